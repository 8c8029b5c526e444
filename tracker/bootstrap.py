"""Closed-loop tracking with bootstrap learning (the paper's section V proposal).

A robot meets a new object with no training data. Round 0 tracks every training video with the physics
(Boltzmann) motion model alone. Round k ≥ 1 learns the experts from round k − 1's *tracks* — never from
ground truth — and tracks again with the product of experts joined with physics. After every round the
held-out trials measure open-loop prediction (with and without physics) and tracking; ground truth is used
there for scoring only. For reference, the same experts are also trained on the training trials' ground
truth.

Every piece of work is one file written atomically and skipped when it already exists, so a killed run
resumes where it stopped, and each piece draws from its own seed (``SeedSequence(seed, spawn_key=...)``),
so a resumed run gives the same files as an uninterrupted one. A trial's tracks share one seed across the
rounds (common random numbers), so the rounds compare their motion models on the same draws. The pieces
are a sweep (predictors.sweep): they run in this process, in local worker processes or on a Dask cluster,
get the trials and models as data and return their tracks and predictions as data, which this process
writes (and a resumed run skips, whichever cluster wrote them).

Layout of OUT::

    plan.json                      the split and the options (a resumed run must match them)
    round_R/model.npz              R ≥ 1: experts learned from round_{R-1}/tracks
    round_R/tracks/TRIAL/          a training trial whose object.txt is this round's track
    round_R/holdout/TRIAL.track.txt, TRIAL.<predictor>.txt
    round_R/report.json            the round's scores (written last: the round is complete)
    reference/model.npz, reference/holdout/..., reference/report.json
    bootstrap.json, bootstrap.png
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from predictors.io import atomic_path, atomic_write_json, directory_hash, kill_point, read_json
from predictors.errors import BadInput
from predictors.metrics import errors_and_ranges, metric_points, score_set, score_trial
from predictors.formats.trial import Trial, load_trial, trial_dirs, write_trial_files
from predictors.formats.tum import read_tum, write_tum
from predictors.sweep import DirectoryData, Piece, Shared, Sweep, pack_directory, unpacked, write_directory

if TYPE_CHECKING:
    from predictors.physics import PhysicsConfig

FORMAT = "pushtrack-bootstrap/2"  # 2: common random numbers across rounds
# the pieces of work, for per-piece seeds
_TRACK, _PREDICT, _LEARN = 0, 1, 2


@dataclass(frozen=True)
class BootstrapOptions:
    """What a bootstrap run does.

    Attributes:
        rounds: learning rounds after round 0.
        holdout: how many of the set's last trials are held out.
        particles: particles of the tracking filter.
        seed: the run's seed.
        physics_config: a physics configuration of one's own (``--physics-config``, e.g. a fitted file), or
            None: the tracks' expert combines it with the tracker's (``tracker.tracking.tracker_physics_config``),
            the held-out predictions with physics use it as ``predict`` does.
    """

    rounds: int
    holdout: int
    particles: int
    seed: int
    physics_config: str | None = None


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


def _scores(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.is_file() else None


class Bootstrap:
    """One bootstrap run over a set of trials with video.

    Args:
        set_path: the set (real-world trials with video).
        out: the run's directory.
        options: what to do.
        on_progress: called with (done, total, note) as pieces of work finish.
        sweep: where the pieces run (default: in this process); the files do not depend on it.

    Raises:
        BadInput: no trials, trials without video or ground truth, too few trials for the hold-out, a physics
            configuration fitted on another object, or an OUT made by a run with other options.
    """

    def __init__(self, set_path: str | os.PathLike, out: str | os.PathLike, options: BootstrapOptions, *,
                 on_progress: Callable[[int, int, str], None] | None = None, sweep: Sweep | None = None) -> None:
        self.out = Path(out)
        self.options = options
        self.on_progress = on_progress
        self.sweep = sweep if sweep is not None else Sweep(jobs=1)
        self._shared: dict[Path, Shared] = {}
        paths = trial_dirs(set_path)
        if options.rounds < 0:
            raise BadInput("rounds", f"must be at least 0, got {options.rounds}")
        if options.particles < 1:
            raise BadInput("particles", f"must be at least 1, got {options.particles}")
        if options.holdout < 1:
            raise BadInput("holdout", f"must be at least 1 (the held-out trials score each round), got"
                                      f" {options.holdout}")
        if options.holdout > len(paths) - 2:
            raise BadInput("holdout", f"must leave at least 2 of the {len(paths)} trials for training,"
                                      f" got {options.holdout}")
        self.trials = [load_trial(p) for p in paths]
        for trial in self.trials:
            if trial.video is None or trial.camera is None:
                raise BadInput(trial.path, "has no video: bootstrap learning tracks the object in video")
            if not trial.has_ground_truth:
                raise BadInput(trial.path / "object.txt", "no such file (held-out scoring needs it)")
        self.physics: PhysicsConfig | None = None
        if options.physics_config is not None:
            from predictors.physics import load_physics_config
            from predictors.physics.config import check_fitted_object

            self.physics = load_physics_config(options.physics_config)
            for trial in self.trials:  # before any work, not in a piece an hour later
                check_fitted_object(self.physics, trial)
        self._physics_arg: Shared | None = None
        self.train = self.trials[: len(self.trials) - options.holdout]
        self.holdout = self.trials[len(self.trials) - options.holdout:]
        self._done = 0
        self._total = self._count_work()
        self._check_plan(Path(set_path))

    # -- bookkeeping ------------------------------------------------------------------------------------

    def _check_plan(self, set_path: Path) -> None:
        # what identifies the inputs: a resume after the set was re-recorded must not mix old and new trials
        plan = {"format": FORMAT, "set": str(set_path.resolve()), "train": [t.name for t in self.train],
                "holdout": [t.name for t in self.holdout], "particles": self.options.particles,
                "seed": self.options.seed, "inputs": {t.name: directory_hash(t.path) for t in self.trials}}
        if self.options.physics_config is not None:  # (absent without one: the plans of earlier runs still match)
            import hashlib

            # the file's content, not its path: the same constants copied elsewhere resume the run
            plan["physics"] = {"sha256": hashlib.sha256(Path(self.options.physics_config).read_bytes()).hexdigest()}
        path = self.out / "plan.json"
        if path.is_file():
            old = read_json(path)
            if not isinstance(old, dict):
                raise BadInput(path, "must hold a JSON object (a bootstrap run's plan)")
            if old != plan:
                changed = sorted(k for k in plan if old.get(k) != plan[k])
                if changed == ["inputs"] and isinstance(old.get("inputs"), dict):
                    trials = sorted(n for n in plan["inputs"] if old["inputs"].get(n) != plan["inputs"][n])
                    raise BadInput(path, f"was made from other trials: {', '.join(trials)} changed since (their"
                                         " files differ); use another output directory")
                raise BadInput(path, f"was made by a run with other {', '.join(changed)}; use another output directory")
        else:
            atomic_write_json(path, plan)  # (a write error is bad input naming the file)
            kill_point("plan")  # the test hook (predictors.io): a run killed as soon as it has a plan

    def _count_work(self) -> int:
        n_train, n_hold = len(self.train), len(self.holdout)
        round0 = n_train + n_hold + n_hold  # tracks, held-out tracks, physics predictions
        later = 1 + n_train + n_hold + 2 * n_hold  # model, tracks, held-out tracks, two predictions
        return round0 + self.options.rounds * later + (1 + 2 * n_hold)

    def _advance(self, note: str) -> None:
        self._done += 1
        if self.on_progress is not None:
            self.on_progress(self._done, self._total, note)

    # -- pieces of work ---------------------------------------------------------------------------------

    def _trial(self, trial: Trial) -> Shared:
        """The trial's files (video included), sent to the cluster once for the whole run."""
        if trial.path not in self._shared:
            self._shared[trial.path] = self.sweep.share(pack_directory(trial.path))
        return self._shared[trial.path]

    def _physics(self) -> Shared | None:
        """The physics configuration of one's own, sent to the cluster once (None without one)."""
        if self.physics is not None and self._physics_arg is None:
            self._physics_arg = self.sweep.share(self.physics)
        return self._physics_arg

    def _run(self, pieces: list[tuple[Piece, Path, Callable[[Path, Any], None]]]) -> None:
        """Do the pieces of work whose output file does not exist yet, and write each output here.

        Args:
            pieces: (the piece, its output, a function writing the piece's result to that output).
        """
        todo = []
        for piece, dest, write in pieces:
            if (dest / "meta.json" if write is _write_trial else dest).is_file():
                self._advance(f"{piece.name} (done before)")
            else:
                todo.append((piece, dest, write))

        def done(i: int, piece: Piece, result: Any) -> None:
            _, dest, write = todo[i]
            write(dest, result)
            self._advance(piece.name)

        self.sweep.run([piece for piece, _, _ in todo], on_done=done)

    def _learn(self, trials: list[Shared], dest: Path, round_: int) -> None:
        if dest.is_file():
            return
        [model] = self.sweep.run([Piece(f"round {round_}: learn", _learn, (trials, self.options.seed, round_))])
        with atomic_path(dest) as tmp:
            tmp.write_bytes(model)

    # -- scores -----------------------------------------------------------------------------------------

    def _prediction_scores(self, folder: Path, name: str) -> dict[str, float | None]:
        scores = []
        for trial in self.holdout:
            _, T = read_tum(folder / f"{trial.name}.{name}.txt")
            scores.append(score_trial(T, trial.ground_truth(), metric_points(trial.mesh)))
        s = score_set(scores)
        return {"E_av": s.E_av, "E_f": s.E_f, "n_scored": s.n_scored, "n_unmoved": s.n_unmoved}

    def _tracking_scores(self, folder: Path) -> dict[str, float]:
        means, finals, worst = [], [], []
        for trial in self.holdout:
            _, T = read_tum(folder / f"{trial.name}.track.txt")
            E, _ = errors_and_ranges(T, trial.ground_truth(), metric_points(trial.mesh))
            means.append(E.mean())
            finals.append(E[-1])
            worst.append(E.max())
        return {"E_t_mean": float(np.mean(means)), "E_t_final_mean": float(np.mean(finals)),
                "E_t_max": float(np.max(worst)), "n_lost_2cm": int(sum(w >= 0.02 for w in worst))}

    # -- the run ----------------------------------------------------------------------------------------

    def _round(self, round_: int) -> dict[str, Any]:
        folder = self.out / f"round_{round_}"
        report_path = folder / "report.json"
        done = _scores(report_path)
        if done is not None:
            self._done += self._round_work(round_)
            if self.on_progress is not None:
                self.on_progress(self._done, self._total, f"round {round_} done before")
            return done
        model = None
        if round_ >= 1:
            model = folder / "model.npz"
            previous = self.out / f"round_{round_ - 1}" / "tracks"
            if not model.is_file():  # (a resumed run need not send the tracks again)
                self._learn(self.sweep.share_each([pack_directory(previous / t.name) for t in self.train]), model,
                            round_)
            self._advance(f"round {round_}: learned from round {round_ - 1}'s tracks")
        seed, particles = self.options.seed, self.options.particles
        model_arg = None if model is None else self.sweep.share(model.read_bytes())
        tracks, holdout = folder / "tracks", folder / "holdout"
        holdout.mkdir(parents=True, exist_ok=True)
        pieces = [(Piece(f"round {round_}: tracked {trial.name}", _track_as_trial,
                         (self._trial(trial), seed, i, round_, particles, model_arg, self._physics())),
                   tracks / trial.name, _write_trial)
                  for i, trial in enumerate(self.train)]
        names = ["physics"] if model is None else ["poe+physics", "poe"]
        for i, trial in enumerate(self.holdout, start=len(self.train)):
            pieces.append((Piece(f"round {round_}: tracked held-out {trial.name}", _track_held_out,
                                 (self._trial(trial), seed, i, round_, particles, model_arg, self._physics())),
                           holdout / f"{trial.name}.track.txt", _tum_writer(trial, f"track, round {round_}")))
            for name in names:
                pieces.append((Piece(f"round {round_}: {name} predicted {trial.name}", _predict,
                                     (self._trial(trial), seed, i, round_, name, model_arg, self._physics())),
                               holdout / f"{trial.name}.{name}.txt", _tum_writer(trial, f"{name}, round {round_}")))
        self._run(pieces)
        report = {"round": round_, "motion": "physics" if model is None else "poe+physics",
                  "prediction": self._prediction_scores(holdout, names[0]),
                  "prediction_learned_only": self._prediction_scores(holdout, "poe") if model is not None else None,
                  "tracking": self._tracking_scores(holdout)}
        atomic_write_json(report_path, report)
        return report

    def _round_work(self, round_: int) -> int:
        n_train, n_hold = len(self.train), len(self.holdout)
        return n_train + 2 * n_hold if round_ == 0 else 1 + n_train + 3 * n_hold

    def _reference(self) -> dict[str, Any]:
        folder = self.out / "reference"
        done = _scores(folder / "report.json")
        if done is not None:
            self._done += 1 + 2 * len(self.holdout)
            return done
        model = folder / "model.npz"
        self._learn([self._trial(t) for t in self.train], model, 10_000)
        self._advance("reference: learned from ground truth")
        (folder / "holdout").mkdir(parents=True, exist_ok=True)
        model_arg = self.sweep.share(model.read_bytes())
        self._run([(Piece(f"reference: {name} predicted {trial.name}", _predict,
                          (self._trial(trial), self.options.seed, i, 10_000, name, model_arg, self._physics())),
                    folder / "holdout" / f"{trial.name}.{name}.txt", _tum_writer(trial, f"{name}, round 10000"))
                   for i, trial in enumerate(self.holdout, start=len(self.train)) for name in ("poe+physics", "poe")])
        report = {"trained_on": "ground truth of the training trials",
                  "prediction": self._prediction_scores(folder / "holdout", "poe+physics"),
                  "prediction_learned_only": self._prediction_scores(folder / "holdout", "poe")}
        atomic_write_json(folder / "report.json", report)
        return report

    def run(self) -> dict[str, Any]:
        """Do (or finish) every round and the reference; write bootstrap.json and bootstrap.png.

        Returns:
            The report, as written to bootstrap.json.
        """
        rounds = [self._round(r) for r in range(self.options.rounds + 1)]
        reference = self._reference()
        report = {
            "format": FORMAT,
            "set": str(self.trials[0].path.parent),
            "n_train": len(self.train), "n_holdout": len(self.holdout), "particles": self.options.particles,
            "seed": self.options.seed,
            "rounds": [{"round": r["round"], "motion": r["motion"],
                        "prediction": {"E_av": r["prediction"]["E_av"], "E_f": r["prediction"]["E_f"]},
                        "prediction_learned_only": r["prediction_learned_only"],
                        "tracking": r["tracking"]} for r in rounds],
            "physics_only": {"prediction": rounds[0]["prediction"], "tracking": rounds[0]["tracking"]},
            "ground_truth_trained": reference,
            "notes": "prediction: open-loop on the held-out trials (eq. 23, 24; steps with R_t < 1 mm left out);"
                     " rounds >= 1 predict with the round's experts and physics (eq. 20), prediction_learned_only"
                     " without physics; tracking: E_t (eq. 21) of the held-out tracks, in metres.",
        }
        atomic_write_json(self.out / "bootstrap.json", report)
        plot_bootstrap(report, self.out / "bootstrap.png")
        return report


