"""The observed silhouette: the object's pixels in an RGB frame, and the pixels the arm and finger hide.

Uses only what a real user has: the frame, the camera, the object's colour and the arm's joint angles
(the arm is drawn from our Katana model's link primitives, :func:`sim.katana.urdf_from_katana`, placed by
numpy forward kinematics; no simulator is involved). Never the simulator's segmentation or ground truth.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from predictors.se3 import invert_transform, transform_from_rotation_translation
from predictors.formats.trial import Camera, FingerGeometry
from tracker.observation.silhouette import NEAR, SHIFT, _project


@dataclass
class Observation:
    """One frame's evidence.

    Attributes:
        object_mask: array, shape (H, W), bool: pixels of the object's colour.
        unknown: array, shape (H, W), bool: pixels hidden by the arm or finger (and not of the object's
            colour): a silhouette there is neither confirmed nor contradicted.
        informative: False when the frame shows no object at all (a black frame, a hidden or lost object):
            the filter then treats the frame as no information.
        edge_distance: array, shape (H, W), float32: each pixel's distance to the frame's nearest edge
            (``tracker.observation.creases.edge_distance_from_rgb``), or None when not computed.
        brightness: array, shape (H, W), float32: each pixel's grey level
            (``tracker.observation.shading.brightness_from_rgb``), or None when not computed.
    """

    object_mask: np.ndarray
    unknown: np.ndarray
    informative: bool
    edge_distance: np.ndarray | None = None
    brightness: np.ndarray | None = None


def object_mask_from_rgb(rgb: np.ndarray, color: np.ndarray, *, max_chroma_distance: float, min_saturation: int,
                         min_value: int, min_neighbours: int) -> np.ndarray:
    """Pixels whose colour matches the object's, whatever the shading.

    Chromaticity (r, g, b) / (r + g + b) is unchanged by the Lambertian shading of the object's faces, so
    one threshold on its distance from the object's chromaticity keeps lit and shaded faces alike; the
    saturation and value floors drop the grey table, the dark arm and black frames.

    Args:
        rgb: array, shape (H, W, 3), uint8.
        color: array, shape (3,), the object's RGB in [0, 1].
        max_chroma_distance: the largest Euclidean distance of a pixel's chromaticity from the object's.
        min_saturation, min_value: HSV floors, 0–255.
        min_neighbours: a pixel is kept when at least this many of the 3 × 3 pixels around it (itself
            included) pass.

    Returns:
        array, shape (H, W), bool.
    """
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    mask = (hsv[..., 1] >= min_saturation) & (hsv[..., 2] >= min_value)
    # the chromaticity test only where the cheap saturation test passed (a few thousand pixels)
    idx = np.flatnonzero(mask)
    rgb_f = rgb.reshape(-1, 3)[idx].astype(np.float32)
    color = np.asarray(color, dtype=np.float32)
    target = color / max(float(color.sum()), 1e-6)
    chroma = rgb_f / (rgb_f.sum(axis=1, keepdims=True) + 1e-3)
    close = np.sum((chroma - target) ** 2, axis=1) < max_chroma_distance**2
    flat = np.zeros(mask.size, bool)
    flat[idx[close]] = True
    mask = flat.reshape(mask.shape)
    # drop isolated specks (compression noise at edges) without eroding thin parts of the object
    count = cv2.boxFilter(mask.view(np.uint8), cv2.CV_16U, (3, 3), normalize=False)
    return mask & (count >= min_neighbours)


def _parse_origin(element: ET.Element | None) -> np.ndarray:
    xyz = np.zeros(3)
    rpy = np.zeros(3)
    if element is not None:
        xyz = np.array([float(v) for v in element.get("xyz", "0 0 0").split()])
        rpy = np.array([float(v) for v in element.get("rpy", "0 0 0").split()])
    r, p, y = rpy
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return transform_from_rotation_translation(Rz @ Ry @ Rx, xyz)


def _primitive_points(kind: str, size: tuple[float, ...], n_round: int = 16) -> np.ndarray:
    """Points whose convex hull is the primitive, in its own frame (array, shape (M, 3))."""
    if kind == "box":
        sx, sy, sz = size
        return np.array([[x, y, z] for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2) for z in (-sz / 2, sz / 2)])
    a = np.linspace(0, 2 * np.pi, n_round, endpoint=False)
    if kind == "cylinder":
        r, length = size
        ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
        return np.vstack([np.column_stack([ring, np.full(n_round, z)]) for z in (-length / 2, length / 2)])
    (r,) = size  # a sphere: rings of latitude
    pts = [[0, 0, r], [0, 0, -r]]
    for lat in np.linspace(-np.pi / 2, np.pi / 2, 7)[1:-1]:
        pts += [[r * np.cos(lat) * np.cos(b), r * np.cos(lat) * np.sin(b), r * np.sin(lat)] for b in a]
    return np.array(pts) * 1.02  # circumscribe the polygonal rings


def _finger_parts(finger: FingerGeometry) -> list[tuple[np.ndarray, np.ndarray]]:
    """The finger's primitives as (T_finger_part, points) pairs."""
    if finger.shape == "sphere_rod":
        rod = np.eye(4)
        rod[2, 3] = finger.rod_length / 2
        return [(np.eye(4), _primitive_points("sphere", (finger.tip_radius,))),
                (rod, _primitive_points("cylinder", (finger.rod_radius, finger.rod_length)))]
    return [(np.eye(4), _primitive_points("cylinder", (finger.radius, finger.length)))]


