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


# the endings write_video can write (OpenCV's mp4v encoder in an MPEG-4 container)
VIDEO_SUFFIXES = (".mp4",)


def read_video(path: str | os.PathLike, *, n_frames: int, width: int, height: int,
               exact: bool = False) -> list[np.ndarray]:
    """The first ``n_frames`` frames of a video, as RGB.

    Args:
        path: the video file.
        n_frames: how many frames are needed (one per finger pose).
        width, height: the camera's image size, which the frames must have.
        exact: the video must hold exactly ``n_frames`` frames (a trial's video: one frame per pose).

    Returns:
        ``n_frames`` arrays, shape (height, width, 3), uint8, RGB.

    Raises:
        BadInput: the file is missing or unreadable, has frames of another size, too few frames (or with
            ``exact``, too many).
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
        if exact and len(frames) == n_frames and capture.grab():
            raise BadInput(path, f"has more frames than the {n_frames} poses of finger.txt (one frame per pose)")
    finally:
        capture.release()
    if not frames:
        raise BadInput(path, "cannot read the video (no decodable frame)")
    if len(frames) < n_frames:
        raise BadInput(path, f"has {len(frames)} frames, but finger.txt has {n_frames} poses (one frame per pose needed)")
    return frames


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], *, fps: float) -> int:
    """Write RGB frames to an .mp4 file, atomically; the file is published only once it has been read back.

    OpenCV's writer reports no error (a full disk gives a file no decoder reads), so the temporary file is
    reopened and its frames counted before it is renamed into place.

    Args:
        path: the file, ending in .mp4.
        frames: arrays, shape (H, W, 3), uint8, RGB.
        fps: frames per second.

    Returns:
        The number of frames written.

    Raises:
        BadInput: ``path`` does not end in .mp4, or the written file does not read back whole (full disk).
        ValueError: no frames (an empty file would not be a video).
    """
    import cv2

    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise BadInput(path, f"a video must end in {' or '.join(VIDEO_SUFFIXES)}, got {path.suffix or 'no ending'!r}")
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
        readable = count_frames(tmp)
        if readable != count:
            raise BadInput(path, f"cannot write the video: {readable} of its {count} frames read back (is the"
                                 " disk full?)")
    return count


def count_frames(path: str | os.PathLike) -> int:
    """How many frames of a video decode (0 when it cannot be opened)."""
    import cv2

    capture = cv2.VideoCapture(os.fspath(path))
    try:
        if not capture.isOpened():
            return 0
        count = 0
        while capture.grab():
            count += 1
        return count
    finally:
        capture.release()
