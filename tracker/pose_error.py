"""E_t of DESIGN.md §Metrics (paper eq. 21), for the viewer's plot.

A small local version: the full metrics (R_t, E_av, E_f, eq. 22-24) belong to ``predictors/metrics.py``.
"""

from __future__ import annotations

import numpy as np
import trimesh

N_POINTS = 1000
SEED = 0  # the points are drawn once, with a fixed seed, so every E_t of an object uses the same points


def points_in_volume(mesh: trimesh.Trimesh, n: int = N_POINTS, *,
                     rng: np.random.Generator | None = None) -> np.ndarray:
    """Points drawn uniformly inside a watertight mesh, by rejection from its bounding box.

    Args:
        mesh: the object's mesh in its own frame.
        n: how many.
        rng: the random generator (default: ``default_rng(SEED)``).

    Returns:
        p_object_points: array, shape (n, 3).
    """
    rng = np.random.default_rng(SEED) if rng is None else rng
    lo, hi = mesh.bounds
    fraction = max(float(mesh.volume) / float(np.prod(hi - lo)), 1e-3)
    found: list[np.ndarray] = []
    count = 0
    while count < n:
        candidates = rng.uniform(lo, hi, size=(int(1.3 * (n - count) / fraction) + 16, 3))
        inside = candidates[mesh.contains(candidates)]
        found.append(inside)
        count += len(inside)
    return np.concatenate(found)[:n]


def error_per_step(T_world_estimate: np.ndarray, T_world_truth: np.ndarray, p_object_points: np.ndarray) -> np.ndarray:
    """E_t (eq. 21): the mean distance between the object's points at the estimated and at the true pose.

    Args:
        T_world_estimate: array, shape (..., T+1, 4, 4).
        T_world_truth: array, shape (T+1, 4, 4).
        p_object_points: array, shape (N, 3), points attached to the object.

    Returns:
        array, shape (..., T+1), metres.
    """
    # (R_e - R_t) p + (t_e - t_t), for all points at once
    dR = T_world_estimate[..., :3, :3] - T_world_truth[:, :3, :3]
    dt = T_world_estimate[..., :3, 3] - T_world_truth[:, :3, 3]
    d = np.einsum("...ij,nj->...ni", dR, p_object_points) + dt[..., None, :]
    return np.linalg.norm(d, axis=-1).mean(axis=-1)
