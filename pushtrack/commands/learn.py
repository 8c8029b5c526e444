"""``pushtrack learn``: train the learned experts (eq. 5, 6, 10) on recorded trials."""

from __future__ import annotations

import argparse

HELP = "train the learned experts on recorded trials"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "learn", help=HELP, description=(
            "Fit the kernel-density experts of the product of experts -- global (eq. 5), local contact (eq. 6)"
            " and environment contact (eq. 10) -- to the recorded finger.txt and object.txt of every trial in"
            " the given sets, with bandwidths chosen by leave-one-trial-out likelihood, and save them as an"
            " .npz model file (no pickle) that records the objects, the world and the number of trials. A trial"
            " known at its first and last steps only (pushtrack import zhou) trains with the steady motion"
            " between them, from the step the finger first touches (gap_fill in the settings; docs/poe.md)."))
    p.add_argument("sets", nargs="+", metavar="SET", help="sets (directories of trials) or single trials")
    p.add_argument("--out", required=True, metavar="M.npz", help="the model file")
    p.add_argument("--config", default=None, metavar="YAML",
                   help="settings of the experts (default: configs/predictors/poe.yaml)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the bandwidth fit (default: 0)")
    return p


def run(args: argparse.Namespace) -> int:
    import sys
    import time
    from pathlib import Path

    import numpy as np

    from predictors.errors import BadInput
    from predictors.io import check_output_files
    from predictors.poe import load_poe_settings, train, trial_training_data, trial_training_poses
    from predictors.formats.trial import load_trial, trial_dirs
    from pushtrack.progress import Progress

    out = Path(args.out)
    settings = load_poe_settings(args.config)
    paths = [p for s in args.sets for p in trial_dirs(s)]
    check_output_files([out], inputs=[*paths, args.config])
    trials = [load_trial(p) for p in paths]
    for trial in trials:
        if not trial.has_ground_truth:
            raise BadInput(trial.path / "object.txt", "no such file (training needs the recorded object motion)")
        trial_training_poses(trial, settings)  # every file checked before the long part starts
    start = time.perf_counter()
    data = []
    with Progress(len(trials), "learn: features") as bar:
        for trial in trials:
            data.append(trial_training_data(trial, settings))
            bar.advance(note=trial.name)
    model = train(trials, rng=np.random.default_rng(args.seed), settings=settings, data=data)
    model.save(out)
    sizes = ", ".join(f"{name} {kde.n} samples (sigma_p {kde.bandwidths.sigma_p * 1000:.2f} mm, ang"
                      f" {kde.bandwidths.ang:.0f}, h {np.array2string(np.unique(kde.bandwidths.h), precision=3)})" for name, kde in model.experts.items())
    print(f"trained on {model.n_trials} trials of {', '.join(model.objects)} ({model.world}) in"
          f" {time.perf_counter() - start:.1f} s: {sizes}", file=sys.stdout)
    filled = sum(not t.ground_truth_complete for t in trials)
    if filled:
        print(f"{filled} of {len(trials)} trials know the object's pose at some steps only: trained with the steady"
              " motion between their known poses (gap_fill: steady, docs/poe.md)")
    print(f"wrote {out}")
    return 0
