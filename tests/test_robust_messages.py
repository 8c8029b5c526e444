"""Robustness, class 8: messages that name the real problem, no empty folders after a failed run, and trials
that do not depend on where the checkout is (docs/robustness.md)."""

from __future__ import annotations

import json

import yaml

from pushtrack.cli import main
from tests._robust import copy_trial, error_line


def test_bootstrap_holdout_messages_name_the_problem(tmp_path, tiny_set, capsys):
    args = ["bootstrap", str(tiny_set), "--rounds", "0", "--out", str(tmp_path / "r")]
    assert main(args + ["--holdout", "0"]) == 2
    assert error_line(capsys).endswith("--holdout: must be at least 1, got 0")
    assert main(args + ["--holdout", "2"]) == 2
    assert error_line(capsys).endswith("--holdout: must leave at least 2 of the 3 trials for training, got 2")
    assert not (tmp_path / "r").exists()


def test_random_bytes_are_not_called_pickled_data(tmp_path, tiny_set, capsys):
    model = tmp_path / "m.npz"
    model.write_bytes(bytes(range(256)) * 8)
    assert main(["predict", str(tiny_set / "trial_0000"), "--predictor", "poe", "--model", str(model),
                 "--out", str(tmp_path / "p.txt")]) == 2
    line = error_line(capsys)
    assert line.endswith("m.npz: not a readable .npz: not a zip archive (other data)") and "pickle" not in line


def test_an_unreadable_meta_json_is_not_called_invalid_json(tmp_path, tiny_set, capsys):
    trial = copy_trial(tiny_set / "trial_0000", tmp_path / "trial")
    (trial / "meta.json").unlink()
    (trial / "meta.json").mkdir()
    assert main(["predict", str(trial), "--predictor", "static", "--out", str(tmp_path / "p.txt")]) == 2
    assert error_line(capsys).endswith("meta.json: cannot read: Is a directory")


def test_a_failed_record_leaves_no_empty_folders(tmp_path, scene_yaml, capsys):
    cfg = yaml.safe_load(scene_yaml.read_text())
    cfg["trial"]["rate_hz"] = 7  # the world's 240 Hz physics is no multiple of it: found while simulating
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "new" / "deeper" / "set"
    assert main(["record", str(out), "--object", "box", "--trials", "1", "--jobs", "1", "--no-video",
                 "--scene", str(scene)]) == 2
    assert "physics_hz: must be a multiple of the sample rate 7 Hz" in error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.yaml"]


def test_trials_do_not_name_the_checkout(tiny_set):
    meta = json.loads((tiny_set / "trial_0000" / "meta.json").read_text())
    assert meta["object"]["source"] == "configs/objects/box.yaml"
