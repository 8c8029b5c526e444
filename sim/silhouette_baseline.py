"""The naive silhouette renderer that bench/track.py compares against: one pybullet TinyRenderer image per pose.

Only the object is in the scene (no table, no arm), so the segmentation mask is the object's silhouette.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import trimesh
from sim._pybullet import pb

from predictors.se3 import pq_from_transform
from predictors.formats.trial import Camera
from sim.camera import PybulletCamera


class PybulletSilhouetteRenderer:
    """Renders an object's silhouette at many poses with pybullet's TinyRenderer, one image per pose.

    Args:
        mesh: the object's mesh in its own frame.
        camera: the camera.
        near, far: the clipping planes, metres.
    """

    def __init__(self, mesh: trimesh.Trimesh, camera: Camera, *, near: float = 0.05, far: float = 3.0) -> None:
        self.camera = camera
        self.pb_camera = PybulletCamera(camera, near, far)
        self.client = pb.connect(pb.DIRECT)
        self._files = tempfile.TemporaryDirectory(prefix="pushtrack-baseline-")
        path = Path(self._files.name) / "object.obj"
        mesh.export(path)
        visual = pb.createVisualShape(pb.GEOM_MESH, fileName=str(path), physicsClientId=self.client)
        self.body = pb.createMultiBody(0, -1, visual, physicsClientId=self.client)

    def render_batch(self, T_world_object: np.ndarray, roi: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """The silhouettes of many poses, cropped to a rectangle.

        Args:
            T_world_object: array, shape (N, 4, 4).
            roi: ``(x0, y0, width, height)``; the whole image when None.

        Returns:
            array, shape (N, height, width), uint8, 1 inside the silhouette.
        """
        x0, y0, w, h = roi if roi is not None else (0, 0, self.camera.width, self.camera.height)
        out = np.zeros((len(T_world_object), h, w), np.uint8)
        for i, T in enumerate(np.asarray(T_world_object, dtype=float)):
            p, quat = pq_from_transform(T)
            pb.resetBasePositionAndOrientation(self.body, p.tolist(), quat.tolist(), physicsClientId=self.client)
            _, seg = self.pb_camera.render(self.client, segmentation=True)
            out[i] = seg[y0:y0 + h, x0:x0 + w] == self.body
        return out

    def close(self) -> None:
        if self.client >= 0:
            pb.disconnect(self.client)
            self.client = -1
        self._files.cleanup()

    def __enter__(self) -> "PybulletSilhouetteRenderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