# -- pieces of work, as module functions that a worker imports; they get data and return data ---------------


def _track(trial: Trial, seed: int, index: int, round_: int, particles: int, model: str | None,
           physics: PhysicsConfig | None = None) -> np.ndarray:
    from tracker.tracking import motion_model, track
    from predictors.formats.video import read_video

    # Common random numbers: a trial is tracked with the same random stream in every round, so that the
    # rounds' E_t differ by their motion models, not by their draws (with a stream per round, one held-out
    # box track of 20 was lost in round 0 and not later, which alone moved the mean E_t by 0.7 mm).
    rng = _rng(seed, _TRACK, index)
    camera = trial.camera
    frames = read_video(trial.video, n_frames=len(trial.t), width=camera.width, height=camera.height, exact=True)
    motion = motion_model("poe" if model is not None else "physics", trial.mesh, trial.finger, rng=rng, model=model,
                          trial=trial, physics=physics)
    base_xyz = trial.meta.get("arm", {}).get("base_xyz", [0.0, 0.0, 0.0])
    result = track(frames, camera=camera, mesh=trial.mesh, finger=trial.finger,
                   T_world_finger=trial.T_world_finger, T_world_object_initial=trial.T_world_object_initial,
                   color=np.asarray(trial.meta["object"]["color"], dtype=float), motion=motion,
                   n_particles=particles, rng=rng, joints=trial.joints, base_xyz=base_xyz)
    return result.T_world_object


