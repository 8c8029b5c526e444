"""Following a fall: when an object is off its faces (tracker/simulation.py support_tilt), the tip about the
support edge nearest the push (tracker/tipping.py), and the search of a badly explained frame
(tracker/relocation.py, and the filter's retry with it in tracker/filter.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from predictors.se3 import rotation_from_rotvec
from tracker.filter import ParticleFilter, Relocation
from tracker.motion import ConstantVelocityMotion
from tracker.relocation import RelocationSearch, fallen_poses, falls_from_start, relocate, supported_poses
from tracker.simulation import support_normals_from_mesh, support_tilt
from tracker.tipping import TippingBranch, support_edge, tipped_poses

TALLBOX = trimesh.creation.box(extents=(0.05, 0.05, 0.15))
CYLINDER = trimesh.creation.cylinder(radius=0.035, height=0.1, sections=48)
HULL = np.asarray(TALLBOX.convex_hull.vertices, dtype=float)
SEARCH = RelocationSearch(samples=200, iterations=3, elite=0.1, sigma_tilt=0.35, sigma_yaw=0.15, sigma_shift=0.01)


def _standing(x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation_from_rotvec(np.array([0.0, 0.0, yaw]))
    T[:3, 3] = (x, y, 0.075)
    return T


def _turned(T: np.ndarray, rotvec) -> np.ndarray:
    out = T.copy()
    out[:3, :3] = rotation_from_rotvec(np.asarray(rotvec, dtype=float)) @ T[:3, :3]
    return out


def test_support_tilt_is_zero_on_any_face_and_the_tilt_over_an_edge():
    normals = support_normals_from_mesh(TALLBOX)
    assert len(normals) == 6
    lying = _turned(_standing(), [np.pi / 2, 0.0, 0.0])
    tips = [_turned(_standing(), [a, 0.0, 0.0]) for a in (0.1, 0.3, np.pi / 4)]
    tilt = support_tilt(np.stack([_standing(yaw=0.7), lying, *tips])[:, :3, :3], normals)
    np.testing.assert_allclose(tilt, [0.0, 0.0, 0.1, 0.3, np.pi / 4], atol=1e-9)
    # a polygonal cylinder on its side is at most half a facet's angle off a face
    side = _turned(np.eye(4), [np.pi / 2, 0.0, 0.0])
    rolled = np.stack([side[:3, :3] @ rotation_from_rotvec(np.array([0.0, 0.0, a])) for a in np.linspace(0, 1, 21)])
    assert support_tilt(rolled, support_normals_from_mesh(CYLINDER)).max() <= np.pi / 48 + 1e-6


def test_the_edge_nearest_the_push_and_its_lever():
    T = _standing(0.1, 0.2, yaw=0.3)
    edge = support_edge(T, HULL, np.zeros(3), np.array([np.cos(0.3), np.sin(0.3)]), band=0.002)
    # pushed along the box's own +x: the edge on that side, 25 mm from the centre
    np.testing.assert_allclose(edge.n_world_out[:2], [np.cos(0.3), np.sin(0.3)], atol=1e-9)
    assert edge.lever == pytest.approx(0.025)
    assert edge.p_world_pivot[2] == pytest.approx(0.0)
    # the push picks the edge: along -y of the box
    edge = support_edge(T, HULL, np.zeros(3), np.array([np.sin(0.3), -np.cos(0.3)]), band=0.002)
    np.testing.assert_allclose(edge.n_world_out[:2], [np.sin(0.3), -np.cos(0.3)], atol=1e-9)
    # on an edge, not a face: no support polygon
    assert support_edge(_turned(_standing(), [0.3, 0.0, 0.0]), HULL, np.zeros(3), np.array([1.0, 0.0]),
                        band=0.002) is None


def test_a_tip_turns_about_the_edge_and_lifts_the_back():
    T = _standing()
    edge = support_edge(T, HULL, np.zeros(3), np.array([1.0, 0.0]), band=0.002)
    tipped = tipped_poses(T, edge, np.array([0.0, 0.2, 0.5]))
    np.testing.assert_allclose(tipped[0], T, atol=1e-12)
    for P in tipped[1:]:
        p = HULL @ P[:3, :3].T + P[:3, 3]
        assert p[:, 2].min() == pytest.approx(0.0, abs=1e-12)  # still on the table, on the front edge
        front = HULL[:, 0] > 0
        bottom_front = front & (HULL[:, 2] < 0)
        np.testing.assert_allclose(p[bottom_front], (HULL @ T[:3, :3].T + T[:3, 3])[bottom_front], atol=1e-12)
        assert P[0, 3] > T[0, 3]  # the top goes the push's way


def test_the_tip_is_proposed_only_for_a_push_high_enough_to_tip():
    branch = TippingBranch(HULL, np.zeros(3), mu=0.45, slack=0.35, band=0.002, max_angle=0.1, angles=20, share=0.25)
    T = _standing()

    def finger(z: float):
        a, b = np.eye(4), np.eye(4)
        a[:3, 3], b[:3, 3] = (-0.04, 0.0, z), (-0.038, 0.0, z)
        return a, b

    # mu h > (1 - slack) b: h > 0.65 * 0.025 / 0.45 = 36 mm
    assert branch.edge_if_tippable(T, *finger(0.030)) is None
    assert branch.edge_if_tippable(T, *finger(0.045)) is not None
    # a flat box (b 50 mm) pushed at its top (50 mm) does not qualify
    flat = TippingBranch(np.asarray(trimesh.creation.box(extents=(0.1, 0.07, 0.05)).convex_hull.vertices), np.zeros(3),
                         mu=0.45, slack=0.35, band=0.002, max_angle=0.1, angles=20, share=0.25)
    low = _standing()
    low[2, 3] = 0.025
    assert flat.edge_if_tippable(low, *finger(0.045)) is None
    # no push: nothing to tip
    a, _ = finger(0.1)
    assert branch.edge_if_tippable(T, a, a) is None


def test_supported_poses_rest_on_the_table_and_pivot_on_their_lowest_point():
    rng = np.random.default_rng(0)
    T0 = _standing(0.1, -0.05, yaw=0.4)
    params = np.c_[rng.normal(scale=0.4, size=(50, 3)), np.zeros((50, 2))]
    poses = supported_poses(T0, params, HULL)
    p = np.einsum("vj,sij->svi", HULL, poses[:, :3, :3]) + poses[:, None, :3, 3]
    np.testing.assert_allclose(p[..., 2].min(axis=1), 0.0, atol=1e-12)
    # a tip about a horizontal axis keeps the corner it pivots on where it was
    tip = supported_poses(T0, np.array([[0.0, 0.3, 0.0, 0.0, 0.0]]), HULL)[0]
    before = HULL @ T0[:3, :3].T + T0[:3, 3]
    after = HULL @ tip[:3, :3].T + tip[:3, 3]
    assert np.min(np.linalg.norm(after - before, axis=1)) < 1e-12
    # the shift moves it horizontally
    shifted = supported_poses(T0, np.array([[0.0, 0.0, 0.0, 0.01, -0.02]]), HULL)[0]
    np.testing.assert_allclose(shifted[:3, 3] - T0[:3, 3], [0.01, -0.02, 0.0], atol=1e-12)


def _points_likelihood(T_target: np.ndarray):
    """A stand-in for the silhouette likelihood: how close the hull's corners are to the target's."""
    target = HULL @ T_target[:3, :3].T + T_target[:3, 3]
    return lambda T: -2000.0 * np.linalg.norm(np.einsum("vj,sij->svi", HULL, T[:, :3, :3]) + T[:, None, :3, 3]
                                              - target, axis=-1).mean(axis=1)


def test_the_search_finds_a_fallen_box_the_start_does_not_explain():
    start = _standing()
    # the box fell 35 degrees over its front edge: 3 cm away in position
    edge = support_edge(start, HULL, np.zeros(3), np.array([1.0, 0.0]), band=0.002)
    fallen = tipped_poses(start, edge, np.array([np.radians(35.0)]))[0]
    found, ll = relocate(_points_likelihood(fallen), start, HULL, SEARCH, rng=np.random.default_rng(1))
    corners = lambda T: HULL @ T[:3, :3].T + T[:3, 3]  # noqa: E731
    assert np.linalg.norm(corners(found) - corners(fallen), axis=1).mean() < 0.006
    assert np.linalg.norm(corners(start) - corners(fallen), axis=1).mean() > 0.025


@pytest.mark.parametrize("relocation", [True, False])
def test_a_frame_no_prediction_explains_is_searched(relocation):
    """The box falls in one frame: neither the walk nor its widened retries reach it, the search does."""
    motion = ConstantVelocityMotion(np.zeros(3), sigma_translation=0.002, sigma_rotation=0.01)
    search = Relocation(SEARCH, HULL, share=0.5) if relocation else None
    start = _standing()
    pf = ParticleFilter(motion, start, n_particles=200, rng=np.random.default_rng(0), resample_fraction=0.5,
                        retry_margin=2.0, retry_spreads=(3.0,), retry_window=10, retry_simulated=False,
                        relocation=search)
    for _ in range(5):  # at rest: a reference of well explained frames
        pf.step(np.eye(4), np.eye(4), _points_likelihood(start))
    edge = support_edge(start, HULL, np.zeros(3), np.array([1.0, 0.0]), band=0.002)
    fallen = tipped_poses(start, edge, np.array([np.radians(60.0)]))[0]
    result = pf.step(np.eye(4), np.eye(4), _points_likelihood(fallen))
    error = np.linalg.norm(result.T_world_object[:3, 3] - fallen[:3, 3])
    if relocation:
        assert result.relocated and pf.relocations == 1 and error < 0.01, error
    else:
        assert not result.relocated and pf.relocations == 0 and error > 0.02, error


def _tallbox_pushed_at(height: float):
    """The tall box standing at the origin and a fingertip touching its -x face at ``height``, moving 2 mm
    along +x: particles at rest there, and the finger's poses before and after the step."""
    from tracker.motion import Particles

    T = _standing()
    finger = [np.eye(4), np.eye(4)]
    finger[0][:3, 3] = (-0.025 - 0.015, 0.0, height)
    finger[1][:3, 3] = (-0.025 - 0.015 + 0.002, 0.0, height)
    n = 40
    particles = Particles(np.repeat(T[None], n, axis=0), np.repeat(T[None], n, axis=0), np.full(n, -np.log(n)))
    return particles, finger



