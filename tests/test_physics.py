"""The minimum-energy expert (eq. 12-19): each energy term against hand-computed cases, the batch API,
the differential-evolution minimum and the open-loop rollout."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from predictors.errors import BadInput
from predictors.metrics import metric_points, score_trial
from predictors.physics import PhysicsConfig, PhysicsExpert, load_physics_config
from predictors.physics.energy import (acceleration_energy, finger_depth, finger_friction_energy, finger_penetration,
                                       friction_energy, gravity_energy, penetration_energy)
from predictors.se3 import rotation_from_rotvec
from predictors.se3 import transform_from_exp, transform_from_rotation_translation
from predictors.formats.trial import FingerGeometry, load_trial

KATANA = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.10)
PROBE = FingerGeometry(shape="cylinder", radius=0.005, length=0.05)
BOX = trimesh.creation.box(extents=(0.10, 0.07, 0.05))
T_BOX_RESTING = transform_from_rotation_translation(np.eye(3), [0.3, 0.0, 0.025])


def finger_at(p) -> np.ndarray:
    return transform_from_rotation_translation(np.eye(3), p)


def test_a_particle_1mm_inside_the_fingertip_adds_C_r_times_1mm():
    # E_r is a plain sum over particles (not divided by N), so one particle adds exactly C_r * 0.001
    C_r = 1000.0
    p = np.array([[0.5, 0.3, 0.2], [0.5 + 0.015 - 0.001, 0.0, 0.2], [0.9, 0.9, 0.2]])  # only the 2nd is inside
    T_f = finger_at([0.5, 0.0, 0.2])
    E = penetration_energy(finger_depth(p, T_f, KATANA)[0], C_r=C_r)
    assert E == pytest.approx(C_r * 0.001, rel=1e-9)
    assert penetration_energy(finger_depth(p[[0, 2]], T_f, KATANA)[0], C_r=C_r) == 0.0


def test_a_particle_1mm_inside_the_fingertip_through_the_expert():
    cfg = load_physics_config().replace(finger_margin=0.0)
    particles = np.array([[0.0, 0.0, 0.0], [0.05 - 0.005, 0.0, 0.0]])  # a centre and one on the +x face
    expert = PhysicsExpert(BOX, KATANA, config=cfg, rng=np.random.default_rng(0), p_object_particles=particles)
    T = finger_at([0.3, 0.0, 0.3])  # in the air: no table terms
    # the fingertip's centre 14 mm from the face particle: the particle is 1 mm inside the sphere
    T_f = finger_at(T[:3, 3] + [0.045 + 0.014, 0.0, 0.0])
    q0 = np.zeros((1, 6))
    E = expert.energy(T, T, T_f, q0)
    E_free = expert.energy(T, T, finger_at([1.0, 1.0, 1.0]), q0)
    assert E[0] - E_free[0] == pytest.approx(cfg.C_r * 0.001, rel=1e-9)


def test_rod_and_probe_penetration():
    T_f = finger_at([0.0, 0.0, 0.0])
    p = np.array([[0.001, 0.0, 0.05],    # 1.5 mm inside the rod (radius 2.5 mm) half way up
                  [0.0, 0.0, 0.2]])      # beyond the rod's end
    np.testing.assert_allclose(finger_penetration(p, T_f, KATANA), [0.0015, 0.0], atol=1e-12)
    q = np.array([[0.003, 0.0, 0.0],     # 2 mm radially inside the probe
                  [0.0, 0.0, 0.024],     # 1 mm inside its top
                  [0.006, 0.0, 0.0]])    # outside
    np.testing.assert_allclose(finger_penetration(q, T_f, PROBE), [0.002, 0.001, 0.0], atol=1e-12)
    # the margin inflates every radius
    np.testing.assert_allclose(finger_penetration(q[2:], T_f, PROBE, margin=0.002), [0.001], atol=1e-12)


def test_a_pure_downward_move_lowers_E_g_by_C_g_g_dz():
    # the paper's sum over N particles lowers by C_g N |g| dz; ours is averaged over N, so by C_g |g| dz
    rng = np.random.default_rng(3)
    p = rng.uniform(0.1, 0.2, size=(50, 3))
    dz = 0.004
    E = gravity_energy(p - [0.0, 0.0, dz], p, C_g=2.0, gravity=9.81)
    assert E == pytest.approx(-2.0 * 9.81 * dz, rel=1e-12)
    assert gravity_energy(p + [0.01, -0.02, 0.0], p, C_g=2.0, gravity=9.81) == pytest.approx(0.0, abs=1e-15)


def test_friction_counts_only_particles_touching_the_table():
    p = np.array([[0.0, 0.0, 0.0005], [0.1, 0.0, 0.0005], [0.0, 0.0, 0.05]])  # two touch, one is high
    d = np.array([0.003, 0.004, 0.0])  # 5 mm sideways
    # averaged over V_f (the two touching particles): C_f * 5 mm
    assert friction_energy(p + d, p, C_f=4.0, contact_distance=0.002) == pytest.approx(4.0 * 0.005)
    # lifting off costs no friction with the tangential form, the full displacement without it
    up = np.array([0.0, 0.0, 0.01])
    assert friction_energy(p + up, p, C_f=4.0, contact_distance=0.002) == pytest.approx(0.0)
    assert friction_energy(p + up, p, C_f=4.0, contact_distance=0.002, tangential=False) == pytest.approx(0.04)
    # in the air: no contact, no friction
    assert friction_energy(p + [0, 0, 0.1] + d, p + [0, 0, 0.1], C_f=4.0, contact_distance=0.002) == 0.0


def test_acceleration_energy_is_zero_at_constant_velocity():
    rng = np.random.default_rng(4)
    p = rng.normal(size=(30, 3))
    v = np.array([0.001, -0.002, 0.0005])
    assert acceleration_energy(p + v, p, p - v, C_a=1.0) == pytest.approx(0.0, abs=1e-15)
    # eq. 14 / N: |mean of (q v - 2 v + v_prev)|
    assert acceleration_energy(p + 2 * v, p, p - v, C_a=3.0) == pytest.approx(3.0 * np.linalg.norm(v))


def test_friction_with_the_finger_counts_tangential_slide_relative_to_the_finger():
    T_f = finger_at([0.0, 0.0, 0.05])
    T_f_next = finger_at([0.002, 0.0, 0.05])  # the finger moves 2 mm along +x
    p = np.array([[0.015 + 0.001, 0.0, 0.05],  # just outside the tip sphere, on its +x side
                  [0.2, 0.0, 0.05]])  # far away: not in contact
    with_finger = p + [0.002, 0.0, 0.0]
    kw = dict(C_ff=1.5, contact_distance=0.002)
    assert finger_friction_energy(with_finger, p, T_f_next, T_f, KATANA, **kw) == pytest.approx(0.0, abs=1e-15)
    # along the probe's axis the normal stays radial: dragged 3 mm along z while the probe moves 2 mm along +x
    p_probe = np.array([[0.005 + 0.001, 0.0, 0.05]])
    along = p_probe + [0.002, 0.0, 0.003]
    assert finger_friction_energy(along, p_probe, T_f_next, T_f, PROBE, **kw) == pytest.approx(1.5 * 0.003)
    # pushed further along the normal than the finger moved: separating, no slide
    away = p + [0.004, 0.0, 0.0]
    assert finger_friction_energy(away, p, T_f_next, T_f, KATANA, **kw) == pytest.approx(0.0, abs=1e-15)


def test_rms_acceleration_matches_the_particles():
    cfg = load_physics_config().replace(acceleration="rms", C_a=2.0)
    ex = PhysicsExpert(BOX, KATANA, config=cfg, rng=np.random.default_rng(0), n_particles=64)
    rng = np.random.default_rng(1)
    T = transform_from_exp(np.r_[0.3, 0.0, 0.025, 0.1, 0.2, 0.3])
    T_prev = transform_from_exp(np.r_[0.299, 0.001, 0.025, 0.1, 0.2, 0.25])
    q = rng.normal(scale=0.01, size=(5, 6))
    far = finger_at([5.0, 5.0, 5.0])
    T_air, T_air_prev = T.copy(), T_prev.copy()
    T_air[2, 3] += 1.0
    T_air_prev[2, 3] += 1.0  # in the air, far from the finger: only E_a and E_g
    E = ex.energy(T_air, T_air_prev, far, q) - cfg.C_g * cfg.gravity * q[:, 2]
    a = ex.particles(ex.apply_motion(T_air[None], q)) - 2 * ex.particles(T_air) + ex.particles(T_air_prev)
    np.testing.assert_allclose(E, 2.0 * np.sqrt((np.linalg.norm(a, axis=-1) ** 2).mean(-1)), rtol=1e-9)


def test_rotation_from_rotvec_matches_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    r = np.concatenate([rng.normal(size=(20, 3)), 1e-6 * rng.normal(size=(5, 3)), np.zeros((1, 3))])
    np.testing.assert_allclose(rotation_from_rotvec(r), Rotation.from_rotvec(r).as_matrix(), atol=1e-12)


@pytest.fixture(scope="module")
def expert() -> PhysicsExpert:
    return PhysicsExpert(BOX, KATANA, rng=np.random.default_rng(7), n_particles=128)


def test_particles_lie_in_the_object(expert):
    assert expert.p_object_particles.shape == (128, 3)
    assert np.all(np.abs(expert.p_object_particles) <= np.array([0.05, 0.035, 0.025]) + 1e-9)


def test_apply_motion_round_trip_and_rotation_about_the_centroid(expert, rng):
    T = transform_from_exp(np.concatenate([rng.normal(scale=0.1, size=(8, 3)), rng.normal(size=(8, 3))], axis=1))
    q = np.concatenate([rng.normal(scale=0.01, size=(8, 3)), rng.normal(scale=0.2, size=(8, 3))], axis=1)
    T_next = expert.apply_motion(T, q)
    np.testing.assert_allclose(expert.motion_from_poses(T, T_next), q, atol=1e-10)
    # the translation part is exactly the centroid's displacement
    np.testing.assert_allclose(expert.centroid(T_next) - expert.centroid(T), q[:, :3], atol=1e-12)


def test_a_motion_leaving_the_finger_is_more_likely_than_staying_inside(expert):
    # the fingertip at t+1 is 4 mm inside the box's -x face, pushing along +x
    T_f = finger_at([0.3 - 0.05 - 0.015 + 0.004, 0.0, 0.025])
    stay, leave = np.zeros(6), np.array([0.006, 0.0, 0.0, 0.0, 0.0, 0.0])
    logp = expert.log_density(T_BOX_RESTING, T_BOX_RESTING, T_f, np.stack([stay, leave]))
    assert logp.shape == (2,)
    assert logp[1] > logp[0]


def test_log_density_broadcasts_over_poses_and_candidates(expert, rng):
    poses = np.stack([T_BOX_RESTING @ transform_from_exp(np.r_[rng.normal(scale=0.002, size=3), 0, 0,
                                                                 rng.normal(scale=0.1)]) for _ in range(5)])
    q = np.concatenate([rng.normal(scale=0.003, size=(5, 7, 3)), rng.normal(scale=0.03, size=(5, 7, 3))], axis=-1)
    T_f = finger_at([0.24, 0.01, 0.03])
    batch = expert.log_density(poses, poses, T_f, q)
    assert batch.shape == (5, 7)
    one_by_one = np.stack([expert.log_density(poses[i], poses[i], T_f, q[i]) for i in range(5)])
    np.testing.assert_allclose(batch, one_by_one, rtol=1e-12, atol=1e-9)
    # one finger per pose, and a shared candidate set for many poses, both broadcast
    fingers = np.repeat(T_f[None], 5, axis=0)
    np.testing.assert_allclose(expert.log_density(poses, poses, fingers, q), batch, rtol=1e-12, atol=1e-9)
    shared = expert.log_density(poses, poses, T_f, q[0])
    assert shared.shape == (5, 7)
    # many poses at once are chunked internally and give the same values
    import predictors.physics.expert as physics

    old, physics._CHUNK_ELEMENTS = physics._CHUNK_ELEMENTS, 7 * 128 * 2
    try:
        np.testing.assert_allclose(expert.log_density(poses, poses, T_f, q), batch, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(expert.log_density(poses, poses, T_f, q[0]), shared, rtol=1e-12, atol=1e-9)
    finally:
        physics._CHUNK_ELEMENTS = old
    # the particle subset used by the optimiser does not change the energy of reachable motions
    subset = expert.relevant_particles(poses[0], T_f, reach=0.02)
    np.testing.assert_allclose(expert.energy(poses[0], poses[0], T_f, q[0], subset=subset),
                               expert.energy(poses[0], poses[0], T_f, q[0]), rtol=1e-12, atol=1e-12)


def test_most_likely_motion_rests_when_nothing_touches(expert):
    q = expert.most_likely_motion(T_BOX_RESTING, T_BOX_RESTING, finger_at([0.0, 0.5, 0.2]),
                                  rng=np.random.default_rng(1))
    assert q.shape == (6,)
    np.testing.assert_allclose(q, 0.0, atol=1e-6)


def test_most_likely_motion_gives_way_to_the_finger(expert):
    T_f_now = finger_at([0.3 - 0.05 - 0.015, 0.0, 0.025])  # touching the -x face
    T_f_next = finger_at([0.3 - 0.05 - 0.015 + 0.003, 0.0, 0.025])  # 3 mm further along +x
    q = expert.most_likely_motion(T_BOX_RESTING, T_BOX_RESTING, T_f_next, rng=np.random.default_rng(2),
                                  T_world_finger=T_f_now)
    assert 0.002 < q[0] < 0.006  # pushed along +x by about the finger's step
    assert abs(q[2]) < 0.001  # neither lifted nor sunk
    E = expert.energy(T_BOX_RESTING, T_BOX_RESTING, T_f_next, np.stack([q, np.zeros(6)]))
    assert E[0] < E[1]


def test_config_rejects_unknown_keys_and_bad_values(tmp_path):
    bad = tmp_path / "physics.yaml"
    bad.write_text("C_r: 1000\nC_x: 3\n")
    with pytest.raises(BadInput, match="unknown key C_x"):
        load_physics_config(bad)
    bad.write_text("kT: -1\n")
    with pytest.raises(BadInput, match="kT must be a non-negative number"):
        load_physics_config(bad)
    bad.write_text("de: {population: 0}\n")
    with pytest.raises(BadInput, match="de.population must be a positive integer"):
        load_physics_config(bad)
    assert load_physics_config().n_particles == 256
    assert isinstance(load_physics_config(), PhysicsConfig)


def test_rollout_beats_static_on_a_real_box_push(box_trial):
    from predictors.rollout import PhysicsPredictor

    trial = load_trial(box_trial)
    prediction = PhysicsPredictor(n_particles=128).predict(trial, rng=np.random.default_rng(0), samples=3)
    assert prediction.T_world_object.shape == (151, 4, 4)
    assert prediction.samples.shape == (3, 151, 4, 4)
    np.testing.assert_allclose(prediction.T_world_object[0], trial.T_world_object_initial)
    score = score_trial(prediction.T_world_object, trial.ground_truth(), metric_points(trial.mesh))
    assert score.moved
    assert score.E_av < 0.6  # static scores exactly 1
