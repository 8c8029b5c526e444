"""Shared pieces of the robustness tests (docs/robustness.md): tiny trials, and running the command line as a
real process under a file-size limit, killed at a chosen moment, or beside another run."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from predictors.io import config_path
from pushtrack.cli import main

# the test hook of predictors.io (docs/robustness.md)
KILL_HOOK_ENV, SIGNAL_HOOK_ENV = "PUSHTRACK_TEST_KILL_AT", "PUSHTRACK_TEST_SIGNAL"
TINY_STEPS = 6  # 7 poses: the finger has not reached the object, which no case here needs


def tiny_scene(folder: Path) -> Path:
    """configs/scene.yaml with trials of TINY_STEPS steps, written into ``folder``."""
    cfg = yaml.safe_load(config_path("scene.yaml").read_text())
    cfg["trial"]["steps"] = TINY_STEPS
    path = folder / "tiny_scene.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.fixture(scope="session")
def tiny_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("robust")


@pytest.fixture(scope="session")
def scene_yaml(tiny_dir: Path) -> Path:
    return tiny_scene(tiny_dir)


@pytest.fixture(scope="session")
def tiny_set(tiny_dir: Path, scene_yaml: Path) -> Path:
    """Three 6-step real-world box trials with video (seed 5), recorded by the command; read-only."""
    out = tiny_dir / "set"
    assert main(["record", str(out), "--object", "box", "--trials", "3", "--seed", "5", "--jobs", "1",
                 "--scene", str(scene_yaml)]) == 0
    return out


@pytest.fixture(scope="session")
def tiny_model(tiny_dir: Path, tiny_set: Path) -> Path:
    """The learned experts of the tiny set (pushtrack learn); read-only."""
    out = tiny_dir / "model.npz"
    assert main(["learn", str(tiny_set), "--out", str(out)]) == 0
    return out


def copy_trial(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def edit_meta(trial: Path, **changes) -> None:
    meta = json.loads((trial / "meta.json").read_text())
    meta.update(changes)
    (trial / "meta.json").write_text(json.dumps(meta))


def pushtrack_args(*args: str) -> list[str]:
    return [sys.executable, "-m", "pushtrack.cli", *map(str, args)]


def run_limited(args: list[str], *, max_bytes: int, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``pushtrack ARGS`` where no file can grow beyond ``max_bytes`` (a full disk without root: writes
    past the limit fail with EFBIG, SIGXFSZ ignored)."""

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))

    return subprocess.run(pushtrack_args(*args), capture_output=True, text=True, preexec_fn=limit, cwd=cwd)


def hook_env(point: str, signal_name: str = "SIGKILL") -> dict[str, str]:
    """The environment that makes a run signal itself at ``point`` (predictors.io's test hook)."""
    return {**os.environ, KILL_HOOK_ENV: point, SIGNAL_HOOK_ENV: signal_name}


def run_killed(args: list[str], point: str) -> subprocess.CompletedProcess:
    """Run ``pushtrack ARGS`` and SIGKILL it at ``point`` ("write:N", "publish:N"); it must die there."""
    result = subprocess.run(pushtrack_args(*args), capture_output=True, text=True, env=hook_env(point))
    assert result.returncode == -signal.SIGKILL, result.stderr
    return result


def start_paused(args: list[str], point: str, *, new_session: bool = False,
                 timeout: float = 120.0) -> subprocess.Popen:
    """Start ``pushtrack ARGS`` (in a session of its own with ``new_session``, so that its worker processes can
    be found by it) and wait until it has stopped itself (SIGSTOP) at ``point``."""
    proc = subprocess.Popen(pushtrack_args(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=hook_env(point, "SIGSTOP"), start_new_session=new_session)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        if state == "T":
            return proc
        if proc.poll() is not None:
            raise AssertionError(f"exited {proc.returncode} before pausing: {proc.communicate()[1]}")
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("never paused")


def last_line(text: str) -> str:
    """The last line of stderr (progress bars come before it)."""
    return text.strip().splitlines()[-1]


def error_line(capsys: pytest.CaptureFixture) -> str:
    """The one error line an in-process run printed on stderr, checked to be one line without a traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.strip().splitlines() if "error:" in line]
    assert len(lines) == 1, err
    return lines[0]


def hidden(folder: Path) -> list[str]:
    """The hidden entries of a folder (temporaries, locks)."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))
