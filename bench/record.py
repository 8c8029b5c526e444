"""Seconds per recorded trial, with and without video (issue: ≤ 3 s with video, ≤ 0.3 s without).

Run: python bench/record.py [--trials N] [--object box]

Prints wall-clock and CPU seconds per trial (the CPU figure is what one core spends, independent of other
load on the machine), and where the time goes with video: physics, rendering, encoding.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from sim.objects import load_object
from sim.push import sample_push
from sim.record import record_set, simulate_push
from sim.scene import PushScene, load_scene_config
from predictors.formats.video import write_video
from sim.worlds import load_world


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--object", default="box")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    obj, world, cfg = load_object(args.object), load_world("real"), load_scene_config()
    print(f"pushtrack record: {args.trials} {args.object} trials, 150 steps at 15 Hz, physics at "
          f"{world.physics_hz:.0f} Hz")
    print(f"{'':<12} {'wall s/trial':>12} {'cpu s/trial':>12}")
    for video in (False, True):
        with tempfile.TemporaryDirectory() as out:
            w0, c0 = time.perf_counter(), time.process_time()
            record_set(out, obj, world, cfg, trials=args.trials, seed=args.seed, video=video)
            wall, cpu = (time.perf_counter() - w0) / args.trials, (time.process_time() - c0) / args.trials
        print(f"{'with video' if video else 'no video':<12} {wall:>12.3f} {cpu:>12.3f}")

    # where the time of one trial with video goes
    with PushScene(world, obj, cfg) as scene:
        plan = sample_push(np.random.default_rng(args.seed), obj, cfg, scene.finger, base_xyz=np.zeros(3))
        c0 = time.process_time()
        recording = simulate_push(scene, plan, video=False)
        physics = time.process_time() - c0
        c0 = time.process_time()
        for _ in range(151):
            scene.render()
        render = time.process_time() - c0
        with tempfile.TemporaryDirectory() as out:
            frames = [scene.render()[0]] * 151
            c0 = time.process_time()
            write_video(f"{out}/v.mp4", frames, fps=15)
            encode = time.process_time() - c0
    print(f"breakdown (cpu s): physics + arm control {physics:.3f}, 151 renders {render:.3f} "
          f"({render / 151 * 1000:.1f} ms each), mp4 encoding {encode:.3f}")
    assert recording is not None


if __name__ == "__main__":
    main()
