"""``pushtrack predict``: open-loop prediction of one trial (docs/design.md, other files)."""

from __future__ import annotations

import argparse
import time

from pushtrack.commands._predictor_options import add_predictor_options
from pushtrack.commands._view_options import add_view_options, check_view_options
from pushtrack.progress import Progress

HELP = "open-loop prediction of one trial"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "predict", help=HELP, description=(
            "Predict the whole object trajectory of a trial open loop, from its initial pose (the first line of"
            " object.txt) and the finger motion (finger.txt) only, and write it as a TUM file of T+1 poses."
            " With --samples K, also draw K trajectories from the predictor's distribution into"
            " P.samples.npz ('poses', shape (K, T+1, 4, 4)). With --view, watch the rollout in the browser step"
            " by step (docs/viewer.md)."))
    p.add_argument("trial", metavar="TRIAL", help="the trial directory")
    add_predictor_options(p)
    p.add_argument("--out", required=True, metavar="P.txt", help="the predicted trajectory (TUM)")
    p.add_argument("--samples", type=int, default=0, metavar="K", help="also draw K trajectories (default: 0)")
    add_view_options(p, run="the prediction", updated="step by step, its samples too")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    return p


def run(args: argparse.Namespace) -> int:
    import os
    from pathlib import Path

    from predictors.errors import BadInput
    from predictors.formats.trial import load_trial
    from pushtrack.registry import make_predictor

    if args.samples < 0:
        raise BadInput("--samples", f"must be 0 or more, got {args.samples}")
    if args.particles is not None and args.particles < 1:
        raise BadInput("--particles", f"must be at least 1, got {args.particles}")
    check_view_options(args)  # before the work, not after it
    predictor = make_predictor(args.predictor, model_path=args.model, with_physics=args.with_physics,
                               temperature=args.temperature, n_particles=args.particles,
                               config_path=args.physics_config, engine_config=args.engine_config)
    trial = load_trial(args.trial)
    out = Path(args.out)
    from predictors.formats.samples import samples_path
    from predictors.io import check_output_files

    extra = samples_path(out) if args.samples > 0 else None
    check_output_files([out, extra], inputs=[trial.path, args.model, args.physics_config])
    need = args.samples * (trial.steps + 1) * 16 * 8  # the samples' float64 poses
    if need > os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"):
        raise BadInput("--samples", f"{args.samples} samples of {trial.steps + 1} poses need {need / 2**30:.0f} GiB,"
                                    " more than this machine's memory")
    if args.view:
        from pushtrack.viewer.live import LiveView
        from pushtrack.viewer.scene import live_prediction_scene

        with LiveView(live_prediction_scene(trial, samples=args.samples), command="predict", unit="step",
                      host=args.host, port=args.port, paused=args.paused) as live:
            return _run(args, predictor, trial, out, extra, live)
    return _run(args, predictor, trial, out, extra, None)


def _run(args, predictor, trial, out, extra, live) -> int:
    """Predict (with ``live``, a :class:`pushtrack.viewer.live.LiveView`, shown as it runs) and write the files
    (``out``, and the samples to ``extra`` unless it is None)."""
    import numpy as np

    from predictors.formats.samples import samples_path, write_samples
    from predictors.formats.tum import format_tum
    from predictors.io import atomic_write_text, output_group
    from pushtrack.commands.demo import motion_summary

    options = {}
    if live is not None:
        live.begin("prediction")
        options["on_step"] = live.on_rollout_step
    with Progress(1, f"predict {trial.name} ({predictor.name})") as bar:
        start = time.perf_counter()
        prediction = predictor.predict(trial, rng=np.random.default_rng(args.seed), samples=args.samples,
                                       **options)
        seconds = time.perf_counter() - start
        bar.advance()
    # checked (format_tum refuses NaN) before anything is written
    text = format_tum(trial.t, prediction.T_world_object, header=f"pushtrack predict --predictor {predictor.name}")
    # P.txt and P.samples.npz are one run's group; an older run's samples beside a prediction without any go
    with output_group(out, [extra], stale=[samples_path(out)]):
        if extra is not None:
            write_samples(extra, prediction.samples)
        atomic_write_text(out, text)
    travel, turn, tilt = motion_summary(prediction.T_world_object)
    print(f"{'trial':<14} {'predictor':<10} {'steps':>5} {'travel [m]':>10} {'turn [deg]':>10} {'tilt [deg]':>10}"
          f" {'seconds':>8}")
    print(f"{trial.name:<14} {predictor.name:<10} {trial.steps:>5} {travel:>10.3f} {turn:>10.1f} {tilt:>10.1f}"
          f" {seconds:>8.2f}")
    summary = f"wrote {out}" + (f" and {extra} ({args.samples} samples)" if extra is not None else "")
    print(summary, flush=True)
    if live is not None:
        live.finish(summary)
        live.serve_until_stopped()
        print("pushtrack predict: stopped", flush=True)
    return 0
