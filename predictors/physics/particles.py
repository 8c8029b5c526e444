"""The expert's "volumetric" particles (section III-B, Fig. 7), fixed in the object's frame.

Two placements (``particle_placement`` in configs/predictors/physics.yaml):

- ``even`` (the default): a deterministic rule, so that the most likely trajectory depends on the trial and
  the constants alone. Inside: a centroidal Voronoi tessellation (Lloyd's iterations, started from the
  first points of a Halton sequence) of a dense Halton sample of the interior, so the particles are spread
  evenly through the volume, about half a spacing from every face. On the surface: farthest-point sampling
  from the mesh's vertices and a dense area-uniform low-discrepancy sample of the surface, so the points are
  spread evenly (no gaps where a random draw left none) and corners get points.
- ``random``: uniform random draws (the placement before; each seed gives other particles).
"""

from __future__ import annotations

import hashlib

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.stats import qmc

from predictors.errors import BadInput
from predictors.geometry import inside_mesh, points_on_surface

_DENSE_SURFACE = 40  # candidates per surface particle for the farthest-point sampling
_DENSE_VOLUME = 12   # interior samples per volume particle for Lloyd's iterations
_LLOYD_ITERATIONS = 10
_EVEN_CACHE: dict[tuple[str, int, int], np.ndarray] = {}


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
    return _inside(mesh, n, lambda lo, hi, count: rng.uniform(lo, hi, size=(count, 3)))


def sample_surface(mesh: trimesh.Trimesh, n: int, *, rng: np.random.Generator) -> np.ndarray:
    """Points drawn uniformly (by area) on a mesh's surface, array, shape (n, 3)."""
    return points_on_surface(mesh, n, rng=rng)[0]


def place_volume(mesh: trimesh.Trimesh, n: int) -> np.ndarray:
    """``n`` points spread evenly through a closed mesh's volume, deterministically.

    Lloyd's iterations (each point moves to the mean of the dense samples nearest to it) over a dense
    interior sample: the points of the Halton sequence (bases 2, 3, 5, unscrambled) in the bounding box
    that lie inside the mesh, the first ``n`` of them the starting points. A point that ends outside a
    non-convex mesh is replaced by the dense sample nearest to it.

    Returns:
        array, shape (n, 3).
    """
    if n <= 0:
        return np.zeros((0, 3))
    halton = qmc.Halton(d=3, scramble=False)
    halton.fast_forward(1)  # the sequence starts at the box's corner
    dense = _inside(mesh, _DENSE_VOLUME * n, lambda lo, hi, count: lo + halton.random(count) * (hi - lo),
                    contains=_contains_fast)
    p = dense[:n].copy()
    for _ in range(_LLOYD_ITERATIONS):
        nearest = cKDTree(p).query(dense)[1]
        count = np.bincount(nearest, minlength=n)
        total = np.zeros_like(p)
        np.add.at(total, nearest, dense)
        p = np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], p)
    outside = ~_contains_fast(mesh, p)
    if outside.any():
        p[outside] = dense[cKDTree(dense).query(p[outside])[1]]
    return p


def place_surface(mesh: trimesh.Trimesh, n: int) -> np.ndarray:
    """``n`` points spread evenly over a mesh's surface, deterministically.

    Farthest-point sampling (each new point the candidate farthest from those already taken, starting from
    the vertex farthest from the centre of the bounding box) over the mesh's vertices and a dense
    area-uniform sample: face by the Halton sequence's first coordinate through the cumulative areas, the
    position in the face by the next two.

    Returns:
        array, shape (n, 3).
    """
    if n <= 0:
        return np.zeros((0, 3))
    m = _DENSE_SURFACE * n
    u = qmc.Halton(d=3, scramble=False).random(m + 1)[1:]
    areas = np.asarray(mesh.area_faces, dtype=float)
    cumulative = np.cumsum(areas) / areas.sum()
    face = np.minimum(np.searchsorted(cumulative, u[:, 0], side="right"), len(areas) - 1)
    a, b = u[:, 1].copy(), u[:, 2].copy()
    flip = a + b > 1.0
    a[flip], b[flip] = 1.0 - a[flip], 1.0 - b[flip]
    tri = np.asarray(mesh.triangles, dtype=float)[face]
    dense = tri[:, 0] + a[:, None] * (tri[:, 1] - tri[:, 0]) + b[:, None] * (tri[:, 2] - tri[:, 0])
    candidates = np.concatenate([np.asarray(mesh.vertices, dtype=float), dense])
    centre = np.asarray(mesh.bounds, dtype=float).mean(axis=0)
    chosen = np.empty(n, dtype=np.intp)
    chosen[0] = int(np.argmax(np.linalg.norm(candidates - centre, axis=1)))
    gap = _squared_distances(candidates, candidates[chosen[0]])
    for i in range(1, n):
        chosen[i] = int(np.argmax(gap))
        np.minimum(gap, _squared_distances(candidates, candidates[chosen[i]]), out=gap)
    return candidates[chosen]


