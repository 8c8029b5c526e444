"""Tracking accuracy (issue 5): E_t (eq. 21) of ``pushtrack track`` against ground truth, per set.

    python bench/track_accuracy.py SET... [--particles 200] [--motion physics] [--dropout 40 70] [--jobs N]
        [--scheduler ADDRESS]

For each set (a directory of trials with video) prints the mean E_t over all frames and trials, the worst
frame, and how many trials were never lost (E_t < 2 cm at every frame). For a rotationally symmetric
object (the cylinder) it also prints both figures with the track's spin about the object's own axis
replaced by the true spin: what the tracker gets right of what the camera can see, since turning a
uniformly coloured cylinder about its axis changes no pixel, while E_t counts it. With ``--dropout A B`` frames
A..B (inclusive) are replaced by black frames and E_t at frame B is reported too. The tracker sees only
the video, the camera, the finger, the joints and the initial pose; ground truth is read here, after.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from pushtrack.commands._sweep_options import add_sweep_options, open_sweep

LOST = 0.02  # metres


def track_one(trial_data, particles: int, motion: str, seed: int, dropout: tuple[int, int] | None) -> dict:
    """A piece: track one trial (its files, as data) and score the track."""
    from predictors.sweep import unpacked

    with unpacked(trial_data) as path:
        return _track_one(path, particles, motion, seed, dropout)


def _track_one(path, particles: int, motion: str, seed: int, dropout: tuple[int, int] | None) -> dict:
    from predictors.metrics import errors_and_ranges, metric_points
    from predictors.formats.trial import load_trial
    from tracker.settings import load_tracking_settings
    from tracker.spin.symmetry import symmetry_axis_from_mesh, with_spin_of
    from tracker.tracking import motion_model, track_trial
    from predictors.formats.video import read_video

    trial = load_trial(path)
    frames = read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width, height=trial.camera.height)
    if dropout is not None:
        a, b = dropout
        frames = [np.zeros_like(f) if a <= k <= b else f for k, f in enumerate(frames)]
    rng = np.random.default_rng(seed)
    model = motion_model(motion, trial.mesh, trial.finger, rng=rng, trial=trial)
    result = track_trial(trial, model, n_particles=particles, rng=rng, frames=frames)
    T_true = trial.ground_truth()
    E, _ = errors_and_ranges(result.T_world_object, T_true, metric_points(trial.mesh))
    # a symmetric object's spin about its axis, which no silhouette shows, taken from the truth
    E_seen = None
    spin = getattr(model, "spin", None)  # the physics motion model has found the axis already
    if spin is not None:
        axis = spin.axis
    else:  # found as the tracker finds it
        s = load_tracking_settings().spin
        axis = symmetry_axis_from_mesh(trial.mesh, rng=np.random.default_rng(0), points=s.symmetry_points,
                                       tolerance=s.symmetry_tolerance)
    if axis is not None:
        centre = np.asarray(trial.mesh.center_mass, dtype=float)
        T_spun = with_spin_of(result.T_world_object, T_true, axis, centre)
        E_seen, _ = errors_and_ranges(T_spun, T_true, metric_points(trial.mesh))
    return {"trial": trial.name, "object": trial.meta["object"]["name"], "E": E, "E_seen": E_seen}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sets", nargs="+")
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--motion", default="physics")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dropout", type=int, nargs=2, default=None, metavar=("A", "B"))
    add_sweep_options(parser)
    args = parser.parse_args()
    from predictors.errors import BadInput
    from predictors.formats.trial import trial_dirs
    from predictors.sweep import Piece, pack_directory
    from pushtrack.progress import Progress

    try:
        sets = {s: [str(p) for p in trial_dirs(s)] for s in args.sets}
    except BadInput as exc:
        print(f"track_accuracy: {exc}", file=sys.stderr)
        return 2
    dropout = tuple(args.dropout) if args.dropout else None
    print(f"motion={args.motion} particles={args.particles} seed={args.seed} dropout={dropout}")
    print(f"{'set':<28} {'trials':>6} {'mean E_t (mm)':>14} {'worst E_t (mm)':>15} {'never lost':>11}"
          + (f" {'E_t at ' + str(dropout[1]) + ' (mm)':>16}" if dropout else ""))
    with open_sweep(args) as sweep:
        for s, paths in sets.items():
            try:
                pieces = [Piece(f"track {p}", track_one, (pack_directory(p), args.particles, args.motion, args.seed,
                                                          dropout)) for p in paths]
                with Progress(len(paths), f"track {Path(s).name}") as bar:
                    results = sweep.run(pieces, on_done=lambda i, piece, r: bar.advance(note=Path(paths[i]).name))
            except BadInput as exc:  # a trial that will not load: say which, as the CLI does
                print(f"track_accuracy: {exc}", file=sys.stderr)
                return 2
            E = np.stack([r["E"] for r in results])
            kept = int(np.sum(E.max(axis=1) < LOST))
            worst = [f"{r['trial']}:{r['E'].max() * 1000:.0f}" for r in results if r["E"].max() >= LOST]
            line = (f"{Path(s).name:<28} {len(results):>6} {E.mean() * 1000:>14.2f} {E.max() * 1000:>15.1f}"
                    f" {kept:>5}/{len(results):<5}")
            if dropout:
                line += f" {np.mean(E[:, dropout[1]]) * 1000:>16.1f}"
            print(line + (f"  lost: {' '.join(worst)}" if worst else ""), flush=True)
            if all(r["E_seen"] is not None for r in results):
                seen = np.stack([r["E_seen"] for r in results])
                print(f"{'  spin from the truth':<28} {len(results):>6} {seen.mean() * 1000:>14.2f}"
                      f" {seen.max() * 1000:>15.1f} {int(np.sum(seen.max(axis=1) < LOST)):>5}/{len(results):<5}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
