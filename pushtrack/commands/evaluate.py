"""``pushtrack evaluate``: E_av and E_f (eq. 23, 24) of a predictor over trials."""

from __future__ import annotations

import argparse

from pushtrack.commands._predictor_options import add_predictor_options
from pushtrack.commands._sweep_options import add_sweep_options, open_sweep

HELP = "E_av and E_f of a predictor over trials"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "evaluate", help=HELP, description=(
            "Predict every trial of the given sets open loop and score the predictions against the ground truth"
            " with the paper's normalised average error E_av (eq. 23) and normalised final error E_f (eq. 24),"
            " on 1000 points drawn once inside the object, and the final errors of the object frame's origin"
            " and yaw. Steps with range R_t < 1 mm are left out of the average; trials whose object never moves"
            " 1 mm are left out and counted separately. A trial whose ground truth is known at its first and"
            " last step only (meta.json ground_truth_steps, e.g. pushtrack import zhou) scores E_f and the final"
            " errors; E_av is not available for it (it is not scored against an interpolation)."))
    p.add_argument("sets", nargs="+", metavar="SET", help="sets (directories of trials) or single trials")
    add_predictor_options(p)
    p.add_argument("--json", default=None, metavar="R.json", help="also write the report as JSON")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--quiet", action="store_true", help="print only the summary, not every trial")
    add_sweep_options(p)
    return p


def evaluate_trials(paths: list, predictor, *, seed: int, progress_label: str | None = None,
                    sweep=None) -> dict:
    """Predict and score trials; the report of ``evaluate --json`` (docs/design.md, the command line).

    Args:
        paths: trial directories.
        predictor: a :class:`predictors.predictor.Predictor`.
        seed: trial i is predicted with ``default_rng([seed, i])``.
        progress_label: draw a progress bar on stderr with this label (None: no bar).
        sweep: where the trials are predicted, one piece each (a :class:`predictors.sweep.Sweep`; default:
            in this process). The report does not depend on it, but for its timing fields.

    Returns:
        ``{"predictor", "n_trials", "n_scored", "n_unmoved", "n_endpoint_only", "E_av", "E_f",
        "final_position_error_m", "final_yaw_error_rad", "seconds_per_trial"`` (wall clock),
        ``"cpu_seconds_per_trial", "per_trial"}``; E_av is the mean over the trials with every step known.
    """
    from predictors.formats.trial import load_trial
    from predictors.metrics import score_set
    from predictors.sweep import Piece, Sweep, pack_directory
    from pushtrack.progress import Progress

    trials = [load_trial(p) for p in paths]  # validate everything before the long work
    for trial in trials:
        trial.known_ground_truth()
    sweep = sweep if sweep is not None else Sweep(jobs=1)
    shared = sweep.share(predictor)
    pieces = [Piece(f"{predictor.name} predicted {trial.path}", _evaluate_one,
                    (shared, pack_directory(trial.path, hollow=_video(trial)), seed, i))
              for i, trial in enumerate(trials)]
    bar = Progress(len(trials), progress_label) if progress_label else None

    def advance(i: int, piece: Piece, result: tuple) -> None:
        if bar:
            bar.advance(note=trials[i].name)

    try:
        results = sweep.run(pieces, on_done=advance)
    finally:
        if bar:
            bar.close()
    scores = [score for score, _, _ in results]
    per_trial = [{"trial": str(trial.path), "E_av": score.E_av, "E_f": score.E_f,
                  "steps_used": score.steps_used, "moved": score.moved, "E_av_available": not score.endpoint_only,
                  "final_position_error_m": score.final_position_error,
                  "final_yaw_error_rad": score.final_yaw_error} for trial, score in zip(trials, scores)]
    seconds, cpu = sum(r[1] for r in results), sum(r[2] for r in results)
    total = score_set(scores)
    note = ("steps with R_t < 1 mm are left out of E_av; trials that never move 1 mm are left out and counted in"
            " n_unmoved")
    if total.n_endpoint_only:
        note += (f"; E_av is not available for the {total.n_endpoint_only} trials whose ground truth is known at"
                 " the first and last step only (they score E_f and the final errors)")
    return {"predictor": predictor.name, "n_trials": total.n_trials, "n_scored": total.n_scored,
            "n_unmoved": total.n_unmoved, "n_endpoint_only": total.n_endpoint_only, "E_av": total.E_av,
            "E_f": total.E_f, "final_position_error_m": total.final_position_error,
            "final_yaw_error_rad": total.final_yaw_error,
            "seconds_per_trial": seconds / max(len(trials), 1),
            "cpu_seconds_per_trial": cpu / max(len(trials), 1),
            "note": note, "per_trial": per_trial}


