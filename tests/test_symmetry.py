"""The unobservable spin of symmetric objects (tracker/spin/symmetry.py), the filter's calls of its motion
model's hooks, and the filter's retry with a wider proposal (tracker/filter.py)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from predictors.physics import PhysicsExpert, load_physics_config
from predictors.formats.trial import FingerGeometry
from predictors.se3 import apply_motion_about_centre
from tracker.filter import ParticleFilter
from tracker.motion import ConstantVelocityMotion, PhysicsMotion
from tracker.spin.symmetry import SpinConditioner, spin_between, spin_transforms, symmetry_axis_from_mesh, with_spin_of

FINGER = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.1)
CYLINDER = trimesh.creation.cylinder(radius=0.035, height=0.1, sections=32)
AXIS_TEST = dict(points=4000, tolerance=0.03)  # the symmetry test's settings (configs/tracking.yaml spin.symmetry_*)
SEARCH = dict(window=0.06, points=25)  # the expert's spin search (spin.search_*)
# the filter's settings (configs/tracking.yaml filter), with retries off unless a test asks for them
FILTER = dict(resample_fraction=0.5, retry_margin=None, retry_spreads=(3.0, 9.0), retry_window=10, retry_simulated=True)


def test_a_cylinder_has_its_axis_and_a_box_or_a_flap_has_none():
    rng = np.random.default_rng(0)
    assert np.allclose(symmetry_axis_from_mesh(CYLINDER, rng=rng, **AXIS_TEST), [0.0, 0.0, 1.0], atol=1e-6)
    lying = CYLINDER.copy()
    lying.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    assert np.allclose(symmetry_axis_from_mesh(lying, rng=rng, **AXIS_TEST), [1.0, 0.0, 0.0], atol=1e-6)
    # a square prism has two equal moments of inertia, like a cylinder, but is not symmetric
    assert symmetry_axis_from_mesh(trimesh.creation.box(extents=(0.05, 0.05, 0.1)), rng=rng, **AXIS_TEST) is None
    assert symmetry_axis_from_mesh(trimesh.creation.box(extents=(0.1, 0.07, 0.05)), rng=rng, **AXIS_TEST) is None


def test_a_spin_transform_turns_about_the_axis_through_the_centre():
    centre = np.array([0.01, 0.02, 0.0])
    M = spin_transforms(np.array([0.0, 0.0, 1.0]), centre, np.array([0.0, np.pi / 2]))
    assert np.allclose(M[0], np.eye(4))
    assert np.allclose(M[1, :3, :3] @ (centre + [0.01, 0, 0]) + M[1, :3, 3], centre + [0, 0.01, 0])


def test_spin_between_finds_the_twist_and_ignores_the_tilt():
    rng = np.random.default_rng(3)
    axis, centre = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.01])
    T_a = np.tile(np.eye(4), (5, 1, 1))
    T_a[:, :3, :3] = Rotation.random(5, random_state=rng.integers(1 << 31)).as_matrix()
    T_a[:, :3, 3] = rng.normal(scale=0.1, size=(5, 3))
    twist = rng.uniform(-3.0, 3.0, size=5)
    tilt = np.tile(np.eye(4), (5, 1, 1))
    tilt[:, :3, :3] = Rotation.from_rotvec(np.c_[rng.uniform(-0.3, 0.3, size=(5, 2)), np.zeros(5)]).as_matrix()
    T_b = T_a @ spin_transforms(axis, centre, twist) @ tilt
    # a tilt about an axis across the symmetry axis, after the twist, is the swing: it leaves the twist
    assert np.allclose(spin_between(T_a, T_b, axis), twist)
    assert np.allclose(spin_between(T_a, T_a @ tilt, axis), 0.0)
    # a given b's spin: b's twist, not its tilt
    assert np.allclose(with_spin_of(T_a, T_b, axis, centre), T_a @ spin_transforms(axis, centre, twist))


def _at(x: float, y: float = 0.0, z: float = 0.05) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _pushed_cylinder(slide: float = 0.002):
    """An upright cylinder pushed along +x, 1 mm per step, by a fingertip on its side that also moves
    ``slide`` along y per step: the estimates at t−2, t−1, t and the finger at t−1, t."""
    config = load_physics_config(overrides={"finger_model": "surface", "C_ff": 2.0, "finger_contact": 0.005,
                                            "solver": "de"})  # as configs/tracking.yaml
    # points symmetric about the axis: 16 drawn, 8 turned copies of each, so that the test sees the
    # conditioner and not the draw (a random draw's table contacts prefer one spin; see tracker/spin/symmetry.py)
    seeds = PhysicsExpert(CYLINDER, FINGER, config=config, rng=np.random.default_rng(0), n_particles=16)
    turns = spin_transforms(np.array([0.0, 0.0, 1.0]), np.zeros(3), 2 * np.pi * np.arange(8) / 8)
    points = np.concatenate([seeds.p_object_particles @ M[:3, :3].T for M in turns])
    expert = PhysicsExpert(CYLINDER, FINGER, config=config, rng=np.random.default_rng(0), p_object_particles=points)
    # tip centre 5 cm behind the axis (touching the side), 1 cm above the centre
    return expert, (_at(-0.001), _at(0.0), _at(0.001)), (_at(-0.05, 0.0, 0.06), _at(-0.049, slide, 0.06))


def test_the_most_likely_spin_rolls_the_side_along_with_the_finger():
    expert, (T2, T1, T0), (F1, F0) = _pushed_cylinder(0.002)
    spin = SpinConditioner(expert, np.array([0.0, 0.0, 1.0]), np.zeros(3), **SEARCH)
    angle = spin.most_likely_spin(T0, T1, T2, F1, F0)
    # the side at -x moves along +y with the finger when the cylinder turns clockwise seen from above:
    # -2 mm / 35 mm if it rolled without slipping; the table's friction resists part of it
    assert -0.002 / 0.035 * 1.05 < angle < -0.002 / 0.035 * 0.2, angle
    # with the finger sliding the other way the cylinder turns the other way
    expert, (T2, T1, T0), (F1, F0) = _pushed_cylinder(-0.002)
    assert SpinConditioner(expert, np.array([0.0, 0.0, 1.0]), np.zeros(3), **SEARCH).most_likely_spin(
        T0, T1, T2, F1, F0) == pytest.approx(-angle, rel=0.3)


def test_the_filter_turns_every_particle_by_the_conditioned_spin_and_keeps_their_weights():
    expert, (T2, T1, T0), (F1, F0) = _pushed_cylinder(0.002)
    axis = np.array([0.0, 0.0, 1.0])
    motion = PhysicsMotion(expert, expert.p_object_centroid, spin=SpinConditioner(expert, axis, np.zeros(3), **SEARCH))
    pf = ParticleFilter(motion, T1, n_particles=50, rng=np.random.default_rng(3), **FILTER)
    pf._estimates = (T1, T2)  # in steady motion along +x
    result = pf.step(F1, F0, lambda P: -1000.0 * np.linalg.norm(P[:, :3, 3] - T0[:3, 3], axis=1))
    yaw = np.arctan2(result.T_world_object[1, 0], result.T_world_object[0, 0])
    assert yaw < -0.01  # turned with the finger although the likelihood does not see spin
    assert np.all(np.isfinite(pf.particles.T_world_object))


def _jump_likelihood(target):
    return lambda P: -2000.0 * np.linalg.norm(P[:, :3, 3] - target, axis=1)


@pytest.mark.parametrize("retry", [True, False])
def test_a_frame_explained_badly_is_proposed_again_wider(retry):
    """The object jumps 3 cm in one frame: only the retry's wider proposal reaches it at once."""
    motion = ConstantVelocityMotion(np.zeros(3), sigma_translation=0.002, sigma_rotation=0.0)
    pf = ParticleFilter(motion, np.eye(4), n_particles=200, rng=np.random.default_rng(0),
                        **{**FILTER, "retry_margin": 2.0 if retry else None})
    for _ in range(5):  # at rest: a reference of well explained frames
        pf.step(np.eye(4), np.eye(4), _jump_likelihood(np.zeros(3)))
    target = np.array([0.03, 0.0, 0.0])
    result = pf.step(np.eye(4), np.eye(4), _jump_likelihood(target))
    error = np.linalg.norm(result.T_world_object[:3, 3] - target)
    if retry:
        assert error < 0.008 and pf.retries >= 1, error
    else:
        assert error > 0.02 and pf.retries == 0, error


