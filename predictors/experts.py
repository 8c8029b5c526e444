"""The frames and conditioning variables of the learned experts (eq. 5, 6, 10) and their training data.

Every expert scores the same candidate: an inertial-frame motion T_in of the object between t and t+1.
Each sees it in its own frame X with eq. 3 / 7b, ``T_body = (T_I_X)^-1 · T_in · T_I_X``:

- **global** (eq. 5): X = the object frame B. Conditioned on the finger's motion and the finger–object
  pose, both in the object frame, and the object–ground pose (the world's up axis in the object frame
  and the object's height). The tip is a sphere, so the finger's own rotation carries no information
  and only translations enter.
- **local contact** (eq. 6–8): X = B^l, a frame on the object's surface at the point closest to the
  fingertip, z along the surface normal there, x along the world's up axis projected onto the surface.
  The finger's frame A^l sits at the matching point of the tip sphere, z towards the object. Conditioned
  on the finger's motion in A^l (eq. 7a) and the pose of B^l in A^l (eq. 8): its translation and B^l's
  normal.
- **environment contact** (eq. 10): X = B^{S_k}, frames on surface patches of the object (the same
  farthest-point selection on any mesh, so the expert carries over to new objects), each conditioned on
  its pose relative to the ground patch E^{S_k} right below it: its height and its normal in E. Only
  patches within ``contact_distance`` of the ground count as environment contacts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from predictors.geometry import points_on_surface
from predictors.se3 import (body_from_inertial_motion, inertial_motion_from_poses, invert_transform, pq_from_transform,
                            quaternion_products, rotation_angle)

UP = np.array([0.0, 0.0, 1.0])


def _normalise(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12), n[..., 0]


def frames_from_normals(origin: np.ndarray, z: np.ndarray, hint: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Frames with a given z axis and x along ``hint`` projected onto the plane ⟂ z (``fallback`` if parallel;
    if both are, the world axis least aligned with z: a lying tall box touched on a face whose normal is its own
    x axis and the world's up).

    Args:
        origin: array, shape (..., 3).
        z: array, shape (..., 3), unit.
        hint, fallback: array, shape (..., 3).

    Returns:
        array, shape (..., 4, 4).
    """
    x, size = _normalise(hint - (hint * z).sum(-1, keepdims=True) * z)
    x_fb, size_fb = _normalise(fallback - (fallback * z).sum(-1, keepdims=True) * z)
    axis = np.eye(3)[np.argmin(np.abs(z), axis=-1)]
    x_last, _ = _normalise(axis - (axis * z).sum(-1, keepdims=True) * z)
    x_fb = np.where((size_fb > 1e-6)[..., None], x_fb, x_last)  # (only where it was no frame at all)
    x = np.where((size > 0.2)[..., None], x, x_fb)
    y = np.cross(z, x)
    shape = np.broadcast_shapes(origin.shape, z.shape)[:-1]
    T = np.zeros(shape + (4, 4))
    T[..., :3, 0], T[..., :3, 1], T[..., :3, 2], T[..., :3, 3] = x, y, z, origin
    T[..., 3, 3] = 1.0
    return T


def global_conditions(T_world_object: np.ndarray, p_world_finger: np.ndarray,
                      p_world_finger_next: np.ndarray) -> np.ndarray:
    """Conditioning variables of the global expert (eq. 5).

    Args:
        T_world_object: array, shape (..., 4, 4).
        p_world_finger, p_world_finger_next: array, shape (..., 3), the tip centre at t and t+1.

    Returns:
        array, shape (..., 10): finger position in B (3), finger motion in B (3), world up in B (3), height (1).
    """
    R = T_world_object[..., :3, :3]
    to_object = lambda v: np.einsum("...ji,...j->...i", R, v)  # noqa: E731  (Rᵀ v)
    return np.concatenate([to_object(p_world_finger - T_world_object[..., :3, 3]),
                           to_object(p_world_finger_next - p_world_finger),
                           to_object(np.broadcast_to(UP, p_world_finger.shape)),
                           T_world_object[..., 2:3, 3]], axis=-1)


