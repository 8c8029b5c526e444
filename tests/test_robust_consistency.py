"""Robustness, class 5: inconsistent input is refused, not used (docs/robustness.md).

The trial reader (predictors.formats.trial) checks finger.txt's time stamps against meta.json's dt and
object.txt's against finger.txt's, a camera's K and T_world_camera for their form, and warns (one line, the
run goes on) when the object starts below the table or with the finger inside it; a trial's video must have
one frame per pose; a model's arrays must be finite.
"""

from __future__ import annotations

import json

import numpy as np

from pushtrack.cli import main
from tests._robust import copy_trial, edit_meta, error_line


def _static(trial, out) -> list[str]:
    return ["predict", str(trial), "--predictor", "static", "--out", str(out)]


def _rewrite_tum(path, change) -> None:
    """Apply ``change(rows)`` to the numbers of a TUM file, array, shape (N, 8)."""
    rows = np.loadtxt(path, comments="#")
    change(rows)
    path.write_text("\n".join(" ".join(f"{v:.9g}" for v in r) for r in rows) + "\n")


def test_a_dt_that_disagrees_with_the_time_stamps_is_refused(tmp_path, tiny_set, capsys):
    trial = copy_trial(tiny_set / "trial_0000", tmp_path / "trial")
    edit_meta(trial, dt=0.1)
    assert main(_static(trial, tmp_path / "p.txt")) == 2
    assert error_line(capsys).endswith("finger.txt: time stamps 0 and 1 are 0.0666666667 s apart, but meta.json's"
                                       " dt is 0.1 s")
    assert not (tmp_path / "p.txt").exists()


def test_object_time_stamps_that_run_backwards_are_not_scored(tmp_path, tiny_set, capsys):
    trial = copy_trial(tiny_set / "trial_0000", tmp_path / "trial")

    def backwards(rows):
        rows[[2, 3], 0] = rows[[3, 2], 0]

    _rewrite_tum(trial / "object.txt", backwards)
    assert main(["evaluate", str(trial), "--predictor", "static", "--jobs", "1"]) == 2
    assert "object.txt: pose 2: time stamp 0.2 s, but finger.txt's is 0.133333333 s" in error_line(capsys)


def test_a_video_with_more_frames_than_poses_is_refused(tmp_path, tiny_set, capsys):
    trial = copy_trial(tiny_set / "trial_0000", tmp_path / "trial")
    meta = json.loads((trial / "meta.json").read_text())
    meta["steps"] = 5
    (trial / "meta.json").write_text(json.dumps(meta))
    for name in ("finger.txt", "object.txt", "joints.txt"):
        lines = (trial / name).read_text().splitlines()
        (trial / name).write_text("\n".join(lines[:-1]) + "\n")  # 6 poses, the video keeps its 7 frames
    assert main(["track", str(trial), "--motion", "cv", "--particles", "3", "--out", str(tmp_path / "t.txt")]) == 2
    assert error_line(capsys).endswith("video.mp4: has more frames than the 6 poses of finger.txt (one frame per"
                                       " pose)")


def test_a_camera_that_is_not_rigid_or_has_a_singular_k_is_refused(tmp_path, tiny_set, capsys):
    trial = tiny_set / "trial_0000"
    camera = json.loads((trial / "meta.json").read_text())["camera"]
    sheared = {**camera, "T_world_camera": (np.asarray(camera["T_world_camera"]) @ np.diag([1, 2, 1, 1])).tolist()}
    singular = {**camera, "K": [[300, 0, 160], [0, 300, 120], [0, 0, 0]]}
    for name, bad, problem in [("sheared", sheared, "T_world_camera is not a rigid transform"),
                               ("singular", singular, "K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")]:
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps({"camera": bad}))
        code = main(["track", str(trial), "--camera", str(path), "--motion", "cv", "--particles", "3",
                     "--out", str(tmp_path / "t.txt")])
        assert code == 2
        assert problem in error_line(capsys)
    assert not (tmp_path / "t.txt").exists()


def test_a_model_with_nan_is_refused(tmp_path, tiny_set, tiny_model, capsys):
    model = tmp_path / "m.npz"
    with np.load(tiny_model) as data:
        arrays = {k: data[k] for k in data.files}
    name = next(k for k, v in arrays.items() if v.dtype.kind == "f" and v.size)
    arrays[name] = arrays[name].copy()
    arrays[name].flat[0] = np.nan
    np.savez(model, **arrays)
    capsys.readouterr()
    code = main(["predict", str(tiny_set / "trial_0000"), "--predictor", "poe", "--model", str(model),
                 "--out", str(tmp_path / "p.txt")])
    assert code == 2
    assert error_line(capsys).endswith(f"m.npz: array {name!r} holds NaN or infinite values")


def test_an_object_below_the_table_or_in_the_finger_is_warned_about(tmp_path, tiny_set, capsys):
    trial = copy_trial(tiny_set / "trial_0000", tmp_path / "trial")
    finger = np.loadtxt(trial / "finger.txt", comments="#")

    def sink(rows):
        rows[:, 3] -= 0.03

    _rewrite_tum(trial / "object.txt", sink)
    assert main(_static(trial, tmp_path / "p.txt")) == 0
    err = capsys.readouterr().err
    assert "object.txt: line 1: the object starts 30.0 mm below the table top (z = 0)" in err

    def onto_finger(rows):
        rows[:, 1:4] = finger[:, 1:4]

    _rewrite_tum(trial / "object.txt", onto_finger)
    assert main(_static(trial, tmp_path / "p.txt")) == 0
    warning = [line for line in capsys.readouterr().err.splitlines() if "warning:" in line]
    assert len(warning) == 1
    assert "line 1: the finger's centre starts" in warning[0] and "inside the object" in warning[0]
