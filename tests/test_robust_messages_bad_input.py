"""Robustness, class 6: no traceback for bad input, anywhere: status 2 and one line naming the file or the
option and the problem (docs/robustness.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
import yaml

from pushtrack.cli import main
from tests._robust import copy_trial, edit_meta, error_line


def test_a_negative_seed_is_refused_by_every_command(tmp_path, tiny_set, capsys):
    trial, out = str(tiny_set / "trial_0000"), str(tmp_path / "out")
    sample = str(tmp_path.parent / "x.json")
    commands = [["record", out, "--object", "box", "--trials", "1"],
                ["import", "mitpush", sample, "--shape", "hex", "--out", out],
                ["predict", trial, "--predictor", "static", "--out", out],
                ["evaluate", trial, "--predictor", "static"],
                ["learn", trial, "--out", out],
                ["experiment", "fig9", "--out", out],
                ["track", trial, "--out", out],
                ["bootstrap", str(tiny_set), "--rounds", "0", "--out", out],
                ["view", trial],
                ["demo", "--out", out]]
    for args in commands:
        assert main(args + ["--seed", "-1"]) == 2, args
        assert error_line(capsys) == f"pushtrack {args[0]}: error: --seed: must be at least 0, got -1"
    assert list(tmp_path.iterdir()) == []


def test_a_negative_first_index_is_refused(tmp_path, capsys):
    assert main(["record", str(tmp_path / "s"), "--object", "box", "--trials", "1", "--first-index", "-5"]) == 2
    assert error_line(capsys).endswith("--first-index: must be at least 0, got -5")


def test_damaged_model_files_are_named(tmp_path, tiny_set, tiny_model, capsys):
    good = tiny_model
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    renamed_json = tmp_path / "json.npz"
    renamed_json.write_text('{"not": "a model"}')
    renamed_npy = tmp_path / "npy.npz"
    with renamed_npy.open("wb") as f:
        np.save(f, np.zeros(3))
    for model, problem in [(truncated, "not a readable .npz without pickles"),
                           (renamed_json, "not a readable .npz: not a zip archive (other data)"),
                           (renamed_npy, "not a readable .npz without pickles: a single .npy array")]:
        assert main(["predict", str(tiny_set / "trial_0000"), "--predictor", "poe", "--model", str(model),
                     "--out", str(tmp_path / "p.txt")]) == 2
        assert error_line(capsys).startswith(f"pushtrack predict: error: {model}: {problem}")


@pytest.mark.parametrize("damage, problem", [
    ("mesh", "meta.json: object.mesh must be the name of a file in the trial directory, got 7"),
    ("binary", "object.txt: cannot read: not a text file"),
    ("directory", "object.txt: cannot read: Is a directory"),
    ("nested", "meta.json: not valid JSON for pushtrack: nested too deeply"),
])
def test_damaged_trial_files_are_named(tmp_path, tiny_set, capsys, damage, problem):
    trial = copy_trial(tiny_set / "trial_0000", tmp_path / "trial")
    if damage == "mesh":
        meta = json.loads((trial / "meta.json").read_text())
        meta["object"]["mesh"] = 7
        (trial / "meta.json").write_text(json.dumps(meta))
    elif damage == "binary":
        (trial / "object.txt").write_bytes(bytes(range(128, 256)) * 4)
    elif damage == "directory":
        (trial / "object.txt").unlink()
        (trial / "object.txt").mkdir()
    else:
        (trial / "meta.json").write_text("[" * 100_000 + "]" * 100_000)
    assert main(["predict", str(trial), "--predictor", "static", "--out", str(tmp_path / "p.txt")]) == 2
    assert error_line(capsys).endswith(problem)


def test_track_outputs_that_cannot_be_written_are_refused_before_the_work(tmp_path, tiny_set, capsys):
    (tmp_path / "file").write_text("")
    code = main(["track", str(tiny_set / "trial_0000"), "--motion", "cv", "--particles", "3",
                 "--out", str(tmp_path / "t.txt"), "--particles-log", str(tmp_path / "file" / "p.npz")])
    assert code == 2
    assert error_line(capsys).endswith(f"p.npz: cannot write there: {tmp_path / 'file'} is not a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # the track was not written first


@pytest.mark.parametrize("key, value", [("steps", 0), ("rate_hz", 0)])
def test_a_scene_without_steps_or_rate_is_refused(tmp_path, scene_yaml, capsys, key, value):
    cfg = yaml.safe_load(scene_yaml.read_text())
    cfg["trial"][key] = value
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(cfg))
    assert main(["record", str(tmp_path / "s"), "--object", "box", "--trials", "1", "--scene", str(scene)]) == 2
    assert error_line(capsys).endswith(f"scene.yaml: trial.{key} must be a positive"
                                       f" {'integer' if key == 'steps' else 'number'}, got 0")
    assert not (tmp_path / "s").exists()


def test_samples_beyond_memory_are_refused(tmp_path, tiny_set, capsys):
    assert main(["predict", str(tiny_set / "trial_0000"), "--predictor", "static", "--out", str(tmp_path / "p.txt"),
                 "--samples", str(10**12)]) == 2
    assert "--samples: 1000000000000 samples of 7 poses need" in error_line(capsys)


def test_a_mesh_in_millimetres_is_named_as_such(tmp_path, capsys):
    mesh = tmp_path / "box_mm.stl"
    trimesh.creation.box(extents=[60, 40, 30]).export(mesh)
    assert main(["record", str(tmp_path / "s"), "--object", str(mesh), "--mass", "0.2", "--trials", "1"]) == 2
    assert error_line(capsys).endswith("box_mm.stl: mesh is 60 x 40 x 30 units across; meshes are read in metres"
                                       " and an object larger than 2 m is not pushed: is it in millimetres? (scale"
                                       " it by 0.001)")
    assert not (tmp_path / "s").exists()
