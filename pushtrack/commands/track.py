"""``pushtrack track``: particle-filter tracking of a pushed object in a video."""

from __future__ import annotations

import argparse
import sys

from pushtrack.commands._view_options import add_view_options, check_view_options

HELP = "track the object through a video with a particle filter"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "track", help=HELP, description=(
            "Track a pushed object through a video with a particle filter: the motion model is the"
            " minimum-energy (Boltzmann) expert (with --motion poe --model M.npz, the learned product of experts),"
            " the observation model compares each particle's projected silhouette with the object's pixels,"
            " found by colour in the RGB frames, leaving out the pixels the arm and finger hide (drawn from the"
            " joint angles). Writes the track in the TUM format (line 0 = the initial pose) and, beside it,"
            " TRACK.txt.confidence.txt with the filter's confidence per step. With --view, watch it in the"
            " browser while it runs (docs/viewer.md)."))
    p.add_argument("trial", metavar="TRIAL", help="a trial directory (meta.json, finger.txt, object.txt line 1, ...)")
    p.add_argument("--video", default=None, metavar="V", help="the video (default: the trial's video.mp4)")
    p.add_argument("--camera", default=None, metavar="C.json",
                   help="the calibration: JSON holding a camera object {width, height, K, T_world_camera}"
                        " (OpenCV convention), alone or under the key \"camera\" (default: the trial's)")
    p.add_argument("--particles", type=int, default=200, metavar="N", help="particles (default: 200)")
    p.add_argument("--motion", default="physics", metavar="physics|poe|cv",
                   help="motion model: physics (the Boltzmann expert; default), poe (with --model), or cv"
                        " (a constant-velocity random walk, the baseline)")
    p.add_argument("--model", default=None, metavar="M.npz", help="the learned experts, for --motion poe")
    p.add_argument("--physics-config", default=None, metavar="YAML",
                   help="physics constants of one's own (a pushtrack fit file, or any physics configuration):"
                        " the filter's expert takes this file's configuration, with the keys of configs/"
                        "tracking.yaml's physics: section replaced by the tracker's values except the fitted"
                        " constants C_f, C_ff, C_a, kT, com_offset and support_rim, which stay the file's (so"
                        " the tracker keeps its surface finger model, contact distance and differential"
                        " evolution); the overlay's open-loop prediction uses the file as predict does. A file"
                        " fitted on another object is refused (default: the tracker's own, docs/track.md)")
    p.add_argument("--no-observe", action="store_true", help="run the same filter open-loop (ignore the video)")
    p.add_argument("--out", required=True, metavar="TRACK.txt", help="the track (TUM format)")
    p.add_argument("--overlay", default=None, metavar="O.mp4",
                   help="write the video with the track (orange) and the open-loop prediction (green) as wireframes")
    p.add_argument("--particles-log", default=None, metavar="P.npz",
                   help="save every step's particles before resampling and their weights (for pushtrack view):"
                        " 'T_world_object' (T+1, N, 4, 4), 'weights' (T+1, N), 't' (T+1,)")
    p.add_argument("--sharpness", type=float, default=None,
                   help="log-likelihood per unit of silhouette IoU (default: configs/tracking.yaml's"
                        " observation.sharpness, 40)")
    add_view_options(p, run="the filter", updated="every frame")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    return p


def open_loop_physics(trial, seed: int, *, on_step=None, config=None):
    """The open-loop prediction of the physics expert (the overlay's and the live view's green), array,
    shape (T+1, 4, 4); its own generators, seeded with ``seed``, leave the filter's draws alone. ``config``:
    the expert's constants (``--physics-config``, as ``predict`` reads them; default: the shipped ones)."""
    import numpy as np

    from predictors.physics import PhysicsExpert
    from predictors.rollout import rollout_most_likely

    expert = PhysicsExpert(trial.mesh, trial.finger, config=config, rng=np.random.default_rng(seed))
    T_open, _ = rollout_most_likely(expert, trial.T_world_object_initial, trial.T_world_finger,
                                    rng=np.random.default_rng(seed), on_step=on_step)
    return T_open


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from predictors.errors import BadInput
    from predictors.formats.camera import read_camera
    from predictors.formats.confidence import confidence_path
    from predictors.formats.trial import load_trial
    from predictors.formats.video import VIDEO_SUFFIXES, read_video
    from predictors.io import check_output_files
    from tracker.tracking import MOTIONS

    if args.particles < 1:
        raise BadInput("--particles", f"must be at least 1, got {args.particles}")
    if args.motion not in MOTIONS:
        raise BadInput("--motion", f"must be one of {', '.join(MOTIONS)}, got {args.motion!r}")
    if args.sharpness is not None and (not np.isfinite(args.sharpness) or args.sharpness <= 0):
        raise BadInput("--sharpness", f"must be a positive number, got {args.sharpness}")
    check_view_options(args)  # before the work, not after it
    out = Path(args.out)
    trial = load_trial(args.trial)
    physics = None
    if args.physics_config is not None:
        from predictors.physics import load_physics_config
        from predictors.physics.config import check_fitted_object

        physics = load_physics_config(args.physics_config)
        check_fitted_object(physics, trial)
    # every output path is checked before the long work, and none may be one of the inputs
    check_output_files([out, confidence_path(out), args.particles_log, args.overlay],
                       inputs=[trial.path, args.video, args.camera, args.model, args.physics_config],
                       suffixes={args.overlay: VIDEO_SUFFIXES} if args.overlay is not None else None)
    n = len(trial.T_world_finger)
    camera = read_camera(args.camera) if args.camera is not None else trial.camera
    video = Path(args.video) if args.video is not None else trial.video
    frames = None
    if args.view and video is not None and camera is not None:
        frames = read_video(video, n_frames=n, width=camera.width, height=camera.height, exact=True)
    elif not args.no_observe or args.overlay is not None:
        if video is None:
            raise BadInput(trial.path, "has no video: give --video V --camera C.json, or use --no-observe")
        if camera is None:
            raise BadInput(trial.path, "has no camera: give --camera C.json")
        frames = read_video(video, n_frames=n, width=camera.width, height=camera.height, exact=True)
    if args.model is not None and not Path(args.model).is_file():
        raise BadInput(args.model, "no such model file")

    color = np.asarray(trial.meta["object"].get("color", (0.8, 0.2, 0.2)), dtype=float)
    if color.shape != (3,) or not np.all(np.isfinite(color)):
        raise BadInput(trial.path / "meta.json", "object.color must be three numbers in [0, 1]")
    base_xyz = trial.meta.get("arm", {}).get("base_xyz", [0.0, 0.0, 0.0]) if trial.joints is not None else None
    rng = np.random.default_rng(args.seed)
    if args.view:
        from pushtrack.viewer.live import LiveView
        from pushtrack.viewer.scene import live_track_scene

        scene = live_track_scene(trial, camera=camera, frames=frames, n_particles=args.particles)
        with LiveView(scene, command="track", host=args.host, port=args.port, paused=args.paused) as live:
            return _run(args, trial, n, camera, frames, color, base_xyz, rng, out, live, physics)
    return _run(args, trial, n, camera, frames, color, base_xyz, rng, out, None, physics)