class _SlidingExpert:
    """A stand-in for the Boltzmann expert that foresees no motion and has a flat density, but whose energy
    falls with the tilt (the box wants to tip): only the tipping branch can propose a tip."""

    def log_density_near(self, T, T_prev, Tf, q, *, T_world_object_mean, T_world_finger=None):
        return np.zeros(q.shape[:-1])

    def apply_motion(self, T, q):
        from predictors.se3 import apply_motion_about_centre

        return apply_motion_about_centre(T, q, np.zeros(3))

    def most_likely_motion(self, T, T_prev, Tf, *, rng, T_world_finger=None, window_scale=1.0):
        return np.zeros(6)

    def energy(self, T, T_prev, Tf, q, *, T_world_finger=None):
        return -np.linalg.norm(q[:, 3:], axis=1)


@pytest.mark.parametrize("height", [0.13, 0.02])
def test_the_motion_model_keeps_a_tip_alive_only_for_a_push_that_could_tip(height):
    """Pushed near its top, a share of the particles is proposed around the expert's most likely tip over
    the front edge (the top moves the push's way: a turn about +y); pushed near its base, none is."""
    from tracker.motion import PhysicsMotion

    share = 0.25
    branch = TippingBranch(HULL, np.zeros(3), mu=0.45, slack=0.35, band=0.002, max_angle=0.1, angles=20,
                           share=share)
    motion = PhysicsMotion(_SlidingExpert(), np.zeros(3), sigma_translation=1e-4, sigma_rotation=1e-4,
                           tipping=branch)
    particles, (F0, F1) = _tallbox_pushed_at(height)
    T_next, _ = motion.propose(particles, F0, F1, rng=np.random.default_rng(1))
    turn_y = np.arctan2(T_next[:, 0, 2], T_next[:, 2, 2])
    tipped = turn_y > 0.05  # the branch's tip is the largest searched, 0.1 rad
    if height > 0.1:
        assert motion.steps["tip"] == 1
        assert 0.05 <= tipped.mean() <= 0.5, tipped.mean()  # share 0.25 of 40, drawn at random
        np.testing.assert_allclose(turn_y[tipped], 0.1, atol=0.01)
        # turned about the front edge: its bottom stays on the table
        p = np.einsum("vj,sij->svi", HULL, T_next[tipped, :3, :3]) + T_next[tipped, None, :3, 3]
        np.testing.assert_allclose(p[..., 2].min(axis=1), 0.0, atol=0.002)
    else:
        assert motion.steps["tip"] == 0 and not tipped.any()


