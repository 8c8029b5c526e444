"""The push world: complete trials, pushes that push, a calibrated camera, distinct worlds, bad input."""

import filecmp

import cv2
import numpy as np
import pytest
import trimesh

from predictors.se3 import tilt_angle, transform_points
from predictors.formats.trial import load_trial, trial_dirs
from sim import katana
from sim.objects import load_object
from sim.push import sample_push
from sim.record import record_set, simulate_push
from sim.scene import PushScene
from sim.worlds import load_world
from tests.conftest import run_cli
from tracker.observation.silhouette import SilhouetteRenderer


def _read_frames(path):
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames


def test_record_cli_writes_complete_trials(tmp_path):
    out = tmp_path / "x"
    result = run_cli("record", str(out), "--object", "box", "--world", "real", "--trials", "2", "--seed", "1")
    assert result.returncode == 0, result.stderr
    trials = trial_dirs(out)
    assert [t.name for t in trials] == ["trial_0000", "trial_0001"]
    for d in trials:
        for name in ("meta.json", "finger.txt", "object.txt", "joints.txt", "object.obj", "video.mp4"):
            assert (d / name).is_file(), name
        for name in ("finger.txt", "object.txt", "joints.txt"):
            lines = [l for l in (d / name).read_text().splitlines() if l and not l.startswith("#")]
            assert len(lines) == 151
        frames = _read_frames(d / "video.mp4")
        assert len(frames) == 151 and frames[0].shape == (240, 320, 3)
        trial = load_trial(d)
        assert trial.camera.width == 320 and trial.camera.height == 240
        assert trial.dt == pytest.approx(1 / 15) and trial.steps == 150
        assert np.all(trial.joints >= katana.LOWER - 1e-3) and np.all(trial.joints <= katana.UPPER + 1e-3)
    assert not list(out.glob(".*"))  # no temporary directories left behind


def test_recorded_finger_is_read_back_not_the_plan(box_video_set):
    trial = load_trial(trial_dirs(box_video_set)[0])
    push = trial.meta["push"]
    start, end = np.array(push["start"]), np.array(push["end"])
    direction = (end - start) / np.linalg.norm(end - start)
    tip = trial.T_world_finger[:, :3, 3]
    off_line = np.linalg.norm(np.cross(tip - start, direction), axis=1)
    # the simulated tip follows the straight plan to within millimetres, but is not the plan itself
    assert off_line.max() < 0.005 and off_line.max() > 0.0
    np.testing.assert_allclose(katana.tip_from_joints(trial.joints)[:, :3, 3], tip, atol=0.005)


def test_recorded_object_pose_is_the_mesh_frame(box_video_set):
    # the real box's centre of mass is 13.6 mm below its centre: the recorded frame must still be the centre
    trial = load_trial(trial_dirs(box_video_set)[0])
    lowest = transform_points(trial.T_world_object_initial, trial.mesh.vertices)[:, 2].min()
    assert abs(lowest) < 0.002
    assert trial.T_world_object_initial[2, 3] == pytest.approx(0.025, abs=0.002)


def test_pushes_push(tmp_path):
    box = record_set(tmp_path / "box", load_object("box"), load_world("real"), _cfg(), trials=20, seed=11, video=False)
    moved = [np.linalg.norm(np.diff(load_trial(d).ground_truth()[[0, -1], :3, 3], axis=0)) for d in box]
    assert sum(m > 0.02 for m in moved) >= 15
    tall = record_set(tmp_path / "tall", load_object("tallbox"), load_world("real"), _cfg(), trials=20, seed=11,
                      video=False)
    toppled = [np.degrees(tilt_angle(load_trial(d).ground_truth())).max() > 45 for d in tall]
    assert 0 < sum(toppled) < 20  # some topple, not all: the height of the push matters


def _cfg():
    from sim.scene import load_scene_config

    return load_scene_config()


