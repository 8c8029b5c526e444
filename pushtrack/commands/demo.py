"""``pushtrack demo``: the main job end to end on the built-in default scene."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pushtrack.progress import Progress

HELP = "the main job end to end on the built-in default scene"
DEFAULT_TRIALS = 3


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "demo", help=HELP, description=(
            "Record a small set of real-world box pushes with video (the built-in default scene), print what"
            " happened in each (how far the box travelled, turned and tilted), predict every trial open loop"
            " with the physics, engine and static predictors and print their E_av and E_f (eq. 23, 24), then"
            " track the object through the first trial's video with the particle filter (physics motion model,"
            " 200 particles) and print its error against the ground truth. Writes OUT/trials/,"
            " OUT/tracks/trial_0000.txt and OUT/tracks/trial_0000.overlay.mp4 (track orange, open-loop"
            " prediction green)."))
    p.add_argument("--out", default="pushtrack-demo", metavar="DIR", help="where to write (default: ./pushtrack-demo)")
    p.add_argument("--object", default="box", metavar="NAME", help="object (default: box)")
    p.add_argument("--trials", type=int, default=DEFAULT_TRIALS, metavar="N", help=f"trials (default: {DEFAULT_TRIALS})")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--view", action="store_true", help="then open the browser viewer on the first trial and its physics prediction (Ctrl-C stops)")
    p.add_argument("--port", type=int, default=8080, help="the viewer's port with --view (default: 8080)")
    return p


def motion_summary(T: np.ndarray) -> tuple[float, float, float]:
    """Travel (m), yaw change (deg) and final tilt (deg) of a trajectory, array, shape (T+1, 4, 4)."""
    from predictors.se3 import rotation_angle, tilt_angle, invert_transform

    travel = float(np.linalg.norm(T[-1, :3, 3] - T[0, :3, 3]))
    turn = float(np.degrees(rotation_angle(invert_transform(T[0]) @ T[-1])))
    tilt = float(np.degrees(tilt_angle(T[-1])))
    return travel, turn, tilt


def run(args: argparse.Namespace) -> int:
    from predictors.errors import BadInput
    from predictors.io import output_directory
    from sim.objects import load_object
    from sim.scene import load_scene_config
    from sim.worlds import load_world

    if args.trials < 1:
        raise BadInput("--trials", f"must be at least 1, got {args.trials}")
    if args.view:  # before the work, not after it
        from pushtrack.viewer.server import check_port

        check_port("127.0.0.1", args.port)
    obj, world, cfg = load_object(args.object), load_world("real"), load_scene_config()
    with output_directory(args.out, ours=lambda d: {p.name for p in d.iterdir() if not p.name.startswith(".")}
                          <= {"trials", "tracks", "predictions"}, what="pushtrack demo's directory") as out:
        return _run(args, out, obj, world, cfg)


def _run(args: argparse.Namespace, out: Path, obj, world, cfg) -> int:
    from predictors.formats.trial import load_trial
    from sim.record import check_set_matches, record_set

    if (out / "trials").is_dir():  # an earlier demo's: the same seed and object, or refused (no mixed set)
        check_set_matches(out / "trials", obj=obj, world=world, cfg=cfg, seed=args.seed, video=True)
    with Progress(args.trials, f"demo: record {obj.name} (real)") as bar:
        paths = record_set(out / "trials", obj, world, cfg, trials=args.trials, seed=args.seed,
                           on_trial=lambda i, p: bar.advance(note=p.name))
    print(f"{'trial':<12} {'travel [m]':>10} {'turn [deg]':>10} {'tilt [deg]':>10}")
    for path in paths:
        travel, turn, tilt = motion_summary(load_trial(path).ground_truth())
        print(f"{path.name:<12} {travel:>10.3f} {turn:>10.1f} {tilt:>10.1f}")
    print(f"trials with video in {out / 'trials'}")
    print_prediction_table(paths, seed=args.seed)
    track_first_trial(paths[0], out / "tracks", seed=args.seed)
    if args.view:
        view_first_trial(paths[0], out / "predictions", seed=args.seed, port=args.port)
    return 0


VIEW_SAMPLES = 10
TRACK_PARTICLES = 200


def track_first_trial(trial_path: Path, tracks: Path, *, seed: int) -> None:
    """Track the first trial's video as ``pushtrack track`` does, and print E_t (eq. 21) of the track."""
    from predictors.metrics import errors_and_ranges, metric_points
    from predictors.formats.trial import load_trial
    from predictors.formats.tum import read_tum
    from pushtrack.cli import main as pushtrack

    track = tracks / f"{trial_path.name}.txt"
    code = pushtrack(["track", str(trial_path), "--particles", str(TRACK_PARTICLES), "--seed", str(seed),
                      "--out", str(track), "--overlay", str(tracks / f"{trial_path.name}.overlay.mp4")])
    if code != 0:
        raise RuntimeError(f"tracking {trial_path} failed with status {code}")
    trial = load_trial(trial_path)
    E, _ = errors_and_ranges(read_tum(track)[1], trial.ground_truth(), metric_points(trial.mesh))
    print(f"track {trial.name}: E_t mean {1000 * E.mean():.1f} mm, final {1000 * E[-1]:.1f} mm, worst"
          f" {1000 * E.max():.1f} mm over {len(E)} frames ({TRACK_PARTICLES} particles, physics motion model)")


