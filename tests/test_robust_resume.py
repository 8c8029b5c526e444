"""Robustness, class 4: a resumed run resumes the same work (docs/robustness.md).

bootstrap's plan.json records a content hash of every trial (``predictors.io.directory_hash``); a resume
after the set changed is refused, naming the trials that changed, and the run's directory is left as it was.
"""

from __future__ import annotations

import json
import shutil

from pushtrack.cli import main
from tests._robust import copy_trial, error_line, run_killed


def test_a_resume_on_a_re_recorded_set_is_refused(tmp_path, tiny_set, capsys):
    work = tmp_path / "set"
    shutil.copytree(tiny_set, work)
    out = tmp_path / "run"
    args = ["bootstrap", str(work), "--rounds", "0", "--holdout", "1", "--particles", "3", "--jobs", "1",
            "--out", str(out)]
    run_killed(args, "plan")  # killed as soon as plan.json is written
    plan = json.loads((out / "plan.json").read_text())
    assert sorted(plan["inputs"]) == ["trial_0000", "trial_0001", "trial_0002"]
    before = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
    # the set is re-recorded: trial_0001 is now another push (here: the same trial with its push shifted)
    lines = (work / "trial_0001" / "finger.txt").read_text().splitlines()
    lines[-1] = " ".join(lines[-1].split()[:1] + [f"{float(lines[-1].split()[1]) + 0.001:.9g}"]
                         + lines[-1].split()[2:])
    (work / "trial_0001" / "finger.txt").write_text("\n".join(lines) + "\n")
    assert main(args) == 2
    assert error_line(capsys).endswith("plan.json: was made from other trials: trial_0001 changed since (their"
                                       " files differ); use another output directory")
    assert {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")} == before


def test_a_bad_seed_leaves_no_plan_behind(tmp_path, tiny_set, capsys):
    out = tmp_path / "run"
    assert main(["bootstrap", str(tiny_set), "--rounds", "0", "--out", str(out), "--seed", "-1"]) == 2
    assert error_line(capsys).endswith("--seed: must be at least 0, got -1")
    assert not out.exists()


def test_a_resume_with_the_same_trials_is_accepted(tmp_path, tiny_set, capsys):
    # the plan check alone: the same set copied elsewhere hashes the same, another trial does not
    from predictors.io import directory_hash

    a = copy_trial(tiny_set / "trial_0000", tmp_path / "a" / "trial_0000")
    assert directory_hash(a) == directory_hash(tiny_set / "trial_0000")
    assert directory_hash(tiny_set / "trial_0001") != directory_hash(a)
