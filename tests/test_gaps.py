"""The learned experts' training poses between a trial's known ones (predictors.poe.gaps): rest until the
finger touches, then one steady body twist; and ``pushtrack learn`` on endpoint-only pushes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from predictors.errors import BadInput
from predictors.formats.trial import Trial, load_trial
from predictors.poe import load_poe_settings, trial_training_poses
from predictors.poe.gaps import first_touch, steady_ground_truth
from predictors.poe.model import contact_radius
from predictors.se3 import invert_transform
from predictors.zhou import import_zhou, read_zhou_log
from pushtrack.cli import main

LOG = Path(__file__).parent / "data" / "plywood_tri1_quadratic_v10.mat"


def endpoints_only(trial: Trial) -> Trial:
    """The same trial as a log that knows its first and last poses only."""
    T = trial.ground_truth()
    return dataclasses.replace(trial, meta={**trial.meta, "ground_truth_steps": [0, trial.steps]},
                               _ground_truth=T[[0, -1]])


def moved(T_world_object: np.ndarray, threshold: float = 1e-5) -> np.ndarray:
    """Per step, whether the object's origin or orientation changed, array, shape (T,)."""
    step = invert_transform(T_world_object[:-1]) @ T_world_object[1:]
    return np.abs(step - np.eye(4)).max(axis=(1, 2)) > threshold


def test_rest_until_the_finger_touches_then_one_steady_twist(box_trial: Path):
    full = load_trial(box_trial)
    T_true = full.ground_truth()
    trial = endpoints_only(full)
    radius = contact_radius(trial.finger)
    T = steady_ground_truth(trial, radius=radius)
    assert T.shape == T_true.shape
    np.testing.assert_allclose(T[[0, -1]], T_true[[0, -1]], atol=1e-12)
    touch = first_touch(trial.mesh, T_true[0], trial.T_world_finger[:, :3, 3], radius=radius)
    first_true_motion = int(np.flatnonzero(moved(T_true))[0])
    assert touch is not None and abs(touch - first_true_motion) <= 2  # the finger's reach, seen from the start
    np.testing.assert_allclose(T[: touch + 1], np.broadcast_to(T_true[0], (touch + 1, 4, 4)), atol=1e-12)
    body_steps = invert_transform(T[touch:-1]) @ T[touch + 1:]
    np.testing.assert_allclose(body_steps, np.broadcast_to(body_steps[0], body_steps.shape), atol=1e-9)
    assert not np.allclose(body_steps[0], np.eye(4), atol=1e-6)


def test_a_complete_trial_trains_with_its_own_poses(box_trial: Path):
    trial = load_trial(box_trial)
    np.testing.assert_array_equal(trial_training_poses(trial, load_poe_settings()), trial.ground_truth())


def test_refuse_keeps_endpoint_only_trials_out(box_trial: Path):
    trial = endpoints_only(load_trial(box_trial))
    with pytest.raises(BadInput, match="holds the object's pose at 2 of 151 steps only"):
        trial_training_poses(trial, load_poe_settings(gap_fill="refuse"))
    with pytest.raises(BadInput, match="gap_fill must be one of steady, refuse, got 'linear'"):
        load_poe_settings(gap_fill="linear")


@pytest.fixture(scope="module")
def pushes(tmp_path_factory) -> list[Path]:
    return import_zhou(read_zhou_log(LOG), tmp_path_factory.mktemp("zhou") / "tri1")[:6]


def test_learn_trains_on_endpoint_only_pushes(pushes: list[Path], tmp_path: Path, capsys):
    push = load_trial(pushes[0])
    T = trial_training_poses(push, load_poe_settings())
    np.testing.assert_allclose(T[[0, -1]], push.known_ground_truth()[1], atol=1e-12)
    assert np.all(np.diff(np.linalg.norm(T[:, :2, 3] - T[0, :2, 3], axis=1)) >= -1e-12)  # no back and forth
    model = tmp_path / "m.npz"
    assert main(["learn", *map(str, pushes), "--out", str(model)]) == 0
    out = capsys.readouterr().out
    assert "trained on 6 trials of tri1 (imported)" in out
    assert "6 of 6 trials know the object's pose at some steps only: trained with the steady motion" in out
    refuse = tmp_path / "refuse.yaml"
    refuse.write_text(yaml.safe_dump({"gap_fill": "refuse"}))
    assert main(["learn", *map(str, pushes), "--config", str(refuse), "--out", str(tmp_path / "r.npz")]) == 2
    assert "object.txt: holds the object's pose at 2 of" in capsys.readouterr().err
    assert not (tmp_path / "r.npz").exists()
