"""Writing recorded camera frames as video.mp4 (MPEG-4 Part 2, fourcc mp4v, which opencv-python-headless has)."""

from __future__ import annotations

import os
from collections.abc import Iterable

import cv2
import numpy as np


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], *, fps: float) -> int:
    """Write RGB frames to an .mp4 file.

    Args:
        path: the file; the caller makes it atomic (trials are written in a temporary directory).
        frames: arrays, shape (H, W, 3), uint8, RGB.
        fps: frames per second.

    Returns:
        The number of frames written.
    """
    writer = None
    count = 0
    try:
        for frame in frames:
            if writer is None:
                h, w = frame.shape[:2]
                writer = cv2.VideoWriter(os.fspath(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
                if not writer.isOpened():
                    raise RuntimeError(f"{path}: OpenCV cannot open an mp4v writer")
            writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
            count += 1
    finally:
        if writer is not None:
            writer.release()
    return count
