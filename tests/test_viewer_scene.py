"""The viewer's scene, built and driven on a real viser server without a browser."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from tests._viewer_data import farthest_pushed_trial, free_port, shifted_prediction
from predictors.errors import BadInput
from predictors.se3 import transform_from_rotation_translation
from predictors.formats.particle_log import ParticleLog, read_particle_log, write_particle_log
from predictors.formats.samples import samples_path, write_samples
from predictors.formats.tum import read_tum, write_tum
from predictors.metrics import errors_and_ranges, metric_points
from pushtrack.viewer.scene import build_viewer_scene


@pytest.fixture(scope="module")
def trial(box_video_set) -> Path:
    """A real-world box trial with video and joints (conftest's session set)."""
    return farthest_pushed_trial(box_video_set)


@pytest.fixture(scope="module")
def files(trial, tmp_path_factory) -> dict[str, Path]:
    """A prediction, samples, a track and a particle log that fit the trial."""
    out = tmp_path_factory.mktemp("viewer-files")
    rng = np.random.default_rng(5)
    prediction = shifted_prediction(trial, out / "p.txt")
    t, T = read_tum(trial / "object.txt")
    track = T.copy()
    track[:, :3, 3] += rng.normal(0, 0.002, (len(T), 3))
    write_tum(out / "track.txt", t, track)
    samples = np.repeat(T[None], 7, axis=0)
    samples[:, :, 1, 3] += rng.normal(0, 0.01, (7, 1)) * np.linspace(0, 1, len(T))
    write_samples(samples_path(prediction), samples)
    particles = np.repeat(T[:, None], 40, axis=1)
    particles[:, :, :3, 3] += rng.normal(0, 0.004, (len(T), 40, 3))
    write_particle_log(out / "particles.npz", ParticleLog(particles, rng.dirichlet(np.ones(40), size=len(T)), t))
    return {"prediction": prediction, "track": out / "track.txt", "samples": samples_path(prediction),
            "particles": out / "particles.npz", "dir": out}


def test_viser_pose_reorders_quaternions_to_wxyz():
    from pushtrack.viewer.server import viser_pose

    a = 0.7
    T = transform_from_rotation_translation(
        np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]), np.array([1.0, 2.0, 3.0]))
    wxyz, p = viser_pose(np.stack([T, np.eye(4)]))
    np.testing.assert_allclose(wxyz, [[np.cos(a / 2), 0, 0, np.sin(a / 2)], [1, 0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(p[0], [1, 2, 3])


def test_viewer_E_t_of_a_rotation_about_the_origin():
    """The E_t the viewer plots (predictors.metrics) against a hand-computed case."""
    rng = np.random.default_rng(2)
    p = rng.uniform(-0.05, 0.05, (300, 3))
    angle = np.array([0.0, 0.1, 0.5])
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((3, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1
    T_estimate = transform_from_rotation_translation(R, np.zeros((3, 3)))
    T_truth = np.broadcast_to(np.eye(4), (3, 4, 4))
    expected = np.hypot(p[:, 0], p[:, 1]).mean() * 2 * np.sin(angle / 2)  # chord of each point's circle
    np.testing.assert_allclose(errors_and_ranges(T_estimate, T_truth, p)[0], expected, rtol=1e-12, atol=1e-15)


def test_scene_places_the_arm_and_measures_the_prediction(trial, files):
    scene = build_viewer_scene(trial, prediction=files["prediction"], samples=files["samples"],
                               track=files["track"], particles=files["particles"])
    n = scene.steps + 1
    assert [tr.name for tr in scene.trajectories] == ["ground truth", "prediction", "track"]
    # the numpy kinematics on joints.txt put the finger where pybullet recorded it
    np.testing.assert_allclose(scene.T_world_links["finger"][:, :3, 3], scene.T_world_finger[:, :3, 3], atol=1e-4)
    assert {s.link for s in scene.arm_shapes} == set(scene.T_world_links)
    # a pure drift along x: E_t is the drift itself
    np.testing.assert_allclose(scene.trajectory("prediction").error, np.linspace(0, 0.03, n), atol=1e-9)
    assert scene.trajectory("ground truth").error is None
    assert scene.sample_error.shape == (7, n) and scene.sample_error[:, 0].max() < 1e-12
    p_object_points = metric_points(scene.trial.mesh)
    truth = scene.trajectory("ground truth").T_world_object
    for sample, error in zip(scene.samples, scene.sample_error):  # the faster E_t is the metrics' E_t
        np.testing.assert_allclose(error, errors_and_ranges(sample, truth, p_object_points)[0], rtol=1e-9,
                                   atol=1e-15)
    assert scene.particles.dtype == np.float32 and scene.particles.shape == (n, 40, 3)
    log = read_particle_log(files["particles"])  # the viewer keeps every particle's origin and weight
    np.testing.assert_allclose(scene.particles, log.T_world_object[:, :, :3, 3], rtol=1e-6)
    np.testing.assert_array_equal(scene.particle_weights, log.weights)
    assert scene.frames.shape == (n, scene.camera.height, scene.camera.width, 3)


def test_bad_files_are_bad_input(trial, files, tmp_path):
    t, T = read_tum(files["prediction"])
    write_tum(tmp_path / "short.txt", t[:-1], T[:-1])
    with pytest.raises(BadInput, match=r"short.txt: has 150 poses but the trial has 151"):
        build_viewer_scene(trial, prediction=tmp_path / "short.txt", video=False)
    with pytest.raises(BadInput, match="no such trial directory"):
        build_viewer_scene(tmp_path / "nothing", video=False)
    np.savez(tmp_path / "s.npz", poses=np.zeros((3, 10, 4, 4)))
    with pytest.raises(BadInput, match=r"'poses' must have shape \(K, 151, 4, 4\) for this trial"):
        build_viewer_scene(trial, samples=tmp_path / "s.npz", video=False)
    # a particle log of another trial: as many frames, other time stamps; or fewer frames
    log = read_particle_log(files["particles"])
    write_particle_log(tmp_path / "other.npz", ParticleLog(log.T_world_object, log.weights, 2 * log.t))
    with pytest.raises(BadInput, match=r"other.npz: its time stamps 't' are not the trial's"):
        build_viewer_scene(trial, particles=tmp_path / "other.npz", video=False)
    write_particle_log(tmp_path / "short.npz", ParticleLog(log.T_world_object[:-1], log.weights[:-1], log.t[:-1]))
    with pytest.raises(BadInput, match=r"short.npz: has 150 frames but the trial has 151"):
        build_viewer_scene(trial, particles=tmp_path / "short.npz", video=False)
    np.savez(tmp_path / "positions.npz", positions=log.T_world_object[:, :, :3, 3])
    with pytest.raises(BadInput, match="a particle log needs the arrays T_world_object, weights, t"):
        build_viewer_scene(trial, particles=tmp_path / "positions.npz", video=False)
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object))
    (tmp_path / "o.npz").write_bytes((tmp_path / "o.npy").read_bytes())
    with pytest.raises(BadInput, match="not a readable .npz without pickles"):
        build_viewer_scene(trial, samples=tmp_path / "o.npz", video=False)


def test_timeline_moves_every_handle_on_a_real_server(trial, files):
    import viser

    from pushtrack.viewer.server import SceneViewer, viser_pose

    scene = build_viewer_scene(trial, prediction=files["prediction"], samples=files["samples"],
                               track=files["track"], particles=files["particles"])
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        viewer = SceneViewer(server, scene)
        assert set(viewer.toggles) == {"ground truth", "prediction", "track", "samples", "paths of the centres",
                                       "particles", "arm", "camera"}
        k = 100
        viewer.step_slider.value = k  # what dragging the slider does, from the server's side
        assert viewer.step == k
        for tr in scene.trajectories:
            wxyz, p = viser_pose(tr.T_world_object[k])
            np.testing.assert_allclose(viewer.objects[tr.name].position, p, atol=1e-6)
            np.testing.assert_allclose(viewer.objects[tr.name].wxyz, wxyz, atol=1e-6)
        np.testing.assert_allclose(viewer.links["link3"].position, scene.T_world_links["link3"][k, :3, 3], atol=1e-6)
        assert viewer.particles.points.dtype == np.float32
        np.testing.assert_array_equal(viewer.particles.points, scene.particles[k])
        np.testing.assert_array_equal(viewer.frustum.image, scene.frames[k])
        np.testing.assert_allclose(viewer.sample_ghosts.batched_positions, scene.samples[:, k, :3, 3], atol=1e-6)
        assert "step 100 of 150" in viewer.status.content
        viewer.toggles["prediction"].value = False
        assert not viewer.objects["prediction"].visible and viewer.objects["ground truth"].visible
        # play: one tick per step, wrapping round at the end
        viewer.step_slider.value = scene.steps
        viewer.advance()
        assert viewer.step == 0
    finally:
        server.stop()


def test_scene_without_joints_or_video_shows_the_finger_alone(trial, tmp_path):
    import shutil

    import viser

    from pushtrack.viewer.server import SceneViewer

    bare = tmp_path / "bare"
    shutil.copytree(trial, bare)
    (bare / "joints.txt").unlink()
    # a video with no ground truth beyond the initial pose
    lines = (bare / "object.txt").read_text().splitlines()
    (bare / "object.txt").write_text("\n".join([l for l in lines if l.startswith("#")] +
                                               [next(l for l in lines if not l.startswith("#"))]) + "\n")
    scene = build_viewer_scene(bare, video=False)
    assert scene.T_world_links == {} and scene.frames is None and scene.trajectories == []
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        viewer = SceneViewer(server, scene)
        viewer.step_slider.value = 30
        np.testing.assert_allclose(viewer.links["finger"].position, scene.T_world_finger[30, :3, 3], atol=1e-6)
    finally:
        server.stop()


def test_play_advances_the_timeline_until_stopped(trial):
    import threading

    import viser

    from pushtrack.viewer.server import SceneViewer

    scene = build_viewer_scene(trial, video=False)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    stop = threading.Event()
    try:
        viewer = SceneViewer(server, scene)
        viewer.speed.value = "4"
        thread = threading.Thread(target=viewer.play_loop, args=(stop,))
        thread.start()
        time.sleep(0.3)
        assert viewer.step == 0  # paused
        viewer.play.value = True
        deadline = time.monotonic() + 10
        while viewer.step < 5 and time.monotonic() < deadline:
            time.sleep(0.05)
        viewer.play.value = False
        assert viewer.step >= 5
        held = viewer.step
        time.sleep(0.3)
        assert viewer.step in (held, held + 1)  # at most the tick already under way
        stop.set()
        thread.join(timeout=5)
        assert not thread.is_alive()
        np.testing.assert_allclose(viewer.objects["ground truth"].position,
                                   scene.trajectory("ground truth").T_world_object[viewer.step, :3, 3], atol=1e-6)
    finally:
        stop.set()
        server.stop()
