"""Fitting the physics expert (``pushtrack fit``, predictors/physics/fit.py): the support pressure and the
centre of mass in the energy, the central region, and the command on three short committed box trials
(tiny budgets: the fit's quality is measured by docs/physics.md's runs, not here)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry
from predictors.io import config_path
from predictors.physics import PhysicsExpert, load_physics_config
from predictors.physics.energy import support_weights
from predictors.physics.fit import (balanced_mean, central_region, chosen_pass, compass_search, load_fit_trials,
                                    next_log_kT, parameters, validation_split)
from predictors.se3 import transform_from_rotation_translation
from pushtrack.cli import main
from tests.conftest import truncate_trial

SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "sample"
KATANA = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.10)


def test_the_centre_of_pressure_lies_under_the_centre_of_mass():
    rng = np.random.default_rng(3)
    p = np.column_stack([rng.uniform(-0.05, 0.05, 200), rng.uniform(-0.035, 0.035, 200), rng.uniform(0.01, 0.05, 200)])
    p[:80, 2] = 0.0005  # a patch on the table
    com = np.array([0.006, -0.003, 0.02])  # near enough the centre that no weight is clipped at 0
    for rim in (0.0, 0.5, -0.5):
        w = support_weights(p, com, contact_distance=0.002, rim=rim)
        patch = p[:80]
        centre = (w[:80, None] * patch[:, :2]).sum(axis=0) / w[:80].sum()
        np.testing.assert_allclose(centre, com[:2], atol=2e-5)  # the covariance's 1 mm² regulariser
    # without a centre of mass: the radial profile alone, heavier towards the rim for rim > 0
    w = support_weights(p, None, contact_distance=0.002, rim=0.8)
    r = np.linalg.norm(p[:80, :2] - p[:80, :2].mean(axis=0), axis=1)
    assert np.corrcoef(r, w[:80])[0, 1] > 0.9
    np.testing.assert_array_equal(support_weights(p + [0, 0, 0.1], com, contact_distance=0.002, rim=0.5), 1.0)


def test_the_support_profile_spans_a_central_disc_to_a_rim_ring(tmp_path: Path):
    """The fitted range of ``support_rim`` (±8) reaches past ±1: below, the pressure gathers into a shrinking disc
    in the middle, above, into a ring at the rim; the mean distance of the pressure from the patch's centre (the
    moment it resists per unit of force) rises monotonically through the range."""
    rng = np.random.default_rng(5)
    p = np.column_stack([rng.uniform(-0.045, 0.045, 4000), rng.uniform(-0.056, 0.056, 4000), np.zeros(4000)])
    r = np.linalg.norm(p[:, :2] - p[:, :2].mean(axis=0), axis=1)
    ratio = []
    for rim in (-8.0, -4.0, -1.0, 0.0, 1.0, 4.0, 8.0):
        w = support_weights(p, None, contact_distance=0.002, rim=rim)
        ratio.append((w * r).sum() / w.sum() / r.mean())
    assert np.all(np.diff(ratio) > 0)
    assert ratio[0] < 0.65 and ratio[2] > 0.75  # below −1 the pressure gathers where −1 cannot put it
    assert ratio[-1] > 1.4 and ratio[4] < 1.3
    bad = tmp_path / "physics.yaml"
    bad.write_text("support_rim: 9.0\n")
    with pytest.raises(BadInput, match=r"support_rim must be a number in \[-8, 8\], got 9.0"):
        load_physics_config(bad)


def test_an_offset_centre_of_mass_tips_the_box_towards_itself():
    """Tilting a resting box about its +x or −x bottom edge raises its centre of mass less on the side it
    leans to: eq. 15 at the centre of mass."""
    box = trimesh.creation.box(extents=(0.10, 0.07, 0.05))
    config = load_physics_config().replace(com_offset=(0.02, 0.0, 0.0))
    expert = PhysicsExpert(box, KATANA, config=config, n_particles=64)
    T = transform_from_rotation_translation(np.eye(3), [0.3, 0.0, 0.025])
    far = transform_from_rotation_translation(np.eye(3), [0.0, 0.5, 0.3])
    c = expert.centroid(T)
    energies = []
    for side in (1.0, -1.0):
        edge = T[:3, 3] + [side * 0.05, 0.0, -0.025]  # the bottom edge itself: nothing sinks into the table
        angle = side * 0.05  # about y: +x edge down-and-in for side +1
        R = trimesh.transformations.rotation_matrix(angle, [0, 1, 0])[:3, :3]
        t = (R @ (c - edge) + edge) - c  # the centroid's move when turning about the edge
        q = np.concatenate([t, [0.0, angle, 0.0]])[None]
        energies.append(float(expert.energy(T, T, far, q)[0]))
    assert energies[0] < energies[1]  # leaning towards +x, where the mass is, costs less


def test_the_central_region_holds_ninety_percent():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(20, 2))
    centre, radius = central_region(p)
    assert (np.linalg.norm(p - centre, axis=1) <= radius).sum() == 18


@pytest.mark.parametrize("q_of_kT", [
    lambda kT: (kT / 0.0045) ** -2.6,  # steeper than a Gaussian's spread (the Zhou pushes' first two passes)
    lambda kT: (kT / 0.02) ** -0.3,  # flatter
    # no power law: flat above kT = 0.003, steep below
    lambda kT: 0.4 + 0.6 * np.exp(-(kT - 0.003) / 0.002) if kT > 0.003 else 1.0 + (0.003 - kT) * 300,
])
def test_the_kT_search_finds_where_the_percentile_is_one(q_of_kT):
    tried = [(np.log(0.01), np.log(q_of_kT(0.01)))]
    for _ in range(5):
        x = next_log_kT(tried)
        tried.append((x, np.log(q_of_kT(np.exp(x)))))
    best = min(abs(y) for _, y in tried)
    # within 10 % of the 90th percentile's goal after 6 passes (the 90th percentile of 20 trials' ratios is
    # itself no better known)
    assert best < 0.1


@pytest.mark.parametrize("start", [0.01, 0.0058, 0.03])
def test_the_kT_search_closes_in_on_a_cliff(start):
    """The Zhou pushes' shape: q flat about 0.5 above a kT where the samples collapse onto the most likely motion
    and q jumps to 100 or more; after 6 passes the search has been within 15 % of that kT (above it, q < 1)."""
    def q_of_kT(kT):
        return 0.5 + 0.1 * (kT - 0.007) / 0.01 if kT > 0.007 else 150.0

    tried = [(np.log(start), np.log(q_of_kT(start)))]
    for _ in range(5):
        x = next_log_kT(tried)
        tried.append((x, np.log(q_of_kT(np.exp(x)))))
    nearest_above = min(np.exp(x) for x, y in tried if y < 0)
    assert nearest_above < 1.15 * 0.007


def test_the_kT_pass_kept_is_the_one_whose_coverage_is_nearest_ninety_percent():
    # the box's passes at 60 evaluations: q = 1.30 covered 75 % of the training trials, q = 0.75 all of them
    tried = [(np.log(0.01), np.log(0.748), 1.0), (np.log(0.0014), np.log(51.4), 0.1),
             (np.log(0.0028), np.log(1.302), 0.75), (np.log(0.0033), np.log(0.95), 0.95),
             (np.log(0.0036), np.log(0.90), 0.85)]
    assert chosen_pass(tried) == 3  # 0.95 and 0.85 tie on coverage; q 0.95 is nearer 1
    assert chosen_pass(tried[:3]) == 0


def test_the_compass_search_steps_each_constant_both_ways_within_its_budget():
    rng = np.random.default_rng(7)
    target = np.array([0.0, 0.83, rng.uniform(0.2, 0.8)])  # the first at its bound, below the start
    scale = np.array([1.0, 3.0, 0.5])
    points: list[np.ndarray] = []

    def objective(u: np.ndarray) -> float:
        points.append(u.copy())
        return float(np.sum(scale * np.abs(u - target)))  # not smooth at the minimum, like the rollouts' error

    u, value = compass_search(objective, np.full(3, 0.5), max_evaluations=60)
    assert len(points) <= 60 and all(((0.0 <= q) & (q <= 1.0)).all() for q in points)
    np.testing.assert_allclose(u, target, atol=1.0 / 64.0)
    assert value == pytest.approx(min(float(np.sum(scale * np.abs(q - target))) for q in points))
    points.clear()
    compass_search(objective, np.full(3, 0.5), max_evaluations=3)
    assert len(points) == 3


@pytest.fixture(scope="module")
def short_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The three committed box trials cut to 40 steps (each is pushed 3-27 mm by then)."""
    out = tmp_path_factory.mktemp("fit_set") / "set"
    out.mkdir()
    for src in sorted(SAMPLE.iterdir()):
        truncate_trial(src, out / src.name, 40)
    return out


