"""Benchmark: frames per second of ``pushtrack track`` at 100, 200 and 500 particles on 320x240 video.

Side by side with the naive baseline: the same filter whose particle silhouettes are rendered one by one
with pybullet's TinyRenderer (sim/silhouette_baseline.py) instead of projected and filled with OpenCV.
Times the filter only (segmentation, motion model, rendering, likelihood, resampling), not video decoding,
nor building the motion model (the surface contact's look-up grid, about 0.5 s per object and process); the
first run is preceded by an untimed 2-frame one, whose time is printed (numba's kernels load from their cache).

    python bench/track.py [TRIAL ...] [--frames 60] [--baseline-frames 4]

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


def frames_per_second(trial, frames, n_particles: int, n_frames: int, *, baseline: bool,
                      seed: int = 0) -> tuple[float, float]:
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
          base_xyz=trial.meta["arm"]["base_xyz"], renderer=renderer)
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    if baseline:
        renderer.pybullet.close()
    return n_frames / elapsed, n_frames / cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trials", nargs="*", help="trial directories with video (default: record one box trial)")
    parser.add_argument("--frames", type=int, default=60, help="frames per run (ours)")
    parser.add_argument("--baseline-frames", type=int, default=4, help="frames per run (pybullet baseline)")
    parser.add_argument("--particles", type=int, nargs="+", default=[100, 200, 500])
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
