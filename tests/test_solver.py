"""The deterministic solver of eq. 12 (predictors/physics/solver.py, kernels.py) and the deterministic
particles (predictors/physics/particles.py): the compiled energy against the numpy one, its gradient
against finite differences, the minimum against a long differential evolution, rest, and seed-independence
of ``pushtrack predict``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry
from predictors.formats.tum import read_tum
from predictors.geometry import inside_mesh
from predictors.io import config_path
from predictors.physics import PhysicsExpert, load_physics_config
from predictors.physics import kernels
from predictors.physics.energy import friction_energy
from predictors.physics.particles import object_particles, place_surface, place_volume
from predictors.physics.solver import LocalSolver
from predictors.se3 import rotation_from_rotvec, transform_from_rotation_translation
from pushtrack.cli import main

KATANA = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.10)
PROBE = FingerGeometry(shape="cylinder", radius=0.005, length=0.05)
BOX = trimesh.creation.box(extents=(0.10, 0.07, 0.05))
T_BOX = transform_from_rotation_translation(np.eye(3), [0.3, 0.0, 0.025])


def finger_at(p) -> np.ndarray:
    return transform_from_rotation_translation(np.eye(3), p)


def pushed_step(finger: FingerGeometry):
    """A resting box whose -x face the finger (2 mm inside it at t, 1.5 mm further at t+1; the thin probe
    4 mm, so that it reaches a particle of the face) pushes along +x, a little off its centre line:
    T, T_prev, T_finger, T_finger_next."""
    if finger.shape == "sphere_rod":
        x, y, z = 0.3 - 0.05 - finger.tip_radius + 0.002, 0.01, 0.02
    else:
        x, y, z = 0.3 - 0.05 - finger.radius + 0.004, 0.005, 0.0
    return T_BOX, T_BOX, finger_at([x, y, z]), finger_at([x + 0.0015, y, z])


def kernel_args(expert: PhysicsExpert, T, T_prev, T_f, T_f_next, *, friction: bool = True):
    R_now = T[:3, :3]
    D = expert._p_object_offsets @ R_now.T
    c = expert.centroid(T)
    k = kernels.pack_constants(expert.config, expert.finger, finger_friction=friction)
    step = T_f_next[:3, 3] - T_f[:3, 3]
    W, m = expert.support(T, np.arange(expert.n_particles))
    return (D, D, c, c - expert.centroid(T_prev), T_prev[:3, :3] @ R_now.T, R_now @ expert._second_moment @ R_now.T,
            np.ascontiguousarray(T_f_next[:3, :3]), np.ascontiguousarray(T_f_next[:3, 3]), step, k, W, m)


# a fitted file's centre of mass and support pressure (predictors/physics/fit.py)
OFF_CENTRE = dict(com_offset=(0.004, -0.003, -0.01), support_rim=0.4)


@pytest.mark.parametrize("finger", [KATANA, PROBE], ids=["sphere_rod", "cylinder"])
@pytest.mark.parametrize("acceleration", ["rms", "sum"])
@pytest.mark.parametrize("tangential", [True, False])
@pytest.mark.parametrize("support", [{}, OFF_CENTRE], ids=["uniform", "off-centre"])
def test_the_compiled_energy_is_the_numpy_energy(finger, acceleration, tangential, support):
    config = load_physics_config().replace(acceleration=acceleration, friction_tangential=tangential, **support)
    expert = PhysicsExpert(BOX, finger, config=config, n_particles=96)
    T, T_prev, T_f, T_f_next = pushed_step(finger)
    T_prev = T_prev.copy()
    T_prev[:3, 3] -= [0.001, 0.0005, 0.0]  # it was moving
    rng = np.random.default_rng(0)
    Q = np.concatenate([rng.normal(scale=0.002, size=(40, 3)), rng.normal(scale=0.03, size=(40, 3))], axis=1)
    Q[0] = 0.0
    for friction, T_now in ((True, T_f), (False, None)):
        E = kernels.energies(Q, *kernel_args(expert, T, T_prev, T_f, T_f_next, friction=friction))
        np.testing.assert_allclose(E, expert.energy(T, T_prev, T_f_next, Q, T_world_finger=T_now),
                                   rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("finger", [KATANA, PROBE], ids=["sphere_rod", "cylinder"])
@pytest.mark.parametrize("support", [{}, OFF_CENTRE], ids=["uniform", "off-centre"])
@pytest.mark.parametrize("norm", [1.5, 2.0])
def test_the_compiled_energy_is_the_numpy_energy_with_the_frictions_power_mean(finger, support, norm):
    config = load_physics_config().replace(friction_norm=norm, **support)
    expert = PhysicsExpert(BOX, finger, config=config, n_particles=96)
    T, T_prev, T_f, T_f_next = pushed_step(finger)
    rng = np.random.default_rng(2)
    Q = np.concatenate([rng.normal(scale=0.002, size=(40, 3)), rng.normal(scale=0.03, size=(40, 3))], axis=1)
    E = kernels.energies(Q, *kernel_args(expert, T, T_prev, T_f, T_f_next, friction=True))
    np.testing.assert_allclose(E, expert.energy(T, T_prev, T_f_next, Q, T_world_finger=T_f), rtol=1e-10, atol=1e-12)


def test_the_frictions_power_mean_charges_a_slide_alike_and_a_turn_more():
    """A straight slide moves every particle alike, so any power mean of the slides is the slide; a turn
    moves them unequally, and the mean of order 2 (the root mean square) exceeds the plain one."""
    rng = np.random.default_rng(3)
    p = np.concatenate([rng.uniform(-0.05, 0.05, size=(200, 2)), np.zeros((200, 1))], axis=1)
    slid = p + [0.003, -0.001, 0.0]
    turned = p @ rotation_from_rotvec(np.array([0.0, 0.0, 0.05])).T
    common = dict(C_f=4.0, contact_distance=0.002)
    norms = (1.0, 1.5, 2.0, 4.0)
    for norm in norms:
        assert np.isclose(friction_energy(slid, p, norm=norm, **common), friction_energy(slid, p, **common))
    turning = [friction_energy(turned, p, norm=norm, **common) for norm in norms]
    assert np.all(np.diff(turning) > 0.01 * turning[0]), turning
    slide = np.linalg.norm((turned - p)[:, :2], axis=1)
    assert np.isclose(friction_energy(turned, p, norm=2.0, **common), 4.0 * np.sqrt(np.mean(slide ** 2)))


def test_config_rejects_a_friction_norm_out_of_range_or_without_tangential_friction(tmp_path):
    for text, match in (("friction_norm: 0.5\n", "friction_norm must be in"),
                        ("friction_norm: 2.0\nfriction_tangential: false\n", "needs friction_tangential")):
        path = tmp_path / "physics.yaml"
        path.write_text((config_path("predictors", "physics.yaml").read_text()
                         .replace("friction_norm: 1.0", "#").replace("friction_tangential: true", "#")) + text)
        with pytest.raises(BadInput, match=match):
            load_physics_config(path)


@pytest.mark.parametrize("finger", [KATANA, PROBE], ids=["sphere_rod", "cylinder"])
@pytest.mark.parametrize("support", [{}, OFF_CENTRE], ids=["uniform", "off-centre"])
@pytest.mark.parametrize("norm", [1.0, 2.0])
def test_the_smoothed_energys_gradient_is_its_derivative(finger, support, norm):
    config = load_physics_config().replace(friction_norm=norm, **support)
    expert = PhysicsExpert(BOX, finger, n_particles=96, config=config)
    args = kernel_args(expert, *pushed_step(finger))
    rng = np.random.default_rng(1)
    grad, H = np.empty(6), np.empty((6, 6))
    work = kernels.scratch(len(args[1]))
    eps = 2e-4
    for _ in range(5):
        q = np.concatenate([rng.normal(scale=0.002, size=3) + [0.0015, 0.0, 0.0], rng.normal(scale=0.02, size=3)])
        kernels.evaluate(q, *args, eps, True, grad, H, work)
        fd = np.empty(6)
        for i in range(6):
            h = 1e-8 if i < 3 else 1e-7
            up, down = q.copy(), q.copy()
            up[i] += h
            down[i] -= h
            fd[i] = (kernels.evaluate(up, *args, eps, False, grad.copy(), H.copy(), work)
                     - kernels.evaluate(down, *args, eps, False, grad.copy(), H.copy(), work)) / (2 * h)
        kernels.evaluate(q, *args, eps, True, grad, H, work)
        np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-5 * np.abs(fd).max())
        assert np.linalg.eigvalsh(H).min() > -1e-9 * np.abs(H).max()  # Gauss-Newton: positive semi-definite


@pytest.mark.parametrize("finger", [KATANA, PROBE], ids=["sphere_rod", "cylinder"])
def test_the_minimum_is_as_low_as_a_long_differential_evolution(finger):
    config = load_physics_config()
    expert = PhysicsExpert(BOX, finger, config=config, n_particles=128)
    long_de = config.replace(solver="de", de=dataclasses.replace(config.de, population=64, generations=100,
                                                                   polish=2, tol=0.0))
    de = PhysicsExpert(BOX, finger, config=long_de, p_object_particles=expert.p_object_particles)
    T, T_prev, T_f, T_f_next = pushed_step(finger)
    q = expert.most_likely_motion(T, T_prev, T_f_next, T_world_finger=T_f)
    E = expert.energy(T, T_prev, T_f_next, q[None], T_world_finger=T_f)[0]
    _, E_de = de._minimise(T, T_prev, T_f_next, rng=np.random.default_rng(0), q_start=None, T_world_finger=T_f)
    assert E <= E_de + 1e-6
    if finger is KATANA:  # (the thin probe reaches one of the face's particles, which slips round it instead)
        assert q[0] > 0.001  # it gives way to the finger


def test_an_object_at_rest_with_the_finger_far_stays_exactly_at_rest_and_a_repeat_is_the_same_answer():
    expert = PhysicsExpert(BOX, KATANA, n_particles=128)
    far, far_next = finger_at([0.0, 0.5, 0.2]), finger_at([0.0, 0.499, 0.2])
    # settle first (the box's bottom particles may sit a hair above the table), then it rests
    T, T_prev = T_BOX, T_BOX
    for _ in range(5):
        q = expert.most_likely_motion(T, T_prev, far_next, T_world_finger=far)
        T, T_prev = expert.apply_motion(T, q), T
    for _ in range(3):
        q = expert.most_likely_motion(T, T_prev, far_next, T_world_finger=far)
        assert np.array_equal(q, np.zeros(6))
        T, T_prev = expert.apply_motion(T, q), T
    solver = expert._local
    assert solver.reused >= 2
    fresh = LocalSolver(expert).minimise(T, T_prev, far_next, T_world_finger=far)
    assert np.array_equal(fresh[0], q)


def test_the_solver_draws_nothing():
    expert = PhysicsExpert(BOX, KATANA, n_particles=64)
    T, T_prev, T_f, T_f_next = pushed_step(KATANA)
    a = expert.most_likely_motion(T, T_prev, T_f_next, rng=np.random.default_rng(0), T_world_finger=T_f)
    b = PhysicsExpert(BOX, KATANA, n_particles=64).most_likely_motion(T, T_prev, T_f_next,
                                                                       rng=np.random.default_rng(1),
                                                                       T_world_finger=T_f)
    assert np.array_equal(a, b)


def test_the_local_solver_refuses_the_surface_finger_model():
    config = load_physics_config().replace(finger_model="surface")
    expert = PhysicsExpert(BOX, KATANA, config=config, n_particles=32)
    T, T_prev, T_f, T_f_next = pushed_step(KATANA)
    with pytest.raises(BadInput, match="solver: local needs finger_model: particles"):
        expert.most_likely_motion(T, T_prev, T_f_next, T_world_finger=T_f)


def test_config_rejects_an_unknown_solver_and_placement(tmp_path):
    bad = tmp_path / "physics.yaml"
    bad.write_text("solver: newton\n")
    with pytest.raises(BadInput, match="solver must be 'local'"):
        load_physics_config(bad)
    bad.write_text("particle_placement: grid\n")
    with pytest.raises(BadInput, match="particle_placement must be 'even'"):
        load_physics_config(bad)
    bad.write_text("local: {smoothing_start: 1.0e-6, smoothing_end: 1.0e-3}\n")
    with pytest.raises(BadInput, match="local.smoothing_end must be positive and at most"):
        load_physics_config(bad)


# -- the particles ------------------------------------------------------------------------------------------


def test_even_particles_are_the_same_every_time_and_spread_evenly():
    mesh = trimesh.creation.cylinder(radius=0.035, height=0.1, sections=48)
    a = object_particles(mesh, 128, surface_fraction=0.5)
    b = object_particles(mesh, 128, surface_fraction=0.5)
    assert np.array_equal(a, b)
    volume, surface = place_volume(mesh, 64), place_surface(mesh, 64)
    np.testing.assert_array_equal(a, np.concatenate([volume, surface]))
    assert inside_mesh(mesh, volume).all()
    _, distance, _ = trimesh.proximity.closest_point(mesh, surface)
    assert distance.max() < 1e-9
    # evenly: no two surface points closer than half the mean nearest-neighbour spacing (a uniform random draw
    # of 64 puts its closest pair a few millimetres apart)
    gaps = np.linalg.norm(surface[:, None] - surface[None], axis=-1) + np.eye(len(surface))
    nearest = gaps.min(axis=1)
    assert nearest.min() > 0.5 * nearest.mean()


def test_random_particles_follow_the_generator():
    a = object_particles(BOX, 64, surface_fraction=0.5, placement="random", rng=np.random.default_rng(0))
    b = object_particles(BOX, 64, surface_fraction=0.5, placement="random", rng=np.random.default_rng(1))
    assert a.shape == (64, 3) and not np.array_equal(a, b)


# -- the command ----------------------------------------------------------------------------------------------


def test_predict_writes_the_same_trajectory_for_every_seed_and_samples_that_follow_it(short_trial, tmp_path,
                                                                                        capsys):
    for seed in ("0", "1"):
        assert main(["predict", str(short_trial), "--predictor", "physics", "--out", str(tmp_path / f"p{seed}.txt"),
                     "--samples", "3", "--seed", seed]) == 0
    capsys.readouterr()
    assert (tmp_path / "p0.txt").read_text() == (tmp_path / "p1.txt").read_text()
    _, T = read_tum(tmp_path / "p0.txt")
    assert np.linalg.norm(T[-1, :3, 3] - T[0, :3, 3]) > 0.002  # it was pushed
    with np.load(tmp_path / "p0.samples.npz") as zero, np.load(tmp_path / "p1.samples.npz") as one:
        assert not np.allclose(zero["poses"], one["poses"])
