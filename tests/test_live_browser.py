"""``pushtrack track --view`` in a real headless Chromium: the page follows the filter frame by frame, draws the
estimate where the track puts the object, holds still while paused, a closed tab does not stop the filter, and
after the end the page is the timeline viewer. One run for all of it: the suite's time is short.

Needs Debian's ``chromium`` (``.ci/install-browser``); without it the tests fail unless PUSHTRACK_SKIP_BROWSER=1.
Screenshots are kept in $PUSHTRACK_ARTIFACTS/viewer (default: the test's tmp_path).
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests._chromium import Chromium
from tests._viewer_data import SAMPLE_TRIAL, free_port, pushtrack_serving
from tests.test_viewer_browser import _CLICK, _canvas_rect, _require_chromium, hue_mask, silhouette
from predictors.formats.tum import read_tum
from pushtrack.viewer.scene import TRACK_COLOR, build_viewer_scene
from pushtrack.viewer.server import initial_view

# the whole sample trial: the finger meets the box at step 27; the box has moved 15 mm by step 40, 44 by step 80.
# The run starts paused (--paused) until the page is up; the test looks at two moments, from frame FIRST and GAP
# frames after the first it held at (on a loaded machine the page lags the run by tens of frames: the steps after
# are the slack). The estimate's accuracy is not what is tested, only that it is drawn where the written track
# puts it; 1000 particles keep the filter below 20 frames/s, so that a page that lags the run by a second or two
# on a loaded machine (the suite's other workers) lags it by tens of frames, not a hundred
STEPS, PARTICLES, FIRST, GAP = 150, 1000, 30, 30

# presses the viser button labelled ``name``; returns whether there was one (_SHOWN: only whether there is one)
_BUTTON = "[...document.querySelectorAll('button')].find(b => b.textContent.trim() === %s)"
_PRESS = f"(b => {{ if (!b) return false; b.click(); return true; }})({_BUTTON})"
_SHOWN = f"!!{_BUTTON}"
# the live status line: "tracking: frame 12 of 90 · 8.1 frames/s · paused"
_LIVE = re.compile(r"(open-loop prediction|tracking): frame (\d+) of (\d+)[^\n]*")


@pytest.fixture
def artifacts(tmp_path) -> Path:
    import os

    out = Path(os.environ.get("PUSHTRACK_ARTIFACTS") or tmp_path) / "viewer"
    out.mkdir(parents=True, exist_ok=True)
    return out


def _live(browser: Chromium) -> tuple[str, int] | None:
    """The page's live status: (phase, frame), or None when it shows none (not loaded, or finished)."""
    match = _LIVE.search(browser.evaluate("document.body.innerText") or "")
    return None if match is None else (match.group(1), int(match.group(2)))


def _until(predicate, *, timeout: float, what: str, poll: float = 0.1):
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(poll)
    return value


def _press(browser: Chromium, name: str) -> None:
    """Press the pause/resume button showing ``name`` and wait until the page shows the run's new state (after
    resume, the run may also have ended: the page lags the run, by tens of frames on a loaded machine)."""
    paused = name == "pause"
    assert browser.evaluate(_PRESS % json.dumps(name)), f"no {name!r} button on the page"

    def changed() -> bool:
        text = browser.evaluate("document.body.innerText") or ""
        if "finished: wrote" in text:
            assert not paused, "the run ended before the pause reached it: the page lagged the run to its end"
            return True
        return ("paused" in text) == paused and browser.evaluate(_SHOWN % json.dumps("resume" if paused else "pause"))

    _until(changed, timeout=60, what=f"the page after {name}")


def _pause_at(browser: Chromium, frame: int) -> int:
    """Let the filter reach ``frame``, press pause, and return the frame it holds at."""
    def reached() -> bool:
        text = browser.evaluate("document.body.innerText") or ""
        assert "finished: wrote" not in text, f"the run ended before the page showed frame {frame}"
        return (s := _live(browser)) is not None and s[0] == "tracking" and s[1] >= frame

    _until(reached, timeout=300, what=f"tracking frame {frame}", poll=0.05)
    _press(browser, "pause")
    time.sleep(0.5)  # the step under way when pause was pressed ends, and the page gets it
    return _live(browser)[1]


