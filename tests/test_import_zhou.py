"""pushtrack import zhou: Zhou et al.'s evaluation logs of the MIT push dataset as sets of endpoint-only trials,
and what evaluate scores on them."""

from __future__ import annotations

import copy
import functools
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from predictors.datasets import (ELLIPSES, HEX_CIRCUMRADIUS, MITPUSH_THICKNESS, RECTANGLES, SHAPES, TRIANGLES,
                                 outline_distance, shape_mesh, shape_outline)
from predictors.errors import BadInput
from predictors.formats.trial import load_trial
from predictors.metrics import metric_points, score_endpoints
from predictors.se3 import transform_from_pq, turn_about_vertical
from predictors.zhou import ZHOU_PROBE_RADIUS, initial_gap, read_zhou_log
from pushtrack.cli import main

# a copy of one of the seven logs (plywood, tri1: 234 pushes, 67 KB)
LOG = Path(__file__).parent / "data" / "plywood_tri1_quadratic_v10.mat"


def run_cli(*argv) -> int:
    return main(["import", "zhou", *map(str, argv)])


@pytest.fixture(scope="module")
def log():
    return read_zhou_log(LOG)


@pytest.fixture(scope="module")
def pushes(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("zhou") / "tri1"
    assert run_cli(LOG, "--out", out) == 0
    return out


def xyyaw(T: np.ndarray) -> np.ndarray:
    return np.array([T[0, 3], T[1, 3], turn_about_vertical(T[:3, :3])])


def test_one_trial_per_push_known_at_the_ends(log, pushes):
    paths = sorted(pushes.iterdir())
    assert len(paths) == len(log) == 234
    for i in (0, 117, 233):
        trial = load_trial(paths[i])
        steps, T = trial.known_ground_truth()
        assert trial.meta["world"] == "imported" and trial.meta["ground_truth_steps"] == [0, trial.steps]
        assert list(steps) == [0, trial.steps] and len(T) == 2
        assert (paths[i] / "object.txt").read_text().count("\n") == 3  # a header and two poses
        np.testing.assert_allclose(T[:, 2, 3], MITPUSH_THICKNESS / 2)
        for T_k, logged in zip(T, (log.init_pose[i], log.final_pose[i])):
            np.testing.assert_allclose(xyyaw(T_k)[:2], logged[:2], atol=1e-8)
            assert np.cos(xyyaw(T_k)[2] - logged[2]) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(trial.T_world_object_initial, T[0])
        with pytest.raises(BadInput, match="object.txt: holds the object's pose at 2 of .* steps only"):
            trial.ground_truth()


def test_probe_moves_straight_at_the_logs_speed_then_rests(log, pushes):
    trial = load_trial(pushes / "push_0005")
    source = trial.meta["source"]
    assert trial.finger.shape == "cylinder" and trial.finger.radius == ZHOU_PROBE_RADIUS == 0.00475
    assert trial.finger.length == MITPUSH_THICKNESS and trial.dt == pytest.approx(1 / 15)
    p = trial.T_world_finger[:, :3, 3]
    np.testing.assert_allclose(p[:, 2], MITPUSH_THICKNESS / 2)
    shift = np.array(source["probe_shift_m"])
    np.testing.assert_allclose(p[0, :2], log.init_tip[5] + shift, atol=1e-8)
    np.testing.assert_allclose(p[-1, :2], log.final_tip[5] + shift, atol=1e-8)
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    np.testing.assert_allclose(step[:-1], 0.01 / 15, atol=1e-8)  # vel = 10 mm/s (finger.txt holds 9 digits)
    assert 0 < step[-1] <= 0.01 / 15 + 1e-12  # it arrives within the last step and waits there
    length = np.linalg.norm(log.final_tip[5] - log.init_tip[5])
    assert trial.steps == int(np.ceil(length / 0.01 * 15))


def test_probes_inside_the_outline_are_moved_out_until_they_touch(log, pushes, tmp_path):
    gap, normal = initial_gap(log)
    inside = np.flatnonzero(gap < -1e-4)
    outside = np.flatnonzero(gap > 1e-4)
    assert 0.3 < len(inside) / len(log) < 0.6  # about half (85 of 234 here)
    outline = shape_outline("tri1")
    for i in (*inside[:5], *outside[:3]):
        trial = load_trial(pushes / f"push_{i:04d}")
        p_world = trial.T_world_finger[0, :3, 3]
        T0 = trial.T_world_object_initial
        p_object = (T0[:3, :3].T @ (p_world - T0[:3, 3]))[:2]
        d, _ = outline_distance(outline, p_object[None])
        new_gap = d[0] - ZHOU_PROBE_RADIUS
        if i in inside:
            assert new_gap == pytest.approx(0.0, abs=1e-8)  # touching, no longer inside
            assert np.linalg.norm(trial.meta["source"]["probe_shift_m"]) == pytest.approx(-gap[i], rel=1e-9)
        else:
            assert new_gap == pytest.approx(gap[i], abs=1e-8) and trial.meta["source"]["probe_shift_m"] == [0, 0]
        assert trial.meta["source"]["initial_gap_m"] == pytest.approx(gap[i])
    # --penetration keep writes the logged path
    assert run_cli(LOG, "--out", tmp_path / "keep", "--penetration", "keep") == 0
    trial = load_trial(tmp_path / "keep" / f"push_{inside[0]:04d}")
    np.testing.assert_allclose(trial.T_world_finger[0, :2, 3], log.init_tip[inside[0]], atol=1e-8)


def test_the_logs_own_limit_surface_and_no_motion_score_as_the_log_says(log, pushes):
    """The import (frames, yaw, shapes) and the endpoint scoring reproduce the log's own stated means."""
    points = metric_points(load_trial(pushes / "push_0000").mesh)
    ls, static = [], []
    for i in range(len(log)):
        trial = load_trial(pushes / f"push_{i:04d}")
        _, T = trial.known_ground_truth()
        baseline = trial.meta["baselines"]["limit_surface"]
        assert baseline["step"] == trial.steps
        pose = np.array(baseline["final_pose"])
        ls.append(score_endpoints(transform_from_pq(pose[:3], pose[3:]), T[0], T[1], points))
        static.append(score_endpoints(T[0], T[0], T[1], points))
    mean = lambda scores, key: np.mean([getattr(s, key) for s in scores])  # noqa: E731
    assert mean(ls, "final_position_error") == pytest.approx(log.summary["avg_diff_disp"], rel=1e-6)
    assert mean(ls, "final_yaw_error") == pytest.approx(log.summary["avg_diff_angle"], rel=1e-6)
    assert mean(static, "final_position_error") == pytest.approx(log.summary["avg_disp_change_norm_gt"], rel=1e-6)
    assert mean(static, "final_yaw_error") == pytest.approx(log.summary["avg_angle_change_gt"], rel=1e-6)


def test_rate_sets_the_steps(log, tmp_path):
    assert run_cli(LOG, "--out", tmp_path / "s", "--rate", "50") == 0
    trial = load_trial(tmp_path / "s" / "push_0000")
    length = np.linalg.norm(log.final_tip[0] - log.init_tip[0])
    assert trial.dt == pytest.approx(0.02) and trial.steps == int(np.ceil(length / 0.01 * 50))
    assert trial.known_ground_truth()[0].tolist() == [0, trial.steps]


@pytest.mark.parametrize("name", SHAPES)
def test_every_shape_is_a_watertight_prism_of_its_outline(name):
    mesh = shape_mesh(name)
    xy = shape_outline(name)
    x, y = xy[:, 0], xy[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area > 0  # counter-clockwise
    if name in RECTANGLES:
        assert area == pytest.approx(np.prod(RECTANGLES[name]), rel=1e-12)
    elif name in TRIANGLES:
        assert area == pytest.approx(np.prod(TRIANGLES[name]) / 2, rel=1e-12)
        np.testing.assert_allclose(mesh.center_mass[:2], xy.mean(axis=0), atol=1e-12)  # not the frame's origin
        assert np.linalg.norm(xy.mean(axis=0)) > 0.004
    elif name in ELLIPSES:
        assert area == pytest.approx(np.pi * np.prod(ELLIPSES[name]), rel=5e-4)  # a 128-gon
    else:
        assert area == pytest.approx(1.5 * np.sqrt(3) * HEX_CIRCUMRADIUS ** 2, rel=1e-12)
    assert mesh.is_watertight and mesh.volume == pytest.approx(area * MITPUSH_THICKNESS, rel=1e-9)
    np.testing.assert_allclose(mesh.bounds[:, 2], [-MITPUSH_THICKNESS / 2, MITPUSH_THICKNESS / 2])


def test_outline_distance_signs_and_normals():
    square = shape_outline("rect1")  # 0.09 x 0.09
    d, n = outline_distance(square, np.array([[0.05, 0.0], [0.04, 0.0], [0.0, -0.0455]]))
    np.testing.assert_allclose(d, [0.005, -0.005, 0.0005], atol=1e-12)
    np.testing.assert_allclose(n, [[1, 0], [1, 0], [0, -1]], atol=1e-12)


def test_evaluate_scores_the_end_and_says_e_av_is_not_available(pushes, tmp_path, capsys):
    report = tmp_path / "r.json"
    trials = [pushes / "push_0000", pushes / "push_0001"]
    assert main(["evaluate", *map(str, trials), "--predictor", "static", "--json", str(report),
                 "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "E_av not available for 2 of 2 trials" in out and "n/a" in out
    r = json.loads(report.read_text())
    assert r["E_av"] is None and r["n_endpoint_only"] == 2 and r["E_f"] == pytest.approx(1.0)
    for row, path in zip(r["per_trial"], trials):
        _, T = load_trial(path).known_ground_truth()
        assert row["E_av"] is None and row["E_av_available"] is False
        assert row["final_position_error_m"] == pytest.approx(np.linalg.norm(T[1, :3, 3] - T[0, :3, 3]))


def test_evaluate_averages_e_av_over_the_trials_that_have_it(pushes, tmp_path):
    sample = Path(__file__).parents[1] / "recordings" / "sample" / "trial_0000"
    report = tmp_path / "r.json"
    assert main(["evaluate", str(sample), str(pushes / "push_0000"), "--predictor", "static", "--json",
                 str(report), "--quiet", "--jobs", "1"]) == 0
    r = json.loads(report.read_text())
    assert r["n_trials"] == 2 and r["n_endpoint_only"] == 1 and r["E_av"] == pytest.approx(1.0)
    assert [row["E_av_available"] for row in r["per_trial"]] == [True, False]


def assert_bad(capsys, parent: Path, out: Path, match: str, *argv) -> None:
    before = sorted(parent.iterdir())
    assert run_cli(*argv, "--out", out) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pushtrack import: error: ") and match in err, err
    assert not out.exists() and sorted(parent.iterdir()) == before  # nothing half-written


@functools.lru_cache(maxsize=1)
def _log_data() -> dict:
    return {k: v for k, v in scipy.io.loadmat(LOG).items() if not k.startswith("__")}


def _resaved(tmp_path: Path, name: str, change) -> Path:
    data = copy.deepcopy(_log_data())
    change(data)
    path = tmp_path / name
    scipy.io.savemat(path, data)
    return path


def test_not_a_mat_file(tmp_path, capsys):
    (tmp_path / "log.mat").write_text("not matlab\n")
    assert_bad(capsys, tmp_path, tmp_path / "set", "log.mat: not a MATLAB .mat file", tmp_path / "log.mat")
    assert_bad(capsys, tmp_path, tmp_path / "set", "missing.mat: no such file", tmp_path / "missing.mat")


def test_missing_key(tmp_path, capsys):
    path = _resaved(tmp_path, "nokey.mat", lambda d: d.pop("record_all"))
    assert_bad(capsys, tmp_path, tmp_path / "set", "nokey.mat: has no 'record_all'", path)


@pytest.mark.parametrize("key", ["record_ls_training", "shape_id", "surface_type", "vel"])
def test_other_missing_keys(tmp_path, capsys, key):
    path = _resaved(tmp_path, "nokey.mat", lambda d: d.pop(key))
    assert_bad(capsys, tmp_path, tmp_path / "set", f"nokey.mat: has no {key!r}", path)


def test_a_matlab_v73_file(tmp_path, capsys):
    # the 128-byte header of an HDF5-based (v7.3) .mat file: text, subsystem offset, version 0x0200, 'IM'
    (tmp_path / "v73.mat").write_bytes(b"MATLAB 7.3 MAT-file".ljust(116) + bytes(8) + b"\x00\x02IM" + bytes(512))
    assert_bad(capsys, tmp_path, tmp_path / "set", "v73.mat: a MATLAB v7.3 (HDF5) file", tmp_path / "v73.mat")


def _set_push(i: int, name: str, value) -> callable:
    def change(data: dict) -> None:
        data["record_all"][i, 0][name][0, 0] = value
    return change


def test_malformed_pushes(tmp_path, capsys):
    path = _resaved(tmp_path, "short.mat", _set_push(3, "final_tip_pt", np.array([[0.3]])))
    assert_bad(capsys, tmp_path, tmp_path / "set", "short.mat: record_all[3].final_tip_pt must be 2 finite numbers",
               path)
    still = lambda d: _set_push(7, "final_tip_pt", d["record_all"][7, 0]["init_tip_pt"][0, 0])(d)  # noqa: E731
    path = _resaved(tmp_path, "still.mat", still)
    assert_bad(capsys, tmp_path, tmp_path / "set", "still.mat: record_all[7]: the probe does not move", path)


def test_unknown_shape(tmp_path, capsys):
    path = _resaved(tmp_path, "shape.mat", lambda d: d.update(shape_id="octagon"))
    assert_bad(capsys, tmp_path, tmp_path / "set", "shape.mat: shape_id 'octagon' has no built-in outline", path)


def test_bad_rate(tmp_path, capsys):
    assert_bad(capsys, tmp_path, tmp_path / "set", "--rate: must be a positive number of Hz", LOG, "--rate", "0")


def test_bad_ground_truth_steps(pushes, tmp_path):
    import shutil

    trial = tmp_path / "t"
    shutil.copytree(pushes / "push_0000", trial)
    meta = json.loads((trial / "meta.json").read_text())
    meta["ground_truth_steps"] = [1, meta["steps"]]
    (trial / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(BadInput, match="ground_truth_steps must start at 0"):
        load_trial(trial)