def view_first_trial(trial_path: Path, predictions: Path, *, seed: int, port: int) -> None:
    """Predict the first trial with physics (as the table did, plus samples), save it, and serve the viewer."""
    from predictors.formats.samples import samples_path, write_samples
    from predictors.formats.trial import load_trial
    from predictors.formats.tum import write_tum
    from predictors.io import output_group
    from pushtrack.registry import make_predictor
    from pushtrack.viewer.scene import build_viewer_scene
    from pushtrack.viewer.server import serve

    trial = load_trial(trial_path)
    with Progress(1, f"demo: predict {trial.name} with {VIEW_SAMPLES} samples for the viewer") as bar:
        prediction = make_predictor("physics").predict(trial, rng=np.random.default_rng([seed, 0]),
                                                       samples=VIEW_SAMPLES)
        bar.advance()
    predictions.mkdir(parents=True, exist_ok=True)
    out = predictions / f"{trial.name}.physics.txt"
    with output_group(out, [samples_path(out)]):  # the prediction and its samples: one run's
        write_samples(samples_path(out), prediction.samples)
        write_tum(out, trial.t, prediction.T_world_object, header="pushtrack demo --predictor physics")
    print(f"wrote {out} and {samples_path(out)}", flush=True)
    try:
        serve(build_viewer_scene(trial, prediction=out, samples=samples_path(out)), host="127.0.0.1", port=port)
    except KeyboardInterrupt:  # before the server was up
        pass
    print("pushtrack view: stopped", flush=True)


def print_prediction_table(paths: list[Path], *, seed: int) -> None:
    """Evaluate physics, engine and static on the trials and print E_av / E_f side by side."""
    from pushtrack.registry import make_predictor
    from pushtrack.commands.evaluate import evaluate_trials

    rows = []
    for name in ("physics", "engine", "static"):
        rows.append(evaluate_trials(paths, make_predictor(name), seed=seed, progress_label=f"demo: predict ({name})"))
    fmt = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    print(f"{'predictor':<10} {'E_av':>7} {'E_f':>7} {'s/trial':>8} {'scored':>6}")
    for r in rows:
        print(f"{r['predictor']:<10} {fmt(r['E_av']):>7} {fmt(r['E_f']):>7} {r['seconds_per_trial']:>8.2f}"
              f" {r['n_scored']:>3}/{r['n_trials']}")
    print("(open loop, 150 steps; steps with R_t < 1 mm left out of E_av; static scores 1 by construction)")
