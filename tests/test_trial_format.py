import json

import numpy as np
import pytest
import trimesh

from predictors.errors import BadInput
from predictors.se3 import transform_from_exp
from predictors.formats.trial import FingerGeometry, load_trial, trial_dirs, write_trial_files
from predictors.formats.tum import read_tum, write_tum


def _trial(tmp_path, steps=5, rng=None):
    rng = rng or np.random.default_rng(0)
    t = np.arange(steps + 1) / 15
    T_f = transform_from_exp(rng.normal(size=(steps + 1, 6)) * 0.1)
    T_o = transform_from_exp(rng.normal(size=(steps + 1, 6)) * 0.1)
    meta = {"dt": 1 / 15, "steps": steps, "world": "test", "seed": 0, "object": {"name": "box", "mesh": "object.obj"},
            "finger": FingerGeometry("sphere_rod", tip_radius=0.015, rod_radius=0.0025, rod_length=0.1).to_meta()}
    d = tmp_path / "trial"
    d.mkdir()
    write_trial_files(d, meta=meta, t=t, T_world_finger=T_f, T_world_object=T_o,
                      mesh=trimesh.creation.box(extents=(0.1, 0.07, 0.05)), joints=rng.normal(size=(steps + 1, 5)))
    return d, T_f, T_o


def test_tum_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    T = transform_from_exp(rng.normal(size=(20, 6)))
    write_tum(tmp_path / "a.txt", np.arange(20) * 0.1, T)
    t, T2 = read_tum(tmp_path / "a.txt")
    np.testing.assert_allclose(T2, T, atol=1e-7)
    np.testing.assert_allclose(t, np.arange(20) * 0.1)


def test_trial_round_trip(tmp_path):
    d, T_f, T_o = _trial(tmp_path)
    trial = load_trial(d)
    np.testing.assert_allclose(trial.T_world_finger, T_f, atol=1e-7)
    np.testing.assert_allclose(trial.T_world_object_initial, T_o[0], atol=1e-7)
    np.testing.assert_allclose(trial.ground_truth(), T_o, atol=1e-7)
    assert trial.finger.tip_radius == 0.015 and trial.joints.shape == (6, 5)
    assert trial_dirs(tmp_path) == [d]


@pytest.mark.parametrize("damage,match", [
    (lambda d: (d / "finger.txt").unlink(), "finger.txt: no such file"),
    (lambda d: (d / "finger.txt").write_text("\n".join((d / "finger.txt").read_text().splitlines()[:-1]) + "\n"),
     "expected 6 poses"),
    (lambda d: (d / "object.txt").write_text("0 nan 0 0 0 0 0 1\n"), "object.txt: line 1"),
    (lambda d: (d / "finger.txt").write_text((d / "finger.txt").read_text().replace("0.0666666667", "nan", 1)),
     "NaN"),
    (lambda d: (d / "meta.json").write_text("{"), "not valid JSON"),
    (lambda d: (d / "meta.json").write_text(json.dumps({"format": "pushtrack-trial/1"})), "missing key 'dt'"),
    (lambda d: (d / "object.obj").unlink(), "no such mesh"),
])
def test_bad_trials_are_named(tmp_path, damage, match):
    d, _, _ = _trial(tmp_path)
    damage(d)
    with pytest.raises(BadInput, match=match) as info:
        load_trial(d)
    assert str(d) in str(info.value)


def test_empty_set_is_bad_input(tmp_path):
    with pytest.raises(BadInput, match="holds no trials"):
        trial_dirs(tmp_path)


def test_progress_logs_tenths_when_not_a_terminal():
    import io

    from pushtrack.progress import Progress

    stream = io.StringIO()
    with Progress(20, "work", stream=stream) as bar:
        for _ in range(20):
            bar.advance()
    lines = stream.getvalue().splitlines()
    # the first item done, then each tenth
    assert len(lines) == 11 and lines[-1].startswith("work [") and "20/20" in lines[-1]
