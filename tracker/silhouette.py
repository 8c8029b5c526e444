"""Object silhouettes rendered by projecting the mesh through the camera (OpenCV, no pybullet)."""

from __future__ import annotations

import cv2
import numpy as np
import trimesh

from predictors.se3 import invert_transform, transform_points
from predictors.trial import Camera


def pixels_from_points(camera: Camera, p_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project world points into the image.

    Args:
        camera: the camera.
        p_world: array, shape (..., N, 3).

    Returns:
        uv: array, shape (..., N, 2), pixel coordinates (pixel centres at integers). z: array, shape (..., N),
        depth along the optical axis (≤ 0 behind the camera).
    """
    p_camera = transform_points(invert_transform(camera.T_world_camera), p_world)
    z = p_camera[..., 2]
    safe = np.where(z > 1e-6, z, 1e-6)
    K = camera.K
    u = K[0, 0] * p_camera[..., 0] / safe + K[0, 2]
    v = K[1, 1] * p_camera[..., 1] / safe + K[1, 2]
    return np.stack([u, v], axis=-1), z


class SilhouetteRenderer:
    """Draws a mesh's silhouette for many poses: one convex fill for convex meshes, else a fill per face.

    Args:
        mesh: the object's mesh in its own frame.
        camera: the camera.
    """

    SHIFT = 4  # sub-pixel bits for cv2's fill functions

    def __init__(self, mesh: trimesh.Trimesh, camera: Camera) -> None:
        self.camera = camera
        self.convex = bool(mesh.is_convex)
        self.vertices = np.asarray(mesh.convex_hull.vertices if self.convex else mesh.vertices, dtype=float)
        self.faces = None if self.convex else np.asarray(mesh.faces)

    def render(self, T_world_object: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The silhouette of the object at one pose.

        Args:
            T_world_object: array, shape (4, 4).
            out: array, shape (H, W), uint8, to draw into (cleared first).

        Returns:
            array, shape (H, W), uint8, 1 inside the silhouette.
        """
        if out is None:
            out = np.zeros((self.camera.height, self.camera.width), np.uint8)
        else:
            out[...] = 0
        uv, z = pixels_from_points(self.camera, transform_points(T_world_object, self.vertices))
        if np.any(z <= 1e-3):
            return out  # partly behind the camera: nothing sensible to draw
        fixed = np.round(uv * (1 << self.SHIFT)).astype(np.int32)
        if self.convex:
            hull = cv2.convexHull(fixed)
            cv2.fillConvexPoly(out, hull, 1, lineType=cv2.LINE_8, shift=self.SHIFT)
        else:
            for tri in fixed[self.faces]:
                cv2.fillConvexPoly(out, tri, 1, lineType=cv2.LINE_8, shift=self.SHIFT)
        return out