GLOBAL_SCALE_FLOOR = np.array([1e-3] * 3 + [2e-4] * 3 + [0.02] * 3 + [1e-3])
LOCAL_SCALE_FLOOR = np.array([2e-4] * 3 + [1e-3] * 3 + [0.02] * 3)
ENV_SCALE_FLOOR = np.array([1e-3, 0.02, 0.02, 0.02])
PREVIOUS_SCALE_FLOOR = np.array([2e-4] * 3 + [2e-3] * 3)  # the previous motion's translation (m), rotation (rad)
# conditioning dimensions that share one kernel width (each gets its own by leave-one-out)
DIM_GROUPS = {"global": [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]], "local": [[0, 1, 2], [3, 4, 5], [6, 7, 8]],
              "environment": [[0], [1, 2, 3]]}


def expert_layout(name: str, *, previous_motion: bool = False, per_dimension: bool = False,
                  lever: bool = False) -> tuple[np.ndarray, list[list[int]]]:
    """An expert's conditioning: the spreads' floors, array, shape (d,), and the dimensions sharing a width.

    Args:
        name: "global", "local" or "environment".
        lever: the local expert's conditioning holds the object's centre in B^l (:func:`local_conditions`).
        previous_motion: the conditioning ends with the previous motion (:func:`previous_motion_conditions`).
        per_dimension: every dimension gets its own width (else the groups of :data:`DIM_GROUPS`).
    """
    floor = {"global": GLOBAL_SCALE_FLOOR, "local": LOCAL_SCALE_FLOOR, "environment": ENV_SCALE_FLOOR}[name]
    groups = [list(g) for g in DIM_GROUPS[name]]
    if lever and name == "local":
        floor = np.concatenate([floor, [1e-3] * 3])
        groups.append([9, 10, 11])
    if previous_motion:
        d = len(floor)
        floor = np.concatenate([floor, PREVIOUS_SCALE_FLOOR])
        groups += [[d, d + 1, d + 2], [d + 3, d + 4, d + 5]]
    if per_dimension:
        groups = [[i] for g in groups for i in g]
    return floor, groups


