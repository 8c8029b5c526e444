"""The expert's "volumetric" particles (section III-B, Fig. 7): drawn once in the object's frame."""

from __future__ import annotations

import numpy as np
import trimesh

from predictors.errors import BadInput
from predictors.geometry import inside_mesh, points_on_surface


def sample_volume(mesh: trimesh.Trimesh, n: int, *, rng: np.random.Generator) -> np.ndarray:
    """Points drawn uniformly inside a watertight mesh (rejection sampling in its bounding box).

    The inside test is the winding number (predictors.geometry), not trimesh's ray-cast ``contains``, whose
    answers near edges change from call to call: the same generator must give the same points.

    Args:
        mesh: the mesh.
        n: how many.
        rng: the random generator.

    Returns:
        array, shape (n, 3).
    """
    lo, hi = mesh.bounds
    fill = max(float(mesh.volume) / float(np.prod(hi - lo)), 1e-3)
    found: list[np.ndarray] = []
    have = 0
    for _ in range(100):
        batch = int(1.5 * (n - have) / fill) + 16
        p = rng.uniform(lo, hi, size=(batch, 3))
        inside = p[inside_mesh(mesh, p)]
        found.append(inside)
        have += len(inside)
        if have >= n:
            return np.concatenate(found)[:n]
    raise BadInput("object mesh", "could not draw points inside it (is it a closed volume?)")


def sample_surface(mesh: trimesh.Trimesh, n: int, *, rng: np.random.Generator) -> np.ndarray:
    """Points drawn uniformly (by area) on a mesh's surface, array, shape (n, 3)."""
    return points_on_surface(mesh, n, rng=rng)[0]
