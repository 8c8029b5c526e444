"""``pushtrack view`` from outside: bad input, serving on 127.0.0.1 only, a headless screenshot, Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from tests._chromium import Chromium, chromium_path
from tests._viewer_data import SAMPLE_TRIAL, farthest_pushed_trial, free_port, pushtrack_serving
from predictors.formats.samples import read_samples, samples_path
from predictors.formats.tum import read_tum, write_tum
from pushtrack.cli import main


@pytest.fixture(scope="module")
def trial(box_video_set) -> Path:
    """A real-world box trial with video and joints (conftest's session set)."""
    return farthest_pushed_trial(box_video_set)


def test_missing_trial_is_exit_2(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"pushtrack view: error: {tmp_path / 'nope'}: no such trial directory"]


def test_prediction_of_another_length_is_exit_2(trial, tmp_path, capsys):
    t, T = read_tum(trial / "object.txt")
    write_tum(tmp_path / "p.txt", t[:100], T[:100])
    assert main(["view", str(trial), "--prediction", str(tmp_path / "p.txt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "p.txt: has 100 poses but the trial has 151" in err[0]


def _listening_addresses(port: int) -> list[str]:
    """Local addresses of the TCP sockets listening on ``port`` (from /proc/net/tcp{,6})."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.rsplit(":", 1)
            if state == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                found.append(address)
    return found


@pytest.mark.slow
def test_view_serves_on_localhost_only_and_stops_on_ctrl_c(tmp_path):
    """From outside, on the committed sample: ``pushtrack view recordings/sample/trial_0000 --port P``."""
    port = free_port()
    with pushtrack_serving("view", str(SAMPLE_TRIAL), "--port", str(port)) as (process, line):
        assert f"http://127.0.0.1:{port}" in line, f"no URL printed (last line: {line!r})"
        assert _listening_addresses(port) == ["0100007F"], "must listen on 127.0.0.1 and nowhere else"

        if chromium_path() is None and os.environ.get("PUSHTRACK_SKIP_BROWSER") != "1":
            pytest.fail("chromium is not installed: run .ci/install-browser, or set PUSHTRACK_SKIP_BROWSER=1",
                        pytrace=False)
        if chromium_path() is not None:
            artifacts = Path(os.environ.get("PUSHTRACK_ARTIFACTS") or tmp_path) / "viewer"
            artifacts.mkdir(parents=True, exist_ok=True)
            with Chromium(f"http://127.0.0.1:{port}/", width=900, height=650) as browser:
                deadline = time.monotonic() + 90
                while True:
                    browser.hide_notifications()
                    image = browser.screenshot(artifacts / "view_cli.png")
                    # the left half of the window holds no control panel: only the 3-D canvas
                    scene = image[:, : image.shape[1] // 2].reshape(-1, 3)
                    colours, counts = np.unique(scene // 8, axis=0, return_counts=True)
                    drawn = len(colours) > 50 and counts.max() < 0.8 * counts.sum()
                    if drawn or time.monotonic() > deadline:
                        break
                    time.sleep(0.5)
            assert drawn, "the page looks blank"

        process.send_signal(signal.SIGINT)  # Ctrl-C
        out, _ = process.communicate(timeout=20)
        assert process.returncode == 0, out
        assert "stopped" in out and "Traceback" not in out


@pytest.mark.slow
def test_demo_view_opens_the_viewer_on_the_first_trial(tmp_path):
    port = free_port()
    with pushtrack_serving("demo", "--out", str(tmp_path / "demo"), "--trials", "1", "--view", "--port", str(port),
                           timeout=120, stderr=subprocess.DEVNULL) as (process, line):
        assert f"{tmp_path / 'demo' / 'trials' / 'trial_0000'} at http://127.0.0.1:{port}" in line, line
        # the demo's result: the trial with its physics prediction and samples
        prediction = tmp_path / "demo" / "predictions" / "trial_0000.physics.txt"
        assert len(read_tum(prediction)[0]) == 151
        assert read_samples(samples_path(prediction), n=151).shape == (10, 151, 4, 4)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=20)
        assert process.returncode == 0


def test_the_viewer_never_loads_pybullet():
    """The viewer places the arm with numpy kinematics: pybullet cannot be called from viser's threads. The live
    view too (its modules, and a live run of the static predictor; the filter may load pybullet for its simulated
    branch: it runs on the main thread, never on viser's)."""
    code = ("import socket, sys, numpy as np, viser\n"
            "from predictors.predictor import StaticPredictor\n"
            "from pushtrack.viewer.live import LiveView\n"
            "from pushtrack.viewer.server import SceneViewer\n"
            "from pushtrack.viewer.scene import build_viewer_scene, live_prediction_scene, live_track_scene\n"
            f"scene = build_viewer_scene({str(SAMPLE_TRIAL)!r})\n"
            "def port():\n"
            "    s = socket.socket(); s.bind(('127.0.0.1', 0)); p = s.getsockname()[1]; s.close(); return p\n"
            "server = viser.ViserServer(host='127.0.0.1', port=port(), verbose=False)\n"
            "viewer = SceneViewer(server, scene); viewer.step_slider.value = 75; server.stop()\n"
            "live_track_scene(scene.trial, camera=scene.camera, frames=list(scene.frames), n_particles=3)\n"
            "with LiveView(live_prediction_scene(scene.trial, samples=2), command='predict', port=port(),\n"
            "              quiet=True) as live:\n"
            "    StaticPredictor().predict(scene.trial, rng=np.random.default_rng(0), samples=2,\n"
            "                              on_step=live.on_rollout_step)\n"
            "    live.finish('done')\n"
            "print(sorted(m for m in sys.modules if 'bullet' in m))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]"