def test_the_objective_weighs_toppled_and_sliding_trials_alike():
    errors = [0.2, 0.2, 0.2, 0.2, 3.0]
    assert balanced_mean(errors, [True, True, True, True, False]) == pytest.approx((0.2 + 3.0) / 2)
    assert balanced_mean(errors, [False] * 5) == pytest.approx(np.mean(errors))  # one kind: the plain mean


def test_a_trial_toppled_when_its_object_tilts_not_when_it_turns(short_set: Path, tmp_path: Path):
    def with_last_pose(name: str, quaternion_xyzw: tuple[float, float, float, float]) -> Path:
        trial = truncate_trial(short_set / "trial_0000", tmp_path / name, 40)
        lines = (trial / "object.txt").read_text().splitlines()
        last = lines[-1].split()
        lines[-1] = " ".join(last[:4] + [f"{v:.9f}" for v in quaternion_xyzw])
        (trial / "object.txt").write_text("\n".join(lines) + "\n")
        return trial

    half = np.sqrt(0.5)
    tipped = with_last_pose("tipped", (half, 0.0, 0.0, half))  # 90 deg about x
    turned = with_last_pose("turned", (0.0, 0.0, half, half))  # 90 deg about the vertical
    trials = load_fit_trials([short_set / "trial_0000", tipped, turned])
    assert [t.toppled for t in trials] == [False, True, False]


