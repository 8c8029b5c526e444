"""Rigid-body transformations: poses as 4x4 matrices, motions, and the paper's frame conversions.

A pose ``T_a_b`` is the pose of frame b in frame a; it maps points in b to a. Batches have shape
(..., 4, 4). Quaternions are x, y, z, w (scipy, pybullet).

Motions follow section II-A of the paper: ``T_in`` is a motion expressed in the inertial frame I and
``T_body`` the same motion seen from the moving body's frame (eq. 3, 4).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def transform_from_rotation_translation(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Build poses from rotations and translations.

    Args:
        R: array, shape (..., 3, 3).
        p: array, shape (..., 3).

    Returns:
        array, shape (..., 4, 4).
    """
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def transform_from_pq(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Poses from positions and quaternions.

    Args:
        p: array, shape (..., 3).
        q: array, shape (..., 4), x y z w; need not be normalised.

    Returns:
        array, shape (..., 4, 4).
    """
    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, 4)
    R = Rotation.from_quat(flat).as_matrix().reshape(q.shape[:-1] + (3, 3))
    return transform_from_rotation_translation(R, p)


def pq_from_transform(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and quaternions of poses, with w ≥ 0 (the canonical one of q and −q).

    Args:
        T: array, shape (..., 4, 4).

    Returns:
        p: array, shape (..., 3). q: array, shape (..., 4), x y z w.
    """
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3].reshape(-1, 3, 3)
    q = Rotation.from_matrix(R).as_quat().reshape(T.shape[:-2] + (4,))
    q = canonical_quaternion(q)
    return T[..., :3, 3].copy(), q


def canonical_quaternion(q: np.ndarray) -> np.ndarray:
    """Pick the representative of q ≡ −q with w ≥ 0.

    Args:
        q: array, shape (..., 4), x y z w.

    Returns:
        array, shape (..., 4).
    """
    q = np.asarray(q, dtype=float)
    return np.where(q[..., 3:4] < 0.0, -q, q)


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms, using R^T rather than a general matrix inverse.

    Args:
        T: array, shape (..., 4, 4).

    Returns:
        array, shape (..., 4, 4).
    """
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    p = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    return transform_from_rotation_translation(Rt, p)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply poses to points.

    Args:
        T: array, shape (..., 4, 4).
        points: array, shape (..., N, 3).

    Returns:
        array, shape (..., N, 3): ``T · points``.
    """
    T = np.asarray(T, dtype=float)
    points = np.asarray(points, dtype=float)
    return np.einsum("...ij,...nj->...ni", T[..., :3, :3], points) + T[..., None, :3, 3]


def transform_from_exp(xi: np.ndarray) -> np.ndarray:
    """Motions from 6-vectors (translation, rotation vector): p = xi[:3], R = exp([xi[3:]]×).

    This is the parametrisation used for candidate motions: the translation is not coupled to the
    rotation, so a candidate's translation is exactly the displacement of the frame's origin.

    Args:
        xi: array, shape (..., 6).

    Returns:
        array, shape (..., 4, 4).
    """
    xi = np.asarray(xi, dtype=float)
    R = Rotation.from_rotvec(xi.reshape(-1, 6)[:, 3:]).as_matrix().reshape(xi.shape[:-1] + (3, 3))
    return transform_from_rotation_translation(R, xi[..., :3])


