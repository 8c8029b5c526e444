"""TUM trajectory files: one pose per line, ``t x y z qx qy qz qw``; ``#`` starts a comment."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from predictors.io import atomic_write_text
from predictors.errors import BadInput
from predictors.se3 import pq_from_transform, transform_from_pq


def read_tum(path: str | os.PathLike, *, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory.

    Args:
        path: the file.
        n: the number of poses it must hold (a prediction or track: the trial's steps + 1), or None for any.

    Returns:
        t: array, shape (N,), seconds. T: array, shape (N, 4, 4), the poses.

    Raises:
        BadInput: the file is missing, not 8 numbers per line, holds NaN/inf or a zero quaternion, or does not
            hold ``n`` poses.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise BadInput(path, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(path, f"cannot read: {exc}") from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) != 8:
            raise BadInput(path, f"line {number}: expected 8 numbers 't x y z qx qy qz qw', got {len(fields)}")
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            raise BadInput(path, f"line {number}: not a number") from None
    if not rows:
        raise BadInput(path, "no poses")
    if n is not None and len(rows) != n:
        raise BadInput(path, f"has {len(rows)} poses but the trial has {n} (steps + 1); is it for this trial?")
    data = np.array(rows)
    if not np.all(np.isfinite(data)):
        bad = int(np.argmax(~np.all(np.isfinite(data), axis=1)))
        raise BadInput(path, f"pose {bad}: NaN or infinite value")
    norms = np.linalg.norm(data[:, 4:8], axis=1)
    if np.any(norms < 1e-9):
        raise BadInput(path, f"pose {int(np.argmax(norms < 1e-9))}: zero quaternion")
    return data[:, 0], transform_from_pq(data[:, 1:4], data[:, 4:8] / norms[:, None])


def format_tum(t: np.ndarray, T: np.ndarray, *, header: str | None = None) -> str:
    """TUM text of a trajectory.

    Args:
        t: array, shape (N,).
        T: array, shape (N, 4, 4).
        header: an optional comment line, without ``#``.

    Returns:
        The file's text.
    """
    T = np.asarray(T, dtype=float)
    if not np.all(np.isfinite(T)):
        raise ValueError("refusing to write a trajectory with NaN or infinite values")
    p, quat = pq_from_transform(T)
    lines = [f"# {header}"] if header else []
    for ti, pi, quat_i in zip(np.asarray(t, dtype=float), p, quat):
        lines.append(" ".join(f"{v:.9g}" for v in (ti, *pi, *quat_i)))
    return "\n".join(lines) + "\n"


def write_tum(path: str | os.PathLike, t: np.ndarray, T: np.ndarray, *, header: str | None = None) -> None:
    """Write a TUM trajectory atomically.

    Args:
        path: the file.
        t: array, shape (N,).
        T: array, shape (N, 4, 4).
        header: an optional comment line.
    """
    atomic_write_text(path, format_tum(t, T, header=header))