def _run(args, trial, n, camera, frames, color, base_xyz, rng, out, live, physics) -> int:
    """Track (with ``live``, a :class:`pushtrack.viewer.live.LiveView`, shown as it runs) and write the files;
    ``physics``: ``--physics-config``'s ``PhysicsConfig``, or None."""
    import numpy as np

    from predictors.formats.confidence import Confidence, confidence_path, write_confidence
    from predictors.formats.particle_log import ParticleLog, write_particle_log
    from predictors.formats.tum import write_tum
    from predictors.formats.video import write_video
    from predictors.io import output_group
    from pushtrack.progress import Progress
    from tracker.tracking import motion_model, track

    T_open = None
    if live is not None:  # the green, drawn step by step before the filter starts
        live.begin("open-loop prediction")
        T_open = open_loop_physics(trial, args.seed, on_step=live.on_rollout_step, config=physics)

    def run_filter(observe: bool, label: str, *, shown: bool = False):
        motion = motion_model(args.motion, trial.mesh, trial.finger, rng=rng, model=args.model, trial=trial,
                              physics=physics)
        with Progress(n - 1, label) as bar:
            def on_step(step) -> None:
                bar.advance()
                if shown:
                    live.on_track_step(step)

            return track(frames if observe else None, camera=camera, mesh=trial.mesh, finger=trial.finger,
                         T_world_finger=trial.T_world_finger, T_world_object_initial=trial.T_world_object_initial,
                         color=color, motion=motion, n_particles=args.particles, rng=rng, joints=trial.joints,
                         base_xyz=base_xyz, sharpness=args.sharpness,
                         log_particles=observe and args.particles_log is not None, on_step=on_step)

    if live is not None:
        live.begin("tracking")
    result = run_filter(not args.no_observe, f"track {trial.name} ({args.motion}, {args.particles} particles)",
                        shown=live is not None)
    T = result.T_world_object
    if not np.all(np.isfinite(T)):
        raise RuntimeError("the filter produced a non-finite pose")
    confidence = result.confidence()
    # the track, its confidence, particle log and overlay are one run's group: published together
    with output_group(out, [confidence_path(out), args.particles_log, args.overlay]):
        write_tum(out, trial.t, T, header=(
            f"pushtrack track {trial.name}: motion={args.motion} particles={args.particles} seed={args.seed}"
            f" observe={'no' if args.no_observe else 'yes'}; t x y z qx qy qz qw"))
        write_confidence(confidence_path(out), Confidence(t=trial.t, ess=result.ess, informative=result.informative,
                                                          best_iou=result.best_iou, spread=result.spread,
                                                          confidence=confidence))
        if args.particles_log is not None:
            # --no-observe logs no particles: the open-loop filter's mean stands for them, with weight 1
            log = (ParticleLog(result.particles, result.weights, trial.t) if result.particles is not None
                   else ParticleLog(T[:, None], np.ones((n, 1)), trial.t))
            write_particle_log(args.particles_log, log)

        if args.overlay is not None:
            from pushtrack.overlay import draw_overlay

            if args.no_observe:
                T_overlay = T
            elif args.motion == "physics":
                T_overlay = T_open if T_open is not None else open_loop_physics(trial, args.seed,
                                                                                config=physics)
            else:
                T_overlay = run_filter(False, "open-loop prediction").T_world_object
            write_video(args.overlay, draw_overlay(frames, camera, trial.mesh, T_world_open_loop=T_overlay,
                                                   T_world_track=None if args.no_observe else T), fps=1.0 / trial.dt)
    low = int(np.sum(confidence[1:] < 0.5))
    summary = f"wrote {out} ({n} poses); {low} of {n - 1} steps with low confidence (< 0.5)"
    print(summary, file=sys.stdout, flush=True)
    if live is not None:
        live.finish(summary)
        live.serve_until_stopped()
        print("pushtrack track: stopped", flush=True)
    return 0