def test_the_falls_tried_first_land_a_standing_box_on_each_side_over_its_own_edge():
    start = _standing(0.1, -0.05, yaw=0.4)
    normals = np.unique(np.round(np.asarray(TALLBOX.convex_hull.face_normals), 6), axis=0)
    falls = falls_from_start(start, normals, steps=3, max_angle=np.radians(120.0))
    assert len(falls) == 4 * 3  # the four sides, a third, two thirds and all of the way; not the top (180 deg)
    poses = fallen_poses(start, np.c_[falls, np.zeros(len(falls))], HULL)
    p = np.einsum("vj,sij->svi", HULL, poses[:, :3, :3]) + poses[:, None, :3, 3]
    np.testing.assert_allclose(p[..., 2].min(axis=1), 0.0, atol=1e-12)
    landed = poses[2::3]
    # all the way: lying on a side, the centre 25 mm up and 100 mm (half the height + the half width) over
    np.testing.assert_allclose(landed[:, 2, 3], 0.025, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(landed[:, :2, 3] - start[:2, 3], axis=1), 0.1, atol=1e-12)
    # each over the edge it pivots on: two corners of the start's base keep their place
    before = HULL @ start[:3, :3].T + start[:3, 3]
    for T in landed:
        after = HULL @ T[:3, :3].T + T[:3, 3]
        kept = np.min(np.linalg.norm(after[:, None] - before[None], axis=-1), axis=1) < 1e-9
        assert kept.sum() == 2
    # a yaw turns the landed pose about its own vertical, in place
    yawed = fallen_poses(start, np.c_[falls[2:3], [[0.3]]], HULL)[0]
    np.testing.assert_allclose(yawed[:3, 3], landed[0, :3, 3], atol=1e-12)
    assert np.isclose(np.arccos((np.trace(yawed[:3, :3] @ landed[0, :3, :3].T) - 1) / 2), 0.3)


