"""The finger's contact measured on the object's surface (predictors/finger_contact.py)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from predictors.errors import BadInput
from predictors.physics.finger_contact import FingerContact, finger_contact_energy, spheres_from_finger
from predictors.physics import PhysicsExpert, load_physics_config
from predictors.se3 import transform_from_exp
from predictors.formats.trial import FingerGeometry

FINGER = FingerGeometry(shape="sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.1)
BOX = trimesh.creation.box(extents=(0.1, 0.08, 0.05))


def finger_at(x: float, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def test_depth_is_the_tips_overlap_with_a_face():
    # to within the surface sample's resolution: the nearest sample lies up to a spacing (2.4 mm here) to
    # the side, which overstates the distance by about spacing^2 / 2r
    contact = FingerContact(BOX, FINGER)
    for gap in (0.004, 0.0, -0.001, -0.003):  # the tip's surface this far outside the +x face
        depth, p, n = contact.contact(np.eye(4), finger_at(0.05 + 0.015 + gap))
        assert depth == pytest.approx(-gap, abs=2.5e-4)
        np.testing.assert_allclose(n, [1.0, 0.0, 0.0], atol=1e-9)
        assert p[0] == pytest.approx(0.05, abs=1e-9) and abs(p[1]) < 0.003 and abs(p[2]) < 0.003


def test_far_from_the_object_the_tip_reports_the_largest_gap():
    contact = FingerContact(BOX, FINGER, max_gap=0.01)
    depth, _, _ = contact.contact(np.eye(4), finger_at(0.3))
    assert depth == pytest.approx(-0.01)


def test_the_rod_keeps_out_of_the_object_from_above():
    contact = FingerContact(BOX, FINGER)
    # the tip well above the box's top face (z = 0.025), the rod above it: nothing touches
    assert contact.contact(np.eye(4), finger_at(0.0, 0.0, 0.06))[0] < 0
    # the finger lowered through the top: the tip is 2 mm deep
    assert contact.contact(np.eye(4), finger_at(0.0, 0.0, 0.038))[0] == pytest.approx(0.002, abs=1e-4)


def test_spinning_a_cylinder_about_its_axis_moves_no_surface_into_the_finger():
    from predictors.physics.energy import finger_depth, penetration_energy

    cylinder = trimesh.creation.cylinder(radius=0.035, height=0.1, sections=48)
    config = load_physics_config()
    expert = PhysicsExpert(cylinder, FINGER, config=config, n_particles=128)
    # the finger faces a particle on the side (at its azimuth and height), its tip 0.2 mm from the side:
    # beyond the facets' sag
    p = expert.p_object_particles
    side = np.flatnonzero((np.hypot(p[:, 0], p[:, 1]) > 0.034) & (np.abs(p[:, 2]) < 0.03))
    assert len(side)
    x, y, z = p[side[0]]
    azimuth = np.arctan2(y, x)
    T_world_object = finger_at(0.0, 0.0, 0.05)
    reach = 0.035 + 0.015 + 0.0002
    T_world_finger = finger_at(reach * np.cos(azimuth), reach * np.sin(azimuth), 0.05 + z)
    spins = np.radians(np.linspace(-5, 5, 21))
    q = np.zeros((len(spins), 6))
    q[:, 5] = spins
    # spun about the axis: the motions are about the particles' centroid, here one particle on the axis
    T_spun = PhysicsExpert(cylinder, FINGER, p_object_particles=np.zeros((1, 3))).apply_motion(T_world_object, q)
    surface = finger_contact_energy(FingerContact(cylinder, FINGER), T_world_object, T_spun, None, T_world_finger,
                                    C_r=1000.0, C_ff=0.0, contact_distance=0.005)
    np.testing.assert_array_equal(surface, 0.0)
    # over 128 particles (the prediction's E_r, with its 3 mm finger margin) the same spins change E_r
    p_world = expert.particles(T_spun)
    particles = (penetration_energy(finger_depth(p_world, T_world_finger, FINGER, margin=config.finger_margin)[0],
                                    C_r=config.C_r)
                 + penetration_energy(config.ground_margin - p_world[..., 2], C_r=config.C_r))
    assert np.ptp(particles) > 0.1  # 10 kT: why the tracker measures the contact on the surface


def test_sliding_past_a_still_finger_costs_C_ff_per_metre_and_pushing_straight_costs_none():
    contact = FingerContact(BOX, FINGER)
    T_world_finger = finger_at(0.05 + 0.015)
    T_now = np.eye(4)
    slide = np.array([[np.eye(4) @ transform_from_exp(np.array([0.0, 0.002, 0.0, 0.0, 0.0, 0.0]))]])[0]
    away = np.array([[transform_from_exp(np.array([-0.002, 0.0, 0.0, 0.0, 0.0, 0.0]))]])[0]
    E_slide = finger_contact_energy(contact, T_now, slide, T_world_finger, T_world_finger, C_r=1000.0, C_ff=2.0,
                                    contact_distance=0.005)
    E_away = finger_contact_energy(contact, T_now, away, T_world_finger, T_world_finger, C_r=1000.0, C_ff=2.0,
                                   contact_distance=0.005)
    assert E_slide[0] == pytest.approx(2.0 * 0.002, rel=1e-6)
    assert E_away[0] == pytest.approx(0.0, abs=1e-12)


def test_the_probe_is_spheres_along_its_axis():
    centres, radii, pushes = spheres_from_finger(FingerGeometry(shape="cylinder", radius=0.005, length=0.05))
    assert np.all(radii == 0.005) and pushes.all()
    assert centres[:, 2].min() == pytest.approx(-0.02) and centres[:, 2].max() == pytest.approx(0.02)


def test_an_unknown_finger_model_is_bad_input(tmp_path):
    bad = tmp_path / "physics.yaml"
    bad.write_text("finger_model: mesh\n")
    with pytest.raises(BadInput, match="finger_model must be"):
        load_physics_config(bad)


def test_a_rod_sphere_out_of_reach_never_poses_as_a_contact():
    from scipy.spatial.transform import Rotation

    contact = FingerContact(BOX, FINGER)
    # the finger lies flat, its rod along +y and 2 mm beside the +x face, its tip 6 cm beyond the box's end:
    # the rod comes near enough to be looked up, but nothing is within any sphere's bound
    T_world_finger = finger_at(0.05 + 0.0025 + 0.002, -0.1, 0.0)
    T_world_finger[:3, :3] = Rotation.from_euler("x", -90, degrees=True).as_matrix()
    depth, _, _ = contact.contact(np.stack([np.eye(4), finger_at(-0.004)]), T_world_finger)
    np.testing.assert_allclose(depth, -contact.max_gap)  # out of contact: not the rod's bound, 1 mm "away"