@contextmanager
def _unpacked(trial: DirectoryData, model: bytes | None) -> Iterator[tuple[Trial, str | None]]:
    """The trial, loaded from its files written into a private directory, and the model's file there."""
    with unpacked(trial) as path:
        model_path = None
        if model is not None:
            model_path = str(path.parent / "model.npz")
            Path(model_path).write_bytes(model)
        yield load_trial(path), model_path


def _track_as_trial(trial_data: DirectoryData, seed: int, index: int, round_: int, particles: int,
                    model: bytes | None, physics: PhysicsConfig | None = None) -> DirectoryData:
    """A copy of a training trial whose object.txt is the track: training data that is not ground truth.
    ``physics``: the run's physics configuration of one's own (a ``PhysicsConfig``), or None."""
    with _unpacked(trial_data, model) as (trial, model_path):
        T = _track(trial, seed, index, round_, particles, model_path, physics)
        meta = {k: v for k, v in trial.meta.items() if k not in ("format", "video", "camera")}
        meta["object_source"] = {"kind": "track", "round": round_, "particles": particles,
                                 "motion": "physics" if model is None else "poe+physics"}
        with tempfile.TemporaryDirectory(prefix="pushtrack-track-") as tmp:
            folder = Path(tmp) / trial.name
            folder.mkdir()
            write_trial_files(folder, meta=meta, t=trial.t, T_world_finger=trial.T_world_finger, T_world_object=T,
                              mesh=trial.mesh, joints=trial.joints)
            return pack_directory(folder)


