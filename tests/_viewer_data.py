"""Test data for the viewer's tests: a recorded real-world box trial with video, and files made from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from predictors.formats.tum import read_tum, write_tum


def farthest_pushed_trial(set_path: Path) -> Path:
    """The trial of a set whose object travels farthest (the viewer's tests want to see it move)."""
    from predictors.formats.trial import trial_dirs

    def travel(trial: Path) -> float:
        _, T = read_tum(trial / "object.txt")
        return float(np.linalg.norm(T[-1, :3, 3] - T[0, :3, 3]))

    return max(trial_dirs(set_path), key=travel)


def shifted_prediction(trial: Path, out: Path, *, drift: float = 0.03) -> Path:
    """A 'prediction': the ground truth drifting linearly to ``drift`` metres along +x by the last step."""
    t, T = read_tum(trial / "object.txt")
    T = T.copy()
    T[:, 0, 3] += np.linspace(0.0, drift, len(T))
    write_tum(out, t, T)
    return out