def exp_from_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of :func:`transform_from_exp`.

    Args:
        T: array, shape (..., 4, 4).

    Returns:
        array, shape (..., 6): translation, rotation vector (angle ≤ π).
    """
    T = np.asarray(T, dtype=float)
    rv = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_rotvec().reshape(T.shape[:-2] + (3,))
    return np.concatenate([T[..., :3, 3], rv], axis=-1)


def body_from_inertial_motion(T_I_X: np.ndarray, T_in: np.ndarray) -> np.ndarray:
    """Eq. 3 (and 7a, 7b): a motion in the inertial frame seen from the body frame X.

    ``T_body = (T_I_X)^-1 · T_in · T_I_X``.

    Args:
        T_I_X: array, shape (..., 4, 4): the pose of frame X at time t.
        T_in: array, shape (..., 4, 4): the motion in the inertial frame, ``T_I_X(t+1) = T_in · T_I_X(t)``.

    Returns:
        array, shape (..., 4, 4): the body-frame motion, ``T_I_X(t+1) = T_I_X(t) · T_body``.
    """
    return invert_transform(T_I_X) @ T_in @ T_I_X


def inertial_from_body_motion(T_I_X: np.ndarray, T_body: np.ndarray) -> np.ndarray:
    """Eq. 4: a body-frame motion expressed in the inertial frame, ``T_I_X · T_body · (T_I_X)^-1``.

    Args:
        T_I_X: array, shape (..., 4, 4).
        T_body: array, shape (..., 4, 4).

    Returns:
        array, shape (..., 4, 4).
    """
    return T_I_X @ T_body @ invert_transform(T_I_X)


def inertial_motion_from_poses(T_I_X_t: np.ndarray, T_I_X_next: np.ndarray) -> np.ndarray:
    """The inertial-frame motion that takes pose t to pose t+1: ``T_in = T_I_X(t+1) · T_I_X(t)^-1``.

    Args:
        T_I_X_t: array, shape (..., 4, 4).
        T_I_X_next: array, shape (..., 4, 4).

    Returns:
        array, shape (..., 4, 4).
    """
    return T_I_X_next @ invert_transform(T_I_X_t)


def body_motion_from_poses(T_I_X_t: np.ndarray, T_I_X_next: np.ndarray) -> np.ndarray:
    """The body-frame motion from pose t to pose t+1: ``T_body = T_I_X(t)^-1 · T_I_X(t+1)``.

    Args:
        T_I_X_t: array, shape (..., 4, 4).
        T_I_X_next: array, shape (..., 4, 4).

    Returns:
        array, shape (..., 4, 4).
    """
    return invert_transform(T_I_X_t) @ T_I_X_next


def relative_pose_in_frame(T_I_L: np.ndarray, T_in_A_B: np.ndarray) -> np.ndarray:
    """Eq. 8: the relative transformation ``T_in^{A,B}`` seen from the local frame L.

    ``T^{A^l, B^l} = (T_I_L)^-1 · T_in^{A,B} · T_I_L``.

    Args:
        T_I_L: array, shape (..., 4, 4).
        T_in_A_B: array, shape (..., 4, 4).

    Returns:
        array, shape (..., 4, 4).
    """
    return body_from_inertial_motion(T_I_L, T_in_A_B)


def average_quaternions(q: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted mean rotation (Markley et al. 2007): the top eigenvector of sum w q qᵀ.

    Invariant to the sign of each quaternion, so q and −q count as the same rotation.

    Args:
        q: array, shape (N, 4), x y z w.
        weights: array, shape (N,), non-negative; uniform when None.

    Returns:
        array, shape (4,), unit, w ≥ 0.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=float)
    M = np.einsum("n,ni,nj->ij", w, q, q)
    _, vecs = np.linalg.eigh(M)
    return canonical_quaternion(vecs[:, -1])


def average_transforms(T: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted mean pose: mean position and :func:`average_quaternions` rotation.

    Args:
        T: array, shape (N, 4, 4).
        weights: array, shape (N,); uniform when None.

    Returns:
        array, shape (4, 4).
    """
    p, q = pq_from_transform(T)
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=float)
    p_mean = (w[:, None] * p).sum(0) / w.sum()
    return transform_from_pq(p_mean, average_quaternions(q, w))


def rotation_angle(T: np.ndarray) -> np.ndarray:
    """Angle of the rotation part of poses, in [0, π].

    Args:
        T: array, shape (..., 4, 4).

    Returns:
        array, shape (...).
    """
    T = np.asarray(T, dtype=float)
    c = (np.trace(T[..., :3, :3], axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def tilt_angle(T_world_object: np.ndarray) -> np.ndarray:
    """Angle between the object's z axis and the world's z axis (0 upright, π/2 on its side).

    Args:
        T_world_object: array, shape (..., 4, 4).

    Returns:
        array, shape (...).
    """
    return np.arccos(np.clip(np.asarray(T_world_object)[..., 2, 2], -1.0, 1.0))


def turn_about_vertical(R: np.ndarray) -> np.ndarray:
    """The turn of rotations about the world's vertical: the angle of their projection onto the x-y plane.

    Exact for a rotation about z; for one that also tilts, the part of it that turns the horizontal.

    Args:
        R: array, shape (..., 3, 3).

    Returns:
        array, shape (...), radians in (-π, π].
    """
    R = np.asarray(R, dtype=float)
    return np.arctan2(R[..., 1, 0] - R[..., 0, 1], R[..., 0, 0] + R[..., 1, 1])


def rotation_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, vectorised and exact near zero.

    Args:
        r: array, shape (..., 3), rotation vectors.

    Returns:
        array, shape (..., 3, 3).
    """
    r = np.asarray(r, dtype=float)
    theta2 = np.einsum("...i,...i->...", r, r)
    theta = np.sqrt(theta2)
    small = theta2 < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / np.where(small, 1.0, theta2))
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    K = np.zeros(r.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -z, y, -x
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = z, -y, x
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def motion_about_centre(q: np.ndarray, p_world_centre: np.ndarray) -> np.ndarray:
    """The inertial-frame transform of a candidate motion about a centre: x ↦ R (x − c) + c + t.

    Args:
        q: array, shape (..., 6), translation and rotation vector.
        p_world_centre: array, shape (..., 3), broadcastable against q's leading dims.

    Returns:
        array, shape (..., 4, 4).
    """
    q = np.asarray(q, dtype=float)
    c = np.asarray(p_world_centre, dtype=float)
    R = rotation_from_rotvec(q[..., 3:])
    shape = np.broadcast_shapes(q.shape[:-1], c.shape[:-1])
    M = np.zeros(shape + (4, 4))
    M[..., :3, :3] = R
    M[..., :3, 3] = c + q[..., :3] - np.einsum("...ij,...j->...i", R, c)
    M[..., 3, 3] = 1.0
    return M