def test_the_search_finds_a_box_that_fell_all_the_way_only_with_the_falls_tried_first():
    start = _standing()
    edge = support_edge(start, HULL, np.zeros(3), np.array([1.0, 0.0]), band=0.002)
    fallen = tipped_poses(start, edge, np.array([np.pi / 2]))[0]
    fallen[0, 3] += 0.02  # and slid on
    fallen[:3, :3] = rotation_from_rotvec(np.array([0.0, 0.0, 0.2])) @ fallen[:3, :3]
    normals = np.unique(np.round(np.asarray(TALLBOX.convex_hull.face_normals), 6), axis=0)
    corners = lambda T: HULL @ T[:3, :3].T + T[:3, 3]  # noqa: E731
    with_falls = dataclasses.replace(SEARCH, fall_steps=3, fall_max_angle=np.radians(120.0), fall_reach=0.04,
                                     fall_yaw=np.radians(20.0))
    found, _ = relocate(_points_likelihood(fallen), start, HULL, with_falls, rng=np.random.default_rng(1),
                        n_object_faces=normals)
    assert np.linalg.norm(corners(found) - corners(fallen), axis=1).mean() < 0.006
    found, _ = relocate(_points_likelihood(fallen), start, HULL, SEARCH, rng=np.random.default_rng(1))
    assert np.linalg.norm(corners(found) - corners(fallen), axis=1).mean() > 0.02


