"""``pushtrack bootstrap``: closed-loop tracking with bootstrap learning."""

from __future__ import annotations

import argparse

from pushtrack.commands._sweep_options import add_sweep_options, open_sweep

HELP = "closed-loop tracking with bootstrap learning"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "bootstrap", help=HELP, description=(
            "Bootstrap learning on a set of real-world trials with video. Round 0 tracks every training trial"
            " with the physics (Boltzmann) motion model; round k >= 1 learns the experts from round k-1's"
            " tracks (never from ground truth) and tracks again with the product of experts and physics. After"
            " each round the held-out trials (the set's last K) measure open-loop prediction E_av and E_f with"
            " and without physics, and tracking E_t; the same experts trained on the training trials' ground"
            " truth are the reference. Writes each round's model and tracks, DIR/bootstrap.json and"
            " DIR/bootstrap.png. Killed and run again with the same arguments, it resumes where it stopped, on"
            " whichever cluster."))
    p.add_argument("set", metavar="SET", help="a set of trials with video (pushtrack record)")
    p.add_argument("--rounds", type=int, required=True, metavar="R", help="learning rounds after round 0")
    p.add_argument("--holdout", type=int, default=None, metavar="K",
                   help="hold out the set's last K trials (default: a fifth, at least 1)")
    p.add_argument("--particles", type=int, default=200, metavar="N", help="tracking particles (default: 200)")
    p.add_argument("--physics-config", default=None, metavar="YAML",
                   help="physics constants of one's own (a pushtrack fit file, or any physics configuration):"
                        " the tracks combine it with configs/tracking.yaml's physics: section as pushtrack track"
                        " --physics-config does (the file's C_f, C_ff, C_a, kT, com_offset and support_rim, the"
                        " tracker's finger model and search), the held-out predictions with physics use it as"
                        " predict does. A file fitted on another object than the set's is refused")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="the run's directory")
    add_sweep_options(p)
    return p


def run(args: argparse.Namespace) -> int:
    from predictors.formats.trial import trial_dirs
    from predictors.io import output_directory
    from tracker.bootstrap import Bootstrap, BootstrapOptions
    from pushtrack.progress import Progress

    holdout = args.holdout if args.holdout is not None else max(1, len(trial_dirs(args.set)) // 5)
    bar: Progress | None = None

    def progress(done: int, total: int, note: str) -> None:
        nonlocal bar
        if bar is None:
            bar = Progress(total, "bootstrap")
        bar.advance(done - bar.done, note=note)

    # OUT is locked while the run writes it; a directory of other files is refused, a run's own is resumed
    with output_directory(args.out, ours=lambda out: (out / "plan.json").is_file(), what="bootstrap run"), \
            open_sweep(args) as sweep:
        run_ = Bootstrap(args.set, args.out, BootstrapOptions(rounds=args.rounds, holdout=holdout,
                                                              particles=args.particles, seed=args.seed,
                                                              physics_config=args.physics_config),
                         on_progress=progress, sweep=sweep)
        try:
            report = run_.run()
        finally:
            if bar is not None:
                bar.close()
    def number(value: float | None) -> str:
        return "    n/a" if value is None else f"{value:>7.3f}"

    print(f"{'held-out trials':<28} {'E_av':>7} {'E_f':>7} {'track E_t [mm]':>15}")
    for r in report["rounds"]:
        p = r["prediction"]
        label = f"round {r['round']} ({r['motion']})"
        print(f"{label:<28} {number(p['E_av'])} {number(p['E_f'])} {1000 * r['tracking']['E_t_mean']:>15.2f}")
    ref = report["ground_truth_trained"]["prediction"]
    print(f"{'ground-truth trained':<28} {number(ref['E_av'])} {number(ref['E_f'])}")
    print(f"wrote {args.out}/bootstrap.json and {args.out}/bootstrap.png")
    return 0
