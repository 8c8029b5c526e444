"""Robustness, class 3: a group of outputs is consistent, and killed runs' temporaries are cleaned up
(docs/robustness.md).

A run's files (a track, its confidence, particle log and overlay; a prediction and its samples) are
published together by ``predictors.io.output_group``: the old main file goes first, the new one comes last,
so a reader that finds it finds beside it only files of the same run. The runs are killed at chosen moments
through the test hook ``PUSHTRACK_TEST_KILL_AT`` (predictors.io).
"""

from __future__ import annotations

import os
import re

from pushtrack.cli import main
from tests._robust import hidden, run_killed


def _seed_of(track) -> str:
    return re.search(r"seed=(\d+)", track.read_text()).group(1)


def test_a_track_killed_while_publishing_leaves_no_mixture(tmp_path, tiny_set):
    trial, out = tiny_set / "trial_0000", tmp_path / "t.txt"
    common = ["track", trial, "--motion", "cv", "--particles", "3", "--out", out,
              "--particles-log", tmp_path / "p.npz", "--overlay", tmp_path / "o.mp4"]
    assert main([str(a) for a in common] + ["--seed", "0"]) == 0
    old = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert _seed_of(out) == "0"
    # killed after the confidence and the particle log of seed 1 are in place, before its overlay and track
    run_killed(common + ["--seed", "1"], "publish:2")
    assert not out.exists()  # never seed 0's track beside seed 1's confidence
    assert (tmp_path / "t.txt.confidence.txt").read_bytes() != old["t.txt.confidence.txt"]
    assert (tmp_path / "o.mp4").read_bytes() == old["o.mp4"]  # not yet replaced; without a track it is no group
    assert main([str(a) for a in common] + ["--seed", "1"]) == 0  # the next run publishes a whole group
    assert _seed_of(out) == "1"
    assert hidden(tmp_path) == []


def test_a_prediction_without_samples_removes_an_older_runs_samples(tmp_path, tiny_set):
    out = tmp_path / "P.txt"
    args = ["predict", str(tiny_set / "trial_0000"), "--predictor", "static", "--out", str(out)]
    assert main(args + ["--samples", "2"]) == 0
    assert (tmp_path / "P.samples.npz").is_file()
    assert main(args) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["P.txt"]


def test_a_killed_write_leaves_a_temporary_that_the_next_run_removes(tmp_path, tiny_set):
    out = tmp_path / "P.txt"
    args = ["predict", str(tiny_set / "trial_0000"), "--predictor", "static", "--out", str(out)]
    run_killed(args, "write:1")
    [left] = hidden(tmp_path)
    assert re.fullmatch(r"\.P\.txt\.pushtrack-\d+-\w+\.tmp", left) and not out.exists()
    live = tmp_path / f".P.txt.pushtrack-{os.getpid()}-live.tmp"  # a running process's: not ours to remove
    live.write_text("")
    assert main(args) == 0
    assert hidden(tmp_path) == [live.name] and out.is_file()


def test_a_killed_record_leaves_a_temporary_trial_that_the_next_run_removes(tmp_path, scene_yaml):
    out = tmp_path / "set"
    args = ["record", out, "--object", "box", "--trials", "1", "--jobs", "1", "--no-video", "--scene", scene_yaml]
    # write 1-4 are the trial's files in the piece's private folder; 5 is the trial about to be renamed into OUT
    run_killed(args, "write:5")
    assert not (out / "trial_0000").exists()
    assert any(re.fullmatch(r"\.trial_0000\.pushtrack-\d+-\w+\.tmp", n) for n in hidden(out))
    assert main([str(a) for a in args]) == 0
    assert hidden(out) == [] and (out / "trial_0000" / "meta.json").is_file()