class _NoDensity:
    """A flat density over q (stands in for a density expert): only the proposal decides."""

    def log_density_near(self, T, T_prev, Tf, q, *, T_world_object_mean, T_world_finger=None):
        return np.zeros(q.shape[:-1])

    def apply_motion(self, T, q):
        return apply_motion_about_centre(T, q, np.zeros(3))

    def most_likely_motion(self, T, T_prev, Tf, *, rng, T_world_finger=None, window_scale=1.0):
        return np.zeros(6)  # a quasi-static expert that foresees no motion


class _SimulationThatKnows:
    """A simulated step (stands in for tracker.simulation.TrialSimulation): it lands on ``target``."""

    def __init__(self, target):
        self.target, self.calls = target, 0

    def step(self, T_prev, T, Tf_prev, Tf, *, lift=True):
        self.calls += 1
        out = np.array(T, dtype=float)
        out[:3, 3] = self.target
        return out


def _never_tipping(simulation):
    """A simulated branch used only by the filter's retry (its tilt gate never opens)."""
    from tracker.motion import SimulatedBranch

    return SimulatedBranch(simulation, np.array([[0.0, 0.0, -1.0]]), tilt=np.pi, share=0.5)


@pytest.mark.parametrize("simulated", [True, False])
def test_a_badly_explained_frame_is_proposed_again_around_the_simulated_step(simulated):
    target = np.array([0.03, 0.0, 0.0])
    simulation = _SimulationThatKnows(target)
    motion = PhysicsMotion(_NoDensity(), np.zeros(3), sigma_translation=0.002, sigma_rotation=1e-6,
                           simulated=_never_tipping(simulation))
    pf = ParticleFilter(motion, np.eye(4), n_particles=100, rng=np.random.default_rng(0),
                        **{**FILTER, "retry_margin": 2.0, "retry_spreads": (), "retry_simulated": simulated})
    for _ in range(5):  # at rest: a reference of well explained frames
        pf.step(np.eye(4), np.eye(4), _jump_likelihood(np.zeros(3)))
    calls = simulation.calls
    result = pf.step(np.eye(4), np.eye(4), _jump_likelihood(target))
    error = np.linalg.norm(result.T_world_object[:3, 3] - target)
    if simulated:
        assert error < 0.004 and simulation.calls == calls + 1 and pf.retries == 1, error
    else:
        assert error > 0.02 and simulation.calls == calls and pf.retries == 0, error