def _track_held_out(trial_data: DirectoryData, seed: int, index: int, round_: int, particles: int,
                    model: bytes | None, physics: PhysicsConfig | None = None) -> np.ndarray:
    """The held-out trial's track, array, shape (T+1, 4, 4)."""
    with _unpacked(trial_data, model) as (trial, model_path):
        return _track(trial, seed, index, round_, particles, model_path, physics)


def _predict(trial_data: DirectoryData, seed: int, index: int, round_: int, name: str,
             model: bytes | None, physics: PhysicsConfig | None = None) -> np.ndarray:
    """The held-out trial's open-loop prediction, array, shape (T+1, 4, 4); with physics, by the constants
    ``physics`` (a ``PhysicsConfig``; None: the shipped ones), as ``predict --physics-config`` would."""
    from predictors.poe import PoEModel, PoEPredictor
    from predictors.rollout import PhysicsPredictor

    with _unpacked(trial_data, model) as (trial, model_path):
        with_physics = name.endswith("physics")
        predictor = PhysicsPredictor(config=physics) if model is None else PoEPredictor(
            PoEModel.load(model_path), with_physics=with_physics, physics_config=physics if with_physics else None)
        kind = {"physics": 0, "poe": 1, "poe+physics": 2}[name]
        return predictor.predict(trial, rng=_rng(seed, _PREDICT, round_, index, kind)).T_world_object


