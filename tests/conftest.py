"""Shared fixtures: recorded trials are expensive, so each is made once per test session."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.objects import load_object
from sim.record import record_set
from sim.scene import load_scene_config
from sim.worlds import load_world


def run_cli(*args: str, cwd: str | os.PathLike | None = None) -> subprocess.CompletedProcess:
    """Run ``pushtrack ARGS`` in a subprocess, as a user would."""
    return subprocess.run([sys.executable, "-m", "pushtrack.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="session")
def scene_cfg() -> dict:
    return load_scene_config()


@pytest.fixture(scope="session")
def box_video_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two real-world box trials with video, seed 1."""
    out = tmp_path_factory.mktemp("box_video") / "set"
    record_set(out, load_object("box"), load_world("real"), load_scene_config(), trials=2, seed=1, video=True)
    return out


def truncate_trial(src: Path, dst: Path, steps: int, *, keep_video: bool = False) -> Path:
    """Copy a trial keeping only its first ``steps`` + 1 poses (meta.json's ``steps`` is updated), and with
    ``keep_video`` the first ``steps`` + 1 frames of its video (else no video and no camera)."""
    shutil.copytree(src, dst)
    meta = json.loads((dst / "meta.json").read_text())
    meta["steps"] = steps
    if keep_video:
        from predictors.formats.video import read_video, write_video

        camera = meta["camera"]
        frames = read_video(src / meta["video"], n_frames=steps + 1, width=camera["width"], height=camera["height"])
        write_video(dst / meta["video"], frames, fps=1.0 / meta["dt"])
    else:
        meta.pop("video", None)
        meta.pop("camera", None)
        (dst / "video.mp4").unlink(missing_ok=True)
    (dst / "meta.json").write_text(json.dumps(meta))
    for name in ("finger.txt", "object.txt", "joints.txt"):
        path = dst / name
        if path.exists():
            lines = path.read_text().splitlines()
            comments = [l for l in lines if l.startswith("#")]
            data = [l for l in lines if l and not l.startswith("#")]
            path.write_text("\n".join(comments + data[: steps + 1]) + "\n")
    return dst


@pytest.fixture(scope="session")
def short_video_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four real-world box trials (seed 21) cut to their first 24 steps, video included: bootstrap's input."""
    full = record_set(tmp_path_factory.mktemp("full"), load_object("box"), load_world("real"), load_scene_config(),
                      trials=4, seed=21)
    out = tmp_path_factory.mktemp("short_video_set")
    for path in full:
        truncate_trial(path, out / path.name, 24, keep_video=True)
    return out


@pytest.fixture(scope="session")
def box_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A full 150-step real-world box trial without video (seed 1)."""
    out = tmp_path_factory.mktemp("box_set")
    [path] = record_set(out, load_object("box"), load_world("real"), load_scene_config(), trials=1, seed=1,
                        video=False)
    return path


@pytest.fixture(scope="session")
def short_trial(box_trial: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The box trial cut to its first 45 steps (3 s: the finger meets the box and pushes it a little)."""
    return truncate_trial(box_trial, tmp_path_factory.mktemp("short") / "trial_short", 45)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


# the robustness tests' tiny trials (tests/_robust.py), made once per session
from tests._robust import scene_yaml, tiny_dir, tiny_model, tiny_set  # noqa: E402, F401
