"""The viewer's server-side cost: building a scene, and moving every handle to a new step.

Usage:  python bench/view.py [--trial recordings/sample/trial_0001] [--samples 100] [--particles 500] [--seed 0]

Makes a synthetic prediction (the ground truth drifting 3 cm), K samples and N particles per frame for the trial,
then times build_viewer_scene (reads the video, computes E_t for the prediction and every sample) and
SceneViewer.set_step on a real viser server with no browser connected (what one tick of play costs the server;
drawing in the browser is not measured). Wall-clock seconds; the machine may be shared.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trial", default="recordings/sample/trial_0001")
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--particles", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import socket

    import viser

    from predictors.formats.particle_log import ParticleLog, write_particle_log
    from predictors.formats.samples import write_samples
    from predictors.formats.tum import read_tum, write_tum
    from pushtrack.viewer.server import SceneViewer
    from pushtrack.viewer.scene import build_viewer_scene

    rng = np.random.default_rng(args.seed)
    trial = Path(args.trial)
    t, T = read_tum(trial / "object.txt")
    with tempfile.TemporaryDirectory(prefix="pushtrack-bench-view-") as tmp:
        tmp = Path(tmp)
        P = T.copy()
        P[:, 0, 3] += np.linspace(0, 0.03, len(T))
        write_tum(tmp / "p.txt", t, P)
        S = np.repeat(P[None], args.samples, axis=0)
        S[:, :, :3, 3] += rng.normal(0, 0.01, (args.samples, 1, 3)) * np.linspace(0, 1, len(T))[:, None]
        write_samples(tmp / "p.samples.npz", S)
        particles = np.repeat(T[:, None], args.particles, axis=1)
        particles[:, :, :3, 3] += rng.normal(0, 0.005, (len(T), args.particles, 3))
        weights = np.full((len(T), args.particles), 1.0 / args.particles)
        write_particle_log(tmp / "particles.npz", ParticleLog(particles, weights, t))
        start = time.perf_counter()
        scene = build_viewer_scene(trial, prediction=tmp / "p.txt", samples=tmp / "p.samples.npz",
                                   particles=tmp / "particles.npz")
        build = time.perf_counter() - start

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        start = time.perf_counter()
        viewer = SceneViewer(server, scene)
        setup = time.perf_counter() - start
        start = time.perf_counter()
        for k in range(1, scene.steps + 1):
            viewer.set_step(k)
        per_step = (time.perf_counter() - start) / scene.steps
    finally:
        server.stop()
    print(f"trial {trial} ({scene.steps} steps, video {scene.frames is not None}), "
          f"{args.samples} samples, {args.particles} particles per frame")
    print(f"{'build_viewer_scene':<28} {build:8.3f} s")
    print(f"{'SceneViewer (all handles)':<28} {setup:8.3f} s")
    print(f"{'set_step, mean of ' + str(scene.steps):<28} {1000 * per_step:8.2f} ms"
          f"   (one tick of play at 15 Hz has {1000 / 15:.1f} ms)")


if __name__ == "__main__":
    main()