def _learn(trials: list[DirectoryData], seed: int, round_: int) -> bytes:
    """The experts learned from the trials (tracks, or the ground truth), as the .npz file's bytes."""
    from predictors.poe import load_poe_settings, train

    with tempfile.TemporaryDirectory(prefix="pushtrack-learn-") as tmp, ExitStack() as stack:
        loaded = [load_trial(stack.enter_context(unpacked(t))) for t in trials]
        path = Path(tmp) / "model.npz"
        train(loaded, rng=_rng(seed, _LEARN, round_), settings=load_poe_settings()).save(path)
        return path.read_bytes()


def _write_trial(dest: Path, data: DirectoryData) -> None:
    write_directory(data, dest)


def _tum_writer(trial: Trial, what: str) -> Callable[[Path, np.ndarray], None]:
    def write(dest: Path, T: np.ndarray) -> None:
        write_tum(dest, trial.t, T, header=f"pushtrack bootstrap: {what}")

    return write


def plot_bootstrap(report: dict[str, Any], path: Path) -> None:
    """Error against round: open-loop E_av (left) and tracking E_t (right), with the two references."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rounds = [r["round"] for r in report["rounds"]]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    e_av = [r["prediction"]["E_av"] for r in report["rounds"]]
    ax1.plot(rounds, e_av, "o-", color="tab:green", label="bootstrapped experts + physics")
    learned = [(r["round"], r["prediction_learned_only"]["E_av"]) for r in report["rounds"]
               if r["prediction_learned_only"]]
    if learned:
        ax1.plot(*zip(*learned), "s--", color="tab:olive", label="bootstrapped experts alone")
    ax1.axhline(report["physics_only"]["prediction"]["E_av"], color="tab:red", ls=":", label="physics alone")
    ax1.axhline(report["ground_truth_trained"]["prediction"]["E_av"], color="tab:blue", ls=":",
                label="experts + physics, trained on ground truth")
    ax1.set(xlabel="round", ylabel="held-out open-loop E_av", xticks=rounds, title="prediction")
    ax1.legend(fontsize=7)
    ax2.plot(rounds, [1000 * r["tracking"]["E_t_mean"] for r in report["rounds"]], "o-", color="tab:orange")
    ax2.set(xlabel="round", ylabel="held-out tracking mean E_t [mm]", xticks=rounds, title="tracking")
    fig.suptitle(f"bootstrap learning: {report['n_train']} training, {report['n_holdout']} held-out trials")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