@pytest.mark.parametrize("falling", [True, False])
def test_every_retry_is_tried_while_the_motion_model_finds_the_object_falling(falling):
    motion = ConstantVelocityMotion(np.zeros(3), sigma_translation=0.002, sigma_rotation=0.01)
    motion.falling = falling  # what PhysicsMotion reports after a step's first proposal
    start = _standing()
    # a margin no fit falls by: only a falling object is proposed again, once per widening
    pf = ParticleFilter(motion, start, n_particles=100, rng=np.random.default_rng(0), resample_fraction=0.5,
                        retry_margin=1e9, retry_spreads=(3.0, 9.0), retry_window=10, retry_simulated=False,
                        retry_while_falling=True)
    results = [pf.step(np.eye(4), np.eye(4), _points_likelihood(start)) for _ in range(4)]
    assert [r.retries for r in results] == ([2] * 4 if falling else [0] * 4)


def test_a_search_that_takes_no_particle_leaves_the_set_as_it_was():
    """A handful of particles and the share's draw takes none of them (a 3-particle track did): no crash."""
    motion = ConstantVelocityMotion(np.zeros(3), sigma_translation=0.002, sigma_rotation=0.01)
    start = _standing()
    pf = ParticleFilter(motion, start, n_particles=3, rng=np.random.default_rng(0), resample_fraction=0.5,
                        retry_margin=2.0, retry_spreads=(3.0,), retry_window=10, retry_simulated=False,
                        relocation=Relocation(SEARCH, HULL, share=0.0))
    for _ in range(5):
        pf.step(np.eye(4), np.eye(4), _points_likelihood(start))
    edge = support_edge(start, HULL, np.zeros(3), np.array([1.0, 0.0]), band=0.002)
    fallen = tipped_poses(start, edge, np.array([np.radians(60.0)]))[0]
    result = pf.step(np.eye(4), np.eye(4), _points_likelihood(fallen))
    assert pf.relocations >= 1 and np.all(np.isfinite(result.T_world_object))


class _FallingSimulation:
    """A stand-in for one simulated step: the box turns a fixed 0.1 rad further about +y, about its origin."""

    def step(self, T_prev, T, T_world_finger, T_world_finger_next):
        return _turned(T, [0.0, 0.1, 0.0])


@pytest.mark.parametrize("speed_spread", [0.0, 1.0])
def test_a_falling_box_is_proposed_around_the_simulated_step_sped_up_by_the_spread(speed_spread):
    """While the box is off its faces, every particle (share 1) is proposed around the simulated step's motion,
    scaled by 1 + speed_spread u: with 0 all turn 0.1 rad, with 1 they spread over 0.1-0.2 rad."""
    from tracker.motion import Particles, PhysicsMotion, SimulatedBranch

    branch = SimulatedBranch(_FallingSimulation(), support_normals_from_mesh(TALLBOX), tilt=np.radians(3.0),
                             share=1.0, speed_spread=speed_spread)
    motion = PhysicsMotion(_SlidingExpert(), np.zeros(3), sigma_translation=1e-6, sigma_rotation=1e-6,
                           simulated=branch)
    T = _turned(_standing(), [0.0, 0.3, 0.0])  # tipped 17 degrees: off every face
    n = 200
    particles = Particles(np.repeat(T[None], n, axis=0), np.repeat(T[None], n, axis=0), np.full(n, -np.log(n)))
    T_next, _ = motion.propose(particles, np.eye(4), np.eye(4), rng=np.random.default_rng(2))
    assert motion.steps["both"] == 1
    turn = np.arctan2(T_next[:, 0, 2], T_next[:, 2, 2]) - 0.3
    if speed_spread == 0.0:
        np.testing.assert_allclose(turn, 0.1, atol=1e-4)
    else:
        assert turn.min() >= 0.1 - 1e-4 and turn.max() <= 0.2 + 1e-4
        assert turn.min() < 0.11 and turn.max() > 0.19  # uniform over the range, 200 draws