@pytest.mark.parametrize("name", ["box", "polyflap"])
def test_camera_projection_matches_the_rendered_object(name):
    """The mesh through K and T_world_camera covers the object's pixels in pybullet's own segmentation."""
    obj, cfg = load_object(name), _cfg()
    ious = []
    with PushScene(load_world("real"), obj, cfg) as scene:
        renderer = SilhouetteRenderer(obj.mesh, scene.camera, erosions=1)  # the tracker's (observation.erosions)

        def check(k, s):
            if k % 15:
                return
            _, seg = s.render(segmentation=True)
            projected = renderer.render(s.object_pose()).astype(bool)
            if projected.sum() < 50 or (projected & ((seg == s.arm))).sum() > 0.01 * projected.sum():
                return  # too small, or occluded by the arm: no fair comparison
            visible = seg == s.body
            ious.append((projected & visible).sum() / (projected | visible).sum())

        rng = np.random.default_rng(4)
        for _ in range(3):
            plan = sample_push(rng, obj, cfg, scene.finger, base_xyz=np.zeros(3))
            simulate_push(scene, plan, video=False, on_sample=check)
    assert len(ious) >= 10
    assert min(ious) >= 0.8, ious


def test_worlds_differ_and_a_seed_repeats(tmp_path):
    cfg, obj = _cfg(), load_object("box")
    real = record_set(tmp_path / "real", obj, load_world("real"), cfg, trials=6, seed=3, video=False)
    virtual = record_set(tmp_path / "virtual", obj, load_world("virtual"), cfg, trials=6, seed=3, video=False)
    gaps = []
    for a, b in zip(real, virtual):
        ta, tb = load_trial(a), load_trial(b)
        np.testing.assert_allclose(ta.T_world_object_initial[:2, 3], tb.T_world_object_initial[:2, 3], atol=1e-3)
        gaps.append(np.linalg.norm(ta.ground_truth()[-1, :3, 3] - tb.ground_truth()[-1, :3, 3]))
    assert np.mean(gaps) > 0.01, gaps
    again = record_set(tmp_path / "again", obj, load_world("real"), cfg, trials=2, seed=3, video=False)
    for a, b in zip(real, again):
        names = sorted(p.name for p in a.iterdir())
        assert names == sorted(p.name for p in b.iterdir())
        match, mismatch, errors = filecmp.cmpfiles(a, b, names, shallow=False)
        assert not mismatch and not errors


def test_same_seed_same_video(tmp_path, box_video_set):
    again = record_set(tmp_path / "again", load_object("box"), load_world("real"), _cfg(), trials=1, seed=1)
    for name in ("video.mp4", "meta.json", "object.txt", "finger.txt"):
        assert filecmp.cmp(box_video_set / "trial_0000" / name, again[0] / name, shallow=False), name


def test_mesh_object_records(tmp_path):
    mesh = tmp_path / "puck.stl"
    trimesh.creation.cylinder(radius=0.04, height=0.03, sections=24).export(mesh)
    result = run_cli("record", str(tmp_path / "s"), "--object", str(mesh), "--mass", "0.2", "--trials", "1",
                     "--no-video")
    assert result.returncode == 0, result.stderr
    trial = load_trial(tmp_path / "s" / "trial_0000")
    assert trial.meta["object"]["name"] == "puck" and trial.camera is None and trial.video is None


def _bad_inputs(tmp_path):
    open_mesh = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) != 0)
    open_mesh.export(tmp_path / "open.obj")
    (tmp_path / "bad.yaml").write_text("name: [oops")
    (tmp_path / "afile").write_text("")
    return [
        (["--object", "teapot"], "unknown object"),
        (["--object", str(tmp_path / "gone.obj"), "--mass", "1"], "no such mesh file"),
        (["--object", str(tmp_path / "open.obj"), "--mass", "1"], "not watertight"),
        (["--object", "box", "--world", str(tmp_path / "bad.yaml")], "malformed YAML"),
        (["--object", "box", "--trials", "0"], "--trials"),
        (["--object", "box", "--mass", "-1"], "--mass: must be positive"),  # the library names the setting
        (["--object", "box", "--world", "mars"], "no such world profile"),
    ]


def test_bad_input_exits_2_with_one_line_and_no_trial(tmp_path):
    for args, match in _bad_inputs(tmp_path):
        out = tmp_path / "out"
        argv = ["record", str(out), *args]
        if "--trials" not in args:
            argv += ["--trials", "1"]
        result = run_cli(*argv, "--no-video")
        assert result.returncode == 2, (args, result.stderr)
        assert match in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert not out.exists() or not any(out.iterdir())
    unwritable = tmp_path / "afile" / "out"
    result = run_cli("record", str(unwritable), "--object", "box", "--trials", "1", "--no-video")
    assert result.returncode == 2 and "cannot write there" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_record_help():
    result = run_cli("record", "--help")
    assert result.returncode == 0 and "--no-video" in result.stdout