def test_fit_writes_a_physics_configuration_that_predict_reads(short_set: Path, tmp_path: Path, capsys):
    out = tmp_path / "fitted.yaml"
    args = ["fit", str(short_set), "--out", str(out), "--evaluations", "4", "--samples", "2", "--kt-trials", "2",
            "--kt-passes", "1", "--jobs", "1", "--seed", "3"]
    assert main(args) == 0
    assert "evaluation 4/4" in capsys.readouterr().err
    raw = yaml.safe_load(out.read_text())
    fitted = raw["fitted"]
    assert fitted["object"] == "box" and fitted["trials"] == 3 and fitted["evaluations"] == 4
    assert fitted["sets"] == [str(short_set)] and fitted["value"] <= fitted["start_value"]
    config = load_physics_config(out)
    assert config.fitted_object == "box" and len(config.com_offset) == 3 and config.kT == raw["kT"]
    again = tmp_path / "again.yaml"
    assert main(args[:3] + [str(again)] + args[4:]) == 0
    assert again.read_text() == out.read_text()  # the same seed, the same file
    # a fitted file of the same object is a warm start: one evaluation keeps the first stage's constants
    warm = tmp_path / "warm.yaml"
    assert main(["fit", str(short_set), "--out", str(warm), "--physics-config", str(out), "--evaluations", "1",
                 "--samples", "2", "--kt-trials", "2", "--kt-passes", "2", "--jobs", "1"]) == 0
    warm_raw = yaml.safe_load(warm.read_text())
    assert [warm_raw[k] for k in ("C_f", "C_ff", "C_a", "com_offset")] == [raw[k] for k in ("C_f", "C_ff", "C_a",
                                                                                            "com_offset")]
    assert warm_raw["fitted"]["base"] == str(out) and len(warm_raw["fitted"]["kT"]["passes"]) == 2
    prediction = tmp_path / "p.txt"
    assert main(["predict", str(short_set / "trial_0001"), "--predictor", "physics", "--physics-config", str(out),
                 "--out", str(prediction)]) == 0
    # on another object: refused, one line
    other = truncate_trial(short_set / "trial_0001", tmp_path / "other", 5)
    meta = json.loads((other / "meta.json").read_text())
    meta["object"]["name"] = "cylinder"
    (other / "meta.json").write_text(json.dumps(meta))
    capsys.readouterr()
    assert main(["predict", str(other), "--predictor", "physics", "--physics-config", str(out),
                 "--out", str(prediction)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fitted on 'box'" in err
    # nor does a fit start from it
    moving = truncate_trial(short_set / "trial_0001", tmp_path / "moving", 40)
    moving_meta = json.loads((moving / "meta.json").read_text())
    moving_meta["object"]["name"] = "cylinder"
    (moving / "meta.json").write_text(json.dumps(moving_meta))
    assert main(["fit", str(moving), "--out", str(tmp_path / "f.yaml"), "--physics-config", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "was fitted on 'box', but the training pushes are of 'cylinder'" in err
    # a fitted file of another format
    raw["fitted"]["format"] = "pushtrack-physics-fit/0"
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(raw))
    assert main(["predict", str(short_set / "trial_0001"), "--predictor", "physics", "--physics-config",
                 str(tmp_path / "old.yaml"), "--out", str(prediction)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "another format" in err


def test_fit_by_compass_search_records_its_method(short_set: Path, tmp_path: Path):
    out = tmp_path / "compass.yaml"
    assert main(["fit", str(short_set), "--out", str(out), "--method", "compass", "--evaluations", "5", "--samples",
                 "0", "--jobs", "1"]) == 0
    fitted = yaml.safe_load(out.read_text())["fitted"]
    assert fitted["method"].startswith("compass search") and fitted["evaluations"] == 5


def test_fit_at_the_fine_resolution_fits_and_writes_that_particle_sample(short_set: Path, tmp_path: Path):
    files = {}
    for resolution in ("base", "fine"):
        files[resolution] = tmp_path / f"{resolution}.yaml"
        assert main(["fit", str(short_set), "--out", str(files[resolution]), "--resolution", resolution,
                     "--evaluations", "1", "--samples", "0", "--jobs", "1"]) == 0
    base, fine = (yaml.safe_load(files[r].read_text()) for r in ("base", "fine"))
    assert [fine[k] for k in ("n_particles", "surface_fraction", "finger_margin")] == [1024, 0.8, 0.0007]
    assert base["n_particles"] == load_physics_config().n_particles != 1024
    assert fine["fitted"]["base"].endswith("with --resolution fine") and not base["fitted"]["base"].endswith("fine")
    # the objective was computed with the fine sample, not only written with it
    assert fine["fitted"]["start_value"] != pytest.approx(base["fitted"]["start_value"], rel=1e-6)
    assert load_physics_config(files["fine"]).n_particles == 1024


def test_fit_refuses_mixed_objects_and_sets_that_never_move(short_set: Path, tmp_path: Path, capsys):
    other = truncate_trial(short_set / "trial_0001", tmp_path / "cyl" / "trial_0000", 5)
    meta = json.loads((other / "meta.json").read_text())
    meta["object"]["name"] = "cylinder"
    (other / "meta.json").write_text(json.dumps(meta))
    assert main(["fit", str(short_set), str(tmp_path / "cyl"), "--out", str(tmp_path / "f.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fit one object at a time" in err
    # the committed trial_0000's box has not moved by step 10
    still = truncate_trial(short_set / "trial_0000", tmp_path / "still" / "trial_0000", 10)
    assert main(["fit", str(still.parent), "--out", str(tmp_path / "f.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nothing to fit" in err
    assert not (tmp_path / "f.yaml").exists()


def test_compiled_sampling_draws_what_numpy_draws(short_set: Path):
    """``rollout_samples(compiled=True)`` (the fit's kT) scores the proposals by the compiled energy: the same
    draws as the numpy energy's, with an off-centre mass and support too."""
    from predictors.formats.trial import load_trial
    from predictors.rollout import rollout_most_likely, rollout_samples

    trial = load_trial(short_set / "trial_0001")
    config = load_physics_config().replace(com_offset=(0.004, 0.001, -0.01), support_rim=0.3)
    expert = PhysicsExpert(trial.mesh, trial.finger, config=config, n_particles=96)
    _, qs = rollout_most_likely(expert, trial.T_world_object_initial, trial.T_world_finger, rng=None)
    drawn = [rollout_samples(expert, trial.T_world_object_initial, trial.T_world_finger, qs, samples=3,
                             rng=np.random.default_rng(5), compiled=compiled) for compiled in (False, True)]
    np.testing.assert_allclose(drawn[0], drawn[1], atol=1e-9)


def test_fit_can_fit_the_friction_power_mean_too(short_set: Path, tmp_path: Path, capsys):
    names = [p.name for p in parameters(np.array([0.1, 0.1, 0.05]), friction_norm=True)]
    assert names[-1] == "friction_norm" and "friction_norm" not in [p.name for p in parameters(np.ones(3))]
    out = tmp_path / "p.yaml"
    # 17 evaluations: the compass's first sweep reaches the eighth constant, p, at the latest
    assert main(["fit", str(short_set), "--out", str(out), "--method", "compass", "--evaluations", "17",
                 "--fit-friction-norm", "--samples", "0", "--jobs", "1"]) == 0
    raw = yaml.safe_load(out.read_text())
    assert raw["fitted"]["constants"][-1] == "friction_norm" and raw["fitted"]["evaluations"] == 17
    assert 1.0 <= raw["friction_norm"] <= 2.0
    assert load_physics_config(out).friction_norm == raw["friction_norm"]
    # without the flag p is the base's, and the file says which constants were fitted
    plain = tmp_path / "plain.yaml"
    assert main(["fit", str(short_set), "--out", str(plain), "--evaluations", "2", "--samples", "0",
                 "--jobs", "1"]) == 0
    plain_raw = yaml.safe_load(plain.read_text())
    assert plain_raw["friction_norm"] == 1.0 and "friction_norm" not in plain_raw["fitted"]["constants"]
    # the power mean needs the horizontal slides
    base = tmp_path / "normal.yaml"
    base.write_text(yaml.safe_dump({**yaml.safe_load(config_path("predictors", "physics.yaml").read_text()),
                                    "friction_tangential": False}))
    capsys.readouterr()
    assert main(["fit", str(short_set), "--out", str(tmp_path / "f.yaml"), "--physics-config", str(base),
                 "--fit-friction-norm", "--evaluations", "1", "--samples", "0", "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fitting friction_norm needs friction_tangential: true" in err
    assert not (tmp_path / "f.yaml").exists()


def test_the_held_out_trials_are_every_kth_of_each_outcome():
    toppled = [True] * 16 + [False] * 4
    held = validation_split(toppled, 0.25)
    assert np.flatnonzero(held).tolist() == [2, 6, 10, 14, 18]  # four topplers and one slider, not the first
    assert not validation_split([True] * 16 + [False] * 3, 0.25)[16:].any()  # three sliders: all trained on
    assert not validation_split(toppled, 0.0).any()


def test_fit_keeps_the_best_the_held_out_trials_choose(short_set: Path, tmp_path: Path, capsys):
    out = tmp_path / "v.yaml"
    assert main(["fit", str(short_set), "--out", str(out), "--method", "compass", "--evaluations", "8",
                 "--validation", "0.5", "--samples", "0", "--jobs", "1"]) == 0
    err = capsys.readouterr().err
    scored = [(int(m[1]), float(m[2])) for m in re.finditer(r"^fit: evaluation (\d+): training \S+, held out (\S+)",
                                                             err, re.MULTILINE)]
    assert scored[0][0] == 1  # the start is among the candidates
    fitted = yaml.safe_load(out.read_text())["fitted"]
    v = fitted["validation"]
    assert v["trials"] == 1 and len(fitted["per_trial"]) == 2 and v["per_trial"][0]["trial"].endswith("trial_0001")
    assert (v["kept_evaluation"], v["value"]) == pytest.approx(min(scored, key=lambda e: e[1]), abs=1e-4)  # as logged
    assert v["start_value"] == pytest.approx(scored[0][1], abs=1e-4)
    # a share out of range, and too few trials to hold any out: one line each, exit 2
    for share, message in (("0.6", "must lie in"), ("0.25", "too few to hold out")):
        assert main(["fit", str(short_set), "--out", str(tmp_path / "f.yaml"), "--validation", share,
                     "--evaluations", "2", "--samples", "0", "--jobs", "1"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err
