"""The object's shading: which way its faces point, which its silhouette cannot show.

A tall box falling along the line of sight keeps nearly the same silhouette from an elevated camera: upright,
its 15 cm height spans about the image rows that, lying, its 15 cm length spans (development tallbox, seed
501 trial 5: after the fall the upright track and the fallen truth differ by 0.00-0.03 in IoU). What changes is
its shading: the face that now points up catches the light the top face caught, the faces that turned away
darken. Under distant light a uniformly coloured surface's brightness depends on its normal alone, so the
pixels that a pose puts on one plane of the object (its samples of one normal) should be about equally bright;
a wrong pose lays one plane over pixels of differently lit faces. :class:`ShadingLikelihood` scores the spread
of the frame's brightness within each of the pose's visible planes. It needs no model of the light, nor of the
camera's response: only that the light is distant and the colour uniform (what the segmentation assumes too).

The tracker ships it off (configs/tracking.yaml ``shading.weight: 0``): on 40 development tallboxes it, with the
retry and the search that use it, kept no more tracks (docs/track.md, "The shading term and the falls tried
first").
"""

from __future__ import annotations

import cv2
import numpy as np
import trimesh

from predictors.formats.trial import Camera
from predictors.se3 import invert_transform
from tracker.observation.creases import _times, sample_pixels

# the R2 low-discrepancy sequence's generators (Roberts 2018: the plastic number's powers)
_PLASTIC = 1.32471795724474602596
_R2 = np.array([1.0 / _PLASTIC, 1.0 / _PLASTIC ** 2])


def surface_samples_from_mesh(mesh: trimesh.Trimesh, *, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points spread evenly over the mesh's surface, with their faces' normals; deterministic.

    Each face gets ``max(1, round(area / spacing²))`` points of the R2 sequence folded into the triangle.

    Args:
        mesh: the object's mesh, object frame.
        spacing: metres: about the distance between neighbouring samples.

    Returns:
        p_object_samples: array, shape (S, 3). n_object_samples: array, shape (S, 3), unit normals.
    """
    triangles = np.asarray(mesh.triangles, dtype=float)  # (F, 3, 3)
    normals = np.asarray(mesh.face_normals, dtype=float)
    counts = np.maximum(np.rint(np.asarray(mesh.area_faces) / spacing ** 2).astype(int), 1)
    face = np.repeat(np.arange(len(triangles)), counts)
    index = np.arange(len(face)) - np.repeat(np.cumsum(counts) - counts, counts)  # 0.. within each face
    uv = np.mod(0.5 + (index[:, None] + 1) * _R2, 1.0)
    fold = uv.sum(axis=1) > 1.0
    uv[fold] = 1.0 - uv[fold]
    a, b, c = triangles[face, 0], triangles[face, 1], triangles[face, 2]
    p = a + uv[:, :1] * (b - a) + uv[:, 1:] * (c - a)
    return p, normals[face]


def brightness_from_rgb(rgb: np.ndarray) -> np.ndarray:
    """A frame's grey level per pixel: array, shape (H, W), float32, 0–255."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)


class ShadingLikelihood:
    """log p(frame's brightness | pose) from how evenly lit the pose's visible planes are.

    Args:
        mesh: the object's mesh.
        camera: the camera.
        weight: nats per grey level of mean absolute deviation from the plane's mean brightness.
        cap: grey levels: deviations are truncated here (a highlight, a shadow, a wrong pixel cost no more).
        prior_samples: a pose with few counted samples is pulled towards ``cap / 2`` as if it had this many
            more at that deviation (so that hiding its faces is neither rewarded nor punished).
        spacing: metres between surface samples (:func:`surface_samples_from_mesh`).
        normal_tolerance: faces whose unit normals differ by less than this form one plane (lit alike).
    """

    def __init__(self, mesh: trimesh.Trimesh, camera: Camera, *, weight: float, cap: float, prior_samples: float,
                 spacing: float, normal_tolerance: float = 1e-3) -> None:
        self.camera = camera
        self.weight = float(weight)
        self.cap = float(cap)
        self.prior_samples = float(prior_samples)
        p, n = surface_samples_from_mesh(mesh, spacing=spacing)
        # samples of one normal are lit alike: grouped, and sorted so that each group is contiguous
        _, group = np.unique(np.round(n / normal_tolerance).astype(np.int64), axis=0, return_inverse=True)
        order = np.argsort(group.ravel(), kind="stable")
        self.p_object_samples, self.n_object_samples = p[order], n[order]
        group = group.ravel()[order]
        self.group_starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
        self.group_of_sample = group
        self._offset = np.einsum("si,si->s", self.p_object_samples, self.n_object_samples)
        self.p_world_camera = np.asarray(camera.T_world_camera, dtype=float)[:3, 3]
        self.T_camera_world = invert_transform(np.asarray(camera.T_world_camera, dtype=float))

    def _seen(self, T_world_object: np.ndarray, brightness: np.ndarray, object_mask: np.ndarray,
              unknown: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each pose and sample: counted (facing the camera, inside the image, on a visible object pixel)
        and the frame's brightness there. Shapes (N, S), (N, S)."""
        T = np.asarray(T_world_object, dtype=float)
        R, t = T[:, :3, :3], T[:, :3, 3]
        # a face turns towards the camera when the camera, in the object's frame, lies in front of it (convex
        # objects: exactly the visible ones; others: also the faces the object itself hides)
        p_object_camera = np.einsum("nji,nj->ni", R, self.p_world_camera - t)  # (N, 3)
        facing = _times(p_object_camera, self.n_object_samples.T) > self._offset
        pixel, inside = sample_pixels(self.camera, self.T_camera_world @ T, self.p_object_samples, brightness.shape)
        counted = facing & inside & (object_mask & ~unknown).ravel()[pixel]
        return counted, brightness.ravel()[pixel]

    def mean_deviation(self, T_world_object: np.ndarray, brightness: np.ndarray, object_mask: np.ndarray,
                       unknown: np.ndarray) -> np.ndarray:
        """Each pose's mean truncated |brightness − its plane's mean brightness| over its counted samples.

        Args:
            T_world_object: array, shape (N, 4, 4).
            brightness: array, shape (H, W), from :func:`brightness_from_rgb`.
            object_mask, unknown: array, shape (H, W), bool, the frame's object and hidden pixels.

        Returns:
            array, shape (N,), grey levels.
        """
        T = np.asarray(T_world_object, dtype=float)
        if len(self.p_object_samples) == 0:
            return np.full(len(T), 0.5 * self.cap)
        counted, value = self._seen(T, brightness, object_mask, unknown)
        value = np.where(counted, value, 0.0)
        starts = self.group_starts
        count = np.add.reduceat(counted, starts, axis=1)  # (N, G)
        mean = np.add.reduceat(value, starts, axis=1) / np.maximum(count, 1)
        deviation = np.minimum(np.abs(value - mean[:, self.group_of_sample]), self.cap)
        d = np.where(counted, deviation, 0.0).sum(axis=1)
        n = counted.sum(axis=1)
        return (d + 0.5 * self.cap * self.prior_samples) / (n + self.prior_samples)

    def log_likelihood(self, T_world_object: np.ndarray, brightness: np.ndarray, object_mask: np.ndarray,
                       unknown: np.ndarray) -> np.ndarray:
        """array, shape (N,): −weight × :meth:`mean_deviation`."""
        return -self.weight * self.mean_deviation(T_world_object, brightness, object_mask, unknown)
