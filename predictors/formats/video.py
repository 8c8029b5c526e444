"""A trial's video.mp4: RGB frames in an MPEG-4 Part 2 file (fourcc mp4v, which opencv-python-headless has).

OpenCV is imported when a video is read or written, so that the rest of predictors stays numpy, scipy and
trimesh only.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from predictors.errors import BadInput
from predictors.io import atomic_path

# FFmpeg's own log lines ("moov atom not found") would break the one-line error contract; the file's
# problem is reported as BadInput instead. Read when OpenCV first opens a capture.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


def read_video(path: str | os.PathLike, *, n_frames: int, width: int, height: int) -> list[np.ndarray]:
    """The first ``n_frames`` frames of a video, as RGB.

    Args:
        path: the video file.
        n_frames: how many frames are needed (one per finger pose).
        width, height: the camera's image size, which the frames must have.

    Returns:
        ``n_frames`` arrays, shape (height, width, 3), uint8, RGB.

    Raises:
        BadInput: the file is missing or unreadable, has frames of another size, or too few frames.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise BadInput(path, "no such video file")
    capture = cv2.VideoCapture(os.fspath(path))
    try:
        if not capture.isOpened():
            raise BadInput(path, "cannot read the video (not a video file OpenCV can decode)")
        frames: list[np.ndarray] = []
        while len(frames) < n_frames:
            ok, bgr = capture.read()
            if not ok or bgr is None:
                break
            if bgr.shape[:2] != (height, width):
                raise BadInput(path, f"frames are {bgr.shape[1]}x{bgr.shape[0]}, the camera says {width}x{height}")
            frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    finally:
        capture.release()
    if not frames:
        raise BadInput(path, "cannot read the video (no decodable frame)")
    if len(frames) < n_frames:
        raise BadInput(path, f"has {len(frames)} frames, but finger.txt has {n_frames} poses (one frame per pose needed)")
    return frames


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], *, fps: float) -> int:
    """Write RGB frames to an .mp4 file, atomically.

    Args:
        path: the file.
        frames: arrays, shape (H, W, 3), uint8, RGB.
        fps: frames per second.

    Returns:
        The number of frames written.

    Raises:
        ValueError: no frames (an empty file would not be a video).
    """
    import cv2

    path = Path(path)
    writer = None
    count = 0
    # the temporary file keeps the ending: OpenCV picks the container by it
    with atomic_path(path, suffix=path.suffix or ".mp4") as tmp:
        try:
            for frame in frames:
                if writer is None:
                    h, w = frame.shape[:2]
                    writer = cv2.VideoWriter(os.fspath(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
                    if not writer.isOpened():
                        raise RuntimeError(f"{path}: OpenCV cannot open an mp4v writer")
                writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
                count += 1
        finally:
            if writer is not None:
                writer.release()
        if writer is None:
            raise ValueError(f"{path}: no frames to write")
    return count