def _video(trial) -> tuple[str, ...]:
    """The trial's video, which no predictor reads: it travels empty."""
    return () if trial.video is None else (trial.video.name,)


def _evaluate_one(predictor, trial_data, seed: int, i: int) -> tuple:
    """A piece: predict trial i with ``default_rng([seed, i])`` and score it; the score and the prediction's
    wall and CPU seconds."""
    import time

    import numpy as np

    from predictors.formats.trial import load_trial
    from predictors.metrics import score_endpoints, score_trial
    from predictors.sweep import unpacked

    with unpacked(trial_data) as path:
        trial = load_trial(path)
        steps, T_true = trial.known_ground_truth()
    start, start_cpu = time.perf_counter(), time.process_time()
    prediction = predictor.predict(trial, rng=np.random.default_rng([seed, i]))
    seconds, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    points = _metric_points(trial.mesh)
    if trial.ground_truth_complete:
        score = score_trial(prediction.T_world_object, T_true, points)
    else:  # known at a few steps: score the last one (eq. 24), never an interpolation (no E_av)
        score = score_endpoints(prediction.T_world_object[steps[-1]], T_true[0], T_true[-1], points)
    return score, seconds, cpu


_POINTS_OF: dict[bytes, object] = {}


def _metric_points(mesh):
    """metric_points of a mesh, drawn once per process: a set of imported pushes shares one mesh (0.66 s for a
    128-gon), and the points depend on the mesh alone (a fixed seed)."""
    import hashlib

    from predictors.metrics import metric_points

    key = hashlib.sha1(mesh.vertices.tobytes() + mesh.faces.tobytes()).digest()
    if key not in _POINTS_OF:
        _POINTS_OF[key] = metric_points(mesh)
    return _POINTS_OF[key]


def _fmt(x: float | None, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if x is None else f"{x * scale:.{digits}f}"


def _fmt_av(row: dict) -> str:
    return _fmt(row["E_av"]) if row.get("E_av_available", True) else "n/a"


def run(args: argparse.Namespace) -> int:
    import math

    from predictors.io import atomic_write_json, check_output_files
    from predictors.errors import BadInput
    from pushtrack.registry import make_predictor
    from predictors.formats.trial import trial_dirs

    if args.particles is not None and args.particles < 1:
        raise BadInput("--particles", f"must be at least 1, got {args.particles}")
    predictor = make_predictor(args.predictor, model_path=args.model, with_physics=args.with_physics,
                               temperature=args.temperature, n_particles=args.particles,
                               config_path=args.physics_config, engine_config=args.engine_config)
    paths = [p for s in args.sets for p in trial_dirs(s)]
    check_output_files([args.json], inputs=[*paths, args.model, args.physics_config])
    with open_sweep(args) as sweep:
        report = evaluate_trials(paths, predictor, seed=args.seed, progress_label=f"evaluate {predictor.name}",
                                 sweep=sweep)
    deg = 180 / math.pi
    if not args.quiet:
        print(f"{'trial':<40} {'E_av':>7} {'E_f':>7} {'pos mm':>7} {'yaw deg':>7}")
        for row in report["per_trial"]:
            print(f"{row['trial'][-40:]:<40} {_fmt_av(row):>7} {_fmt(row['E_f']):>7}"
                  f" {_fmt(row['final_position_error_m'], 1000, 2):>7} {_fmt(row['final_yaw_error_rad'], deg, 2):>7}")
    endpoint_only = report["n_endpoint_only"] == report["n_trials"]
    print(f"{'predictor':<10} {'trials':>6} {'scored':>6} {'unmoved':>7} {'E_av':>7} {'E_f':>7} {'pos mm':>7}"
          f" {'yaw deg':>7} {'s/trial':>8}")
    print(f"{report['predictor']:<10} {report['n_trials']:>6} {report['n_scored']:>6} {report['n_unmoved']:>7}"
          f" {'n/a' if endpoint_only else _fmt(report['E_av']):>7} {_fmt(report['E_f']):>7}"
          f" {_fmt(report['final_position_error_m'], 1000, 2):>7} {_fmt(report['final_yaw_error_rad'], deg, 2):>7}"
          f" {report['seconds_per_trial']:>8.2f}")
    print("(steps with R_t < 1 mm left out of E_av; trials that never move 1 mm left out and counted as unmoved;"
          " pos/yaw: the final errors of the object frame's origin and yaw, means over all trials)")
    if report["n_endpoint_only"]:
        print(f"E_av not available for {report['n_endpoint_only']} of {report['n_trials']} trials: their ground truth"
              " is known at the first and last step only (meta.json ground_truth_steps); they score E_f and the"
              " final errors")
    if args.json is not None:
        atomic_write_json(args.json, report)
    return 0
