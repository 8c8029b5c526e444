"""Shared fixtures: recorded trials are expensive, so each is made once per test session."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim.objects import load_object
from sim.record import record_set
from sim.scene import load_scene_config
from sim.worlds import load_world


def run_cli(*args: str, cwd: str | os.PathLike | None = None) -> subprocess.CompletedProcess:
    """Run ``pushtrack ARGS`` in a subprocess, as a user would."""
    return subprocess.run([sys.executable, "-m", "tracker.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="session")
def scene_cfg() -> dict:
    return load_scene_config()


@pytest.fixture(scope="session")
def box_video_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two real-world box trials with video, seed 1."""
    out = tmp_path_factory.mktemp("box_video") / "set"
    record_set(out, load_object("box"), load_world("real"), load_scene_config(), trials=2, seed=1, video=True)
    return out