def previous_motion_conditions(T_world_X: np.ndarray, T_in_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The previous motion as frames X at t see it (eq. 1's T^{B_{t-1}, B_t}, by eq. 3), as conditioning.

    Args:
        T_world_X: array, shape (..., 4, 4), the frames at t.
        T_in_prev: array, shape (..., 4, 4), the object's inertial motion from t − 1 to t.

    Returns:
        conditions: array, shape (..., 6), its translation and rotation vector in X. quat: array, shape (..., 4),
        its quaternion (for :func:`residual_motions`).
    """
    p, quat = body_motions(T_world_X, T_in_prev)
    quat = np.where(quat[..., 3:4] < 0, -quat, quat)
    half = np.arctan2(np.linalg.norm(quat[..., :3], axis=-1), quat[..., 3])
    scale = np.where(half > 1e-9, 2.0 * half / np.maximum(np.sin(half), 1e-300), 2.0)
    return np.concatenate([p, quat[..., :3] * scale[..., None]], axis=-1), quat


def residual_motions(p: np.ndarray, quat: np.ndarray, p_prev: np.ndarray, quat_prev: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Motions relative to the previous motion, ``(p − p_prev, quat_prev⁻¹ ⊗ quat)``, arrays (..., 3), (..., 4).

    Both maps preserve the measure (a shift, a left multiplication), so a density over these residuals is the
    same density over the motions: the kernel then sits on the change of motion, which a slow push barely
    changes from one step to the next.
    """
    inv = quat_prev * np.array([-1.0, -1.0, -1.0, 1.0])
    return p - p_prev, quaternion_products(inv, quat)


@dataclass
class LocalFrames:
    """The local frames at the points of closest proximity (eq. 6–8).

    Attributes:
        T_world_Bl: array, shape (..., 4, 4), on the object's surface.
        T_world_Al: array, shape (..., 4, 4), on the fingertip's surface.
    """

    T_world_Bl: np.ndarray
    T_world_Al: np.ndarray


def local_frames(mesh: trimesh.Trimesh, T_world_object: np.ndarray, p_world_finger: np.ndarray,
                 tip_radius: float) -> LocalFrames:
    """Frames on the object and the fingertip at their points of closest proximity.

    Args:
        mesh: the object's mesh in its own frame.
        T_world_object: array, shape (N, 4, 4).
        p_world_finger: array, shape (N, 3), the tip sphere's centre.
        tip_radius: the tip sphere's radius.
    """
    R, p = T_world_object[:, :3, :3], T_world_object[:, :3, 3]
    p_object_finger = np.einsum("nji,nj->ni", R, p_world_finger - p)
    p_object_closest, _, triangle = trimesh.proximity.closest_point(mesh, p_object_finger)
    face_normal = mesh.face_normals[triangle]
    away, gap = _normalise(p_object_finger - p_object_closest)
    outside = (away * face_normal).sum(-1) > 0
    # the direction to the finger is the surface normal of closest proximity (right at edges and corners);
    # in contact or inside, the face's normal
    n_object = np.where((outside & (gap > 1e-4))[:, None], away, face_normal)
    n_world = np.einsum("nij,nj->ni", R, n_object)
    p_world_closest = np.einsum("nij,nj->ni", R, p_object_closest) + p
    x_fallback = R[:, :, 0]
    T_world_Bl = frames_from_normals(p_world_closest, n_world, np.broadcast_to(UP, n_world.shape), x_fallback)
    T_world_Al = frames_from_normals(p_world_finger - tip_radius * n_world, -n_world,
                                     np.broadcast_to(UP, n_world.shape), x_fallback)
    return LocalFrames(T_world_Bl, T_world_Al)


def local_conditions(frames: LocalFrames, p_world_finger: np.ndarray, p_world_finger_next: np.ndarray, *,
                     p_world_centre: np.ndarray | None = None) -> np.ndarray:
    """Conditioning variables of the local contact expert (eq. 6).

    Args:
        frames: from :func:`local_frames`, N of them.
        p_world_finger, p_world_finger_next: array, shape (N, 3).
        p_world_centre: array, shape (N, 3), the object's centre of mass: when given, its position in B^l
            joins the conditioning (where on the face the contact lies, the push's lever arm).

    Returns:
        array, shape (N, 9), or (N, 12) with the centre: finger motion in A^l (eq. 7a, 3), B^l's origin in A^l
        (3), B^l's z in A^l (3) [, the centre in B^l (3)].
    """
    R_A = frames.T_world_Al[:, :3, :3]
    T_Al_Bl = invert_transform(frames.T_world_Al) @ frames.T_world_Bl  # eq. 8
    motion = np.einsum("nji,nj->ni", R_A, p_world_finger_next - p_world_finger)
    parts = [motion, T_Al_Bl[:, :3, 3], T_Al_Bl[:, :3, 2]]
    if p_world_centre is not None:
        R_B, o_B = frames.T_world_Bl[:, :3, :3], frames.T_world_Bl[:, :3, 3]
        parts.append(np.einsum("nji,nj->ni", R_B, p_world_centre - o_B))
    return np.concatenate(parts, axis=-1)


def surface_patches(mesh: trimesh.Trimesh, count: int, *, rng: np.random.Generator,
                    candidates: int = 2000) -> np.ndarray:
    """Frames on ``count`` patches spread over the surface (farthest-point selection of surface samples).

    Args:
        mesh: the object's mesh in its own frame.
        count: how many patches.
        rng: draws the surface samples.
        candidates: how many surface samples to select from.

    Returns:
        array, shape (count, 4, 4), ``T_object_patch``: z the outward normal, x the object's z projected.
    """
    points, face = points_on_surface(mesh, candidates, rng=rng)
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(1, count):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[-1]], axis=1))
    normals = mesh.face_normals[face[chosen]]
    return frames_from_normals(points[chosen], normals, np.broadcast_to(UP, normals.shape),
                               np.broadcast_to([1.0, 0.0, 0.0], normals.shape))


def environment_conditions(T_world_patch: np.ndarray) -> np.ndarray:
    """Conditioning variables of the environment contact expert (eq. 10): the patch's pose in E^{S_k}.

    E^{S_k} is the ground patch below the patch: on z = 0, z up, x along the patch's x projected onto
    the ground.

    Args:
        T_world_patch: array, shape (..., 4, 4).

    Returns:
        array, shape (..., 4): the patch's height and its normal in E^{S_k}.
    """
    origin = T_world_patch[..., :3, 3] * np.array([1.0, 1.0, 0.0])
    up = np.broadcast_to(UP, origin.shape)
    T_world_ground = frames_from_normals(origin, up, T_world_patch[..., :3, 0], T_world_patch[..., :3, 2])
    T_ground_patch = invert_transform(T_world_ground) @ T_world_patch
    return np.concatenate([T_ground_patch[..., 2:3, 3], T_ground_patch[..., :3, 2]], axis=-1)