def _scene_region(rect, dpr: float, shape) -> np.ndarray:
    """The part of the screen the scene is drawn on: a boolean array of ``shape[:2]``."""
    x0, y0, w, h = (int(round(v * dpr)) for v in rect)
    region = np.zeros(shape[:2], bool)
    region[y0:y0 + h, x0:x0 + int(0.6 * w)] = True  # left of the control panel ...
    region[y0 + h - int(90 * dpr):, x0:x0 + int(90 * dpr)] = False  # ... but for the axes in the corner
    return region


@pytest.mark.slow
def test_track_view_follows_the_filter_pauses_survives_a_closed_tab_and_ends_as_the_timeline_viewer(tmp_path,
                                                                                                    artifacts):
    _require_chromium()
    trial, out, port = SAMPLE_TRIAL, tmp_path / "tr.txt", free_port()
    with pushtrack_serving("track", str(trial), "--particles", str(PARTICLES), "--seed", "1", "--out", str(out),
                           "--view", "--paused", "--port", str(port), stderr=subprocess.DEVNULL) as (process, line):
        assert f"at http://127.0.0.1:{port} while it runs" in line, line
        with Chromium(f"http://127.0.0.1:{port}/", width=1000, height=700) as browser:
            rect = _until(lambda: (r := _canvas_rect(browser)) and r[2] >= 900 and r, timeout=60, what="the canvas")
            assert _until(lambda: _live(browser), timeout=60, what="the live status") == ("open-loop prediction", 0)
            assert browser.evaluate(_SHOWN % json.dumps("resume")), "--paused: the run waits for resume"
            browser.hide_notifications()
            dpr = browser.evaluate("window.devicePixelRatio")
            # only the estimate may be blue: hide the ground truth and the prediction it is seen through, the
            # particles inside it and the centre paths (the layers' checkboxes are the server's: every tab's)
            for name in ("ground truth", "prediction", "particles", "paths of the centres"):
                assert browser.evaluate(_CLICK % json.dumps(name)) is False, name
                time.sleep(1.0)  # viser's page throttles its messages: of two clicks 50 ms apart, one was lost
            _press(browser, "resume")

            shots, moment = {}, FIRST
            for _ in range(2):
                k = _pause_at(browser, moment)
                held = [(time.monotonic(), _live(browser)[1])]
                while held[-1][0] - held[0][0] < 1.5:  # the frame counter stands still while paused
                    time.sleep(0.25)
                    held.append((time.monotonic(), _live(browser)[1]))
                assert {f for _, f in held} == {k}, f"the frame counter moved while paused: {held}"
                time.sleep(1.0)  # the page draws the frame
                shots[k] = browser.screenshot(artifacts / f"live_frame{k}.png")
                _press(browser, "resume")
                moment = k + GAP
            assert len(shots) == 2 and max(shots) < STEPS, "two different moments"
            closed_at = _live(browser)
        # the tab is closed mid-run: the filter goes on to the end without any page
        assert closed_at is not None and closed_at[1] < STEPS, \
            f"the run ended before the tab was closed (held at {sorted(shots)}: the page lags the run)"
        closed_at = closed_at[1]
        deadline = time.monotonic() + 300
        while "now shows the finished run" not in line and time.monotonic() < deadline and process.poll() is None:
            line = process.stdout.readline()
        assert "now shows the finished run" in line, f"the run did not finish after the tab closed ({line!r})"
        _, T_track = read_tum(out)
        assert np.isfinite(T_track).all() and len(T_track) == STEPS + 1
        # where the estimate should be: the written track, seen from the browser's first view
        scene = build_viewer_scene(trial, track=out, video=False)
        view, mesh = initial_view(scene), scene.trial.mesh
        shape = next(iter(shots.values())).shape  # every screenshot is of the same window
        region = _scene_region(rect, dpr, shape)
        expected0 = silhouette(mesh, T_track[0], view, rect, dpr, shape)

        # a new tab after the end: the timeline viewer of the finished track
        with Chromium(f"http://127.0.0.1:{port}/", width=1000, height=700) as browser:
            _until(lambda: "finished: wrote" in (browser.evaluate("document.body.innerText") or ""), timeout=120,
                   what="the finished page")
            browser.hide_notifications()
            assert _canvas_rect(browser) == rect, "the page's layout changed"
            assert not browser.evaluate(_SHOWN % json.dumps("pause")), "a finished run has nothing to pause"
            browser.evaluate("document.querySelector('[role=slider]').focus()")
            for kind in ("keyDown", "keyUp"):  # the slider is the user's now: Home takes it to step 0
                browser.call("Input.dispatchKeyEvent", type=kind, key="Home", code="Home", windowsVirtualKeyCode=36,
                             nativeVirtualKeyCode=36)
            _until(lambda: f"(step 0 of {STEPS})" in (browser.evaluate("document.body.innerText") or ""),
                   timeout=30, what="the slider at step 0")
            # a new page fades the scene in: wait until the estimate is drawn in full colour where step 0 puts it
            _until(lambda: (hue_mask(browser.screenshot(), TRACK_COLOR) & region & expected0).sum()
                   > 0.5 * expected0.sum(), timeout=90, what="step 0's estimate drawn", poll=2.0)
            end = browser.screenshot(artifacts / "live_finished.png")
            text = browser.evaluate("document.body.innerText")
            for label in ("play", "speed (x real time)", "ground truth", "track", "camera",
                          "segmentation", "E_t (eq. 21) against the ground truth", "effective sample size",
                          "confidence (best particle's IoU)"):
                assert label in text, f"the finished page lacks {label!r}"
        process.send_signal(signal.SIGINT)
        stdout, _ = process.communicate(timeout=30)
        assert process.returncode == 0 and "pushtrack track: stopped" in stdout, stdout

    centres = {}
    for k, image in shots.items():
        blue = hue_mask(image, TRACK_COLOR) & region
        expected = silhouette(mesh, T_track[k], view, rect, dpr, image.shape)
        near = cv2.dilate(expected.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        assert blue.sum() > 200, f"frame {k}: hardly any blue on screen ({blue.sum()} pixels)"
        inside, covered = (blue & near).sum() / blue.sum(), (blue & expected).sum() / expected.sum()
        assert inside > 0.9, f"frame {k}: only {inside:.0%} of the blue pixels are where the track puts the object"
        assert covered > 0.5, f"frame {k}: the track's silhouette is only {covered:.0%} blue"
        centres[k] = np.argwhere(blue).mean(axis=0)
        print(f"frame {k}: {blue.sum()} blue pixels, {inside:.0%} on the track's silhouette, which is {covered:.0%}"
              " blue")
    (k1, a), (k2, b) = shots.items()
    changed = (np.abs(a.astype(int) - b.astype(int)).sum(axis=-1) > 30) & region
    assert changed.sum() > 2000, f"the screenshots of frames {k1} and {k2} hardly differ ({changed.sum()} pixels)"
    moved = np.linalg.norm(centres[k2] - centres[k1])
    assert moved > 5, f"the estimate moved only {moved:.1f} px on screen between frames {k1} and {k2}"
    # the finished page at step 0: the estimate is back at the start
    assert (hue_mask(end, TRACK_COLOR) & region & expected0).sum() > 0.5 * expected0.sum(), \
        "the timeline does not show step 0 at the end"
    print(f"{changed.sum()} pixels differ between frames {k1} and {k2}; the estimate moved {moved:.0f} px; the tab"
          f" closed at frame {closed_at} of {STEPS} and the run went on to the end; screenshots in {artifacts}")
