"""Bootstrap learning: the report's keys, no ground truth in training, and resuming after a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from predictors.formats.trial import load_trial
from tests.conftest import run_cli, truncate_trial


def files_of(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.read_bytes()) for p in folder.rglob("*") if p.is_file()}


def test_killed_after_round_0_resumes_without_redoing_it(short_video_set, tmp_path):
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "pushtrack.cli", "bootstrap", str(short_video_set), "--rounds", "1", "--holdout", "1",
            "--particles", "40", "--seed", "3", "--out", str(out)]
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    report0 = out / "round_0" / "report.json"
    deadline = time.monotonic() + 300
    while not report0.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert report0.exists(), "round 0 never finished"
    assert not (out / "bootstrap.json").exists(), "the run finished before it could be killed"
    before = files_of(out / "round_0")

    result = run_cli("bootstrap", str(short_video_set), "--rounds", "1", "--holdout", "1", "--particles", "40",
                     "--seed", "3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "round 0 done before" in result.stderr
    assert files_of(out / "round_0") == before  # not one file of round 0 rewritten

    report = json.loads((out / "bootstrap.json").read_text())
    assert [r["round"] for r in report["rounds"]] == [0, 1]
    for r in report["rounds"]:
        assert set(r["prediction"]) == {"E_av", "E_f"} and "E_t_mean" in r["tracking"]
    assert "physics_only" in report and "ground_truth_trained" in report
    assert (out / "bootstrap.png").stat().st_size > 0 and (out / "round_1" / "model.npz").is_file()

    # round 1 learned from round 0's tracks, which are not the ground truth
    for name in report_train_names(out):
        track = load_trial(out / "round_0" / "tracks" / name)
        truth = load_trial(short_video_set / name)
        assert track.meta["object_source"]["kind"] == "track"
        assert not np.allclose(track.ground_truth(), truth.ground_truth())
        np.testing.assert_allclose(track.T_world_object_initial, truth.T_world_object_initial)


def report_train_names(out: Path) -> list[str]:
    return json.loads((out / "plan.json").read_text())["train"]


def test_bad_input(short_video_set, tmp_path):
    result = run_cli("bootstrap", str(short_video_set), "--rounds", "1", "--holdout", "3", "--out", str(tmp_path / "r"))
    assert result.returncode == 2 and "--holdout" in result.stderr
    no_video = tmp_path / "nv"
    truncate_trial(short_video_set / "trial_0000", no_video / "trial_0000", 5)
    truncate_trial(short_video_set / "trial_0001", no_video / "trial_0001", 5)
    truncate_trial(short_video_set / "trial_0002", no_video / "trial_0002", 5)
    result = run_cli("bootstrap", str(no_video), "--rounds", "1", "--holdout", "1", "--out", str(tmp_path / "r2"))
    assert result.returncode == 2 and "has no video" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_resumed_run_must_have_the_same_options(short_video_set, tmp_path):
    from predictors.errors import BadInput
    from tracker.bootstrap import Bootstrap, BootstrapOptions

    Bootstrap(short_video_set, tmp_path / "r", BootstrapOptions(rounds=1, holdout=1, particles=40, seed=0))
    with pytest.raises(BadInput, match="other particles"):
        Bootstrap(short_video_set, tmp_path / "r", BootstrapOptions(rounds=2, holdout=1, particles=50, seed=0))


def test_worker_processes_write_the_same_files(short_video_set, tmp_path):
    for jobs in ("1", "2"):
        result = run_cli("bootstrap", str(short_video_set), "--rounds", "0", "--holdout", "1", "--particles", "30",
                         "--seed", "5", "--jobs", jobs, "--out", str(tmp_path / f"jobs{jobs}"))
        assert result.returncode == 0, result.stderr
    one = {k: v for k, (_, v) in files_of(tmp_path / "jobs1").items() if not k.endswith(".png")}
    two = {k: v for k, (_, v) in files_of(tmp_path / "jobs2").items() if not k.endswith(".png")}
    assert one.keys() == two.keys() and len(one) > 5
    assert one == two
