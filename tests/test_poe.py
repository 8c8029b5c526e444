"""The learned experts, the product of experts, the model file and the learn / experiment commands."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from predictors.errors import BadInput
from predictors.se3 import motion_about_centre
from predictors.poe import PoEModel, PoEPredictor, load_poe_settings, train
from predictors.poe.predictor import body_motions_of_candidates, candidates_from_body_motions, maximise
from predictors.se3 import invert_transform, pq_from_transform, transform_from_exp
from predictors.formats.trial import load_trial
from tests.conftest import truncate_trial


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pushtrack.cli", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def small_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three real-world box trials cut to 60 steps (the finger reaches and pushes the box)."""
    from sim.objects import load_object
    from sim.record import record_set
    from sim.scene import load_scene_config
    from sim.worlds import load_world

    raw = tmp_path_factory.mktemp("raw")
    paths = record_set(raw, load_object("box"), load_world("real"), load_scene_config(), trials=3, seed=11,
                       video=False)
    out = tmp_path_factory.mktemp("set")
    for p in paths:
        truncate_trial(p, out / p.name, 60)
    return out


@pytest.fixture(scope="module")
def model(small_set: Path) -> PoEModel:
    trials = [load_trial(p) for p in sorted(small_set.iterdir())]
    return train(trials, rng=np.random.default_rng(0), settings=load_poe_settings())


def test_body_motions_of_candidates_is_eq_7b():
    rng = np.random.default_rng(1)
    q = np.concatenate([rng.normal(scale=0.01, size=(5, 3)), rng.normal(scale=0.1, size=(5, 3))], axis=1)
    c = rng.normal(size=3)
    T_world_X = transform_from_exp(np.concatenate([rng.normal(size=(3, 3)), rng.normal(size=(3, 3))], axis=1))
    p, quat = body_motions_of_candidates(q, c, T_world_X)
    for s in range(5):
        T_in = motion_about_centre(q[s], c)
        for f in range(3):
            p_ref, q_ref = pq_from_transform(invert_transform(T_world_X[f]) @ T_in @ T_world_X[f])
            assert np.allclose(p[s, f], p_ref, atol=1e-12)
            assert abs(abs(quat[s, f] @ q_ref) - 1) < 1e-12
    back = candidates_from_body_motions(p[:, 1], quat[:, 1], T_world_X[1], c)
    assert np.allclose(back, q, atol=1e-10)


def test_differential_evolution_finds_a_known_maximum():
    target = np.array([0.001, -0.002, 0.0005, 0.01, 0.0, -0.02])
    scale = np.array([1e-3] * 3 + [1e-2] * 3)
    f = lambda X: -(((X - target) / scale) ** 2).sum(-1)  # noqa: E731
    settings = load_poe_settings().replace(generations=60, tol=1e-9)
    X, fx = maximise(f, np.zeros(6), np.array([0.005] * 3 + [0.06] * 3), np.zeros((0, 6)),
                     rng=np.random.default_rng(2), settings=settings)
    assert np.allclose(X[np.argmax(fx)], target, atol=0.05 * scale.max())


def test_model_file_round_trip_and_metadata(model: PoEModel, tmp_path: Path):
    path = tmp_path / "m.npz"
    model.save(path)
    loaded = PoEModel.load(path)
    assert loaded.objects == ["box"] and loaded.world == "real" and loaded.n_trials == 3
    for name, kde in model.experts.items():
        assert np.array_equal(loaded.experts[name].p, kde.p)
        assert loaded.experts[name].bandwidths == kde.bandwidths
    with np.load(path, allow_pickle=False) as data:  # loads without pickle
        assert str(data["format"]) == "pushtrack-poe/1"


def test_model_file_of_another_version_is_bad_input(model: PoEModel, tmp_path: Path):
    path = tmp_path / "m.npz"
    model.save(path)
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["format"] = np.array("pushtrack-poe/0")
    np.savez(tmp_path / "old.npz", **arrays)
    with pytest.raises(BadInput, match="model format must be 'pushtrack-poe/1', got 'pushtrack-poe/0'"):
        PoEModel.load(tmp_path / "old.npz")
    r = _cli("evaluate", str(tmp_path), "--predictor", "poe",
             "--model", str(tmp_path / "old.npz"))
    assert r.returncode == 2 and "model format must be" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_predicting_a_training_trial_beats_static(model: PoEModel, small_set: Path):
    """On a trial it was trained on, the learned product must follow the push (a sanity check)."""
    from predictors.metrics import metric_points, score_trial

    trial = load_trial(sorted(small_set.iterdir())[0])
    prediction = PoEPredictor(model).predict(trial, rng=np.random.default_rng(3), samples=2)
    assert prediction.T_world_object.shape == (61, 4, 4) and prediction.samples.shape == (2, 61, 4, 4)
    score = score_trial(prediction.T_world_object, trial.ground_truth(), metric_points(trial.mesh))
    assert score.moved and score.E_av < 0.9  # static scores 1


