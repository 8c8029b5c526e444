"""The committed sample set is what `pushtrack record` makes today."""

from pathlib import Path

import numpy as np

from predictors.formats.trial import load_trial, trial_dirs
from sim.objects import load_object
from sim.record import record_set
from sim.scene import load_scene_config
from sim.worlds import load_world

SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "sample"


def test_sample_is_three_real_box_trials_with_video():
    trials = [load_trial(d) for d in trial_dirs(SAMPLE)]
    assert len(trials) == 3
    assert all(t.meta["world"] == "real" and t.meta["object"]["name"] == "box" and t.video for t in trials)
    assert sum(f.stat().st_size for f in SAMPLE.rglob("*") if f.is_file()) < 5e6


def test_sample_is_reproduced_by_record(tmp_path):
    again = record_set(tmp_path, load_object("box"), load_world("real"), load_scene_config(), trials=1, seed=1,
                       video=False)[0]
    committed = load_trial(SAMPLE / "trial_0000")
    # to 1e-5, not to the last digit: other numpy / scipy builds' rounding (a fresh install's) grew to
    # 1.04e-6 over this trial (2026-12-16), while the world's changes move it by more: table friction
    # 0.45 -> 0.46 by 2.8e-4, finger friction 0.30 -> 0.31 by 5.0e-4, masses 1 % heavier by 2.5e-5
    np.testing.assert_allclose(load_trial(again).ground_truth(), committed.ground_truth(), atol=1e-5)
    np.testing.assert_allclose(load_trial(again).T_world_finger, committed.T_world_finger, atol=1e-5)