def body_motions(T_world_X: np.ndarray, T_in: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3 / 7b: inertial motions seen from frames X, as positions and quaternions.

    Args:
        T_world_X: array, shape (..., 4, 4).
        T_in: array, shape (..., 4, 4).

    Returns:
        p: array, shape (..., 3). quat: array, shape (..., 4).
    """
    return pq_from_transform(body_from_inertial_motion(T_world_X, T_in))


@dataclass
class TrainingData:
    """Conditioning variables and body-frame motions for each expert, from recorded trials.

    Each of ``global_``, ``local``, ``environment`` is a tuple (conditions (N, d), p (N, 3), quat (N, 4)).
    """

    global_: tuple[np.ndarray, np.ndarray, np.ndarray]
    local: tuple[np.ndarray, np.ndarray, np.ndarray]
    environment: tuple[np.ndarray, np.ndarray, np.ndarray]

    @classmethod
    def concatenate(cls, parts: list["TrainingData"]) -> "TrainingData":
        def cat(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return tuple(np.concatenate([getattr(part, name)[i] for part in parts]) for i in range(3))

        return cls(cat("global_"), cat("local"), cat("environment"))


def training_data(mesh: trimesh.Trimesh, T_world_object: np.ndarray, T_world_finger: np.ndarray, *,
                  tip_radius: float, T_object_patch: np.ndarray, contact_distance: float,
                  rest_threshold: float = 2e-4, previous_motion: bool = False, residual: bool = False,
                  lever: bool = False) -> TrainingData:
    """The experts' samples from one recorded trial (its finger.txt and object.txt).

    Args:
        mesh: the object's mesh.
        T_world_object: array, shape (T+1, 4, 4), the recorded object poses.
        T_world_finger: array, shape (T+1, 4, 4), the recorded fingertip poses.
        tip_radius: the fingertip sphere's radius.
        T_object_patch: array, shape (K, 4, 4), from :func:`surface_patches`.
        contact_distance: patches at most this high above the ground are environment contacts.
        rest_threshold: metres; the environment expert learns only from steps in which some point of the
            object within 0.1 m of its origin moved more than this. It does not see the finger, so from
            resting steps it would learn only "objects are mostly at rest" -- a bias towards standing still
            counted once per patch -- rather than which motions the ground allows (section II-C).
        previous_motion: each expert is also conditioned on the object's previous motion in its own frame
            (eq. 1's T^{B_{t-1}, B_t}; the object is at rest before the first step).
        residual: each expert's motions are taken relative to that previous motion
            (:func:`residual_motions`).
        lever: the local expert is also conditioned on the centre of mass in B^l (:func:`local_conditions`).
    """
    T_t, T_next = T_world_object[:-1], T_world_object[1:]
    p_f, p_f_next = T_world_finger[:-1, :3, 3], T_world_finger[1:, :3, 3]
    T_in = inertial_motion_from_poses(T_t, T_next)
    T_in_prev = np.concatenate([np.eye(4)[None], T_in[:-1]])
    frames = local_frames(mesh, T_t, p_f, tip_radius)
    T_world_patch = T_t[:, None] @ T_object_patch[None]
    cond = environment_conditions(T_world_patch)

    def sample(conditions: np.ndarray, T_world_X: np.ndarray, T_in_X: np.ndarray, T_in_prev_X: np.ndarray):
        p, quat = body_motions(T_world_X, T_in_X)
        if previous_motion or residual:
            c_prev, quat_prev = previous_motion_conditions(T_world_X, T_in_prev_X)
            if previous_motion:
                conditions = np.concatenate([conditions, c_prev], axis=-1)
            if residual:
                p, quat = residual_motions(p, quat, c_prev[..., :3], quat_prev)
        return conditions, p, quat

    g = sample(global_conditions(T_t, p_f, p_f_next), T_t, T_in, T_in_prev)
    centre = T_t[:, :3, :3] @ np.asarray(mesh.center_mass) + T_t[:, :3, 3] if lever else None
    loc = sample(local_conditions(frames, p_f, p_f_next, p_world_centre=centre), frames.T_world_Bl, T_in, T_in_prev)
    moving = (np.linalg.norm(T_next[:, :3, 3] - T_t[:, :3, 3], axis=1)
              + 0.1 * rotation_angle(T_in)) > rest_threshold
    contact = (cond[..., 0] <= contact_distance) & moving[:, None]
    env = sample(cond, T_world_patch, np.broadcast_to(T_in[:, None], T_world_patch.shape),
                 np.broadcast_to(T_in_prev[:, None], T_world_patch.shape))
    env = tuple(a[contact] for a in env)
    return TrainingData(g, loc, env)
