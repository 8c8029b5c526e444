"""The fixed off-screen camera: its OpenCV intrinsics/extrinsics and pybullet's matching matrices."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from sim._pybullet import pb

from predictors.se3 import invert_transform, transform_from_rotation_translation
from predictors.formats.trial import Camera

# OpenGL's camera frame (x right, y up, z backward) from OpenCV's (x right, y down, z forward)
_R_CV_GL = np.diag([1.0, -1.0, -1.0])
# TinyRenderer leaves the z-buffer at (just under) 1 where it drew nothing; scenery is far nearer than that
_EMPTY_DEPTH = 0.9999


def camera_from_config(cfg: dict) -> Camera:
    """A camera looking at ``target`` from ``distance`` at ``elevation_deg`` down and ``azimuth_deg``.

    Args:
        cfg: the ``camera`` section of configs/scene.yaml.

    Returns:
        The camera, with pixel centres at integer coordinates (OpenCV).
    """
    width, height = int(cfg["width"]), int(cfg["height"])
    target = np.asarray(cfg["target"], dtype=float)
    el, az = math.radians(cfg["elevation_deg"]), math.radians(cfg["azimuth_deg"])
    eye = target + cfg["distance"] * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T_world_camera = transform_from_rotation_translation(np.column_stack([x, y, z]), eye)
    fy = (height / 2) / math.tan(math.radians(cfg["fov_y_deg"]) / 2)
    K = np.array([[fy, 0.0, (width - 1) / 2], [0.0, fy, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera(width=width, height=height, K=K, T_world_camera=T_world_camera)


@dataclass
class PybulletCamera:
    """pybullet's view and projection matrices for a :class:`Camera` (square pixels, centred principal point)."""

    camera: Camera
    near: float
    far: float

    def __post_init__(self) -> None:
        T_world_gl = self.camera.T_world_camera.copy()
        T_world_gl[:3, :3] = T_world_gl[:3, :3] @ _R_CV_GL
        self.view = invert_transform(T_world_gl).T.reshape(-1).tolist()  # column-major
        fov_y = 2 * math.degrees(math.atan((self.camera.height / 2) / self.camera.K[1, 1]))
        self.projection = pb.computeProjectionMatrixFOV(fov_y, self.camera.width / self.camera.height,
                                                        self.near, self.far)

    def render(self, client: int, *, segmentation: bool = False,
               background: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Render with TinyRenderer.

        Args:
            client: the pybullet client.
            segmentation: also return the segmentation mask.
            background: array, shape (H, W, 3), uint8: drawn wherever nothing was (static scenery rendered
                once, so that each frame pays only for what moves).

        Returns:
            rgb: array, shape (H, W, 3), uint8. seg: array, shape (H, W), int (body id, −1 background) or None.
        """
        h, w = self.camera.height, self.camera.width
        flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth, seg = pb.getCameraImage(w, h, self.view, self.projection, renderer=pb.ER_TINY_RENDERER,
                                                   flags=flags, physicsClientId=client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3].copy()
        if background is not None:
            empty = np.asarray(depth, dtype=np.float32).reshape(h, w) > _EMPTY_DEPTH
            rgb[empty] = background[empty]
        if not segmentation:
            return rgb, None
        seg = np.asarray(seg).reshape(h, w)
        return rgb, np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