def test_learn_predict_evaluate_commands(small_set: Path, tmp_path: Path):
    model = tmp_path / "m.npz"
    r = _cli("learn", str(small_set), "--out", str(model))
    assert r.returncode == 0, r.stderr
    assert "trained on 3 trials of box (real)" in r.stdout
    trial = sorted(small_set.iterdir())[1]
    out = tmp_path / "p.txt"
    r = _cli("predict", str(trial), "--predictor", "poe", "--model", str(model), "--with-physics", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert len([l for l in out.read_text().splitlines() if l and not l.startswith("#")]) == 61
    r = _cli("evaluate", str(trial), "--predictor", "poe", "--model", str(model), "--json", str(tmp_path / "r.json"))
    assert r.returncode == 0, r.stderr


def test_learn_without_trials_or_model_is_bad_input(tmp_path: Path, small_set: Path):
    (tmp_path / "empty").mkdir()
    r = _cli("learn", str(tmp_path / "empty"), "--out", str(tmp_path / "m.npz"))
    assert r.returncode == 2 and "holds no trials" in r.stderr
    assert not (tmp_path / "m.npz").exists()
    r = _cli("evaluate", str(small_set), "--predictor", "poe")
    assert r.returncode == 2 and "needs a model file" in r.stderr
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    r = _cli("evaluate", str(small_set), "--predictor", "poe", "--model", str(tmp_path / "junk.npz"))
    assert r.returncode == 2 and "not a readable .npz" in r.stderr


def test_experiment_folds_larger_than_trials_is_bad_input(tmp_path: Path):
    r = _cli("experiment", "fig9", "--objects", "box", "--trials", "3", "--folds", "5", "--out", str(tmp_path / "x"))
    assert r.returncode == 2
    assert "--folds: 5 folds need at least 5 trials, but --trials is 3" in r.stderr
    assert not (tmp_path / "x").exists()
    r = _cli("experiment", "fig9", "--objects", "nosuchthing", "--trials", "3", "--folds", "2", "--out", str(tmp_path / "y"))
    assert r.returncode == 2


def test_residual_motions_keep_the_kernel_distance_and_invert():
    """The residual of a motion after the previous one is a shift and a left multiplication: two motions'
    residuals after the same previous motion are as far apart as the motions (the density is unchanged)."""
    from predictors.experts import previous_motion_conditions, residual_motions
    from predictors.se3 import quaternion_products, quaternions_from_rotvecs

    rng = np.random.default_rng(4)
    p = rng.normal(scale=1e-3, size=(2, 3))
    quat = quaternions_from_rotvecs(rng.normal(scale=0.02, size=(2, 3)))
    p_prev, quat_prev = rng.normal(scale=1e-3, size=3), quaternions_from_rotvecs(rng.normal(scale=0.02, size=3))
    r_p, r_quat = residual_motions(p, quat, p_prev, quat_prev)
    assert np.allclose(r_p[0] - r_p[1], p[0] - p[1])
    assert np.isclose(abs(r_quat[0] @ r_quat[1]), abs(quat[0] @ quat[1]))
    assert np.allclose(quaternion_products(quat_prev, r_quat), quat) or np.allclose(
        quaternion_products(quat_prev, r_quat), -quat)
    T_world_X = transform_from_exp(rng.normal(size=(3, 6)))
    c, q_prev = previous_motion_conditions(T_world_X, np.broadcast_to(np.eye(4), (3, 4, 4)))
    assert np.allclose(c, 0.0) and np.allclose(np.abs(q_prev[:, 3]), 1.0)
    rotvec = np.array([0.01, -0.02, 0.005])
    T_in = motion_about_centre(np.concatenate([[0.001, 0.0, 0.0], rotvec]), np.zeros(3))
    c, _ = previous_motion_conditions(np.eye(4)[None], T_in[None])
    assert np.allclose(c[0, 3:], rotvec, atol=1e-12)


def test_previous_motion_residual_and_lever_settings_train_and_predict(small_set: Path):
    """With the previous motion in the conditioning, residual kernels and the lever arm, the experts gain the
    dimensions they should and still follow a push they were trained on."""
    from predictors.metrics import metric_points, score_trial

    trials = [load_trial(p) for p in sorted(small_set.iterdir())]
    settings = load_poe_settings(previous_motion=True, residual=True, local_lever=True,
                                 per_dimension_bandwidths=True)
    model = train(trials, rng=np.random.default_rng(0), settings=settings)
    assert model.experts["global"].conditions.shape[1] == 10 + 6
    assert model.experts["local"].conditions.shape[1] == 9 + 3 + 6
    assert model.experts["environment"].conditions.shape[1] == 4 + 6
    assert len(set(model.experts["local"].bandwidths.h)) > 6  # a width per dimension
    prediction = PoEPredictor(model).predict(trials[0], rng=np.random.default_rng(3))
    score = score_trial(prediction.T_world_object, trials[0].ground_truth(), metric_points(trials[0].mesh))
    assert score.moved and score.E_av < 0.9


def test_experts_setting_chooses_the_factors(model: PoEModel, small_set: Path):
    trial = load_trial(sorted(small_set.iterdir())[0])
    predictor = PoEPredictor(model, settings=model.settings.replace(experts=("local",)))
    T = trial.ground_truth()[30]
    step = predictor.experts_at(T, trial.T_world_finger[30, :3, 3], trial.T_world_finger[31, :3, 3],
                                mesh=trial.mesh, finger=trial.finger, T_object_patch=predictor.patches(trial.mesh))
    assert [slot[0] for slot in step.slots] == [model.experts["local"]]
    empty = PoEPredictor(model, settings=model.settings.replace(experts=()))
    step = empty.experts_at(T, trial.T_world_finger[30, :3, 3], trial.T_world_finger[31, :3, 3],
                            mesh=trial.mesh, finger=trial.finger, T_object_patch=predictor.patches(trial.mesh))
    assert step.slots == [] and np.array_equal(step.log_density(np.zeros((4, 6)), np.zeros(3)), np.zeros(4))
    with pytest.raises(BadInput, match="experts must be a list of distinct names"):
        load_poe_settings(experts=["global", "physics"])


def test_physics_seed_makes_the_product_no_worse_than_the_boltzmann_minimum(model: PoEModel, small_set: Path):
    """With ``physics_seed`` the Boltzmann expert's own minimum is a candidate of the step's search, and the
    DE keeps the best it saw: with no learned expert the product's maximum is then at least as likely as it."""
    from predictors.physics import PhysicsExpert

    trial = load_trial(sorted(small_set.iterdir())[0])
    truth, Tf = trial.ground_truth(), trial.T_world_finger
    t = 40
    physics = PhysicsExpert(trial.mesh, trial.finger, rng=np.random.default_rng(0), n_particles=64)
    c = physics.centroid(truth[t])
    q_prev = physics.motion_from_poses(truth[t - 1], truth[t])
    for seeded in (False, True):
        predictor = PoEPredictor(model, settings=model.settings.replace(experts=(), physics_seed=seeded,
                                                                        finger_friction=True))
        step = predictor.experts_at(truth[t], Tf[t, :3, 3], Tf[t + 1, :3, 3], mesh=trial.mesh, finger=trial.finger,
                                    T_object_patch=predictor.patches(trial.mesh))
        kwargs = dict(physics=physics, T_world_object=truth[t], T_world_object_prev=truth[t - 1],
                      T_world_finger=Tf[t], T_world_finger_next=Tf[t + 1])
        X, fx = predictor.search(step, c, q_prev=q_prev, rng=np.random.default_rng(1), **kwargs)
        f = predictor.objective(step, c, **kwargs)
        assert np.allclose(f(X), fx)
        if seeded:
            q_phys = physics.most_likely_motion(truth[t], truth[t - 1], Tf[t + 1], q_start=q_prev,
                                                T_world_finger=Tf[t])
            assert fx.max() >= f(q_phys[None])[0] - 1e-9


def test_a_contact_frame_exists_when_the_normal_is_vertical_and_along_the_object_s_x_axis():
    """A lying tall box touched on top, its own x axis pointing up: neither the world's up nor the object's x
    gives the frame an x axis (a fig9 tallbox trial's training features failed there)."""
    from predictors.experts import frames_from_normals

    up = np.array([[0.0, 0.0, 1.0], [0.0, 0.1, 1.0] / np.hypot(0.1, 1.0)])
    T = frames_from_normals(np.zeros((2, 3)), up, np.broadcast_to([0.0, 0.0, 1.0], (2, 3)),
                            np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]))
    for R in T[:, :3, :3]:
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(T[:, :3, 2], up)
    # where the fallback gives an x axis, it is the one used, as before
    np.testing.assert_allclose(T[1, :3, 0], [1.0, 0.0, 0.0])
