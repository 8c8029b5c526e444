"""Rigid-body transformations: poses as 4x4 matrices, motions, and the paper's frame conversions.

A pose ``T_a_b`` is the pose of frame b in frame a; it maps points in b to a. Batches have shape
(..., 4, 4). Quaternions ``quat`` are x, y, z, w (scipy, pybullet). A candidate motion ``q`` is a 6-vector
(translation, rotation vector): a rigid motion in the world frame about a centre, x ↦ R (x − c) + c + t
(:func:`motion_about_centre`).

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


def transform_from_pq(p: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Poses from positions and quaternions.

    Args:
        p: array, shape (..., 3).
        quat: array, shape (..., 4), x y z w; need not be normalised.

    Returns:
        array, shape (..., 4, 4).
    """
    quat = np.asarray(quat, dtype=float)
    flat = quat.reshape(-1, 4)
    R = Rotation.from_quat(flat).as_matrix().reshape(quat.shape[:-1] + (3, 3))
    return transform_from_rotation_translation(R, p)


def pq_from_transform(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and quaternions of poses, with w ≥ 0 (the canonical one of quat and −quat).

    Args:
        T: array, shape (..., 4, 4).

    Returns:
        p: array, shape (..., 3). quat: array, shape (..., 4), x y z w.
    """
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3].reshape(-1, 3, 3)
    quat = Rotation.from_matrix(R).as_quat().reshape(T.shape[:-2] + (4,))
    quat = canonical_quaternion(quat)
    return T[..., :3, 3].copy(), quat


def canonical_quaternion(quat: np.ndarray) -> np.ndarray:
    """Pick the representative of quat ≡ −quat with w ≥ 0.

    Args:
        quat: array, shape (..., 4), x y z w.

    Returns:
        array, shape (..., 4).
    """
    quat = np.asarray(quat, dtype=float)
    return np.where(quat[..., 3:4] < 0.0, -quat, quat)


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


def average_quaternions(quat: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted mean rotation (Markley et al. 2007): the top eigenvector of Σ w quat quatᵀ.

    Invariant to the sign of each quaternion, so quat and −quat count as the same rotation.

    Args:
        quat: array, shape (N, 4), x y z w.
        weights: array, shape (N,), non-negative; uniform when None.

    Returns:
        array, shape (4,), unit, w ≥ 0.
    """
    quat = np.asarray(quat, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    w = np.ones(len(quat)) if weights is None else np.asarray(weights, dtype=float)
    M = np.einsum("n,ni,nj->ij", w, quat, quat)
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
    p, quat = pq_from_transform(T)
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=float)
    p_mean = (w[:, None] * p).sum(0) / w.sum()
    return transform_from_pq(p_mean, average_quaternions(quat, w))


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


def apply_motion_about_centre(T_world_object: np.ndarray, q: np.ndarray, p_object_centre: np.ndarray) -> np.ndarray:
    """Move poses by candidate motions about a point fixed in the object (its centroid): ``M(q, c) · T``.

    Args:
        T_world_object: array, shape (..., 4, 4).
        q: array, shape (..., 6), translation and rotation vector, broadcastable against the poses' leading
            dims.
        p_object_centre: array, shape (3,), the centre in the object frame.

    Returns:
        array, shape (..., 4, 4).
    """
    T = np.asarray(T_world_object, dtype=float)
    return motion_about_centre(q, T[..., :3, :3] @ p_object_centre + T[..., :3, 3]) @ T


def motion_from_poses(T_world_object: np.ndarray, T_world_object_next: np.ndarray,
                      p_object_centre: np.ndarray) -> np.ndarray:
    """The candidate motion about a point fixed in the object that takes one pose to the next (the inverse
    of :func:`apply_motion_about_centre`, the rotation vector's angle at most π).

    Args:
        T_world_object, T_world_object_next: array, shape (..., 4, 4).
        p_object_centre: array, shape (3,), the centre in the object frame.

    Returns:
        array, shape (..., 6): the centre's translation, the rotation vector.
    """
    T0 = np.asarray(T_world_object, dtype=float)
    T1 = np.asarray(T_world_object_next, dtype=float)
    R = T1[..., :3, :3] @ np.swapaxes(T0[..., :3, :3], -1, -2)
    rotvec = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))
    c0 = T0[..., :3, :3] @ p_object_centre + T0[..., :3, 3]
    c1 = T1[..., :3, :3] @ p_object_centre + T1[..., :3, 3]
    return np.concatenate([c1 - c0, rotvec], axis=-1)


def quaternion_products(quat_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """Hamilton products a ⊗ b of x y z w quaternions.

    Args:
        quat_a: array, shape (..., 4).
        quat_b: array, shape (..., 4).

    Returns:
        array, shape (...broadcast, 4).
    """
    ax, ay, az, aw = np.moveaxis(quat_a, -1, 0)
    bx, by, bz, bw = np.moveaxis(quat_b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quaternions_from_rotvecs(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (x y z w) of rotation vectors.

    Args:
        r: array, shape (..., 3).

    Returns:
        array, shape (..., 4).
    """
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * theta
    # sin(θ/2)/θ → 1/2 as θ → 0
    scale = np.where(theta > 1e-12, np.sin(half) / np.maximum(theta, 1e-300), 0.5)
    return np.concatenate([r * scale, np.cos(half)], axis=-1)
