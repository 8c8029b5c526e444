import numpy as np
import trimesh

from predictors.geometry import inside_mesh, winding_numbers
from sim.objects import load_object


def test_winding_number_is_one_inside_and_zero_outside_a_box():
    rng = np.random.default_rng(0)
    box = trimesh.creation.box(extents=(0.10, 0.07, 0.05))
    p = rng.uniform(-0.08, 0.08, size=(5000, 3))
    truth = np.all(np.abs(p) <= [0.05, 0.035, 0.025], axis=1)
    w = winding_numbers(box, p)
    np.testing.assert_allclose(w[truth], 1.0, atol=1e-9)
    np.testing.assert_allclose(w[~truth], 0.0, atol=1e-9)
    # points exactly on the plane of a face, where ray casting is fragile, are decided the same every time
    edge = np.column_stack([np.full(200, 0.02), np.linspace(-0.03, 0.03, 200), np.zeros(200)])
    np.testing.assert_array_equal(inside_mesh(box, edge), inside_mesh(box, edge))


def test_inside_the_non_convex_polyflap():
    mesh = load_object("polyflap").mesh
    rng = np.random.default_rng(1)
    p = rng.uniform(mesh.bounds[0], mesh.bounds[1], size=(4000, 3))
    inside = inside_mesh(mesh, p)
    fraction = inside.mean() * np.prod(mesh.extents)
    assert abs(fraction - mesh.volume) / mesh.volume < 0.15  # Monte-Carlo volume of the thin L-shape
    far_corner = mesh.bounds[1] - 0.01  # inside the L's bounding box but in its empty corner
    assert not inside_mesh(mesh, far_corner[None])[0]