def test_every_motion_model_answers_the_filter_s_hooks():
    """The filter calls ``simulates``, ``propose_simulated``, ``propose_towards`` and ``condition_unobserved``
    on any motion model (the MotionModel protocol); a model without a simulator says so and refuses to
    simulate."""
    from tracker.motion import Particles
    from tracker.spin.quasi_static import QuasiStaticSpin

    walk = ConstantVelocityMotion(np.zeros(3), sigma_translation=0.002, sigma_rotation=0.0)
    particles = Particles(np.tile(np.eye(4), (3, 1, 1)), np.tile(np.eye(4), (3, 1, 1)), np.full(3, -np.log(3)))
    assert walk.simulates is False
    assert walk.condition_unobserved(np.eye(4), np.eye(4), np.eye(4), np.eye(4), np.eye(4)) is None
    with pytest.raises(ValueError, match="no simulator"):
        walk.propose_simulated(particles, np.eye(4), np.eye(4), rng=np.random.default_rng(0))
    T_target = _at(0.03, 0.0, 0.0)
    moved, _ = walk.propose_towards(particles, T_target, np.eye(4), np.eye(4), rng=np.random.default_rng(0))
    assert np.allclose(moved[:, :3, 3], T_target[:3, 3], atol=0.01)
    expert, (T2, T1, T0), (F1, F0) = _pushed_cylinder(0.002)
    axis = np.array([0.0, 0.0, 1.0])
    energy = SpinConditioner(expert, axis, np.zeros(3), **SEARCH)
    quasi_static = QuasiStaticSpin(CYLINDER, axis, np.zeros(3), expert.surface_contact, energy, mu=0.4,
                                   finger_mu=0.25, limits="cone", contact_gap=0.005, tilt_limit=np.radians(5.0),
                                   lying_exit=np.radians(15.0), outline_points=72, outline_band=0.001,
                                   moment_reach=0.3, moment_grid=1201)
    for spin in (energy, quasi_static):
        motion = PhysicsMotion(expert, expert.p_object_centroid, spin=spin)
        assert motion.simulates is False
        with pytest.raises(ValueError, match="no simulator"):
            motion.propose_simulated(particles, F1, F0, rng=np.random.default_rng(0))
        turn = motion.condition_unobserved(T0, T1, T2, F1, F0)
        assert turn.shape == (4, 4) and np.allclose(turn[:3, :3] @ axis, axis)  # a turn about the axis
    assert PhysicsMotion(expert, expert.p_object_centroid).condition_unobserved(T0, T1, T2, F1, F0) is None
