"""Finding the object again in a frame the particles explain badly: a search of the frame itself.

Every proposal of the filter is centred on a prediction from its own estimate — the expert's most likely
motion, a simulated step, or those widened. When the estimate is already wrong (the expert toppled a box
that the finger still holds; the track trails a fall that took three frames) every centre is wrong with
it, and a wider spread around it finds the object only by chance. :func:`relocate` asks the frame
instead: a cross-entropy search, by the observation's log-likelihood alone, over *supported* poses near
a start — poses resting on the table, turned about the object's lowest point, so a tilt is a tip about an
edge and not a lift — and returns the best pose found. With ``fall_steps`` it starts from the best of the
start and of the falls the start could be in (turned onto each face of the object's convex hull, part of the
way and all of it), since a fall the track trailed has gone farther than any spread around the track reaches.
The filter then proposes part of its particles around that pose (``tracker.filter.ParticleFilter``;
settings: configs/tracking.yaml ``relocation``).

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
        fall_steps: the falls onto each hull face tried first, at 1/fall_steps, 2/fall_steps, ..., 1 of the
            turn (0: none).
        fall_max_angle: radians: faces that need a larger turn to face down are left out.
        fall_reach: metres: each fall is tried shifted on a 5 x 5 grid of horizontal offsets up to this (a
            trailed fall ends away from where the track would have put it).
        fall_yaw: radians: and turned about the vertical by 5 yaws up to this.
    """

    samples: int
    iterations: int
    elite: float
    sigma_tilt: float
    sigma_yaw: float
    sigma_shift: float
    fall_steps: int = 0
    fall_max_angle: float = 2.0
    fall_reach: float = 0.0
    fall_yaw: float = 0.0


def falls_from_start(T_world_start: np.ndarray, n_object_faces: np.ndarray, *, steps: int,
                     max_angle: float) -> np.ndarray:
    """The turns that bring each face of the object down onto the table, and the steps of each on the way.

    The turn of a face is the smallest rotation taking its outward normal, in the world, to straight down:
    a fall over the edge between the faces, for a face next to the one the object stands on.

    Args:
        T_world_start: array, shape (4, 4).
        n_object_faces: array, shape (F, 3), the convex hull's outward unit face normals, object frame.
        steps: each turn at 1/steps, ..., steps/steps of its angle.
        max_angle: radians: faces that need more are left out (as are faces already down, within 1e-3 rad).

    Returns:
        array, shape (M, 5): rotation vectors (world frame) and zero shifts (:func:`fallen_poses` takes them
        with a yaw column).
    """
    if steps <= 0 or len(n_object_faces) == 0:
        return np.zeros((0, 5))
    n_world = np.asarray(n_object_faces, dtype=float) @ np.asarray(T_world_start, dtype=float)[:3, :3].T
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(n_world, down)
    s = np.linalg.norm(axis, axis=1)
    angle = np.arctan2(s, n_world @ down)
    keep = (angle > 1e-3) & (angle <= max_angle) & (s > 1e-9)
    axis, angle = axis[keep] / s[keep, None], angle[keep]
    fractions = np.arange(1, steps + 1) / steps
    rotvec = (fractions[None, :, None] * angle[:, None, None] * axis[:, None, :]).reshape(-1, 3)
    return np.concatenate([rotvec, np.zeros((len(rotvec), 2))], axis=1)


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


