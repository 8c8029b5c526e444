"""pushtrack import: MIT push dataset (.json, .h5) and Omnipush (.h5) logs into trials."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from predictors.errors import BadInput
from predictors.geometry import inside_mesh
from predictors.datasets import HEX_CIRCUMRADIUS, MITPUSH_THICKNESS, read_planar_push, shape_mesh
from predictors.se3 import invert_transform, transform_points, turn_about_vertical
from predictors.formats.trial import load_trial
from pushtrack.cli import main

# one real push of the MIT push dataset, the plywood hexagon (docs/import.md)
SAMPLE = Path(__file__).parent / "data" / "mit-push-plywood-hex-sample.json"
PROBE_RADIUS = 0.004745
FLAT_DISTANCE = HEX_CIRCUMRADIUS * np.cos(np.pi / 6) + PROBE_RADIUS  # 0.0524 + 0.004745 = 0.0571


def run_cli(*argv: str) -> int:
    return main(["import", *map(str, argv)])


@pytest.fixture(scope="module")
def hex_trial(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("imp") / "hex"
    assert run_cli("mitpush", SAMPLE, "--shape", "hex", "--out", out) == 0
    return out


def test_sample_becomes_a_trial_on_the_table(hex_trial):
    trial = load_trial(hex_trial)
    raw = json.loads(SAMPLE.read_text())
    o, p = np.array(raw["object_pose"]), np.array(raw["tip_pose"])
    start, end = max(o[0, 0], p[0, 0]), min(o[-1, 0], p[-1, 0])
    assert trial.meta["world"] == "imported" and trial.video is None and trial.camera is None
    assert trial.dt == pytest.approx(1 / 15)
    assert trial.steps == int(np.floor((end - start) * 15))  # cut to the overlap: 0.814 s -> 12 steps
    assert trial.t[0] == 0 and trial.t[-1] <= end - start
    assert trial.finger.shape == "cylinder" and trial.finger.radius == PROBE_RADIUS
    T_obj = trial.ground_truth()
    np.testing.assert_allclose(T_obj[:, 2, 3], MITPUSH_THICKNESS / 2)
    np.testing.assert_allclose(trial.T_world_finger[:, 2, 3], MITPUSH_THICKNESS / 2)  # the object's mid-height
    np.testing.assert_allclose(T_obj[:, 2, 2], 1.0, atol=1e-12)  # yaw only, about z
    # each pose is the log interpolated at its time (positions linearly, yaw along the short arc)
    t_log = start + trial.t
    np.testing.assert_allclose(T_obj[:, 0, 3], np.interp(t_log, o[:, 0], o[:, 1]), atol=1e-8)
    np.testing.assert_allclose(trial.T_world_finger[:, 1, 3], np.interp(t_log, p[:, 0], p[:, 2]), atol=1e-8)
    yaw = np.interp(t_log, o[:, 0], np.unwrap(o[:, 3]))
    np.testing.assert_allclose(np.angle(np.exp(1j * (turn_about_vertical(T_obj[..., :3, :3]) - yaw))), 0, atol=1e-6)
    assert trial.T_world_object_initial == pytest.approx(T_obj[0])


def probe_in_object_frame(trial_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """The probe's axis in the object's frame, array (T+1, 3), and |F| of the log at each step (T+1,)."""
    trial = load_trial(trial_dir)
    p = transform_points(invert_transform(trial.ground_truth()), trial.T_world_finger[:, None, :3, 3])[:, 0]
    w = read_planar_push(SAMPLE).ft_wrench
    t_log = trial.meta["source"]["t0_epoch_s"] + trial.t
    force = np.hypot(np.interp(t_log, w[:, 0], w[:, 1]), np.interp(t_log, w[:, 0], w[:, 2]))
    return p, force


def test_probe_stays_on_the_hexagon_boundary(hex_trial):
    p, force = probe_in_object_frame(hex_trial)
    mesh = load_trial(hex_trial).mesh
    _, distance, _ = trimesh.proximity.closest_point(mesh, p)
    gap = np.where(inside_mesh(mesh, p), -distance, distance) - PROBE_RADIUS
    # the probe's surface is within 1 mm of the hexagon's at every step: the mesh, its orientation and the
    # resampled poses agree with each other (a wrong yaw or a 30-degree-rotated hexagon is off by >= 8 mm)
    assert np.all(np.abs(gap) < 0.001)
    in_contact = force > 0.5  # N; the sensor reads < 0.1 N before the push
    assert in_contact.sum() >= 4
    # while pushing, the probe's centre is 0.057 m from the object's centre along the normal of the face it
    # touches; straight-line centre distance equals that only once the contact is mid-face (see docs/import.md)
    normals = np.array([[np.cos(a), np.sin(a)] for a in np.pi / 6 + np.arange(6) * np.pi / 3])
    along_normal = (p[:, :2] @ normals.T).max(axis=1)
    np.testing.assert_allclose(along_normal[in_contact], 0.057, atol=0.002)
    # measured (docs/import.md, the contact check): at steps 0-3 the probe presses the face near its corner, centre
    # distance 0.0646 m (no force) and 0.0627 m (7 N); from step 4 on the contact is mid-face
    centre = np.linalg.norm(p[:, :2], axis=1)
    late = in_contact & (np.arange(len(p)) >= 4)
    np.testing.assert_allclose(centre[late], 0.057, atol=0.002)


def test_h5_gives_the_same_trial_as_json(hex_trial, tmp_path):
    raw = json.loads(SAMPLE.read_text())
    h5 = tmp_path / "push.h5"
    with h5py.File(h5, "w") as f:
        for key, rows in raw.items():
            f[key] = np.array(rows)
    assert run_cli("mitpush", h5, "--shape", "hex", "--out", tmp_path / "t") == 0
    for name in ("finger.txt", "object.txt"):
        assert (tmp_path / "t" / name).read_text() == (hex_trial / name).read_text()


def test_rate_sets_the_length(tmp_path):
    assert run_cli("mitpush", SAMPLE, "--shape", "rect1", "--out", tmp_path / "t", "--rate", "50") == 0
    trial = load_trial(tmp_path / "t")
    assert trial.steps == 40 and len(trial.ground_truth()) == 41  # 0.814 s at 50 Hz
    assert trial.meta["object"]["name"] == "rect1"


@pytest.mark.parametrize("name, volume", [
    ("rect1", 0.09 * 0.09 * 0.0127), ("rect2", 0.08991 * 0.11258 * 0.0127), ("rect3", 0.13501 * 0.08994 * 0.0127),
    ("hex", 1.5 * np.sqrt(3) * 0.0605 ** 2 * 0.0127)])
def test_builtin_shapes_are_watertight_prisms(name, volume):
    mesh = shape_mesh(name)
    assert mesh.is_watertight and mesh.volume == pytest.approx(volume, rel=1e-9)
    np.testing.assert_allclose(mesh.bounds[:, 2], [-0.00635, 0.00635])
    np.testing.assert_allclose(mesh.centroid, 0, atol=1e-12)


def omnipush_file(path: Path, *, t_object: np.ndarray, t_tip: np.ndarray) -> None:
    """A small Omnipush-style h5: object moves at 0.1 m/s in x and turns at 0.5 rad/s; the tip follows."""
    with h5py.File(path, "w") as f:
        f["object_pose"] = np.column_stack([t_object, 0.3 + 0.1 * (t_object - 100), 0.02 + 0 * t_object,
                                            np.angle(np.exp(1j * (3.0 + 0.5 * (t_object - 100))))])
        f["tip_pose"] = np.column_stack([t_tip, 0.2 + 0.1 * (t_tip - 100), 0.02 + 0 * t_tip, 0 * t_tip])


def test_omnipush_h5_cut_to_overlap_and_rested_on_the_table(tmp_path):
    rng = np.random.default_rng(8)
    t_object = 100 + np.sort(rng.uniform(0.0, 1.5, 300))  # irregular, ~200 Hz, from 100.0 s
    t_tip = 100.2 + np.arange(0, 1.8, 0.004)               # 250 Hz, from 100.2 s
    omnipush_file(tmp_path / "push.h5", t_object=t_object, t_tip=t_tip)
    # a mesh whose frame is at its bottom: it must rest on z = 0, the probe at its mid-height
    mesh = trimesh.creation.box(extents=(0.08, 0.06, 0.04))
    mesh.apply_translation([0, 0, 0.02])
    mesh.export(tmp_path / "obj.obj")
    assert run_cli("omnipush", tmp_path / "push.h5", "--mesh", tmp_path / "obj.obj", "--out", tmp_path / "t") == 0
    trial = load_trial(tmp_path / "t")
    start, end = 100.2, t_object[-1]
    assert trial.meta["source"]["dataset"] == "omnipush" and trial.meta["world"] == "imported"
    assert trial.meta["source"]["t0_epoch_s"] == pytest.approx(start)
    assert trial.steps == int(np.floor((end - start) * 15))
    t = start + trial.t
    T_obj = trial.ground_truth()
    # linear motion is reproduced exactly by linear interpolation and by slerp of a constant turn rate
    np.testing.assert_allclose(T_obj[:, 0, 3], 0.3 + 0.1 * (t - 100), atol=1e-9)
    np.testing.assert_allclose(np.exp(1j * turn_about_vertical(T_obj[..., :3, :3])),
                               np.exp(1j * (3.0 + 0.5 * (t - 100))), atol=1e-6)
    np.testing.assert_allclose(T_obj[:, 2, 3], 0.0, atol=1e-12)
    np.testing.assert_allclose(trial.T_world_finger[:, 0, 3], 0.2 + 0.1 * (t - 100), atol=1e-9)
    np.testing.assert_allclose(trial.T_world_finger[:, 2, 3], 0.02)
    assert trial.finger.length == pytest.approx(0.04)


def test_slerp_takes_the_short_way_across_pi(tmp_path):
    # yaw logged as wrapped angles jumping from +3.1 to -3.1: the object turns 0.083 rad, not 6.2
    t = 50 + np.linspace(0, 1, 11)
    with h5py.File(tmp_path / "p.h5", "w") as f:
        f["object_pose"] = np.column_stack([t, 0 * t, 0 * t, np.angle(np.exp(1j * (3.1 + 0.083 * (t - 50))))])
        f["tip_pose"] = np.column_stack([t, 0 * t - 0.1, 0 * t, 0 * t])
    shape = trimesh.creation.box(extents=(0.05, 0.05, 0.02))
    shape.export(tmp_path / "m.obj")
    assert run_cli("omnipush", tmp_path / "p.h5", "--mesh", tmp_path / "m.obj", "--out", tmp_path / "t") == 0
    R = Rotation.from_matrix(load_trial(tmp_path / "t").ground_truth()[:, :3, :3])
    step = (R[:-1].inv() * R[1:]).magnitude()
    np.testing.assert_allclose(step, 0.083 / 15, rtol=1e-6)


def assert_bad(capsys, parent: Path, out: Path, match: str, *argv) -> None:
    before = sorted(parent.iterdir())
    assert run_cli(*argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pushtrack import: error: ")
    assert match in err, err
    assert not out.exists() and sorted(parent.iterdir()) == before  # nothing half-written, no temp left


def test_json_without_object_pose(tmp_path, capsys):
    raw = json.loads(SAMPLE.read_text())
    del raw["object_pose"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(raw))
    assert_bad(capsys, tmp_path, tmp_path / "t", "bad.json: has no 'object_pose'",
               "mitpush", bad, "--shape", "hex", "--out", tmp_path / "t")


def test_logs_that_do_not_overlap(tmp_path, capsys):
    omnipush_file(tmp_path / "p.h5", t_object=100 + np.linspace(0, 1, 50), t_tip=102 + np.linspace(0, 1, 50))
    shape_mesh("rect1").export(tmp_path / "m.obj")
    assert_bad(capsys, tmp_path, tmp_path / "t", "do not overlap in time",
               "omnipush", tmp_path / "p.h5", "--mesh", tmp_path / "m.obj", "--out", tmp_path / "t")


def test_unknown_and_mesh_only_shapes(tmp_path, capsys):
    assert_bad(capsys, tmp_path, tmp_path / "t", "--shape: unknown shape 'octagon'",
               "mitpush", SAMPLE, "--shape", "octagon", "--out", tmp_path / "t")
    assert_bad(capsys, tmp_path, tmp_path / "t", "--shape: 'butter' has no built-in mesh; give its outline as a mesh",
               "mitpush", SAMPLE, "--shape", "butter", "--out", tmp_path / "t")


@pytest.mark.parametrize("option, value, setting, match", [
    ("--mass", "-1", "mass", "must be a positive number of kg"),
    ("--probe-radius", "0", "probe_radius", "must be a positive number of metres"),
    ("--rate", "0", "rate", "must be a positive number of Hz")])
def test_the_library_names_settings_and_the_command_line_its_flags(tmp_path, capsys, option, value, setting, match):
    from predictors.datasets import import_push, mesh_for

    assert_bad(capsys, tmp_path, tmp_path / "t", f"{option}: {match}",
               "mitpush", SAMPLE, "--shape", "hex", "--out", tmp_path / "t", option, value)
    options = {"rate": 15.0, "probe_radius": PROBE_RADIUS, "mass": None, setting: float(value)}
    with pytest.raises(BadInput, match=match) as caught:
        import_push(read_planar_push(SAMPLE), shape_mesh("hex"), tmp_path / "t", dataset="mitpush",
                    object_name="hex", source=SAMPLE, **options)
    assert caught.value.where == setting
    with pytest.raises(BadInput, match="exactly one of a built-in shape and a mesh") as caught:
        mesh_for("hex", tmp_path / "m.obj")
    assert caught.value.where == "shape"


def test_failed_import_keeps_the_old_trial(hex_trial, tmp_path, capsys):
    out = tmp_path / "t"
    shutil.copytree(hex_trial, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert run_cli("mitpush", tmp_path / "missing.json", "--shape", "hex", "--out", out) == 2
    assert "missing.json: no such file" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("rows, match", [
    ([[1, 2, 3]], "4 columns"), ([[0, 0, 0, 0], [0, 1, 1, 1]], "at least 2 rows with distinct time stamps"),
    ([[0, 0, 0, 0], [1, float("nan"), 0, 0]], "NaN"), ("abc", "not a table of numbers")])
def test_malformed_tables(tmp_path, capsys, rows, match):
    raw = json.loads(SAMPLE.read_text())
    raw["tip_pose"] = rows
    (tmp_path / "b.json").write_text(json.dumps(raw))
    assert_bad(capsys, tmp_path, tmp_path / "t", match, "mitpush", tmp_path / "b.json", "--shape", "hex",
               "--out", tmp_path / "t")


@pytest.mark.parametrize("rate, steps", [(15, 12), (50, 40)])
def test_predict_and_evaluate_run_on_imported_trials(tmp_path, capsys, rate, steps):
    out = tmp_path / "t"
    assert run_cli("mitpush", SAMPLE, "--shape", "hex", "--out", out, "--rate", rate) == 0
    assert main(["predict", str(out), "--predictor", "physics", "--particles", "64", "--out",
                 str(tmp_path / "p.txt")]) == 0
    from predictors.formats.tum import read_tum

    t, T = read_tum(tmp_path / "p.txt")
    assert len(T) == steps + 1 and t == pytest.approx(np.arange(steps + 1) / rate)
    np.testing.assert_allclose(T[0], load_trial(out).T_world_object_initial, atol=1e-8)
    assert main(["evaluate", str(out), "--predictor", "physics", "--particles", "64", "--json",
                 str(tmp_path / "r.json"), "--jobs", "1"]) == 0
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["n_trials"] == 1 and report["n_scored"] == 1  # the hexagon moves 42 mm: it is scored
    assert np.isfinite(report["E_av"]) and np.isfinite(report["E_f"])


@pytest.mark.parametrize("rate, match", [("0", "--rate: must be a positive number of Hz"),
                                         ("1", "overlap for 0.8141 s, less than one step at 1 Hz")])
def test_bad_rate(tmp_path, capsys, rate, match):
    assert_bad(capsys, tmp_path, tmp_path / "t", match,
               "mitpush", SAMPLE, "--shape", "hex", "--out", tmp_path / "t", "--rate", rate)


def test_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert run_cli("mitpush", SAMPLE, "--shape", "hex", "--out", blocker / "t") == 2
    assert "cannot write there" in capsys.readouterr().err
