"""``pushtrack predict`` and ``pushtrack evaluate``: outputs, the JSON contract, and bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from predictors.formats.trial import load_trial
from predictors.formats.samples import read_samples
from predictors.formats.tum import read_tum
from pushtrack.cli import main


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_predict_writes_a_trajectory_and_samples(short_trial, tmp_path, capsys):
    out = tmp_path / "p.txt"
    code, stdout, _ = run([ "predict", str(short_trial), "--predictor", "physics", "--out", str(out),
                           "--samples", "4", "--particles", "64", "--seed", "3"], capsys)
    assert code == 0
    t, T = read_tum(out)
    assert T.shape == (46, 4, 4)
    np.testing.assert_allclose(T[0], load_trial(short_trial).T_world_object_initial, atol=1e-7)
    assert read_samples(tmp_path / "p.samples.npz", n=46).shape == (4, 46, 4, 4)
    assert "physics" in stdout and "p.samples.npz" in stdout
    # the same seed gives the same prediction
    run(["predict", str(short_trial), "--predictor", "physics", "--out", str(tmp_path / "q.txt"),
         "--particles", "64", "--seed", "3"], capsys)
    assert (tmp_path / "q.txt").read_text() == out.read_text()


def test_engine_replays_the_finger(short_trial, tmp_path, capsys):
    code, _, _ = run(["predict", str(short_trial), "--predictor", "engine", "--out", str(tmp_path / "e.txt")], capsys)
    assert code == 0
    _, T = read_tum(tmp_path / "e.txt")
    truth = load_trial(short_trial).ground_truth()
    # the box was pushed in the real world, and the engine (virtual world) pushes it too
    assert np.linalg.norm(truth[-1, :3, 3] - truth[0, :3, 3]) > 0.005
    assert np.linalg.norm(T[-1, :3, 3] - T[0, :3, 3]) > 0.005


def test_engine_in_the_real_world_reproduces_the_recording(short_trial):
    from sim.engine import EnginePredictor
    from sim.worlds import load_world

    trial = load_trial(short_trial)
    truth = trial.ground_truth()[:, :3, 3]
    real = EnginePredictor(world=load_world("real")).predict(trial, rng=np.random.default_rng(0)).T_world_object
    # the recording settled the box before step 0 and drove the arm from its plan, the replay from finger.txt;
    # contact with the off-centre box amplifies that sub-millimetre difference (4.0 mm here with the recorder's
    # 20 solver iterations; under 3 mm with Bullet's default 50), so this bounds the drift, it is no exact replay
    assert np.abs(real[:, :3, 3] - truth).max() < 0.006


def test_evaluate_json_contract(short_trial, tmp_path, capsys):
    report_path = tmp_path / "r.json"
    code, stdout, _ = run(["evaluate", str(short_trial), "--predictor", "static", "--json", str(report_path)], capsys)
    assert code == 0
    report = json.loads(report_path.read_text())
    for key in ("predictor", "n_trials", "E_av", "E_f", "seconds_per_trial", "per_trial"):
        assert key in report
    assert report["predictor"] == "static" and report["n_trials"] == 1
    assert report["E_av"] == pytest.approx(1.0)
    assert set(report["per_trial"][0]) >= {"trial", "E_av", "E_f"}
    assert "E_av" in stdout and "1.000" in stdout


def expect_bad_input(argv: list[str], capsys, *needles: str) -> str:
    code, stdout, err = run(argv, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    for needle in needles:
        assert needle in lines[0]
    return lines[0]


def copy(short_trial: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(short_trial, tmp_path / "trial"))


def test_trial_without_finger_txt(short_trial, tmp_path, capsys):
    trial = copy(short_trial, tmp_path)
    (trial / "finger.txt").unlink()
    out = tmp_path / "p.txt"
    expect_bad_input(["predict", str(trial), "--predictor", "static", "--out", str(out)], capsys,
                     "finger.txt", "no such file")
    assert not out.exists()


def test_finger_txt_of_the_wrong_length(short_trial, tmp_path, capsys):
    trial = copy(short_trial, tmp_path)
    lines = (trial / "finger.txt").read_text().splitlines()
    (trial / "finger.txt").write_text("\n".join(lines[:-3]) + "\n")
    expect_bad_input(["predict", str(trial), "--predictor", "physics", "--out", str(tmp_path / "p.txt")], capsys,
                     "finger.txt", "expected 46 poses")


def test_nan_in_a_pose(short_trial, tmp_path, capsys):
    trial = copy(short_trial, tmp_path)
    lines = (trial / "finger.txt").read_text().splitlines()
    fields = lines[5].split()
    fields[2] = "nan"
    lines[5] = " ".join(fields)
    (trial / "finger.txt").write_text("\n".join(lines) + "\n")
    expect_bad_input(["predict", str(trial), "--predictor", "physics", "--out", str(tmp_path / "p.txt")], capsys,
                     "finger.txt", "NaN")
    # NaN in the ground truth: only evaluate reads it
    trial2 = Path(shutil.copytree(short_trial, tmp_path / "trial2"))
    lines = (trial2 / "object.txt").read_text().splitlines()
    fields = lines[-1].split()
    fields[1] = "nan"
    lines[-1] = " ".join(fields)
    (trial2 / "object.txt").write_text("\n".join(lines) + "\n")
    report = tmp_path / "r.json"
    expect_bad_input(["evaluate", str(trial2), "--predictor", "static", "--json", str(report)], capsys,
                     "object.txt", "NaN")
    assert not report.exists()


def test_unknown_predictor(short_trial, tmp_path, capsys):
    expect_bad_input(["predict", str(short_trial), "--predictor", "oracle", "--out", str(tmp_path / "p.txt")], capsys,
                     "--predictor", "unknown predictor 'oracle'")
    expect_bad_input(["evaluate", str(short_trial), "--predictor", "oracle"], capsys, "unknown predictor")


def test_missing_trial_and_bad_samples(tmp_path, short_trial, capsys):
    expect_bad_input(["predict", str(tmp_path / "nope"), "--predictor", "static", "--out", str(tmp_path / "p.txt")],
                     capsys, "nope", "no such trial directory")
    expect_bad_input(["predict", str(short_trial), "--predictor", "static", "--out", str(tmp_path / "p.txt"),
                      "--samples", "-1"], capsys, "--samples")
    expect_bad_input(["evaluate", str(tmp_path), "--predictor", "static"], capsys, "holds no trials")
