"""``TRACK.txt.confidence.txt``: the tracker's confidence per frame, written beside the track.

A text table, one line per frame k = 0..T after the header ``# t ess informative best_iou spread_m
confidence``:

- ``t``: seconds (6 decimals);
- ``ess``: the effective sample size of the weighted particles (2 decimals);
- ``informative``: 1 when the frame carried information about the object, else 0;
- ``best_iou``: the visible-pixel IoU of the particle the likelihood ranks best, 0 when uninformative (4);
- ``spread_m``: the particles' weighted RMS distance from the estimate, metres (5);
- ``confidence``: ``best_iou`` where the frame was informative, else 0 (4).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from predictors.errors import BadInput
from predictors.io import atomic_write_text

HEADER = "# t ess informative best_iou spread_m confidence"


def confidence_path(track: str | os.PathLike) -> Path:
    """Where the confidence of a track goes: TRACK.txt → TRACK.txt.confidence.txt."""
    return Path(f"{os.fspath(track)}.confidence.txt")


@dataclass(frozen=True)
class Confidence:
    """The tracker's confidence per frame.

    Attributes:
        t: array, shape (T+1,), seconds.
        ess: array, shape (T+1,).
        informative: array, shape (T+1,), bool.
        best_iou: array, shape (T+1,), in [0, 1].
        spread: array, shape (T+1,), metres.
        confidence: array, shape (T+1,), in [0, 1].
    """

    t: np.ndarray
    ess: np.ndarray
    informative: np.ndarray
    best_iou: np.ndarray
    spread: np.ndarray
    confidence: np.ndarray


def format_confidence(c: Confidence) -> str:
    """The file's text."""
    rows = [HEADER]
    rows += [f"{t:.6f} {e:.2f} {int(i)} {b:.4f} {s:.5f} {k:.4f}"
             for t, e, i, b, s, k in zip(c.t, c.ess, c.informative, c.best_iou, c.spread, c.confidence)]
    return "\n".join(rows) + "\n"


def write_confidence(path: str | os.PathLike, c: Confidence) -> None:
    """Write the confidence table atomically (usually to :func:`confidence_path` of the track)."""
    lengths = {len(np.atleast_1d(getattr(c, name))) for name in Confidence.__dataclass_fields__}
    if len(lengths) != 1:
        raise ValueError(f"refusing to write a confidence table with columns of different lengths {sorted(lengths)}")
    atomic_write_text(path, format_confidence(c))


def read_confidence(path: str | os.PathLike) -> Confidence:
    """Read a confidence table.

    Raises:
        BadInput: the file is missing, not a table of six numbers per line, or holds values out of range.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInput(path, "no such confidence file")
    try:
        table = np.loadtxt(path, comments="#", ndmin=2)
    except (ValueError, UnicodeDecodeError) as exc:
        raise BadInput(path, f"not a table of numbers: {exc}") from None
    if table.shape[1:] != (6,) or len(table) == 0:
        raise BadInput(path, f"expected lines of 6 numbers ({HEADER[2:]}), got shape {table.shape}")
    if not np.all(np.isfinite(table)):
        raise BadInput(path, "NaN or infinite value")
    t, ess, informative, best_iou, spread, confidence = table.T
    if np.any(np.diff(t) <= 0):
        raise BadInput(path, "time stamps must increase")
    if not np.all(np.isin(informative, (0.0, 1.0))):
        raise BadInput(path, "informative must be 0 or 1")
    if np.any(ess < 0) or np.any(spread < 0):
        raise BadInput(path, "ess and spread_m must be non-negative")
    if np.any((best_iou < 0) | (best_iou > 1) | (confidence < 0) | (confidence > 1)):
        raise BadInput(path, "best_iou and confidence must lie in [0, 1]")
    return Confidence(t=t, ess=ess, informative=informative.astype(bool), best_iou=best_iou, spread=spread,
                      confidence=confidence)
