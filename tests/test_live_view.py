"""Live views without a browser: what the filter and the predictors hand out per step, the scene a live track
fills (the one a finished file gives), pausing and Ctrl-C, and ``track --view`` / ``predict --view`` from outside
(127.0.0.1 only, a port in use, the same files as without ``--view``)."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from tests._viewer_data import SAMPLE_TRIAL, free_port
from tests.conftest import truncate_trial
from tests.test_view_cli import _listening_addresses
from predictors.formats.camera import write_camera
from predictors.formats.confidence import confidence_path
from predictors.formats.samples import read_samples, samples_path
from predictors.formats.trial import load_trial
from predictors.formats.tum import write_tum
from predictors.formats.video import read_video
from pushtrack.cli import main

STEPS, PARTICLES = 20, 15


@pytest.fixture(scope="module")
def trial(tmp_path_factory) -> Path:
    """The committed sample box trial, cut to 20 steps with its video."""
    return truncate_trial(SAMPLE_TRIAL, tmp_path_factory.mktemp("live") / "trial", STEPS, keep_video=True)


def _frames(trial):
    return read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width, height=trial.camera.height)


def _track(trial, rng, **options):
    from tracker.tracking import motion_model, track

    motion = motion_model("physics", trial.mesh, trial.finger, rng=rng, trial=trial)
    return track(_frames(trial), camera=trial.camera, mesh=trial.mesh, finger=trial.finger,
                 T_world_finger=trial.T_world_finger, T_world_object_initial=trial.T_world_object_initial,
                 color=np.asarray(trial.meta["object"]["color"]), motion=motion, n_particles=PARTICLES, rng=rng,
                 joints=trial.joints, base_xyz=trial.meta["arm"]["base_xyz"], **options)


def _reports(predictor, trial, samples: int):
    """The prediction, and the trajectory and samples rebuilt from its RolloutSteps (NaN where none came)."""
    n = trial.steps + 1
    T = np.full((n, 4, 4), np.nan)
    S = np.full((samples, n, 4, 4), np.nan)
    order = []

    def on_step(step) -> None:
        if step.T_world_object is not None:
            T[step.step] = step.T_world_object
            order.append(("most likely", step.step))
        if step.samples is not None:
            S[step.sample_index, step.step] = step.samples
            order.append(("samples", step.step))

    prediction = predictor.predict(trial, rng=np.random.default_rng(4), samples=samples, on_step=on_step)
    return prediction, T, S, order


@pytest.mark.parametrize("name", ["physics", "static", "engine"])
def test_predictors_report_every_step_of_their_rollout(trial, name):
    from pushtrack.registry import make_predictor

    trial = load_trial(trial)
    predictor = make_predictor(name)
    prediction, T, S, order = _reports(predictor, trial, samples=3)
    np.testing.assert_array_equal(T[1:], prediction.T_world_object[1:])
    np.testing.assert_array_equal(S[:, 1:], prediction.samples[:, 1:])
    # the most likely trajectory first, step by step, then the samples, step by step
    assert order == [("most likely", k) for k in range(1, STEPS + 1)] + [("samples", k) for k in range(1, STEPS + 1)]
    if name == "physics":  # watching draws nothing from the generator
        plain = predictor.predict(trial, rng=np.random.default_rng(4), samples=3)
        np.testing.assert_array_equal(plain.T_world_object, prediction.T_world_object)
        np.testing.assert_array_equal(plain.samples, prediction.samples)


def test_live_track_fills_the_scene_a_finished_file_gives(trial, tmp_path, monkeypatch):
    """A live track's scene, filled frame by frame, is the scene ``pushtrack view`` builds from the files the
    track wrote; during the run the viewer shows each frame as it comes (redrawn at every frame here: the
    default redraws at most ten times a second, next test)."""
    from pushtrack.viewer import live as live_module

    monkeypatch.setattr(live_module, "DRAW_INTERVAL", 0.0)
    from predictors.formats.confidence import Confidence, write_confidence
    from predictors.formats.particle_log import ParticleLog, write_particle_log
    from pushtrack.commands.track import open_loop_physics
    from pushtrack.viewer.live import LiveView
    from pushtrack.viewer.scene import SEGMENT_HIDDEN, SEGMENT_OBJECT, build_viewer_scene, live_track_scene
    from pushtrack.viewer.server import viser_pose

    trial = load_trial(trial)
    frames = _frames(trial)
    scene = live_track_scene(trial, camera=trial.camera, frames=frames, n_particles=PARTICLES)
    shown, steps = [], []
    with LiveView(scene, command="track", port=free_port(), quiet=True) as live:
        live.begin("open-loop prediction")
        T_open = open_loop_physics(trial, 0, on_step=live.on_rollout_step)
        live.begin("tracking")

        def on_step(step) -> None:
            # what the filter hands out (its own arrays: copies) ...
            steps.append((step.k, step.T_world_object.copy(), step.T_world_particles.copy(), step.weights.copy(),
                          step.ess, step.confidence, step.informative, step.spread, step.object_mask.copy(),
                          step.unknown.copy()))
            live.on_track_step(step)
            viewer = live.viewer  # ... and the step on the page is the filter's
            shown.append((viewer.step, viewer.step_slider.value, np.array(viewer.objects["track"].position),
                          step.T_world_object[:3, 3].copy(), np.array(viewer.particles.points)))

        result = _track(trial, np.random.default_rng(5), log_particles=True, on_step=on_step)
        assert live.viewer.step_slider.disabled and live.viewer.play.disabled  # the run holds the timeline
        live.finish("done")
        assert not live.viewer.step_slider.disabled and not live.viewer.play.disabled
        assert not live.pause.visible

    # the filter hands out each frame as it is done, equal to what its Track holds in the end
    assert [s[0] for s in steps] == list(range(1, STEPS + 1))
    for k, T, particles, weights, ess, confidence, informative, spread, mask, hidden in steps:
        np.testing.assert_array_equal(T, result.T_world_object[k])
        np.testing.assert_array_equal(particles, result.particles[k])
        np.testing.assert_array_equal(weights, result.weights[k])
        assert (ess, confidence, informative, spread) == (result.ess[k], result.confidence()[k],
                                                          result.informative[k], result.spread[k])
        assert mask.shape == hidden.shape == (trial.camera.height, trial.camera.width) and not (mask & hidden).any()
    assert sum(s[8].sum() > 100 for s in steps) == STEPS, "the box is in every frame of the sample's start"
    for k, (step, slider, position, estimate, points) in enumerate(shown, start=1):
        assert step == slider == k
        np.testing.assert_allclose(position, estimate, atol=1e-6)
        np.testing.assert_allclose(points, result.particles[k, :, :3, 3], atol=1e-6)
    assert live.frames_shown == 2 * STEPS

    write_tum(tmp_path / "p.txt", trial.t, T_open)
    write_tum(tmp_path / "tr.txt", trial.t, result.T_world_object)
    write_confidence(confidence_path(tmp_path / "tr.txt"),
                     Confidence(trial.t, result.ess, result.informative, result.best_iou, result.spread,
                                result.confidence()))
    write_particle_log(tmp_path / "log.npz", ParticleLog(result.particles, result.weights, trial.t))
    files = build_viewer_scene(trial, prediction=tmp_path / "p.txt", track=tmp_path / "tr.txt",
                               particles=tmp_path / "log.npz")
    assert [tr.name for tr in scene.trajectories] == [tr.name for tr in files.trajectories] == \
        ["ground truth", "prediction", "track"]
    for live_tr, file_tr in zip(scene.trajectories, files.trajectories):
        np.testing.assert_allclose(live_tr.T_world_object, file_tr.T_world_object, atol=1e-6)  # TUM's digits
        if file_tr.error is not None:
            np.testing.assert_allclose(live_tr.error, file_tr.error, atol=1e-6)
    np.testing.assert_allclose(scene.particles, files.particles, atol=1e-6)
    np.testing.assert_allclose(scene.particle_weights[1:], files.particle_weights[1:], rtol=1e-12)
    np.testing.assert_allclose(scene.ess[1:], files.ess[1:], atol=0.005)  # the table's 2 decimals
    np.testing.assert_allclose(scene.confidence[1:], files.confidence[1:], atol=5e-5)
    np.testing.assert_array_equal(scene.frames, files.frames)
    # the segmentation kept per frame: the object's pixels, the arm's, never both
    assert all((scene.segmentation[k] == SEGMENT_OBJECT).sum() > 100 for k in range(1, STEPS + 1))
    assert all((scene.segmentation[k] == SEGMENT_HIDDEN).sum() > 100 for k in range(1, STEPS + 1))
    assert not scene.segmentation[0].any()  # no observation at the initial pose
    wxyz, _ = viser_pose(result.T_world_object[STEPS])
    np.testing.assert_allclose(live.viewer.objects["track"].wxyz, wxyz, atol=1e-6)


def test_live_prediction_fills_the_prediction_and_its_samples(trial):
    from pushtrack.registry import make_predictor
    from pushtrack.viewer.live import LiveView
    from pushtrack.viewer.scene import errors_of_samples, live_prediction_scene

    trial = load_trial(trial)
    scene = live_prediction_scene(trial, samples=4)
    ghosts = []
    with LiveView(scene, command="predict", unit="step", port=free_port(), quiet=True) as live:
        def on_step(step) -> None:
            live.on_rollout_step(step)
            ghosts.append(np.array(live.viewer.sample_ghosts.batched_scales))

        prediction = make_predictor("physics").predict(trial, rng=np.random.default_rng(6), samples=4,
                                                       on_step=on_step)
        live.finish("done")
    np.testing.assert_array_equal(scene.trajectory("prediction").T_world_object, prediction.T_world_object)
    np.testing.assert_array_equal(scene.samples, prediction.samples)
    np.testing.assert_allclose(scene.sample_error, errors_of_samples(prediction.samples, scene.truth,
                                                                      scene.p_object_points), rtol=1e-12)
    # the ghosts have no size until their samples are drawn: during the first pass, then all of them
    assert all(not g.any() for g in ghosts[:STEPS]) and all(g.all() for g in ghosts[STEPS:])


def test_the_page_is_redrawn_at_most_every_draw_interval_and_always_at_the_end(trial):
    from predictors.predictor import StaticPredictor
    from pushtrack.viewer.live import DRAW_INTERVAL, LiveView
    from pushtrack.viewer.scene import live_prediction_scene

    trial = load_trial(trial)
    with LiveView(live_prediction_scene(trial), command="predict", unit="step", port=free_port(),
                  quiet=True) as live:
        drawn, show_live = [], live.viewer.show_live

        def counted(k: int, **kwargs) -> None:
            drawn.append((time.monotonic(), k))
            show_live(k, **kwargs)

        live.viewer.show_live = counted
        live.begin("prediction")
        StaticPredictor().predict(trial, rng=np.random.default_rng(0), on_step=live.on_rollout_step)
    steps = [k for _, k in drawn]
    assert live.frames_shown == trial.steps and steps[-1] == trial.steps  # every step handed over, the last drawn
    assert len(steps) < trial.steps, "a static rollout takes far less than DRAW_INTERVAL a step"
    gaps = np.diff([t for t, _ in drawn[:-1]])
    assert (gaps >= DRAW_INTERVAL).all()


def test_pause_holds_the_run_between_steps_and_ctrl_c_stops_it(trial):
    from predictors.predictor import StaticPredictor
    from pushtrack.viewer.live import LiveView
    from pushtrack.viewer.scene import live_prediction_scene

    trial = load_trial(trial)
    with LiveView(live_prediction_scene(trial), command="predict", unit="step", port=free_port(), quiet=True,
                  paused=True) as live:  # --paused: nothing runs before the page's resume
        outcome = []

        def on_step(step) -> None:
            if step.step == 5:
                live.set_paused(True)  # as the page's button does, mid-run
            live.on_rollout_step(step)

        def run() -> None:
            try:
                live.begin("prediction")
                StaticPredictor().predict(trial, rng=np.random.default_rng(0), on_step=on_step)
                outcome.append("finished")
            except KeyboardInterrupt:
                outcome.append("stopped")

        assert live.pause.label == "resume"
        thread = threading.Thread(target=run)
        thread.start()
        time.sleep(1.0)
        assert live.frames_shown == 0 and thread.is_alive(), "the run started while paused"
        assert "paused" in live.live_status.content and "step 0 of 20" in live.live_status.content
        live.set_paused(False)
        deadline = time.monotonic() + 30
        while live.frames_shown < 5 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        assert live.frames_shown == 5 and thread.is_alive(), "the run went on while paused"
        assert "paused" in live.live_status.content and "step 5 of 20" in live.live_status.content
        assert live.viewer.step == 5, "a paused run's page shows the step it holds at"
        live.stop.set()  # Ctrl-C while paused stops the run at once
        thread.join(timeout=10)
        assert outcome == ["stopped"]


@pytest.mark.parametrize("command", ["track", "predict", "view"])
def test_a_port_in_use_is_exit_2_with_one_line(trial, tmp_path, capsys, command):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        args = {"track": ["track", str(trial), "--particles", "5", "--out", str(tmp_path / "tr.txt"), "--view"],
                "predict": ["predict", str(trial), "--predictor", "static", "--out", str(tmp_path / "p.txt"),
                            "--view"],
                "view": ["view", str(trial)]}[command]
        assert main([*args, "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"pushtrack {command}: error: --port: {port} is in use on 127.0.0.1; give another with --port"]
    assert not (tmp_path / "tr.txt").exists() and not (tmp_path / "p.txt").exists()


def _serve_in_process(args: list[str], *, port: int, written: Path, look=None) -> tuple[int, dict]:
    """Run ``pushtrack ARGS`` (with ``--view``) in this process, as the command line does, and press Ctrl-C
    (SIGINT) once ``written`` exists and ``look`` (called on another thread) has looked at the finished page.

    Returns:
        The exit status, and what was seen: ``"addresses"`` (where the port listened while the run went on),
        ``"look"`` (what ``look`` returned), ``"returned early"`` (the command ended before Ctrl-C).
    """
    seen, returned = {}, threading.Event()

    def watch() -> None:
        deadline = time.monotonic() + 240
        while not _listening_addresses(port) and time.monotonic() < deadline and not returned.is_set():
            time.sleep(0.05)
        seen["addresses"] = _listening_addresses(port)
        while not written.exists() and time.monotonic() < deadline and not returned.is_set():
            time.sleep(0.1)
        time.sleep(0.5)  # the page is still up a while after the last frame
        seen["returned early"] = returned.is_set()
        if look is not None and not returned.is_set():
            seen["look"] = look()
        if not returned.is_set():
            os.kill(os.getpid(), signal.SIGINT)  # the live view's Ctrl-C handler sets its stop flag

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        status = main(args)
    finally:
        returned.set()
        watcher.join(timeout=30)
    return status, seen


def _page_status(port: int) -> int:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
        return page.status


def test_track_view_on_any_video_serves_localhost_and_writes_what_track_writes(trial, tmp_path, capsys):
    """``pushtrack track T --video V --camera C.json --view`` on a trial that has neither in its meta.json and no
    ground truth: 127.0.0.1 only, the same files as without --view, the page up until Ctrl-C."""
    bare = truncate_trial(trial, tmp_path / "bare", STEPS)  # no video, no camera
    lines = (bare / "object.txt").read_text().splitlines()
    (bare / "object.txt").write_text("\n".join([l for l in lines if l.startswith("#")] +
                                               [next(l for l in lines if not l.startswith("#"))]) + "\n")
    write_camera(tmp_path / "camera.json", load_trial(trial).camera)
    common = ["track", str(bare), "--video", str(trial / "video.mp4"), "--camera", str(tmp_path / "camera.json"),
              "--particles", str(PARTICLES), "--seed", "2"]
    assert main([*common, "--out", str(tmp_path / "plain.txt")]) == 0
    capsys.readouterr()

    port = free_port()
    live = tmp_path / "live.txt"
    status, seen = _serve_in_process([*common, "--out", str(live), "--view", "--port", str(port)], port=port,
                                     written=confidence_path(live), look=lambda: _page_status(port))
    out = capsys.readouterr().out
    assert status == 0 and not seen["returned early"], out
    assert seen["addresses"] == ["0100007F"], "must listen on 127.0.0.1 and nowhere else"
    assert seen["look"] == 200
    assert f"serving {bare} at http://127.0.0.1:{port} while it runs" in out
    assert "now shows the finished run" in out and "pushtrack track: stopped" in out
    for name in ("{}.txt", "{}.txt.confidence.txt"):
        live_text, plain_text = ((tmp_path / name.format(x)).read_text() for x in ("live", "plain"))
        assert live_text.replace("live.txt", "") == plain_text.replace("plain.txt", "")


def test_predict_view_writes_what_predict_writes(trial, tmp_path, capsys):
    common = ["predict", str(trial), "--predictor", "physics", "--samples", "3", "--seed", "1"]
    assert main([*common, "--out", str(tmp_path / "plain.txt")]) == 0
    port = free_port()
    live = tmp_path / "live.txt"
    status, seen = _serve_in_process([*common, "--out", str(live), "--view", "--port", str(port)], port=port,
                                     written=samples_path(live))
    out = capsys.readouterr().out
    assert status == 0 and not seen["returned early"], out
    assert f"at http://127.0.0.1:{port} while it runs" in out and "now shows the finished run" in out
    assert "pushtrack predict: stopped" in out
    assert live.read_text() == (tmp_path / "plain.txt").read_text()
    np.testing.assert_array_equal(read_samples(samples_path(live)), read_samples(samples_path(tmp_path / "plain.txt")))