class OccluderRenderer:
    """Draws the silhouette of the arm (from its joint angles) and of the finger (from its pose).

    Args:
        camera: the camera.
        finger: the finger geometry.
        base_xyz: array, shape (3,), the arm's base in the world, or None when the video has no arm model
            (then only the finger is drawn).
    """

    def __init__(self, camera: Camera, finger: FingerGeometry, *, base_xyz: np.ndarray | None = None) -> None:
        self.camera = camera
        self.T_camera_world = invert_transform(camera.T_world_camera)
        self.finger_parts = _finger_parts(finger)
        self.arm_parts: list[tuple[str, np.ndarray, np.ndarray]] = []
        self.T_world_base = None
        if base_xyz is not None:
            from sim.katana import urdf_from_katana  # numpy-only module: the arm's geometry, not the simulator

            self.T_world_base = np.eye(4)
            self.T_world_base[:3, 3] = np.asarray(base_xyz, dtype=float)
            root = ET.fromstring(urdf_from_katana())
            for link in root.iter("link"):
                if link.get("name") == "finger":
                    continue  # drawn from the finger pose
                for visual in link.iter("visual"):
                    geometry = visual.find("geometry")[0]
                    if geometry.tag == "box":
                        size = tuple(float(v) for v in geometry.get("size").split())
                    elif geometry.tag == "cylinder":
                        size = (float(geometry.get("radius")), float(geometry.get("length")))
                    elif geometry.tag == "sphere":
                        size = (float(geometry.get("radius")),)
                    else:
                        continue
                    points = _primitive_points(geometry.tag, size)
                    self.arm_parts.append((link.get("name"), _parse_origin(visual.find("origin")), points))

    def render(self, T_world_finger: np.ndarray, joints: np.ndarray | None = None) -> np.ndarray:
        """The occluders' silhouette.

        Args:
            T_world_finger: array, shape (4, 4).
            joints: array, shape (5,), or None.

        Returns:
            array, shape (H, W), uint8, 1 where the arm or finger is.
        """
        out = np.zeros((self.camera.height, self.camera.width), np.uint8)
        placed = [(T_world_finger @ T, pts) for T, pts in self.finger_parts]
        if joints is not None and self.T_world_base is not None:
            from sim.katana import link_poses_from_joints

            T_base_link = link_poses_from_joints(np.asarray(joints, dtype=float))
            placed += [(self.T_world_base @ T_base_link[name] @ T, pts) for name, T, pts in self.arm_parts]
        for T_world_part, pts in placed:
            p_camera = (self.T_camera_world @ T_world_part)[:3, :3] @ pts.T
            p_camera = p_camera.T + (self.T_camera_world @ T_world_part)[:3, 3]
            if np.any(p_camera[:, 2] <= NEAR):
                continue
            uv, _ = _project(self.camera, p_camera)
            uv = np.clip(uv, -4 * self.camera.width, 4 * self.camera.width)
            fixed = np.round(uv * (1 << SHIFT)).astype(np.int32)
            cv2.fillConvexPoly(out, cv2.convexHull(fixed), 1, lineType=cv2.LINE_8, shift=SHIFT)
        return out


class Segmenter:
    """Turns RGB frames into :class:`Observation` s.

    Args:
        camera: the camera.
        color: array, shape (3,), the object's RGB in [0, 1].
        max_chroma_distance, min_saturation, min_value, min_neighbours: the object's colour
            (:func:`object_mask_from_rgb`).
        min_pixels: fewer object pixels than this make a frame uninformative.
        dilate: pixels by which the occluders' silhouette is grown (model and calibration error).
        occluders: draws the arm and finger, or None to assume nothing hides the object.
        edge_map: maps a frame to each pixel's distance to its edges (array, shape (H, W); for the crease
            term: ``tracker.observation.creases.CreaseLikelihood.edge_distance``), or None.
        brightness_map: maps a frame to its grey levels (array, shape (H, W); for the shading term:
            ``tracker.observation.shading.brightness_from_rgb``), or None.
    """

    def __init__(self, camera: Camera, color: np.ndarray, *, max_chroma_distance: float, min_saturation: int,
                 min_value: int, min_neighbours: int, min_pixels: int, dilate: int,
                 occluders: OccluderRenderer | None = None,
                 edge_map: Callable[[np.ndarray], np.ndarray] | None = None,
                 brightness_map: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.edge_map = edge_map
        self.brightness_map = brightness_map
        self.colour = dict(max_chroma_distance=max_chroma_distance, min_saturation=min_saturation,
                           min_value=min_value, min_neighbours=min_neighbours)
        self.camera = camera
        self.color = np.asarray(color, dtype=float)
        self.occluders = occluders
        self.min_pixels = int(min_pixels)
        self.kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate + 1, 2 * dilate + 1)) if dilate else None

    def observe(self, rgb: np.ndarray | None, T_world_finger: np.ndarray,
                joints: np.ndarray | None = None) -> Observation:
        """One frame's observation.

        Args:
            rgb: array, shape (H, W, 3), uint8, or None for a missing frame.
            T_world_finger: array, shape (4, 4).
            joints: array, shape (5,), or None.
        """
        H, W = self.camera.height, self.camera.width
        if rgb is None:
            empty = np.zeros((H, W), bool)
            return Observation(empty, empty, False)
        mask = object_mask_from_rgb(rgb, self.color, **self.colour)
        if self.occluders is not None:
            occ = self.occluders.render(T_world_finger, joints)
            if self.kernel is not None:
                occ = cv2.dilate(occ, self.kernel)
            unknown = occ.astype(bool) & ~mask
        else:
            unknown = np.zeros((H, W), bool)
        edge_distance = None
        if self.edge_map is not None:
            edge_distance = self.edge_map(rgb)
        brightness = None if self.brightness_map is None else self.brightness_map(rgb)
        return Observation(mask, unknown, int(mask.sum()) >= self.min_pixels, edge_distance, brightness)
