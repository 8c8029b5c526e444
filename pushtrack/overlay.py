"""Wireframe overlays of poses on video frames, like the paper's figures 8, 10 and 11."""

from __future__ import annotations

import cv2
import numpy as np
import trimesh

from predictors.formats.trial import Camera
from tracker.observation.silhouette import NEAR, pixels_from_points

ORANGE = (255, 140, 0)  # RGB: the tracked pose
GREEN = (40, 220, 40)  # RGB: the open-loop prediction


def wireframe_edges(mesh: trimesh.Trimesh, *, min_angle_deg: float = 20.0) -> np.ndarray:
    """The mesh's sharp edges (between faces meeting at more than ``min_angle_deg``).

    Returns:
        array, shape (E, 2, 3), edge end points in the object frame.
    """
    sharp = mesh.face_adjacency_edges[mesh.face_adjacency_angles > np.radians(min_angle_deg)]
    return np.asarray(mesh.vertices)[sharp]


def draw_wireframe(rgb: np.ndarray, camera: Camera, edges: np.ndarray, T_world_object: np.ndarray,
                   color: tuple[int, int, int], *, thickness: int = 1) -> np.ndarray:
    """Draw an object's edges at a pose into a frame (in place).

    Args:
        rgb: array, shape (H, W, 3), uint8.
        camera: the camera.
        edges: array, shape (E, 2, 3), from :func:`wireframe_edges`.
        T_world_object: array, shape (4, 4).
        color: RGB.

    Returns:
        ``rgb``.
    """
    if not np.all(np.isfinite(T_world_object)):
        return rgb
    p_world = edges.reshape(-1, 3) @ T_world_object[:3, :3].T + T_world_object[:3, 3]
    uv, z = pixels_from_points(camera, p_world)
    uv, z = uv.reshape(-1, 2, 2), z.reshape(-1, 2)
    shift = 4
    for (a, b), (za, zb) in zip(uv, z):
        if za > NEAR and zb > NEAR and np.all(np.abs(np.concatenate([a, b])) < 1e5):
            pa = tuple(int(round(v * (1 << shift))) for v in a)
            pb = tuple(int(round(v * (1 << shift))) for v in b)
            cv2.line(rgb, pa, pb, color, thickness, lineType=cv2.LINE_AA, shift=shift)
    return rgb


def draw_overlay(frames: list[np.ndarray], camera: Camera, mesh: trimesh.Trimesh, *,
                 T_world_open_loop: np.ndarray, T_world_track: np.ndarray | None = None) -> list[np.ndarray]:
    """The video of ``pushtrack track --overlay``: each frame with the open-loop prediction's wireframe (green)
    and, when given, the track's (orange) drawn over it.

    Args:
        frames: arrays, shape (H, W, 3), uint8 RGB, one per step; left unchanged.
        camera: the camera the frames were taken with.
        mesh: the object's mesh.
        T_world_open_loop: array, shape (T+1, 4, 4).
        T_world_track: array, shape (T+1, 4, 4), or None.

    Returns:
        New frames, arrays, shape (H, W, 3), uint8 RGB.
    """
    edges = wireframe_edges(mesh)
    drawn = []
    for k, frame in enumerate(frames):
        image = frame.copy()
        draw_wireframe(image, camera, edges, T_world_open_loop[k], GREEN)
        if T_world_track is not None:
            draw_wireframe(image, camera, edges, T_world_track[k], ORANGE)
        drawn.append(image)
    return drawn
