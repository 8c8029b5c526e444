"""The other branch of a push's onset: tipping about the support edge nearest the push.

A pushed object standing on a face either slides or tips over the edge of its support that the push
points at; which one depends on the push's height, the table's friction and where the centre of mass
lies — and the last is hidden. The Boltzmann expert cannot tell the two apart at the onset: on the ground
truth of 20 development tallbox pushes its most likely motion and the best tip about that edge lie within
1 kT of each other in the first steps of contact, whether the box went on to topple or not
(docs/track.md, "Falls"), so its choice is close to a coin's. :class:`TippingBranch` keeps the tip alive
while the push is high enough that it could happen: the quasi-static tipping condition mu h > b (the
friction force at the base, times the push's height h, against the weight's lever b from the centre of
mass to the edge), with a slack for the centre of mass and the friction the tracker does not know.

Everything comes from the object's mesh (its hull, its volume centroid) and the expert's friction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from predictors.se3 import motion_from_poses, rotation_from_rotvec


@dataclass(frozen=True)
class SupportEdge:
    """The edge of an object's support polygon that a push points at.

    Attributes:
        p_world_pivot: array, shape (3,), a point of the edge, on the table.
        n_world_out: array, shape (3,), horizontal, unit: the edge's outward normal (where the object tips to).
        lever: metres: how far the centre of mass lies behind the edge, along that normal.
    """

    p_world_pivot: np.ndarray
    n_world_out: np.ndarray
    lever: float


def support_edge(T_world_object: np.ndarray, p_object_hull: np.ndarray, p_object_centre: np.ndarray,
                 push: np.ndarray, *, band: float) -> SupportEdge | None:
    """The edge of the support polygon whose outward normal is nearest the push direction.

    Args:
        T_world_object: array, shape (4, 4).
        p_object_hull: array, shape (V, 3), the mesh's convex-hull vertices, object frame.
        p_object_centre: array, shape (3,), the centre of mass (the volume centroid), object frame.
        push: array, shape (2,), the push's horizontal direction (need not be unit).
        band: metres: hull vertices this close to the lowest one are the support.

    Returns:
        The edge, or None when the object does not rest on a face (fewer than three support points in a
        polygon with area) or there is no push.
    """
    norm = float(np.linalg.norm(push))
    if norm < 1e-12:
        return None
    d = np.asarray(push, dtype=float) / norm
    p = p_object_hull @ T_world_object[:3, :3].T + T_world_object[:3, 3]
    z0 = float(p[:, 2].min())
    support = p[p[:, 2] < z0 + band][:, :2]
    if len(support) < 3:
        return None
    try:
        hull = ConvexHull(support)
    except QhullError:  # collinear: resting on an edge
        return None
    corners = support[hull.vertices]  # counter-clockwise
    edges = np.roll(corners, -1, axis=0) - corners
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1, keepdims=True)
    j = int(np.argmax(normals @ d))
    c = T_world_object[:3, :3] @ p_object_centre + T_world_object[:3, 3]
    lever = float((corners[j] - c[:2]) @ normals[j])
    return SupportEdge(np.array([corners[j, 0], corners[j, 1], z0]), np.array([*normals[j], 0.0]), lever)


def tipped_poses(T_world_object: np.ndarray, edge: SupportEdge, angles: np.ndarray) -> np.ndarray:
    """The pose tipped about the edge, outward, by each angle.

    Args:
        T_world_object: array, shape (4, 4).
        edge: the edge.
        angles: array, shape (S,), radians.

    Returns:
        array, shape (S, 4, 4).
    """
    axis = np.cross([0.0, 0.0, 1.0], edge.n_world_out)  # a positive turn about it lifts the back
    R = rotation_from_rotvec(np.asarray(angles, dtype=float)[:, None] * axis)  # (S, 3, 3)
    out = np.zeros((len(angles), 4, 4))
    out[:, :3, :3] = R @ T_world_object[:3, :3]
    out[:, :3, 3] = np.einsum("sij,j->si", R, T_world_object[:3, 3] - edge.p_world_pivot) + edge.p_world_pivot
    out[:, 3, 3] = 1.0
    return out


@dataclass(frozen=True)
class TippingBranch:
    """When and how the motion model proposes a tip about the support edge nearest the push (configs/
    tracking.yaml ``tipping``).

    Attributes:
        p_object_hull: array, shape (V, 3), the mesh's convex-hull vertices, object frame.
        p_object_centre: array, shape (3,), its volume centroid (the centre of mass of a uniform object).
        mu: the table's friction coefficient (the expert's C_f over gravity).
        slack: the tip is proposed while mu h > (1 - slack) b.
        band: metres: hull vertices this close to the lowest are the support.
        max_angle: radians: the tips searched for the expert's most likely one, up to this per step.
        angles: grid points of that search.
        share: the share of the particles proposed around the tip.
    """

    p_object_hull: np.ndarray
    p_object_centre: np.ndarray
    mu: float
    slack: float
    band: float
    max_angle: float
    angles: int
    share: float

    def edge_if_tippable(self, T_world_object: np.ndarray, T_world_finger: np.ndarray,
                         T_world_finger_next: np.ndarray) -> SupportEdge | None:
        """The edge the push could tip the object over, or None when the object does not rest on a face,
        the finger does not move, or the push is too low to tip it (mu h <= (1 - slack) b)."""
        push = (np.asarray(T_world_finger_next)[:3, 3] - np.asarray(T_world_finger)[:3, 3])[:2]
        edge = support_edge(T_world_object, self.p_object_hull, self.p_object_centre, push, band=self.band)
        if edge is None or edge.lever <= 0:
            return None
        height = float(np.asarray(T_world_finger_next)[2, 3] - edge.p_world_pivot[2])
        return edge if self.mu * height > (1.0 - self.slack) * edge.lever else None

    def most_likely_tip(self, expert, T_world_object: np.ndarray, T_world_object_prev: np.ndarray,
                        T_world_finger: np.ndarray, T_world_finger_next: np.ndarray, edge: SupportEdge,
                        p_object_centroid: np.ndarray) -> np.ndarray:
        """The expert's most likely motion (array, shape (6,), about ``p_object_centroid``) among the tips
        about ``edge`` by up to ``max_angle``: one batched energy call (eq. 13)."""
        angles = np.linspace(self.max_angle / self.angles, self.max_angle, self.angles)
        q = motion_from_poses(T_world_object, tipped_poses(T_world_object, edge, angles), p_object_centroid)
        E = expert.energy(T_world_object, T_world_object_prev, T_world_finger_next, q, T_world_finger=T_world_finger)
        return q[int(np.argmin(E))]
