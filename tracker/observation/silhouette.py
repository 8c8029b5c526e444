"""Object silhouettes rendered by projecting the mesh through the camera (OpenCV, no pybullet).

Convex meshes are drawn as one filled convex hull per pose; other meshes as their front-facing triangles
(a watertight mesh's silhouette is the union of those). Projection and back-face culling are vectorised
over all poses; only the cv2 fills loop in Python.
"""

from __future__ import annotations

import cv2
import numpy as np
import trimesh
from numba import njit

from predictors.se3 import invert_transform, transform_points
from predictors.formats.trial import Camera

SHIFT = 4  # sub-pixel bits for cv2's fill functions
NEAR = 1e-3  # metres: poses with a vertex closer than this to the camera plane are not drawn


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
    return _project(camera, p_camera)


def _project(camera: Camera, p_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    z = p_camera[..., 2]
    safe = np.where(z > 1e-6, z, 1e-6)
    K = camera.K
    u = K[0, 0] * p_camera[..., 0] / safe + K[0, 2]
    v = K[1, 1] * p_camera[..., 1] / safe + K[1, 2]
    return np.stack([u, v], axis=-1), z


class SilhouetteRenderer:
    """Draws a mesh's silhouette for many poses: one convex fill for convex meshes, else a fill per face.

    The fill is eroded by one pixel (4-neighbour): cv2's polygon fill takes every pixel its edges touch,
    0.5–0.75 px more than the pixels whose centres lie inside, and the segmentation loses the pixels
    where the object's colour blends with the background. Uncorrected, the best-matching pose sat
    farther from the camera than the true one, where the silhouette is smaller: by 2.4–3.4 mm on average
    along the horizontal viewing direction, 1.2–1.8 mm after one erosion (docs/track.md, "Rendering";
    ``erosions=0`` gives the plain fill).

    Args:
        mesh: the object's mesh in its own frame.
        camera: the camera.
        erosions: how many times each silhouette is eroded by one pixel.
    """

    SHIFT = SHIFT

    def __init__(self, mesh: trimesh.Trimesh, camera: Camera, *, erosions: int) -> None:
        self.camera = camera
        self.erosions = int(erosions)
        self.convex = bool(mesh.is_convex)
        self.vertices = np.asarray(mesh.convex_hull.vertices if self.convex else mesh.vertices, dtype=float)
        self.faces = None if self.convex else np.asarray(mesh.faces)
        self.T_camera_world = invert_transform(camera.T_world_camera)

    def project(self, T_world_object: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The mesh's vertices in the image for many poses.

        Args:
            T_world_object: array, shape (N, 4, 4).

        Returns:
            uv: array, shape (N, V, 2). p_camera: array, shape (N, V, 3), the vertices in the camera frame.
        """
        T_camera_object = np.ascontiguousarray(self.T_camera_world @ T_world_object)
        # compiled: numpy's einsum took a slow path here (a cylinder's 98 vertices at 200 poses: a fifth of the
        # tracker's time), and a BLAS product would start threads
        uv = np.empty((len(T_camera_object), len(self.vertices), 2))
        p_camera = np.empty((len(T_camera_object), len(self.vertices), 3))
        _project_vertices(T_camera_object, self.vertices, np.asarray(self.camera.K, dtype=float), uv, p_camera)
        return uv, p_camera

    def bounds(self, T_world_object: np.ndarray, *, margin: int = 2) -> tuple[int, int, int, int] | None:
        """The image rectangle that holds every pose's silhouette, clipped to the image.

        Args:
            T_world_object: array, shape (N, 4, 4).
            margin: pixels added on every side.

        Returns:
            ``(x0, y0, width, height)``, or None when nothing falls inside the image.
        """
        uv, p_camera = self.project(T_world_object)
        ok = np.all(p_camera[..., 2] > NEAR, axis=1)
        if not ok.any():
            return None
        uv = uv[ok].reshape(-1, 2)
        x0 = max(int(np.floor(uv[:, 0].min())) - margin, 0)
        y0 = max(int(np.floor(uv[:, 1].min())) - margin, 0)
        x1 = min(int(np.ceil(uv[:, 0].max())) + margin + 1, self.camera.width)
        y1 = min(int(np.ceil(uv[:, 1].max())) + margin + 1, self.camera.height)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1 - x0, y1 - y0

    def render_batch(self, T_world_object: np.ndarray, roi: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """The silhouettes of many poses, cropped to a rectangle of the image.

        Args:
            T_world_object: array, shape (N, 4, 4).
            roi: ``(x0, y0, width, height)``; the whole image when None.

        Returns:
            array, shape (N, height, width), uint8, 1 inside the silhouette.
        """
        T_world_object = np.asarray(T_world_object, dtype=float).reshape(-1, 4, 4)
        x0, y0, w, h = roi if roi is not None else (0, 0, self.camera.width, self.camera.height)
        out = np.zeros((len(T_world_object), h, w), np.uint8)
        uv, p_camera = self.project(T_world_object)
        drawable = np.all(p_camera[..., 2] > NEAR, axis=1)  # partly behind the camera: nothing sensible to draw
        # coordinates far outside the crop overflow cv2's fixed point; clamping keeps the visible part exact
        # enough because such vertices only occur for poses far off screen
        uv = np.clip(uv - np.array([x0, y0]), -4 * (w + h), 4 * (w + h))
        fixed = np.round(uv * (1 << SHIFT)).astype(np.int32)
        if self.convex:
            for i in np.flatnonzero(drawable):
                cv2.fillConvexPoly(out[i], cv2.convexHull(fixed[i]), 1, lineType=cv2.LINE_8, shift=SHIFT)
        else:
            tri = p_camera[:, self.faces]  # (N, F, 3, 3)
            normal = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
            front = np.einsum("nfi,nfi->nf", normal, tri[:, :, 0]) < 0  # faces towards the camera at the origin
            tri_uv = fixed[:, self.faces]  # (N, F, 3, 2)
            for i in np.flatnonzero(drawable):
                image = out[i]
                for t in tri_uv[i, front[i]]:
                    cv2.fillConvexPoly(image, t, 1, lineType=cv2.LINE_8, shift=SHIFT)
        for _ in range(self.erosions):
            out = _erode_4(out)
        return out

    def render(self, T_world_object: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The silhouette of the object at one pose, over the whole image.

        Args:
            T_world_object: array, shape (4, 4).
            out: array, shape (H, W), uint8, to draw into (cleared first).

        Returns:
            array, shape (H, W), uint8, 1 inside the silhouette.
        """
        image = self.render_batch(np.asarray(T_world_object)[None])[0]
        if out is None:
            return image
        out[...] = image
        return out


@njit(cache=True)
def _project_vertices(T_camera_object, vertices, K, uv, p_camera) -> None:
    """The vertices (V, 3) in the camera (p_camera, (N, V, 3)) and the image (uv, (N, V, 2)) at each pose
    (T_camera_object, (N, 4, 4)), as :func:`_project`."""
    for n in range(T_camera_object.shape[0]):
        T = T_camera_object[n]
        for v in range(vertices.shape[0]):
            x, y, z = vertices[v, 0], vertices[v, 1], vertices[v, 2]
            px = T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3]
            py = T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3]
            pz = T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3]
            p_camera[n, v, 0], p_camera[n, v, 1], p_camera[n, v, 2] = px, py, pz
            safe = pz if pz > 1e-6 else 1e-6
            uv[n, v, 0] = K[0, 0] * px / safe + K[0, 2]
            uv[n, v, 1] = K[1, 1] * py / safe + K[1, 2]


def _erode_4(masks: np.ndarray) -> np.ndarray:
    """One 4-neighbour erosion of each mask; beyond the crop counts as inside (an object cut by the
    image's border keeps its cut edge). Array, shape (N, H, W), uint8."""
    out = masks.copy()
    out[:, 1:, :] &= masks[:, :-1, :]
    out[:, :-1, :] &= masks[:, 1:, :]
    out[:, :, 1:] &= masks[:, :, :-1]
    out[:, :, :-1] &= masks[:, :, 1:]
    return out
