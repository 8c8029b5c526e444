"""Watching a run in the browser while it runs: ``pushtrack track --view`` and ``pushtrack predict --view``.

The run (the particle filter, or a predictor's rollout) stays on the thread that started it — the main thread —
and hands out each step through its ``on_step`` callback (``tracker.tracking.TrackStep``,
``predictors.predictor.RolloutStep``). :class:`LiveView` copies the step into the scene's arrays
(pushtrack/viewer/scene.py: the same scene a finished file gives) and moves only the handles that change
(:meth:`~pushtrack.viewer.server.SceneViewer.show_live`). viser's callbacks, on its thread pool, only set
flags (pause) or move handles: nothing the run uses (pybullet included) is touched from them. Between two
steps the run waits while the page's pause button is pressed; Ctrl-C stops it. When the run is over, the page
becomes the ordinary timeline viewer of what was made, until Ctrl-C.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from pushtrack.viewer.scene import ViewerScene
from pushtrack.viewer.server import CtrlC, SceneViewer, start_server

PAUSE_POLL = 0.05  # seconds between looks at the pause button and Ctrl-C while paused
# seconds between two redraws of the page: every step fills the scene, but sending its handles costs the run's
# thread several ms, more than the filter's own time per frame allows at 30 frames/s (bench/track.py --view);
# a page redrawn ten times a second looks continuous, and a paused or finished run is always drawn at its step
DRAW_INTERVAL = 0.1


class LiveView:
    """A viewer served while a run fills its scene; use as a context manager around the run.

    Args:
        scene: the scene to fill (pushtrack.viewer.scene.live_track_scene, live_prediction_scene).
        command: ``"track"`` or ``"predict"``, for the messages.
        unit: what a step is called on the page (``"frame"`` for a track, ``"step"`` for a prediction).
        host: the address to bind; 127.0.0.1 keeps it on this machine.
        port: the port.
        quiet: print nothing (the benchmark).
        paused: start paused: the run waits for the page's resume button (or :meth:`set_paused`).

    Attributes:
        viewer: the :class:`~pushtrack.viewer.server.SceneViewer`.
        pause: the page's pause/resume button.
        stop: set by Ctrl-C.
        frames_shown: how many steps the run has shown.

    Raises:
        BadInput: the port is in use.
    """

    def __init__(self, scene: ViewerScene, *, command: str, unit: str = "frame", host: str = "127.0.0.1",
                 port: int = 8080, quiet: bool = False, paused: bool = False) -> None:
        self.scene, self.command, self.unit, self.host, self.quiet = scene, command, unit, host, quiet
        self.server = start_server(host=host, port=port)
        self.stop = threading.Event()
        self._paused = threading.Event()
        self._ctrl_c = CtrlC(self.stop)
        self.frames_shown = 0
        self._phase, self._started, self._steps_in_phase, self._k = "", time.monotonic(), 0, 0
        self._drawn_at, self._drawn_k = -np.inf, 0  # when the page was last redrawn, and at which step
        try:
            self.viewer = SceneViewer(self.server, scene, live=True)
            gui = self.server.gui
            with gui.add_folder("Live", order=-1):  # above the timeline
                self.live_status = gui.add_markdown("starting")
                self.pause = gui.add_button("pause", hint="stop the run between two steps; press again to resume")
            self.pause.on_click(lambda _: self._toggle_pause())
            self.set_paused(paused)
        except BaseException:
            self.server.stop()
            raise

    def __enter__(self) -> "LiveView":
        self._ctrl_c.__enter__()
        if not self.quiet:
            print(f"pushtrack {self.command}: serving {self.scene.trial.path} at"
                  f" http://{self.host}:{self.server.get_port()} while it runs (Ctrl-C stops)", flush=True)
        return self

    def __exit__(self, *exc) -> None:
        try:
            self._ctrl_c.__exit__(*exc)
        finally:
            self.server.stop()

    # --- the run's side ----------------------------------------------------------------------------------------
    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def _toggle_pause(self) -> None:  # viser's thread: only the flag and the page
        if self._paused.is_set():
            self._paused.clear()
        else:
            self._paused.set()
        self.pause.label = "resume" if self.paused else "pause"
        self._write_status()

    def set_paused(self, paused: bool) -> None:
        """Pause or resume the run, as the page's button does."""
        if paused != self.paused:
            self._toggle_pause()

    def begin(self, phase: str) -> None:
        """A new phase of the run (``"open-loop prediction"``, ``"tracking"``, ``"samples"``); holds while paused."""
        self._phase, self._k, self._drawn_k, self._drawn_at = phase, 0, 0, -np.inf  # a phase's first step is drawn
        self._write_status()  # the page says what runs before its first step (the physics kernels load first)
        self.checkpoint()
        self._started, self._steps_in_phase = time.monotonic(), 0

    def checkpoint(self) -> None:
        """Between two steps: wait while paused (the page drawn at the step it holds at); Ctrl-C raises
        KeyboardInterrupt (the run stops)."""
        if self._paused.is_set():
            if self._drawn_k != self._k:
                self._draw(self._k)
            else:  # the page says "paused" whatever status this thread wrote while the button was pressed
                self._write_status()
        while self._paused.is_set() and not self.stop.is_set():
            self.stop.wait(PAUSE_POLL)
        if self.stop.is_set():
            raise KeyboardInterrupt

    def shown(self, k: int) -> None:
        """The run has filled step ``k`` of the scene: show it (at most every DRAW_INTERVAL; always the last
        step), then hold while paused."""
        self.frames_shown += 1
        self._steps_in_phase += 1
        self._k = k
        last = k == self.scene.steps
        if last or time.monotonic() - self._drawn_at >= DRAW_INTERVAL:
            self._draw(k, force=last)
        self.checkpoint()

    def _draw(self, k: int, *, force: bool = False) -> None:
        self.viewer.show_live(k, force=force)
        self._write_status()
        self._drawn_at, self._drawn_k = time.monotonic(), k

    def _write_status(self) -> None:
        rate = self._steps_in_phase / max(time.monotonic() - self._started, 1e-9)
        state = " · **paused**" if self.paused else ""
        self.live_status.content = (f"{self._phase or 'starting'}: {self.unit} {self._k} of {self.scene.steps} ·"
                                    f" {rate:.1f} {self.unit}s/s{state}")

    def finish(self, summary: str) -> None:
        """The run is over: the page becomes the timeline viewer of its result."""
        self.pause.visible = False
        self.viewer.finish_live()
        self.live_status.content = f"finished: {summary}"

    def serve_until_stopped(self) -> None:
        """Keep the page up (the timeline plays) until Ctrl-C."""
        if not self.quiet:
            print(f"pushtrack {self.command}: the page at http://{self.host}:{self.server.get_port()} now shows the"
                  " finished run (Ctrl-C stops)", flush=True)
        self.viewer.play_loop(self.stop)

    # --- the runs' callbacks ------------------------------------------------------------------------------------
    def on_rollout_step(self, step) -> None:
        """``predict(on_step=...)``: a :class:`~predictors.predictor.RolloutStep` of the prediction or its samples."""
        k = step.step
        if step.samples is not None and self._phase != "samples":
            self.begin("samples")
        if step.T_world_object is not None:
            self.scene.set_pose("prediction", k, step.T_world_object)
        if step.samples is not None:
            self.scene.set_samples(k, step.samples, np.asarray(step.sample_index))
        self.shown(k)

    def on_track_step(self, step) -> None:
        """``track(on_step=...)``: a :class:`~tracker.tracking.TrackStep` of the filter."""
        s, k = self.scene, step.k
        s.set_pose("track", k, step.T_world_object)
        s.set_particles(k, step.T_world_particles, step.weights)
        s.set_filter(k, ess=step.ess, confidence=step.confidence)
        if s.segmentation is not None:
            s.set_segmentation(k, step.object_mask, step.unknown)
        self.shown(k)
