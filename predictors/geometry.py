"""Exact, deterministic geometric queries on closed triangle meshes."""

from __future__ import annotations

import numpy as np
import trimesh


def winding_numbers(mesh: trimesh.Trimesh, points: np.ndarray, *, chunk: int = 2048) -> np.ndarray:
    """Generalised winding numbers of points with respect to a closed mesh (Jacobson et al. 2013).

    Each triangle contributes its signed solid angle (Van Oosterom–Strackee); the sum over 4π is 1 inside a
    closed, outward-oriented mesh and 0 outside. Unlike ray casting (trimesh's ``contains``) it has no random
    ray directions and no trouble with rays through edges, so the same points always get the same answer.

    Args:
        mesh: a closed mesh with outward normals.
        points: array, shape (P, 3).
        chunk: points per batch (memory is chunk × faces × 3 floats per temporary).

    Returns:
        array, shape (P,).
    """
    points = np.asarray(points, dtype=float)
    tri = np.asarray(mesh.triangles, dtype=float)  # (F, 3, 3)
    out = np.empty(len(points))
    for start in range(0, len(points), chunk):
        d = tri[None] - points[start:start + chunk, None, None, :]  # (P, F, 3, 3)
        a, b, c = d[:, :, 0], d[:, :, 1], d[:, :, 2]
        la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
        numerator = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        denominator = (la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc + np.einsum("pfi,pfi->pf", b, c) * la
                       + np.einsum("pfi,pfi->pf", c, a) * lb)
        out[start:start + chunk] = np.arctan2(numerator, denominator).sum(axis=1) / (2 * np.pi)
    return out


def inside_mesh(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Which points lie inside a closed mesh.

    Args:
        mesh: a closed mesh with outward normals.
        points: array, shape (P, 3).

    Returns:
        array of bool, shape (P,).
    """
    return winding_numbers(mesh, points) > 0.5


def points_on_surface(mesh: trimesh.Trimesh, n: int, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Points drawn uniformly (by area) on a mesh's surface, and the faces they lie on.

    Returns:
        p_mesh_points: array, shape (n, 3). faces: array, shape (n,), int.
    """
    areas = mesh.area_faces
    face = rng.choice(len(areas), size=n, p=areas / areas.sum())
    u, v = rng.uniform(size=(2, n))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    tri = mesh.triangles[face]
    return tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0]), face