def fallen_poses(T_world_start: np.ndarray, params: np.ndarray, p_object_hull: np.ndarray) -> np.ndarray:
    """Poses turned from a start about the point a fall that way pivots on, and set down on the table.

    As :func:`supported_poses`, but the pivot is the hull vertex lowest after a tenth of the turn — the edge
    the fall starts over — rather than after all of it: a box turned a whole 90° lands with a whole face
    down, every vertex of which is lowest, and only the one on the edge it fell over keeps its place. Then
    the pose turns about the vertical through its hull's centre by a yaw (a fall seldom keeps its heading).

    Args:
        T_world_start: array, shape (4, 4).
        params: array, shape (S, 6): rotation vector (rad, world frame), horizontal shift (m), yaw (rad).
        p_object_hull: array, shape (V, 3), the mesh's convex-hull vertices, object frame.

    Returns:
        array, shape (S, 4, 4).
    """
    T0 = np.asarray(T_world_start, dtype=float)
    params = np.asarray(params, dtype=float)
    p0 = p_object_hull @ T0[:3, :3].T + T0[:3, 3]  # (V, 3)
    early = np.einsum("sij,vj->svi", rotation_from_rotvec(0.1 * params[:, :3]), p0 - p0.mean(axis=0))
    pivot = p0[np.argmin(early[..., 2], axis=1)]  # (S, 3)
    yaw = np.zeros((len(params), 3))
    yaw[:, 2] = params[:, 5]
    R_fall, R_yaw = rotation_from_rotvec(params[:, :3]), rotation_from_rotvec(yaw)
    R = R_yaw @ R_fall
    # the fall about the pivot, then the yaw about the landed hull's centre: one rotation R and a translation
    fallen = np.einsum("sij,svj->svi", R_fall, p0[None] - pivot[:, None]) + pivot[:, None]
    centre = fallen.mean(axis=1)  # (S, 3)
    p = np.einsum("sij,svj->svi", R_yaw, fallen - centre[:, None]) + centre[:, None]
    t = p[:, 0] - np.einsum("sij,j->si", R, p0[0])  # the translation that, with R, gives p
    t[:, :2] += params[:, 3:5]
    t[:, 2] -= p[..., 2].min(axis=1)  # the lowest point on the table
    out = np.zeros((len(params), 4, 4))
    out[:, :3, :3] = R @ T0[:3, :3]
    out[:, :3, 3] = np.einsum("sij,j->si", R, T0[:3, 3]) + t
    out[:, 3, 3] = 1.0
    return out


def relocate(log_likelihood: Callable[[np.ndarray], np.ndarray], T_world_start: np.ndarray,
             p_object_hull: np.ndarray, search: RelocationSearch, *, rng: np.random.Generator,
             n_object_faces: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """The supported pose near a start that explains the frame best, by a cross-entropy search.

    Args:
        log_likelihood: maps poses (S, 4, 4) to log-likelihoods (S,).
        T_world_start: array, shape (4, 4), where to search about (the start itself is a candidate, set
            down on the table).
        p_object_hull: array, shape (V, 3), the mesh's convex-hull vertices, object frame.
        search: the search's settings.
        rng: draws the candidates.
        n_object_faces: array, shape (F, 3), the convex hull's outward face normals, object frame, for the
            falls tried first (:func:`falls_from_start`); None: the search starts at the start.

    Returns:
        The best pose found (array, shape (4, 4)) and its log-likelihood.
    """
    mean = np.zeros(5)
    sigma = np.array([search.sigma_tilt, search.sigma_tilt, search.sigma_yaw, search.sigma_shift,
                      search.sigma_shift])
    n_elite = max(2, int(round(search.elite * search.samples)))
    best_T, best_ll = None, -np.inf
    if n_object_faces is not None and search.fall_steps > 0:
        falls = falls_from_start(T_world_start, n_object_faces, steps=search.fall_steps,
                                 max_angle=search.fall_max_angle)
        falls = np.concatenate([falls, np.zeros((len(falls), 1))], axis=1)
        if len(falls) and (search.fall_reach > 0 or search.fall_yaw > 0):
            offsets = np.linspace(-search.fall_reach, search.fall_reach, 5)
            yaws = np.linspace(-search.fall_yaw, search.fall_yaw, 5)
            grid = np.stack(np.meshgrid(offsets, offsets, yaws), axis=-1).reshape(-1, 3)
            grid = np.unique(grid, axis=0)  # a zero reach or yaw: one value
            falls = np.repeat(falls, len(grid), axis=0)
            falls[:, 3:6] = np.tile(grid, (len(falls) // len(grid), 1))
        if len(falls):
            T = np.concatenate([supported_poses(T_world_start, np.zeros((1, 5)), p_object_hull),
                                fallen_poses(T_world_start, falls, p_object_hull)])
            ll = np.asarray(log_likelihood(T), dtype=float)
            ll = np.where(np.isfinite(ll), ll, -np.inf)
            j = int(np.argmax(ll))
            best_T, best_ll = T[j], float(ll[j])
            T_world_start = T[j]  # the search goes on about the best of them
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
