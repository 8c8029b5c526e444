"""``pushtrack view``: the browser viewer of a trial with its prediction, samples, track and particles."""

from __future__ import annotations

import argparse

HELP = "browser viewer of a trial, its prediction, samples, track and particles (viser)"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "view", help=HELP, description=(
            "Serve a 3-D view of a trial in the browser: the table, the arm at its recorded joints, the object at"
            " the ground truth (orange), the prediction (green) and the track (blue), predicted samples, the"
            " tracker's particles and the camera with its video frame, on a timeline with E_t plotted against the"
            " ground truth (and, beside a track, the filter's confidence and effective sample size). Ctrl-C stops"
            " it."))
    p.add_argument("trial", metavar="TRIAL", help="a trial directory")
    p.add_argument("--prediction", metavar="P.txt", help="a prediction (TUM, one pose per step)")
    p.add_argument("--samples", metavar="P.samples.npz",
                   help="predicted samples (pushtrack predict --samples): 'poses' (K, T+1, 4, 4)")
    p.add_argument("--track", metavar="TRACK.txt", help="a track (TUM, one pose per step)")
    p.add_argument("--particles-log", metavar="P.npz",
                   help="the tracker's particles (pushtrack track --particles-log): 'T_world_object'"
                        " (T+1, N, 4, 4), 'weights' (T+1, N), 't' (T+1,)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1, this machine only)")
    p.add_argument("--port", type=int, default=8080, help="port (default: 8080)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the 1000 object points E_t is measured on (default: the fixed seed of"
                        " pushtrack evaluate, so the plot agrees with it)")
    return p


def run(args: argparse.Namespace) -> int:
    from pushtrack.viewer.server import check_port, serve
    from pushtrack.viewer.scene import build_viewer_scene

    check_port(args.host, args.port)  # before the scene is built
    scene = build_viewer_scene(args.trial, prediction=args.prediction, samples=args.samples, track=args.track,
                               particles=args.particles_log,
                               **({} if args.seed is None else {"seed": args.seed}))
    try:
        serve(scene, host=args.host, port=args.port)
    except KeyboardInterrupt:  # before the server was up
        pass
    print("pushtrack view: stopped", flush=True)
    return 0
