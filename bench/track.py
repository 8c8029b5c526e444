"""Benchmark: frames per second of ``pushtrack track`` at 100, 200 and 500 particles on 320x240 video.

Side by side with the naive baseline: the same filter whose particle silhouettes are rendered one by one
with pybullet's TinyRenderer (sim/silhouette_baseline.py) instead of projected and filled with OpenCV.
Times the filter only (segmentation, motion model, rendering, likelihood, resampling), not video decoding,
nor building the motion model (the surface contact's look-up grid, about 0.5 s per object and process); the
first run is preceded by an untimed 2-frame one, whose time is printed (numba's kernels load from their cache).

    python bench/track.py [TRIAL ...] [--frames 60] [--baseline-frames 4]

With ``--view``, instead of the baseline: the same filter without the live view, with it (``track --view``: a
real viser server updated every frame, no page open), and, when /usr/bin/chromium is there, with a headless
Chromium page open on it, not updated and updated (the browser draws on the same cores), each ``--repeats``
times in turn; the median. It also prints the time the filter's thread spends in the live view's callback per
frame (no page open). The open-loop prediction ``track --view`` draws before the filter starts is timed apart.

With no TRIAL it records one box trial (seed 7) into a temporary directory first.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from predictors.formats.trial import load_trial
from tracker.observation.silhouette import SilhouetteRenderer
from tracker.settings import load_tracking_settings
from tracker.tracking import motion_model, track
from predictors.formats.video import read_video


class _BaselineRenderer:
    """Our renderer's bounds (the crop), pybullet's silhouettes."""

    def __init__(self, mesh, camera) -> None:
        from sim.silhouette_baseline import PybulletSilhouetteRenderer

        self.ours = SilhouetteRenderer(mesh, camera, erosions=load_tracking_settings().observation.erosions)
        self.pybullet = PybulletSilhouetteRenderer(mesh, camera)

    def bounds(self, T, *, margin: int = 2):
        return self.ours.bounds(T, margin=margin)

    def render_batch(self, T, roi=None):
        return self.pybullet.render_batch(T, roi)


def frames_per_second(trial, frames, n_particles: int, n_frames: int, *, baseline: bool = False,
                      seed: int = 0, on_step=None) -> tuple[float, float]:
    """Frames per second of the filter over the trial's first ``n_frames`` frames: wall clock and CPU time
    (on a loaded machine the CPU figure is the steadier one)."""
    rng = np.random.default_rng(seed)
    motion = motion_model("physics", trial.mesh, trial.finger, rng=rng, trial=trial)
    renderer = _BaselineRenderer(trial.mesh, trial.camera) if baseline else None
    n = n_frames + 1
    start, cpu = time.perf_counter(), time.process_time()
    track(frames[:n], camera=trial.camera, mesh=trial.mesh, finger=trial.finger, T_world_finger=trial.T_world_finger[:n],
          T_world_object_initial=trial.T_world_object_initial, color=np.asarray(trial.meta["object"]["color"]),
          motion=motion, n_particles=n_particles, rng=rng, joints=trial.joints[:n],
          base_xyz=trial.meta["arm"]["base_xyz"], renderer=renderer, on_step=on_step)
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    if baseline:
        renderer.pybullet.close()
    return n_frames / elapsed, n_frames / cpu


def live_frames_per_second(trial, frames, n_particles: int, n_frames: int, *, browser: bool,
                           update: bool = True) -> tuple[float, float]:
    """frames_per_second with ``track --view``'s live view updated every frame (and a page open, with ``browser``;
    without ``update``, the page is open on the live view but the filter does not update it), and the seconds per
    frame the filter's thread spent in the live view's callback (0 without ``update``)."""
    import contextlib
    import io

    from pushtrack.viewer.live import LiveView
    from pushtrack.viewer.scene import live_track_scene

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests._chromium import Chromium  # the browser tests' headless Chromium, driven over DevTools
    from tests._viewer_data import free_port

    scene = live_track_scene(trial, camera=trial.camera, frames=frames, n_particles=n_particles)
    with contextlib.redirect_stdout(io.StringIO()), \
            LiveView(scene, command="bench", port=free_port(), quiet=True) as live:  # viser prints its banner
        with contextlib.ExitStack() as stack:
            if browser:
                stack.enter_context(Chromium(f"http://127.0.0.1:{live.server.get_port()}/", width=1000, height=700))
                deadline = time.monotonic() + 60
                while not live.server.get_clients() and time.monotonic() < deadline:
                    time.sleep(0.2)
                if not live.server.get_clients():
                    raise RuntimeError("the headless Chromium page did not connect")
                time.sleep(3.0)  # the page loads the scene before the timing starts
            live.begin("tracking")
            spent = [0.0]

            def on_step(step) -> None:
                start = time.perf_counter()
                live.on_track_step(step)
                spent[0] += time.perf_counter() - start

            fps, _ = frames_per_second(trial, frames, n_particles, n_frames, on_step=on_step if update else None)
            return fps, spent[0] / n_frames


def open_loop_seconds(trial) -> float:
    from pushtrack.commands.track import open_loop_physics

    start = time.perf_counter()
    open_loop_physics(trial, 0)
    return time.perf_counter() - start


def view_table(paths: list[Path], args: argparse.Namespace) -> None:
    """Frames per second without the live view, with it, and with it in a browser page: medians of the repeats."""
    import os
    import statistics

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests._chromium import chromium_path

    browser = chromium_path() is not None
    # column → (browser, update): None is the filter without any view
    kinds = {"without view": None, "live view, no page": (False, True)}
    if browser:
        kinds.update({"page open, not updated": (True, False), "live view + page": (True, True)})
    columns = list(kinds)
    print(f"{'trial':<14} {'particles':>9} " + " ".join(f"{c + ' (frames/s)':>31}" for c in columns)
          + f" {'cost (no page)':>15}" + (f" {'cost (page)':>12} {'cost (all)':>11}" if browser else ""))
    for path in paths:
        trial = load_trial(path)
        frames = read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width, height=trial.camera.height)
        frames_per_second(trial, frames, args.particles[0], 2)  # untimed: numba's kernels load (or compile)
        for n_particles in args.particles:
            runs: dict[str, list[float]] = {c: [] for c in columns}
            in_view = []  # the share of a frame's time spent in the live view's callback, no page open
            for _ in range(args.repeats):  # in turn, so that the machine's other work falls on every column alike
                for c, kind in kinds.items():
                    if kind is None:
                        runs[c].append(frames_per_second(trial, frames, n_particles, args.frames)[0])
                        continue
                    fps_c, seconds = live_frames_per_second(trial, frames, n_particles, args.frames,
                                                            browser=kind[0], update=kind[1])
                    runs[c].append(fps_c)
                    if kind == (False, True):
                        in_view.append((seconds, seconds * fps_c))
            fps = {c: statistics.median(v) for c, v in runs.items()}
            spread = {c: f"{fps[c]:.1f} ({min(v):.1f}-{max(v):.1f})" for c, v in runs.items()}
            cost = f" {1 - fps[columns[1]] / fps[columns[0]]:>14.0%}"
            if browser:
                cost += (f" {1 - fps['live view + page'] / fps['page open, not updated']:>11.0%}"
                         f" {1 - fps['live view + page'] / fps['without view']:>10.0%}")
            print(f"{trial.name:<14} {n_particles:>9} " + " ".join(f"{spread[c]:>31}" for c in columns) + cost,
                  flush=True)
            ms, share = (statistics.median(v) for v in zip(*in_view))
            print(f"{'':<14} {n_particles:>9} the live view's callback (no page): {1000 * ms:.1f} ms a frame, {share:.0%}"
                  " of the frame's time on the filter's thread (median)", flush=True)
        seconds = open_loop_seconds(trial)
        print(f"{trial.name}: before the filter, --view draws the open-loop physics prediction, {seconds:.1f} s for"
              f" {trial.steps} steps (not in the frames/s above)")
    print(f"(median and range of {args.repeats} runs of {args.frames} frames each, 320x240 video; cost (no page): the"
          " live view against none; cost (page): the live view's updates against the same page open but not"
          " updated; cost (all): the live view in a page against no view at all. The headless Chromium draws with"
          f" software WebGL on the same {os.cpu_count()} cores as the filter; load average {os.getloadavg()[0]:.1f}"
          " at the end: other work on the machine slows every column)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trials", nargs="*", help="trial directories with video (default: record one box trial)")
    parser.add_argument("--frames", type=int, default=60, help="frames per run (ours)")
    parser.add_argument("--baseline-frames", type=int, default=4, help="frames per run (pybullet baseline)")
    parser.add_argument("--particles", type=int, nargs="+", default=[100, 200, 500])
    parser.add_argument("--view", action="store_true",
                        help="time the live view (track --view) against none, instead of the pybullet baseline")
    parser.add_argument("--repeats", type=int, default=3, help="with --view: runs per column (default: 3)")
    args = parser.parse_args()
    tmp = None
    paths = [Path(p) for p in args.trials]
    if not paths:
        from sim.objects import load_object
        from sim.record import record_set
        from sim.scene import load_scene_config
        from sim.worlds import load_world

        tmp = tempfile.TemporaryDirectory(prefix="bench-track-")
        paths = record_set(tmp.name, load_object("box"), load_world("real"), load_scene_config(), trials=1, seed=7)
    if args.view:
        view_table(paths, args)
        if tmp is not None:
            tmp.cleanup()
        return 0
    # the steps after the finger reaches the object are the costly ones: start timing at step 0 anyway
    print(f"{'trial':<24} {'object':<9} {'particles':>9} {'ours (frames/s)':>16} {'ours, CPU':>10}"
          f" {'pybullet TinyRenderer (frames/s)':>33} {'speed-up':>9}")
    for i, path in enumerate(paths):
        trial = load_trial(path)
        frames = read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width, height=trial.camera.height)
        if i == 0:  # once, untimed: numba's compiled kernels load from their cache (or compile)
            start = time.perf_counter()
            frames_per_second(trial, frames, args.particles[0], 2, baseline=False)
            print(f"(one-time cost, untimed: {time.perf_counter() - start:.1f} s for the first 2-frame run)")
        for n_particles in args.particles:
            ours, ours_cpu = frames_per_second(trial, frames, n_particles, args.frames, baseline=False)
            base, _ = frames_per_second(trial, frames, n_particles, args.baseline_frames, baseline=True)
            print(f"{trial.name:<24} {trial.meta['object']['name']:<9} {n_particles:>9} {ours:>16.1f} {ours_cpu:>10.1f}"
                  f" {base:>33.2f} {ours / base:>8.0f}x", flush=True)
    import os

    print(f"(320x240 video; {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end: other work on"
          " the machine slows both columns)")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
