"""Finding the object again in a frame the particles explain badly: a search of the frame itself.

Every proposal of the filter is centred on a prediction from its own estimate — the expert's most likely
motion, a simulated step, or those widened. When the estimate is already wrong (the expert toppled a box
that the finger still holds; the track trails a fall that took three frames) every centre is wrong with
it, and a wider spread around it finds the object only by chance. :func:`relocate` asks the frame
instead: a cross-entropy search, by the observation's log-likelihood alone, over *supported* poses near
a start — poses resting on the table, turned about the object's lowest point, so a tilt is a tip about an
edge and not a lift — and returns the best pose found. The filter then proposes part of its particles
around that pose (``tracker.filter.ParticleFilter``; settings: configs/tracking.yaml ``relocation``).

Nothing here is particular to an object: the search needs the mesh's hull vertices and the likelihood.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from predictors.se3 import rotation_from_rotvec


@dataclass(frozen=True)
class RelocationSearch:
    """A cross-entropy search over supported poses (see :func:`relocate`; the values the tracker uses are
    configs/tracking.yaml's ``relocation`` section).

    Attributes:
        samples: poses per iteration (one likelihood call each iteration).
        iterations: iterations.
        elite: the share of each iteration's best poses that sets the next iteration's distribution.
        sigma_tilt: radians, the first iteration's spread of the turn about each horizontal axis.
        sigma_yaw: radians, about the vertical.
        sigma_shift: metres, of the horizontal position after the turn.
    """

    samples: int
    iterations: int
    elite: float
    sigma_tilt: float
    sigma_yaw: float
    sigma_shift: float


def supported_poses(T_world_start: np.ndarray, params: np.ndarray, p_object_hull: np.ndarray) -> np.ndarray:
    """Poses turned from a start about its lowest point and set down on the table.

    Each pose turns the start by the rotation vector ``params[:3]`` (world frame) about the hull vertex
    that is lowest after the turn — the point it would pivot on, which keeps its place — then shifts by
    ``params[3:5]`` horizontally and sets the lowest vertex at z = 0.

    Args:
        T_world_start: array, shape (4, 4).
        params: array, shape (S, 5): rotation vector (rad), horizontal shift (m).
        p_object_hull: array, shape (V, 3), the mesh's convex-hull vertices, object frame.

    Returns:
        array, shape (S, 4, 4).
    """
    T0 = np.asarray(T_world_start, dtype=float)
    params = np.asarray(params, dtype=float)
    p0 = p_object_hull @ T0[:3, :3].T + T0[:3, 3]  # (V, 3) at the start
    R = rotation_from_rotvec(params[:, :3])  # (S, 3, 3)
    p = np.einsum("sij,vj->svi", R, p0)  # turned about the world origin: only differences matter below
    low = np.argmin(p[..., 2], axis=1)  # (S,) the pivot
    rows = np.arange(len(params))
    t = p0[low] - p[rows, low]  # keeps the pivot where it was
    t[:, :2] += params[:, 3:5]
    t[:, 2] = -p[rows, low, 2]  # the pivot on the table
    out = np.zeros((len(params), 4, 4))
    out[:, :3, :3] = R @ T0[:3, :3]
    out[:, :3, 3] = np.einsum("sij,j->si", R, T0[:3, 3]) + t
    out[:, 3, 3] = 1.0
    return out


def relocate(log_likelihood: Callable[[np.ndarray], np.ndarray], T_world_start: np.ndarray,
             p_object_hull: np.ndarray, search: RelocationSearch, *, rng: np.random.Generator
             ) -> tuple[np.ndarray, float]:
    """The supported pose near a start that explains the frame best, by a cross-entropy search.

    Args:
        log_likelihood: maps poses (S, 4, 4) to log-likelihoods (S,).
        T_world_start: array, shape (4, 4), where to search about (the start itself is a candidate, set
            down on the table).
        p_object_hull: array, shape (V, 3), the mesh's convex-hull vertices, object frame.
        search: the search's settings.
        rng: draws the candidates.

    Returns:
        The best pose found (array, shape (4, 4)) and its log-likelihood.
    """
    mean = np.zeros(5)
    sigma = np.array([search.sigma_tilt, search.sigma_tilt, search.sigma_yaw, search.sigma_shift,
                      search.sigma_shift])
    n_elite = max(2, int(round(search.elite * search.samples)))
    best_T, best_ll = None, -np.inf
    for i in range(search.iterations):
        params = mean + rng.normal(size=(search.samples, 5)) * sigma
        if i == 0:
            params[0] = 0.0
        T = supported_poses(T_world_start, params, p_object_hull)
        ll = np.asarray(log_likelihood(T), dtype=float)
        ll = np.where(np.isfinite(ll), ll, -np.inf)
        j = int(np.argmax(ll))
        if ll[j] > best_ll:
            best_T, best_ll = T[j], float(ll[j])
        elite = params[np.argsort(-ll)[:n_elite]]
        mean, sigma = elite.mean(axis=0), elite.std(axis=0) + 1e-6
    return best_T, best_ll
