"""Test data for the viewer's tests: a recorded real-world box trial with video, and files made from it."""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from predictors.formats.tum import read_tum, write_tum

SAMPLE_TRIAL = Path(__file__).resolve().parents[1] / "recordings" / "sample" / "trial_0000"  # committed, with video


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def pushtrack_serving(*args: str, timeout: float = 60.0,
                      stderr: int = subprocess.STDOUT) -> Iterator[tuple[subprocess.Popen, str]]:
    """Run ``pushtrack ARGS`` (``view ...``, ``demo --view ...``) in a subprocess, as a user would, until it
    prints where it serves.

    Yields:
        The process (stdout a text pipe) and the line that says where it serves (the last line read, if it
        never said so within ``timeout`` seconds). The process is killed afterwards if it still runs.
    """
    process = subprocess.Popen([sys.executable, "-m", "pushtrack.cli", *args], stdout=subprocess.PIPE,
                               stderr=stderr, text=True)
    try:
        line = ""
        deadline = time.monotonic() + timeout
        while "serving" not in line and time.monotonic() < deadline and process.poll() is None:
            line = process.stdout.readline()
        yield process, line
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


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
