"""The camera calibration file of ``pushtrack track --camera C.json``: JSON holding one camera object
``{width, height, K, T_world_camera}`` (OpenCV convention: x right, y down, z forward; K 3x3, T_world_camera
4x4), alone or under the key ``"camera"`` (so that a trial's meta.json serves as one too)."""

from __future__ import annotations

import os

from predictors.errors import BadInput
from predictors.formats.trial import Camera
from predictors.io import atomic_write_json, read_json


def read_camera(path: str | os.PathLike) -> Camera:
    """Read a calibration file.

    Raises:
        BadInput: the file is missing, not JSON, holds no camera object, or a malformed one.
    """
    raw = read_json(path, missing="no such camera file")
    if isinstance(raw, dict) and isinstance(raw.get("camera"), dict):
        raw = raw["camera"]
    if not isinstance(raw, dict):
        raise BadInput(path, "must hold a camera object {width, height, K, T_world_camera}")
    return Camera.from_meta(raw, path)


def write_camera(path: str | os.PathLike, camera: Camera) -> None:
    """Write a calibration file atomically, the camera under ``"camera"``."""
    atomic_write_json(path, {"camera": camera.to_meta()})