def _squared_distances(points: np.ndarray, point: np.ndarray) -> np.ndarray:
    d = points - point
    return np.einsum("ij,ij->i", d, d)


def object_particles(mesh: trimesh.Trimesh, n: int, *, surface_fraction: float, placement: str = "even",
                     rng: np.random.Generator | None = None) -> np.ndarray:
    """The expert's particles in the object's frame: ``round(surface_fraction · n)`` on the surface, the rest
    inside.

    Surface particles: with 256 particles inside a box the nearest lies ~5 mm inside each face, so the
    finger and the table would sink into the object by that much; a share on the surface fixes the contact
    geometry while the rest keeps the mass spread through the volume.

    Args:
        mesh: the object's watertight mesh.
        n: how many.
        surface_fraction: the share on the surface.
        placement: ``even`` (deterministic) or ``random`` (needs ``rng``).
        rng: the random generator of ``random``.

    Returns:
        array, shape (n, 3): the inside particles first.
    """
    n_surface = int(round(surface_fraction * n))
    if placement == "even":
        # a pure function of the mesh and the counts: computed once per process for each object
        key = (hashlib.sha1(np.ascontiguousarray(mesh.vertices, dtype=float).tobytes()
                            + np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes()).hexdigest(), n, n_surface)
        if key not in _EVEN_CACHE:
            if len(_EVEN_CACHE) >= 32:
                _EVEN_CACHE.pop(next(iter(_EVEN_CACHE)))
            _EVEN_CACHE[key] = np.concatenate([place_volume(mesh, n - n_surface), place_surface(mesh, n_surface)])
        return _EVEN_CACHE[key].copy()
    if placement == "random":
        if rng is None:
            raise ValueError("particle_placement random needs a random generator")
        parts = [sample_volume(mesh, n - n_surface, rng=rng)] if n > n_surface else []
        if n_surface:
            parts.append(sample_surface(mesh, n_surface, rng=rng))
    else:
        raise ValueError(f"unknown particle placement {placement!r}")
    return np.concatenate(parts).reshape(-1, 3)


def _inside(mesh: trimesh.Trimesh, n: int, draw, *, contains=inside_mesh) -> np.ndarray:
    """The first ``n`` points that ``draw(lo, hi, count)`` puts inside the mesh, array, shape (n, 3)."""
    lo, hi = mesh.bounds
    fill = max(float(mesh.volume) / float(np.prod(hi - lo)), 1e-3)
    found: list[np.ndarray] = []
    have = 0
    for _ in range(100):
        if have >= n:
            return np.concatenate(found)[:n] if found else np.zeros((0, 3))
        batch = int(1.5 * (n - have) / fill) + 16
        p = draw(lo, hi, batch)
        inside = p[contains(mesh, p)]
        found.append(inside)
        have += len(inside)
    if have >= n:
        return np.concatenate(found)[:n]
    raise BadInput("object mesh", "could not draw points inside it (is it a closed volume?)")


def _contains_fast(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Which points lie inside: behind every face's plane for a convex mesh (the same answer as the winding
    number off the surface, at a fraction of its cost for the cylinder's 192 faces), else the winding number.

    Returns:
        array of bool, shape (P,).
    """
    if not mesh.is_convex:
        return inside_mesh(mesh, points)
    normals = np.asarray(mesh.face_normals, dtype=float)
    offsets = np.einsum("ij,ij->i", normals, np.asarray(mesh.triangles, dtype=float)[:, 0])
    return np.all(np.asarray(points, dtype=float) @ normals.T < offsets, axis=1)
