"""Robustness, class 2: never delete or overwrite what is not ours (docs/robustness.md).

An output directory that holds something else is refused (``predictors.io.output_directory``), a set holding
trials recorded otherwise is refused, an output that is one of the command's inputs is refused
(``predictors.io.check_output_files``), and a set is locked while it is written.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pushtrack.cli import main
from tests._robust import copy_trial, error_line, pushtrack_args, start_paused

SAMPLE = Path(__file__).parent / "data" / "mit-push-plywood-hex-sample.json"


def _import(out: Path) -> list[str]:
    return ["import", "mitpush", str(SAMPLE), "--shape", "hex", "--out", str(out)]


def test_import_refuses_a_directory_that_is_not_an_imported_trial(tmp_path, tiny_set, capsys):
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "thesis.tex").write_text("years of work")
    assert main(_import(thesis)) == 2
    assert "holds something other than a trial written by pushtrack import" in error_line(capsys)
    assert (thesis / "thesis.tex").read_text() == "years of work"
    assert main(_import(tiny_set)) == 2  # a whole set
    assert "refusing to replace it" in error_line(capsys)
    assert (tiny_set / "trial_0000" / "meta.json").is_file()
    recorded = copy_trial(tiny_set / "trial_0000", tmp_path / "recorded")  # a recorded trial is not an import's
    assert main(_import(recorded)) == 2
    capsys.readouterr()


def test_import_replaces_its_own_trial(tmp_path, capsys):
    out = tmp_path / "push"
    assert main(_import(out)) == 0
    assert main(_import(out)) == 0  # documented: an imported trial is replaced
    assert json.loads((out / "meta.json").read_text())["world"] == "imported"


@pytest.mark.parametrize("option, value, differs", [("--seed", "6", "seed 5 (this run: 6)"),
                                                    ("--world", "virtual", "world 'real' (this run: 'virtual')"),
                                                    ("--object", "cylinder", "object 'box' (this run: 'cylinder')")])
def test_record_refuses_a_set_of_other_trials(tmp_path, tiny_set, scene_yaml, capsys, option, value, differs):
    out = tmp_path / "set"
    copy_trial(tiny_set / "trial_0000", out / "trial_0000")
    before = (out / "trial_0000" / "object.txt").read_bytes()
    args = {"--seed": "5", "--world": "real", "--object": "box", option: value}
    code = main(["record", str(out), "--trials", "1", "--first-index", "1", "--jobs", "1", "--scene", str(scene_yaml),
                 *[x for k, v in args.items() for x in (k, v)]])
    assert code == 2
    assert f"already holds trials recorded otherwise (trial_0000: {differs})" in error_line(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["trial_0000"]
    assert (out / "trial_0000" / "object.txt").read_bytes() == before


def test_record_refuses_a_directory_of_other_files(tmp_path, scene_yaml, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["record", str(tmp_path), "--object", "box", "--trials", "1", "--scene", str(scene_yaml)]) == 2
    assert "holds files that are not a set of trials" in error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_outputs_that_are_inputs_are_refused(tmp_path, tiny_set, capsys):
    trial = copy_trial(tiny_set / "trial_0000", tmp_path / "trial")
    files = {p.name: p.read_bytes() for p in trial.iterdir()}
    cases = [["predict", str(trial), "--predictor", "static", "--out", str(trial / "object.txt")],
             ["track", str(trial), "--motion", "cv", "--particles", "3", "--out", str(trial / "finger.txt")],
             ["track", str(trial), "--motion", "cv", "--particles", "3", "--out", str(tmp_path / "t.txt"),
              "--overlay", str(trial / "video.mp4")],
             ["evaluate", str(trial), "--predictor", "static", "--json", str(trial / "meta.json")],
             ["learn", str(trial), "--out", str(trial / "joints.txt")]]
    for args in cases:
        assert main(args) == 2, args
        assert "is one of this command's inputs; refusing to replace it" in error_line(capsys)
    assert {p.name: p.read_bytes() for p in trial.iterdir()} == files
    assert not (tmp_path / "t.txt").exists()


def test_fit_refuses_to_replace_its_own_physics_configuration(tmp_path, tiny_set, capsys):
    from predictors.io import config_path

    cfg = tmp_path / "physics.yaml"
    cfg.write_bytes(config_path("predictors", "physics.yaml").read_bytes())
    before = cfg.read_bytes()
    assert main(["fit", str(tiny_set), "--physics-config", str(cfg), "--out", str(cfg)]) == 2
    assert "is one of this command's inputs; refusing to replace it" in error_line(capsys)
    assert cfg.read_bytes() == before


def test_two_records_into_one_set_at_once(tmp_path, scene_yaml):
    import subprocess

    out = tmp_path / "set"
    # the first stops itself while writing its first trial, holding the set's lock
    first = start_paused(["record", out, "--object", "box", "--trials", "1", "--seed", "1", "--jobs", "1",
                          "--no-video", "--scene", scene_yaml], "write:1")
    try:
        second = subprocess.run(pushtrack_args("record", out, "--object", "box", "--trials", "1", "--seed", "2",
                                               "--jobs", "1", "--no-video", "--scene", scene_yaml),
                                capture_output=True, text=True)
    finally:
        first.send_signal(__import__("signal").SIGCONT)
        _, err = first.communicate(timeout=120)
    assert second.returncode == 2, second.stderr
    assert f"{out}: is being written by another pushtrack process (pid {first.pid})" in second.stderr
    assert first.returncode == 0, err
    seeds = {json.loads((p / "meta.json").read_text())["seed"] for p in out.iterdir() if p.is_dir()}
    assert seeds == {1}
    assert [p.name for p in out.iterdir()] == ["trial_0000"]  # and the lock is gone


def test_demo_refuses_an_earlier_demo_of_another_seed(tmp_path, tiny_set, capsys):
    trials = tmp_path / "demo" / "trials"
    copy_trial(tiny_set / "trial_0000", trials / "trial_0000")
    assert main(["demo", "--out", str(tmp_path / "demo"), "--trials", "1", "--seed", "0"]) == 2
    assert "already holds trials recorded otherwise (trial_0000: seed 5 (this run: 0)" in error_line(capsys)
    assert [p.name for p in trials.iterdir()] == ["trial_0000"]


def test_import_zhou_refuses_a_directory_that_is_not_its_set(tmp_path, tiny_set, capsys):
    log = Path(__file__).parent / "data" / "plywood_tri1_quadratic_v10.mat"
    (tmp_path / "thesis.tex").write_text("years of work")
    for out in (tmp_path, tiny_set):
        assert main(["import", "zhou", str(log), "--out", str(out)]) == 2
        assert "holds something other than trials written by pushtrack import" in error_line(capsys)
    assert (tmp_path / "thesis.tex").read_text() == "years of work"
    assert sorted(p.name for p in tiny_set.iterdir()) == ["trial_0000", "trial_0001", "trial_0002"]
