import numpy as np
import pytest
import trimesh

from predictors.errors import BadInput
from sim.objects import builtin_object_names, load_object
from sim.worlds import load_world


@pytest.mark.parametrize("name,mass,extents", [
    ("box", 0.25, (0.10, 0.07, 0.05)),
    ("cylinder", 0.30, (0.07, 0.07, 0.10)),
    ("polyflap", 0.10, (0.10, 0.10, 0.10)),
    ("tallbox", 0.25, (0.05, 0.05, 0.15)),
])
def test_builtin_objects(name, mass, extents):
    obj = load_object(name)
    assert obj.mass == mass
    assert obj.mesh.is_watertight and obj.mesh.volume > 0
    np.testing.assert_allclose(obj.mesh.extents, extents, atol=1e-3)


def test_polyflap_is_two_thin_plates():
    obj = load_object("polyflap")
    assert obj.mesh.volume == pytest.approx(2 * 0.10 * 0.10 * 0.004 - 0.004 * 0.004 * 0.10, rel=1e-6)
    np.testing.assert_allclose(obj.geometric_center, 0.0, atol=1e-9)  # the frame sits at the volume centroid
    assert len(obj.boxes) == 2


def test_builtin_names():
    assert builtin_object_names() == ["box", "cylinder", "polyflap", "tallbox"]


def test_mesh_object_needs_mass_and_watertightness(tmp_path):
    good = tmp_path / "ico.obj"
    trimesh.creation.icosphere(radius=0.04).export(good)
    obj = load_object(good, mass=0.2)
    assert obj.primitive == "mesh" and obj.mass == 0.2
    with pytest.raises(BadInput, match="needs a mass"):
        load_object(good)
    broken = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    broken.update_faces(np.arange(len(broken.faces)) != 0)
    bad = tmp_path / "open.stl"
    broken.export(bad)
    with pytest.raises(BadInput, match="not watertight"):
        load_object(bad, mass=0.2)
    with pytest.raises(BadInput, match="no such mesh"):
        load_object(tmp_path / "missing.obj", mass=0.2)
    with pytest.raises(BadInput, match="unknown object"):
        load_object("sphere")


def test_worlds_differ_as_specified():
    real, virtual = load_world("real"), load_world("virtual")
    assert (real.ground_friction, real.finger_friction, real.restitution, real.mass_scale) == (0.45, 0.3, 0.0, 1.0)
    assert (virtual.ground_friction, virtual.finger_friction, virtual.restitution) == (0.3, 0.5, 0.2)
    assert virtual.mass_scale == pytest.approx(1.25)
    assert real.rolling_friction > 0 and real.spinning_friction > 0
    for name in builtin_object_names():
        offset = real.com_offset(name)
        assert 0 < np.linalg.norm(offset) <= 0.015
        np.testing.assert_array_equal(virtual.com_offset(name), 0.0)
    # objects given as meshes get a fixed offset too, the same on every call
    np.testing.assert_array_equal(real.com_offset("mug"), real.com_offset("mug"))
    assert 0 < np.linalg.norm(real.com_offset("mug")) <= 0.015


@pytest.mark.parametrize("text,match", [
    ("name: [unclosed", "malformed YAML"),
    ("- a list", "must be a mapping"),
    ("name: w\nphysics_hz: 240\n", "gravity must be"),
])
def test_malformed_world(tmp_path, text, match):
    path = tmp_path / "w.yaml"
    path.write_text(text)
    with pytest.raises(BadInput, match=match):
        load_world(path)
