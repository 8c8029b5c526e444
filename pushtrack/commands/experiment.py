"""``pushtrack experiment``: the paper's Fig. 9 on our two worlds, and the novel-object transfer."""

from __future__ import annotations

import argparse

from pushtrack.commands._sweep_options import add_sweep_options, open_sweep

HELP = "the paper's Fig. 9 (and the novel-object transfer) with a table and a chart"


def _objects(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError("give at least one object name, e.g. box,cylinder")
    return names


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "experiment", help=HELP, description=(
            "fig9: for each object, record N real-world and N virtual-world trials (same push plans, no video),"
            " run K-fold cross-validation on the real ones -- each fold trains the learned experts on the other"
            " folds' real trials, or on the virtual trials of the same pushes, and predicts the held-out real"
            " fold with real+multi, real+physics, virtual+physics, virtual+multi, physics, real+fitted and"
            " virtual+fitted (physics fitted on the fold's real, or virtual, training trials within the config's"
            " fit: budget), engine and static -- and write DIR/fig9.json, DIR/fig9.md and DIR/fig9.png. transfer: train on real trials of"
            " box and cylinder, predict real trials of polyflap and tallbox, learned-only against with-physics;"
            " DIR/transfer.json, .md and .png."))
    p.add_argument("name", choices=["fig9", "transfer"], help="which experiment")
    p.add_argument("--config", default=None, metavar="YAML", help="default: configs/fig9.yaml")
    p.add_argument("--objects", type=_objects, default=None, metavar="A,B",
                   help="fig9: objects (default from the config: box, cylinder, polyflap, tallbox)")
    p.add_argument("--trials", type=int, default=None, metavar="N", help="fig9: real trials per object")
    p.add_argument("--folds", type=int, default=None, metavar="K", help="fig9: cross-validation folds")
    p.add_argument("--physics-config", default=None, metavar="YAML",
                   help="physics constants of one's own (a pushtrack fit file, or any physics configuration) for"
                        " the physics and +physics configurations (transfer: physics and with-physics), and where"
                        " fig9's fits start; a file fitted on one object is refused when the experiment predicts"
                        " another (default: the config's physics_config, else configs/predictors/physics.yaml)")
    p.add_argument("--seed", type=int, default=None, metavar="S", help="random seed (folds, fits, DE)")
    p.add_argument("--out", required=True, metavar="DIR", help="where the report, the chart and the trials go")
    add_sweep_options(p)
    return p


def run(args: argparse.Namespace) -> int:
    from predictors.io import output_directory
    from pushtrack.experiments import fig9

    cfg = fig9.load_fig9_config(args.config, objects=args.objects, trials=args.trials, folds=args.folds,
                                seed=args.seed, physics_config=args.physics_config)
    for name in (cfg.objects if args.name == "fig9" else cfg.transfer_train + cfg.transfer_test):
        from sim.objects import load_object

        load_object(name)  # an unknown object is bad input before any long work
    # a physics file that cannot be read, or that was fitted on another object, too
    fig9.load_experiment_physics(cfg, cfg.objects if args.name == "fig9" else cfg.transfer_test)
    with output_directory(args.out, ours=_ours, what="pushtrack experiment's directory") as out:
        return _run(args, cfg, out)


OUTPUTS = {"sets", "fig9.json", "fig9.md", "fig9.png", "transfer.json", "transfer.md", "transfer.png"}


def _ours(out) -> bool:
    """Whether a directory holds only what an experiment writes (a killed or earlier run's)."""
    return {p.name for p in out.iterdir() if not p.name.startswith(".")} <= OUTPUTS


def _run(args: argparse.Namespace, cfg, out) -> int:
    import sys

    from predictors.io import atomic_write_json, atomic_write_text
    from pushtrack.experiments import fig9, transfer
    from pushtrack.progress import Progress

    if args.name == "fig9":
        with open_sweep(args) as sweep, Progress(fig9.count_pieces(cfg), "experiment fig9") as bar:
            report = fig9.run_fig9(cfg, out, sweep=sweep, progress=bar)
        atomic_write_json(out / "fig9.json", report)
        table = fig9.fig9_markdown(report)
        atomic_write_text(out / "fig9.md", table)
        fig9.bar_chart(out / "fig9.png", {n: o["configs"] for n, o in report["objects"].items()}, fig9.CONFIGS,
                       "Fig. 9 on our worlds: predicting real trials (lower is better)")
    else:
        with open_sweep(args) as sweep, Progress(transfer.count_pieces(cfg), "experiment transfer") as bar:
            report = transfer.run_transfer(cfg, out, sweep=sweep, progress=bar)
        atomic_write_json(out / "transfer.json", report)
        table = transfer.transfer_markdown(report)
        atomic_write_text(out / "transfer.md", table)
        fig9.bar_chart(out / "transfer.png", {n: o["configs"] for n, o in report["objects"].items()},
                       transfer.TRANSFER_ORDER, f"Novel objects, experts trained on {', '.join(cfg.transfer_train)}")
    print(table, file=sys.stdout)
    print(f"wrote {out / (args.name + '.json')}, {out / (args.name + '.md')}, {out / (args.name + '.png')}")
    return 0
