"""Test data for the viewer's tests: one recorded real-world box trial with video, and files made from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from predictors.tum import read_tum, write_tum


def record_trial(out: Path) -> Path:
    """One box trial with video (about 3 s)."""
    from sim.objects import load_object
    from sim.record import record_set
    from sim.scene import load_scene_config
    from sim.worlds import load_world

    return record_set(out, load_object("box"), load_world("real"), load_scene_config(), trials=1, seed=3)[0]


def shifted_prediction(trial: Path, out: Path, *, drift: float = 0.03) -> Path:
    """A 'prediction': the ground truth drifting linearly to ``drift`` metres along +x by the last step."""
    t, T = read_tum(trial / "object.txt")
    T = T.copy()
    T[:, 0, 3] += np.linspace(0.0, drift, len(T))
    write_tum(out, t, T)
    return out
