"""The viewer in a real headless Chromium: the object is drawn where it is, and the timeline moves it; a track's
particle log, from ``pushtrack track`` to ``pushtrack view``, is drawn where its particles are.

Needs Debian's ``chromium`` (``.ci/install-browser``). Without it the test fails, unless
PUSHTRACK_SKIP_BROWSER=1. Screenshots are kept in $PUSHTRACK_ARTIFACTS (default: the test's tmp_path).
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests._chromium import Chromium, chromium_path
from tests._viewer_data import SAMPLE_TRIAL, farthest_pushed_trial, free_port, pushtrack_serving, shifted_prediction
from tests.conftest import run_cli, truncate_trial
from predictors.formats.particle_log import read_particle_log
from predictors.se3 import transform_points
from pushtrack.viewer.scene import GROUND_TRUTH_COLOR, PARTICLE_COLOR, TRACK_COLOR, build_viewer_scene


def _require_chromium() -> None:
    if chromium_path() is None:
        if os.environ.get("PUSHTRACK_SKIP_BROWSER") == "1":
            pytest.skip("PUSHTRACK_SKIP_BROWSER=1 and chromium is not installed")
        pytest.fail("chromium is not installed: run .ci/install-browser (apt-get install chromium), "
                    "or set PUSHTRACK_SKIP_BROWSER=1 to skip the browser tests", pytrace=False)


@pytest.fixture(scope="module")
def trial(box_video_set) -> Path:
    """A real-world box trial with video and joints (conftest's session set)."""
    return farthest_pushed_trial(box_video_set)


@pytest.fixture
def artifacts(tmp_path) -> Path:
    out = Path(os.environ.get("PUSHTRACK_ARTIFACTS") or tmp_path) / "viewer"
    out.mkdir(parents=True, exist_ok=True)
    return out


def pixels_from_view(p_world: np.ndarray, camera, rect: tuple[float, float, float, float], dpr: float) -> np.ndarray:
    """Project points through the browser's view camera (position, look_at, up, vertical fov) into screenshot pixels.

    Args:
        p_world: array, shape (N, 3).
        camera: the view camera (position, look_at, up, fov): viser's initial camera config, or
            pushtrack.viewer.server.initial_view (the page's camera has not been touched since it loaded).
        rect: the canvas in CSS pixels, (x, y, width, height).
        dpr: device pixels per CSS pixel.

    Returns:
        array, shape (N, 2).
    """
    position, look_at, up = (np.asarray(v, dtype=float) for v in (camera.position, camera.look_at, camera.up))
    z = look_at - position
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # OpenCV: x right, y down, z forward
    p = (p_world - position) @ np.stack([x, y, z]).T
    left, top, width, height = rect
    f = (height / 2) / np.tan(camera.fov / 2)
    u = left + width / 2 + f * p[:, 0] / p[:, 2]
    v = top + height / 2 + f * p[:, 1] / p[:, 2]
    return np.stack([u, v], axis=1) * dpr


def hue_mask(rgb: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """Pixels of ``color``'s hue under any shading (within 12 degrees, saturated)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)  # OpenCV hue is degrees / 2
    hue = cv2.cvtColor(np.uint8([[color]]), cv2.COLOR_RGB2HSV)[0, 0, 0]
    return (np.abs(hsv[..., 0].astype(int) - int(hue)) <= 6) & (hsv[..., 1] > 90) & (hsv[..., 2] > 60)


def orange_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the ground truth's orange (hue about 33 degrees)."""
    return hue_mask(rgb, GROUND_TRUTH_COLOR)


def silhouette(mesh, T_world_object, camera, rect, dpr, shape) -> np.ndarray:
    uv = pixels_from_view(transform_points(T_world_object, np.asarray(mesh.vertices)), camera, rect, dpr)
    mask = np.zeros(shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, cv2.convexHull(np.round(uv).astype(np.int32)), 1)
    return mask.astype(bool)


def _canvas_rect(browser: Chromium) -> list[float] | None:
    """The 3-D canvas (the largest), CSS pixels: x, y, width, height; None before the page has one."""
    return browser.evaluate(
        "(() => { const c = [...document.querySelectorAll('canvas')]"
        ".sort((a, b) => b.width * b.height - a.width * a.height)[0];"
        " if (!c) return null; const r = c.getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; })()")


def wait_for(browser: Chromium, predicate, *, timeout: float = 90.0) -> np.ndarray:
    """Screenshot until ``predicate(image)`` holds; returns the last screenshot."""
    deadline = time.monotonic() + timeout
    while True:
        image = browser.screenshot()
        if predicate(image) or time.monotonic() > deadline:
            return image
        time.sleep(0.5)


@pytest.mark.slow
def test_browser_draws_the_object_and_follows_the_timeline(trial, artifacts, tmp_path):
    _require_chromium()
    import viser

    from pushtrack.viewer.server import SceneViewer

    scene = build_viewer_scene(trial, prediction=shifted_prediction(trial, tmp_path / "p.txt"))
    truth = scene.trajectory("ground truth").T_world_object
    last = scene.steps
    assert np.linalg.norm(truth[last, :3, 3] - truth[0, :3, 3]) > 0.03, "the test needs a trial where the box moves"

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        viewer = SceneViewer(server, scene)
        # only the ground truth may be orange on screen: hide its path, and the prediction and the video that
        # would stand in front of it
        for name in ("prediction", "paths of the centres", "camera"):
            viewer.toggles[name].value = False
        with Chromium(f"http://127.0.0.1:{server.get_port()}/", width=1000, height=700) as browser:
            deadline = time.monotonic() + 60
            while not server.get_clients() and time.monotonic() < deadline:
                time.sleep(0.2)
            assert len(server.get_clients()) == 1, "the page did not connect to the viewer"
            # viser's notices (e.g. "software WebGL") have an orange bar: keep them off the screenshots
            browser.hide_notifications()
            image = wait_for(browser, lambda im: orange_mask(im).sum() > 200)
            cv2.imwrite(str(artifacts / "viewer_step0.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            rect = _canvas_rect(browser)
            dpr = browser.evaluate("window.devicePixelRatio")
            assert rect[2] >= 900 and rect[3] >= 600, f"the 3-D canvas should fill the window, got {rect}"

            # the canvas is not blank: many pixels differ from the most common (background) colour
            x0, y0, w, h = (int(round(v * dpr)) for v in rect)
            canvas = image[y0:y0 + h, x0:x0 + w].reshape(-1, 3)
            colours, counts = np.unique(canvas // 8, axis=0, return_counts=True)
            assert len(colours) > 50 and counts.max() < 0.9 * len(canvas), "the canvas looks blank"

            def check(image: np.ndarray, k: int) -> np.ndarray:
                orange = orange_mask(image)
                expected = silhouette(scene.trial.mesh, truth[k], server.initial_camera, rect, dpr, image.shape)
                near = cv2.dilate(expected.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
                assert orange.sum() > 200, f"step {k}: hardly any orange on screen ({orange.sum()} pixels)"
                inside = (orange & near).sum() / orange.sum()
                covered = (orange & expected).sum() / expected.sum()
                assert inside > 0.9, f"step {k}: only {inside:.0%} of the orange pixels are where the object is"
                assert covered > 0.5, f"step {k}: the object's silhouette is only {covered:.0%} orange"
                return np.argwhere(orange).mean(axis=0)

            centre0 = check(image, 0)

            # the timeline, moved on the server, moves the object's handle ...
            viewer.step_slider.value = last
            np.testing.assert_allclose(viewer.objects["ground truth"].position, truth[last, :3, 3], atol=1e-6)
            # ... and the browser draws it there
            expected_last = silhouette(scene.trial.mesh, truth[last], server.initial_camera, rect, dpr, image.shape)
            image = wait_for(browser, lambda im: (orange_mask(im) & expected_last).sum() > 0.5 * expected_last.sum())
            cv2.imwrite(str(artifacts / f"viewer_step{last}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            centre_last = check(image, last)
            assert np.linalg.norm(centre_last - centre0) > 20, "the object did not move on screen"
            print(f"screenshots in {artifacts}")
    finally:
        server.stop()


def test_a_missing_chromium_fails_unless_skipping_is_asked_for(monkeypatch):
    import tests.test_viewer_browser as this

    monkeypatch.setattr(this, "chromium_path", lambda: None)
    monkeypatch.delenv("PUSHTRACK_SKIP_BROWSER", raising=False)
    with pytest.raises(pytest.fail.Exception, match="chromium is not installed: run .ci/install-browser"):
        _require_chromium()
    monkeypatch.setenv("PUSHTRACK_SKIP_BROWSER", "1")
    with pytest.raises(pytest.skip.Exception):
        _require_chromium()


TRACK_STEPS, TRACK_PARTICLES = 45, 20  # by step 45 the finger has pushed the sample's box 18 mm

# clicks the checkbox of the viewer's GUI control labelled ``name``; returns whether it is now ticked
_CLICK = """(name => { const label = [...document.querySelectorAll('label')].find(l => l.textContent.trim() === name);
  if (!label) return null; const box = document.getElementById(label.htmlFor); box.click(); return box.checked; })(%s)"""


@pytest.mark.slow
def test_track_then_view_shows_the_tracked_particles(tmp_path, artifacts):
    """``pushtrack track T --particles-log P.npz --out TR.txt``, then ``pushtrack view T --track TR.txt
    --particles-log P.npz``: the browser draws the logged particles of the step on the timeline, where they are."""
    _require_chromium()
    from pushtrack.viewer.server import initial_view

    trial = truncate_trial(SAMPLE_TRIAL, tmp_path / "trial", TRACK_STEPS, keep_video=True)
    log_path, track = tmp_path / "p.npz", tmp_path / "tr.txt"
    result = run_cli("track", str(trial), "--particles", str(TRACK_PARTICLES), "--particles-log", str(log_path),
                     "--out", str(track), "--seed", "1")
    assert result.returncode == 0, result.stderr
    log = read_particle_log(log_path)
    assert log.T_world_object.shape == (TRACK_STEPS + 1, TRACK_PARTICLES, 4, 4)

    port = free_port()
    with pushtrack_serving("view", str(trial), "--track", str(track), "--particles-log", str(log_path), "--port",
                           str(port)) as (process, line):
        assert f"http://127.0.0.1:{port}" in line, f"pushtrack view did not serve (last line: {line!r})"
        with Chromium(f"http://127.0.0.1:{port}/", width=1000, height=700) as browser:
            def clicked(name: str):
                return browser.evaluate(_CLICK % json.dumps(name))

            deadline = time.monotonic() + 60
            while (rect := _canvas_rect(browser)) is None or rect[2] < 900:
                assert time.monotonic() < deadline, f"the page has no 3-D canvas filling the window ({rect})"
                time.sleep(0.5)
            browser.hide_notifications()
            dpr = browser.evaluate("window.devicePixelRatio")
            x0, y0, w, h = (int(round(v * dpr)) for v in rect)
            panel = int(0.6 * w)  # the control panel stands over the canvas's right; the scene is left of it

            def colour(image: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
                mask = np.zeros(image.shape[:2], bool)
                mask[y0:y0 + h, x0:x0 + panel] = hue_mask(image, color)[y0:y0 + h, x0:x0 + panel]
                return mask

            # the objects would hide the particles (at the object's origin, inside it): show the particles alone,
            # once the page has drawn the track (a click before the scene is up may be lost)
            blue = colour(wait_for(browser, lambda im: colour(im, TRACK_COLOR).sum() > 500), TRACK_COLOR).sum()
            assert blue > 500, f"the track is hardly drawn ({blue} pixels of its blue)"
            for name in ("ground truth", "track", "paths of the centres"):
                assert clicked(name) is False, name
                time.sleep(1.0)  # viser's page throttles its messages: of two clicks 50 ms apart, one was lost
            # (the blue left is the axes' z in the corner)
            left = colour(wait_for(browser, lambda im: colour(im, TRACK_COLOR).sum() < 0.1 * blue), TRACK_COLOR).sum()
            assert left < 0.1 * blue, f"the track stays on screen ({left} of {blue} blue pixels)"
            # the timeline to its last step, as a user does from the keyboard: the slider's thumb, End
            browser.evaluate("document.querySelector('[role=slider]').focus()")
            for kind in ("keyDown", "keyUp"):
                browser.call("Input.dispatchKeyEvent", type=kind, key="End", code="End", windowsVirtualKeyCode=35,
                             nativeVirtualKeyCode=35)
            status = f"step {TRACK_STEPS} of {TRACK_STEPS}"
            deadline = time.monotonic() + 30
            while status not in (browser.evaluate("document.body.innerText") or "") and time.monotonic() < deadline:
                time.sleep(0.2)
            assert status in browser.evaluate("document.body.innerText"), "the slider did not reach the last step"

            def magenta(image: np.ndarray) -> np.ndarray:
                return colour(image, PARTICLE_COLOR)

            shown = wait_for(browser, lambda im: magenta(im).sum() >= 10)
            cv2.imwrite(str(artifacts / "track_view_particles.png"), cv2.cvtColor(shown, cv2.COLOR_RGB2BGR))
            assert clicked("particles") is False
            hidden = wait_for(browser, lambda im: magenta(im).sum() == 0, timeout=30)
            on = magenta(shown)
            assert on.sum() >= 10, f"hardly any particle colour on screen ({on.sum()} pixels)"
            assert magenta(hidden).sum() == 0, "the particle colour stays when the particles are switched off"

        # where the particles should be: the logged particles of the last step, seen from the browser's camera
        scene = build_viewer_scene(trial, track=track, particles=log_path, video=False)
        view = initial_view(scene)

        def projected(k: int) -> np.ndarray:
            return pixels_from_view(log.p_world_particles[k], view, rect, dpr)

        drawn = np.argwhere(on)[:, ::-1]  # (u, v)
        last, first = projected(TRACK_STEPS), projected(0)
        nearest = np.linalg.norm(drawn[:, None] - last[None], axis=-1).min(axis=1)
        assert nearest.max() < 6 * dpr, f"particle-coloured pixels {nearest.max():.1f} px from every particle"
        # the last step's particles, not the first's: the box and its particles moved on screen
        assert np.linalg.norm(last.mean(axis=0) - first.mean(axis=0)) > 8 * dpr, "the test needs particles that move"
        assert np.linalg.norm(drawn.mean(axis=0) - last.mean(axis=0)) < 3 * dpr
        assert np.linalg.norm(drawn.mean(axis=0) - first.mean(axis=0)) > 8 * dpr
        print(f"{on.sum()} particle pixels, at most {nearest.max():.1f} px from a particle of step {TRACK_STEPS};"
              f" their centre {np.linalg.norm(drawn.mean(axis=0) - last.mean(axis=0)):.1f} px from the particles'"
              f" and {np.linalg.norm(drawn.mean(axis=0) - first.mean(axis=0)):.1f} px from step 0's; screenshot in"
              f" {artifacts}")
        process.send_signal(signal.SIGINT)  # Ctrl-C
        out, _ = process.communicate(timeout=20)
        assert process.returncode == 0, out
