"""The object's creases in the image: what its silhouette cannot show.

A cylinder tilting towards or away from the camera keeps nearly the same silhouette (development
cylinder, seed 103 trial 14: the true pose, tilted 23°, and the track, tilted 10°, differ by 0.02 in IoU,
in the track's favour), but the rim between its top and its side — an edge *inside* the silhouette, where
the two faces are lit differently — moves. :class:`CreaseLikelihood` scores how close the mesh's visible
internal creases (edges between two faces both turned towards the camera, with a dihedral angle of at least
``min_angle``) fall to the image's edges: the chamfer distance to the frame's Canny edges, truncated, as in
edge-based model tracking.
"""

from __future__ import annotations

import cv2
import numpy as np
import trimesh

from predictors.formats.trial import Camera
from predictors.se3 import invert_transform


def crease_samples_from_mesh(mesh: trimesh.Trimesh, *, min_angle: float,
                             spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points along the mesh's sharp edges, with the normals of the two faces that meet there.

    Args:
        mesh: the object's mesh, object frame.
        min_angle: radians: edges whose faces meet at a smaller angle are left out (a cylinder's side facets).
        spacing: metres between samples along an edge.

    Returns:
        p_object_samples: array, shape (S, 3). n_object_a, n_object_b: array, shape (S, 3), unit normals.
    """
    sharp = np.asarray(mesh.face_adjacency_angles) >= min_angle
    edges = np.asarray(mesh.face_adjacency_edges)[sharp]
    faces = np.asarray(mesh.face_adjacency)[sharp]
    v = np.asarray(mesh.vertices, dtype=float)
    normals = np.asarray(mesh.face_normals, dtype=float)
    points, na, nb = [], [], []
    for (i, j), (fa, fb) in zip(edges, faces):
        k = max(int(np.ceil(np.linalg.norm(v[j] - v[i]) / spacing)), 1)
        s = (np.arange(k) + 0.5) / k
        points.append(v[i] + s[:, None] * (v[j] - v[i]))
        na.append(np.broadcast_to(normals[fa], (k, 3)))
        nb.append(np.broadcast_to(normals[fb], (k, 3)))
    if not points:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(points), np.concatenate(na), np.concatenate(nb)


def edge_distance_from_rgb(rgb: np.ndarray, *, low: int, high: int, cap: float) -> np.ndarray:
    """Each pixel's distance to the nearest Canny edge of the frame, truncated at ``cap``.

    Args:
        rgb: array, shape (H, W, 3), uint8.
        low, high: Canny's hysteresis thresholds (gradient magnitude, 8-bit grey levels).
        cap: pixels.

    Returns:
        array, shape (H, W), float32, pixels.
    """
    edges = cv2.Canny(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), low, high)
    distance = cv2.distanceTransform((edges == 0).astype(np.uint8), cv2.DIST_L2, 3)
    return np.minimum(distance, cap).astype(np.float32)


class CreaseLikelihood:
    """log p(image edges | pose) from the visible creases' chamfer distance.

    Args:
        mesh: the object's mesh.
        camera: the camera.
        weight: nats per pixel of mean distance.
        cap: pixels: distances are truncated here (an edge the detector missed costs no more than this).
        prior_samples: a pose with few visible samples is pulled towards ``cap / 2`` as if it had this many
            more at that distance (so that hiding every crease is neither rewarded nor punished).
        min_angle, spacing: which edges are creases and how densely they are sampled
            (:func:`crease_samples_from_mesh`).
        canny_low, canny_high: the image edges' detector (:func:`edge_distance_from_rgb`).
    """

    def __init__(self, mesh: trimesh.Trimesh, camera: Camera, *, weight: float, cap: float, prior_samples: float,
                 min_angle: float, spacing: float, canny_low: int, canny_high: int) -> None:
        self.camera = camera
        self.canny_low, self.canny_high = int(canny_low), int(canny_high)
        self.p_object_samples, self.n_object_a, self.n_object_b = crease_samples_from_mesh(
            mesh, min_angle=min_angle, spacing=spacing)
        self.weight = float(weight)
        self.cap = float(cap)
        self.prior_samples = float(prior_samples)
        self.p_world_camera = np.asarray(camera.T_world_camera, dtype=float)[:3, 3]
        self.T_camera_world = invert_transform(np.asarray(camera.T_world_camera, dtype=float))
        self._offset_a = np.einsum("si,si->s", self.p_object_samples, self.n_object_a)
        self._offset_b = np.einsum("si,si->s", self.p_object_samples, self.n_object_b)

    def edge_distance(self, rgb: np.ndarray) -> np.ndarray:
        """:func:`edge_distance_from_rgb` of a frame with this term's detector and cap: array, shape (H, W)."""
        return edge_distance_from_rgb(rgb, low=self.canny_low, high=self.canny_high, cap=self.cap)

    def mean_distance(self, T_world_object: np.ndarray, edge_distance: np.ndarray, unknown: np.ndarray) -> np.ndarray:
        """Mean truncated distance of each pose's visible crease samples to the image's edges.

        Args:
            T_world_object: array, shape (N, 4, 4).
            edge_distance: array, shape (H, W), from :meth:`edge_distance`.
            unknown: array, shape (H, W), bool: hidden pixels (the finger and arm), not counted.

        Returns:
            array, shape (N,), pixels.
        """
        T = np.asarray(T_world_object, dtype=float)
        if len(self.p_object_samples) == 0:
            return np.full(len(T), 0.5 * self.cap)
        R, t = T[:, :3, :3], T[:, :3, 3]
        # a face turns towards the camera when the camera, in the object's frame, lies in front of it:
        # (c_object − p) · n > 0, one matrix product per face side
        # (products written out over the 3 coordinates: a BLAS matrix product here starts threads that, in
        # the bootstrap's two worker processes, doubled the CPU time)
        p_object_camera = np.einsum("nji,nj->ni", R, self.p_world_camera - t)  # (N, 3)
        seen = ((_times(p_object_camera, self.n_object_a.T) > self._offset_a)
                & (_times(p_object_camera, self.n_object_b.T) > self._offset_b))  # (N, S)
        pixel, inside = sample_pixels(self.camera, self.T_camera_world @ T, self.p_object_samples,
                                      edge_distance.shape)
        # hidden pixels read as NaN
        value = np.where(unknown, np.nan, edge_distance).ravel()[pixel]
        counted = seen & inside & ~np.isnan(value)
        d = np.where(counted, value, 0.0)
        n = counted.sum(axis=1)
        return (d.sum(axis=1) + 0.5 * self.cap * self.prior_samples) / (n + self.prior_samples)

    def log_likelihood(self, T_world_object: np.ndarray, edge_distance: np.ndarray, unknown: np.ndarray) -> np.ndarray:
        """array, shape (N,): −weight × :meth:`mean_distance`."""
        return -self.weight * self.mean_distance(T_world_object, edge_distance, unknown)


def sample_pixels(camera: Camera, T_camera_object: np.ndarray, p_object_samples: np.ndarray,
                  shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Each pose's object-frame samples projected to their nearest pixel (the crease and shading terms).

    Args:
        camera: the camera (its K).
        T_camera_object: array, shape (N, 4, 4).
        p_object_samples: array, shape (S, 3).
        shape: the image's (H, W).

    Returns:
        pixel: array, shape (N, S), int, the flat index of the nearest pixel (0 outside the image).
        inside: array, shape (N, S), bool, in front of the camera and inside the image.
    """
    n = len(T_camera_object)
    p_camera = (_times(T_camera_object[:, :3, :3].reshape(-1, 3), p_object_samples.T).reshape(n, 3, -1)
                + T_camera_object[:, :3, 3:])  # (N, 3, S)
    z = p_camera[:, 2]
    inverse_z = 1.0 / np.maximum(z, 1e-6)
    K = camera.K
    x = K[0, 0] * p_camera[:, 0] * inverse_z + K[0, 2]
    y = K[1, 1] * p_camera[:, 1] * inverse_z + K[1, 2]
    h, w = shape
    inside = (z > 0) & (x > -0.5) & (x < w - 0.5) & (y > -0.5) & (y < h - 0.5)
    # the nearest pixel (truncation is rounding inside the image)
    pixel = np.where(inside, (y + 0.5).astype(np.int64) * w + (x + 0.5).astype(np.int64), 0)
    return pixel, inside


def _times(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for b of shape (3, S), as three broadcast multiply-adds (no BLAS threads). Shape (M, S)."""
    return a[:, :1] * b[0] + a[:, 1:2] * b[1] + a[:, 2:3] * b[2]
