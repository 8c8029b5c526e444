"""sim.katana.link_visuals is the one source of the arm's shapes: the URDF is written from it, unchanged."""

import hashlib
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sim.katana import FingerSpec, link_poses_from_joints, link_visuals, urdf_from_katana

# sha256 of urdf_from_katana() as main wrote it before link_visuals existed (commit 64168ac)
URDF_SHA256 = {
    FingerSpec(): "35f44405d0fe414fe110c2c46530c45416cc8311365e4d4e4de0e5b2bd6bf0b3",
    FingerSpec(0.012, 0.003, 0.08): "ec70ed75e24a9b349002e97893492129456f5528b0a70f0002585b3e4a107595",
}


@pytest.mark.parametrize("finger", list(URDF_SHA256))
def test_urdf_text_is_unchanged_by_the_refactor(finger):
    assert hashlib.sha256(urdf_from_katana(finger).encode()).hexdigest() == URDF_SHA256[finger]


def test_visuals_match_the_urdf_geometry():
    finger = FingerSpec(0.012, 0.003, 0.08)
    root = ET.fromstring(urdf_from_katana(finger))
    visuals = link_visuals(finger)
    assert set(visuals) == {link.get("name") for link in root.iter("link")} == set(link_poses_from_joints(np.zeros(5)))
    for link in root.iter("link"):
        shapes = visuals[link.get("name")]
        xml_visuals = link.findall("visual")
        assert len(xml_visuals) == len(shapes)
        for xml_visual, shape in zip(xml_visuals, shapes):
            geometry = xml_visual.find("geometry")[0]
            assert geometry.tag == shape.kind
            if shape.kind == "box":
                size = [float(v) for v in geometry.get("size").split()]
            elif shape.kind == "cylinder":
                size = [float(geometry.get("radius")), float(geometry.get("length"))]
            else:
                size = [float(geometry.get("radius"))]
            np.testing.assert_allclose(size, shape.size, atol=5e-4)
            origin = xml_visual.find("origin")
            np.testing.assert_allclose([float(v) for v in origin.get("xyz").split()], shape.xyz, atol=1e-5)
            np.testing.assert_allclose([float(v) for v in origin.get("rpy").split()], shape.rpy, atol=1e-6)
            assert xml_visual.find("material").get("name") == shape.material
    materials = {m.get("name"): [float(v) for v in m.find("color").get("rgba").split()]
                 for m in root.findall("material")}
    for shapes in visuals.values():
        for shape in shapes:
            np.testing.assert_allclose(materials[shape.material], shape.rgba)


def test_rod_visual_ends_at_the_flange():
    finger = FingerSpec()
    q = np.random.default_rng(0).uniform(-1, 1, 5)
    T = link_poses_from_joints(q, finger)
    rod = link_visuals(finger)["finger"][1]
    # the rod's far end (its +z half length) is the flange face, ROLL_LINK along link5's x axis
    p_rod_end = (T["finger"] @ rod.T_link_visual @ np.array([0, 0, rod.size[1] / 2, 1]))[:3]
    flange = link_visuals(finger)["link5"][0]
    p_flange = (T["link5"] @ flange.T_link_visual @ np.array([0, 0, flange.size[1] / 2, 1]))[:3]
    np.testing.assert_allclose(p_rod_end, p_flange, atol=1e-9)
