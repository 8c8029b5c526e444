"""The quasi-static spin of a pushed symmetric object (tracker/spin/quasi_static.py)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from predictors.physics.finger_contact import FingerContact
from predictors.physics import PhysicsExpert, load_physics_config
from predictors.se3 import rotation_from_rotvec
from predictors.formats.trial import FingerGeometry
from tracker.spin.quasi_static import (QuasiStaticSpin, pressure_with_centre, rolling_on_table_spin, rolling_spin,
                                       spin_from_moment_balance, sticks, support_outlines_from_mesh)
from tracker.spin.symmetry import SpinConditioner

R = 0.035
CYLINDER = trimesh.creation.cylinder(radius=R, height=0.1, sections=32)
FINGER = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.1)
RIM = R * np.stack([np.cos(np.linspace(0, 2 * np.pi, 72, endpoint=False)),
                    np.sin(np.linspace(0, 2 * np.pi, 72, endpoint=False))], axis=1)
UNIFORM = np.full(72, 1.0 / 72)
MOMENT = dict(reach=0.3, grid=1201)  # the zero-moment spin's search (configs/tracking.yaml spin.moment_*)


def _moment(d, omega, p_contact, p_support, weight):
    v = d + omega * np.stack([-p_support[:, 1], p_support[:, 0]], axis=1)
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    arm = p_support - p_contact
    return float(weight @ (arm[:, 0] * u[:, 1] - arm[:, 1] * u[:, 0]))


def test_a_cylinder_stands_on_the_circles_of_its_two_ends():
    low, high = support_outlines_from_mesh(CYLINDER, np.array([0.0, 0.0, 1.0]), np.zeros(3), points=64, band=0.001)
    assert low.shape == high.shape == (64, 3)
    assert np.allclose(low[:, 2], -0.05) and np.allclose(high[:, 2], 0.05)
    r = np.linalg.norm(low[:, :2], axis=1)
    assert np.all((r > R * np.cos(np.pi / 32) - 1e-9) & (r < R + 1e-9))
    # evenly spread round the whole circle
    angles = np.sort(np.arctan2(low[:, 1], low[:, 0]))
    assert np.max(np.diff(angles)) < 2 * np.pi / 64 * 1.5


@pytest.mark.parametrize("shift", [(0.0, 0.0), (0.01, 0.0), (-0.006, 0.012)])
def test_the_pressure_is_positive_and_centred_where_asked(shift):
    w = pressure_with_centre(RIM, np.array(shift))
    assert np.all(w > 0) and np.isclose(w.sum(), 1.0)
    assert np.allclose(w @ RIM, shift, atol=1e-6)


def test_a_pressure_beyond_the_edge_is_clipped_at_it():
    w = pressure_with_centre(RIM, np.array([0.1, 0.0]))
    assert np.isclose((w @ RIM)[0], 0.97 * R, rtol=1e-4)


def test_a_head_on_push_does_not_spin_and_an_off_centre_one_spins_with_zero_moment_about_the_finger(rng):
    d = np.array([0.001, 0.0])
    assert abs(spin_from_moment_balance(d, np.array([-R, 0.0]), RIM, UNIFORM, **MOMENT)) < 1e-6
    contact = R * np.array([-np.cos(0.6), -np.sin(0.6)])
    weight = pressure_with_centre(RIM, np.array([0.01, 0.0]))
    omega = spin_from_moment_balance(d, contact, RIM, weight, **MOMENT)
    assert abs(omega) > 1e-3
    assert abs(_moment(d, omega, contact, RIM, weight)) < 1e-3 * abs(_moment(d, 0.0, contact, RIM, weight))
    # the mirror image spins the other way; twice the push, twice the spin
    mirrored = spin_from_moment_balance(d, contact * [1, -1], RIM, pressure_with_centre(RIM, np.array([0.01, 0.0])),
                                        **MOMENT)
    assert np.isclose(mirrored, -omega, rtol=1e-3)
    assert np.isclose(spin_from_moment_balance(2 * d, contact, RIM, weight, **MOMENT), 2 * omega, rtol=1e-3)


def test_rolling_on_the_finger_leaves_no_slide_at_the_contact():
    contact = R * np.array([-np.cos(0.3), np.sin(0.3)])
    d, u = np.array([0.001, 0.0002]), np.array([0.0012, -0.0009])
    omega = rolling_spin(d, u, contact)
    tangent = np.array([-contact[1], contact[0]]) / R
    material = d + omega * np.array([-contact[1], contact[0]])  # the object's point at the contact
    assert np.isclose(tangent @ (u - material), 0.0, atol=1e-12)


def test_a_head_on_push_sticks_and_a_grazing_one_slips():
    contact = np.array([-R, 0.0])
    assert sticks(np.array([0.001, 0.0]), 0.0, contact, RIM, UNIFORM, finger_mu=0.25)
    # the object translates mostly across the push: the finger would need a large tangential force
    assert not sticks(np.array([0.0003, 0.001]), 0.0, contact, RIM, UNIFORM, finger_mu=0.25)
    # the finger cannot pull
    assert not sticks(np.array([-0.001, 0.0]), 0.0, contact, RIM, UNIFORM, finger_mu=0.25)


def test_a_lying_cylinder_rolls_on_the_table_without_slipping():
    axis = np.array([np.cos(0.4), np.sin(0.4), 0.0])
    d = np.array([0.0, 0.0015, 0.0])
    omega = rolling_on_table_spin(d, axis, R)
    # the line it touches the table along (R below the axis) stays put
    bottom = np.array([0.0, 0.0, -R])
    v = d + omega * np.cross(axis, bottom)
    across = np.cross(axis, [0.0, 0.0, 1.0])
    assert np.isclose(v @ across, 0.0, atol=1e-12)


def _conditioner(limits: str = "cone") -> QuasiStaticSpin:
    config = load_physics_config(overrides={"finger_model": "surface", "C_ff": 2.0, "finger_contact": 0.005})
    expert = PhysicsExpert(CYLINDER, FINGER, config=config, rng=np.random.default_rng(0), n_particles=32)
    axis = np.array([0.0, 0.0, 1.0])
    fallback = SpinConditioner(expert, axis, np.zeros(3), window=0.06, points=25)
    # the rest as configs/tracking.yaml's spin section and physics.finger_contact ship them
    return QuasiStaticSpin(CYLINDER, axis, np.zeros(3), FingerContact(CYLINDER, FINGER), fallback,
                           mu=0.4, finger_mu=0.25, limits=limits, contact_gap=0.005, tilt_limit=np.radians(5.0),
                           lying_exit=np.radians(15.0), outline_points=72, outline_band=0.001, moment_reach=0.3,
                           moment_grid=1201)


def _pose(xyz, R_world_object=np.eye(3)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_world_object, xyz
    return T


def test_the_conditioner_takes_the_regime_the_pose_is_in():
    spin = _conditioner()
    # standing, the finger touching its side 5 cm behind the axis: pushed head-on, it rolls on the finger
    T0, T1 = _pose([0.0, 0.0, 0.05]), _pose([0.001, 0.0, 0.05])
    F0, F1 = _pose([-0.05, 0.0, 0.06]), _pose([-0.049, 0.0, 0.06])
    turn = spin.most_likely_spin(T1, T0, T0, F0, F1)
    assert spin.steps["rolls on the finger"] == 1 and abs(turn) < 1e-9
    # the finger dragging sideways as it pushes: the object turns with it
    turn = spin.most_likely_spin(T1, T0, T0, F0, _pose([-0.049, 0.0006, 0.06]))
    assert turn < 0  # the side at -x moving +y turns it clockwise seen from above
    # lying on its side (axis along y, the table 3.5 cm below it), rolled across the axis by 1.5 mm
    lying = rotation_from_rotvec(np.array([np.pi / 2, 0.0, 0.0]))
    L0, L1 = _pose([0.0, 0.0, R], lying), _pose([0.0015, 0.0, R], lying)
    turn = spin.most_likely_spin(L1, L0, L0, _pose([0.2, 0.2, 0.2]), _pose([0.2, 0.2, 0.2]))
    assert spin.steps["rolls on the table"] == 1
    assert np.isclose(abs(turn), 0.0015 / R, rtol=0.05)
    # standing, the finger far away: the Boltzmann expert decides
    spin.most_likely_spin(T1, T0, T0, _pose([0.2, 0.2, 0.2]), _pose([0.2, 0.2, 0.2]))
    assert spin.steps["fallback"] == 1


def _tipped(angle: float) -> np.ndarray:
    """The standing cylinder (base on the table at z = 0) tipped by ``angle`` about its rim point at +x."""
    pivot = np.array([R, 0.0, 0.0])
    R_tip = rotation_from_rotvec(np.array([0.0, angle, 0.0]))
    return _pose(pivot + R_tip @ (np.array([0.0, 0.0, 0.05]) - pivot), R_tip)


def test_a_tipping_step_s_spin_does_not_depend_on_the_twist_the_proposals_gave_it():
    from tracker.spin.symmetry import spin_between, spin_transforms

    spin = _conditioner()
    axis, far = np.array([0.0, 0.0, 1.0]), _pose([0.3, 0.3, 0.3])
    T0, T1 = _tipped(np.radians(20.0)), _tipped(np.radians(40.0))
    twisted = T1 @ spin_transforms(axis, np.zeros(3), np.array([0.8]))[0]  # the invisible part, off by 0.8 rad
    turns = [spin.most_likely_spin(T, T0, _tipped(np.radians(5.0)), far, far) for T in (T1, twisted)]
    assert spin.steps["fallback"] == 2
    T_plain = T1 @ spin_transforms(axis, np.zeros(3), np.array([turns[0]]))[0]
    T_twisted = twisted @ spin_transforms(axis, np.zeros(3), np.array([turns[1]]))[0]
    np.testing.assert_allclose(T_twisted, T_plain, atol=1e-9)
    # and it stays within the expert's narrow search of a tip about the rim, which has no twist
    assert abs(float(spin_between(T0[None], T_plain[None], axis)[0])) <= 0.07


def test_a_lying_cylinder_whose_estimate_wobbles_off_its_side_still_rolls():
    far = _pose([0.3, 0.3, 0.3])

    def lying(x: float, elevation_deg: float) -> np.ndarray:  # axis along y, raised by the elevation
        return _pose([x, 0.0, R], rotation_from_rotvec(np.array([np.pi / 2 - np.radians(elevation_deg), 0.0, 0.0])))

    spin = _conditioner()
    spin.most_likely_spin(lying(0.0015, 1.0), lying(0.0, 0.0), lying(0.0, 0.0), far, far)
    assert spin.steps["rolls on the table"] == 1
    # 7° off its side, rolled on by 1.5 mm: still lying, so still rolling
    turn = spin.most_likely_spin(lying(0.003, 7.0), lying(0.0015, 1.0), lying(0.0, 0.0), far, far)
    assert spin.steps["rolls on the table"] == 2
    assert np.isclose(abs(turn), 0.0015 / R, rtol=0.1)
    # risen past lying_exit (15°) it no longer lies; and an object never seen lying is tipping at 7°
    spin.most_likely_spin(lying(0.0045, 20.0), lying(0.003, 7.0), lying(0.0015, 1.0), far, far)
    assert spin.steps["fallback"] == 1
    fresh = _conditioner()
    fresh.most_likely_spin(lying(0.003, 7.0), lying(0.0015, 6.0), lying(0.0, 6.0), far, far)
    assert fresh.steps["fallback"] == 1 and fresh.steps["rolls on the table"] == 0


def test_the_mean_of_the_limits_lies_halfway_between_rolling_and_the_zero_moment_spin():
    # standing, pushed 1 mm along +x by a finger 5 cm behind the axis that drags 0.6 mm along +y
    T0, T1 = _pose([0.0, 0.0, 0.05]), _pose([0.001, 0.0, 0.05])
    F0, F1 = _pose([-0.05, 0.0, 0.06]), _pose([-0.049, 0.0006, 0.06])
    rolling = _conditioner(limits="cone")
    rolling.finger_mu = np.inf
    moment = _conditioner(limits="cone")
    moment.finger_mu = -1.0
    mean = _conditioner(limits="mean")
    turns = [c.most_likely_spin(T1, T0, T0, F0, F1) for c in (rolling, moment, mean)]
    assert rolling.steps["rolls on the finger"] == 1 and moment.steps["slides on the finger"] == 1
    assert mean.steps["between the limits"] == 1
    assert abs(turns[0] - turns[1]) > 1e-3  # the two limits differ here
    assert turns[2] == pytest.approx(0.5 * (turns[0] + turns[1]))
    with pytest.raises(ValueError, match="limits must be one of"):
        _conditioner(limits="halfway")


def test_the_tracker_s_cylinder_gets_the_quasi_static_spin_unless_configured_otherwise():
    import dataclasses

    from tracker.settings import load_tracking_settings
    from tracker.tracking import motion_model

    settings = load_tracking_settings()
    model = motion_model("physics", CYLINDER, FINGER, rng=np.random.default_rng(0), settings=settings)
    assert type(model.spin) is QuasiStaticSpin  # no trial: nothing to simulate
    assert model.spin.mu == pytest.approx(settings.physics["C_f"] / 9.81)
    assert model.spin.limits == settings.spin.limits
    assert model.spin.tilt_limit == pytest.approx(np.radians(settings.spin.standing_tilt_deg))
    assert model.spin.moment_grid == settings.spin.moment_grid
    assert model.spin.fallback.window == settings.spin.search_window
    energy = motion_model("physics", CYLINDER, FINGER, rng=np.random.default_rng(0),
                          settings=dataclasses.replace(settings, spin=dataclasses.replace(settings.spin,
                                                                                          model="energy")))
    assert type(energy.spin) is SpinConditioner
    box = motion_model("physics", trimesh.creation.box(extents=(0.1, 0.07, 0.05)), FINGER,
                       rng=np.random.default_rng(0), settings=settings)
    assert box.spin is None
