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
rounds (common random numbers), so the rounds compare their motion models on the same draws.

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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from predictors.io import atomic_directory, atomic_path, atomic_write_json
from predictors.errors import BadInput
from predictors.metrics import errors_and_ranges, metric_points, score_set, score_trial
from predictors.formats.trial import Trial, load_trial, trial_dirs, write_trial_files
from predictors.formats.tum import read_tum, write_tum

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
        jobs: worker processes for the tracks and predictions (results do not depend on it).
    """

    rounds: int
    holdout: int
    particles: int
    seed: int
    jobs: int = 1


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

    Raises:
        BadInput: no trials, trials without video or ground truth, too few trials for the hold-out, or an OUT
            made by a run with other options.
    """

    def __init__(self, set_path: str | os.PathLike, out: str | os.PathLike, options: BootstrapOptions, *,
                 on_progress: Callable[[int, int, str], None] | None = None) -> None:
        self.out = Path(out)
        self.options = options
        self.on_progress = on_progress
        paths = trial_dirs(set_path)
        if options.rounds < 0:
            raise BadInput("rounds", f"must be at least 0, got {options.rounds}")
        if options.particles < 1:
            raise BadInput("particles", f"must be at least 1, got {options.particles}")
        if options.jobs < 1:
            raise BadInput("jobs", f"must be at least 1, got {options.jobs}")
        if not 1 <= options.holdout <= len(paths) - 2:
            raise BadInput("holdout", f"must leave at least 2 of the {len(paths)} trials for training,"
                                      f" got {options.holdout}")
        self.trials = [load_trial(p) for p in paths]
        for trial in self.trials:
            if trial.video is None or trial.camera is None:
                raise BadInput(trial.path, "has no video: bootstrap learning tracks the object in video")
            if not trial.has_ground_truth:
                raise BadInput(trial.path / "object.txt", "no such file (held-out scoring needs it)")
        self.train = self.trials[: len(self.trials) - options.holdout]
        self.holdout = self.trials[len(self.trials) - options.holdout:]
        self._done = 0
        self._total = self._count_work()
        self._check_plan(Path(set_path))

    # -- bookkeeping ------------------------------------------------------------------------------------

    def _check_plan(self, set_path: Path) -> None:
        plan = {"format": FORMAT, "set": str(set_path.resolve()), "train": [t.name for t in self.train],
                "holdout": [t.name for t in self.holdout], "particles": self.options.particles,
                "seed": self.options.seed}
        path = self.out / "plan.json"
        if path.is_file():
            old = json.loads(path.read_text())
            if old != plan:
                changed = sorted(k for k in plan if old.get(k) != plan[k])
                raise BadInput(path, f"was made by a run with other {', '.join(changed)}; use another output directory")
        else:
            try:
                atomic_write_json(path, plan)
            except OSError as exc:
                raise BadInput(self.out, f"cannot write there: {exc.strerror or exc}") from None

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

    def _run(self, pieces: list[tuple[str, Callable[..., None], tuple]]) -> None:
        """Do independent pieces of work (``(note, function, arguments)``), in worker processes with jobs > 1."""
        if self.options.jobs <= 1 or len(pieces) <= 1:
            for note, fn, args in pieces:
                fn(*args)
                self._advance(note)
            return
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=self.options.jobs) as pool:
            futures = {pool.submit(fn, *args): note for note, fn, args in pieces}
            for future in as_completed(futures):
                future.result()
                self._advance(futures[future])

    def _learn(self, sources: list[Path], dest: Path, round_: int) -> None:
        if dest.is_file():
            return
        from predictors.poe import load_poe_settings, train

        trials = [load_trial(p) for p in sources]
        train(trials, rng=_rng(self.options.seed, _LEARN, round_), settings=load_poe_settings()).save(dest)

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
            self._learn([previous / t.name for t in self.train], model, round_)
            self._advance(f"round {round_}: learned from round {round_ - 1}'s tracks")
        seed, particles = self.options.seed, self.options.particles
        model_arg = None if model is None else str(model)
        pieces: list[tuple[str, Callable[..., None], tuple]] = [
            (f"round {round_}: tracked {trial.name}", _track_as_trial,
             (str(trial.path), seed, i, round_, particles, model_arg, str(folder / "tracks" / trial.name)))
            for i, trial in enumerate(self.train)]
        holdout = folder / "holdout"
        holdout.mkdir(parents=True, exist_ok=True)
        names = ["physics"] if model is None else ["poe+physics", "poe"]
        for i, trial in enumerate(self.holdout, start=len(self.train)):
            pieces.append((f"round {round_}: tracked held-out {trial.name}", _track_held_out,
                           (str(trial.path), seed, i, round_, particles, model_arg,
                            str(holdout / f"{trial.name}.track.txt"))))
            for name in names:
                pieces.append((f"round {round_}: {name} predicted {trial.name}", _predict,
                               (str(trial.path), seed, i, round_, name, model_arg,
                                str(holdout / f"{trial.name}.{name}.txt"))))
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
        self._learn([t.path for t in self.train], model, 10_000)
        self._advance("reference: learned from ground truth")
        (folder / "holdout").mkdir(parents=True, exist_ok=True)
        self._run([(f"reference: {name} predicted {trial.name}", _predict,
                    (str(trial.path), self.options.seed, i, 10_000, name, str(model),
                     str(folder / "holdout" / f"{trial.name}.{name}.txt")))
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


# -- pieces of work, as module functions so that worker processes can run them ----------------------------


def _track(trial: Trial, seed: int, index: int, round_: int, particles: int, model: str | None) -> np.ndarray:
    from tracker.tracking import motion_model, track
    from predictors.formats.video import read_video

    # Common random numbers: a trial is tracked with the same random stream in every round, so that the
    # rounds' E_t differ by their motion models, not by their draws (with a stream per round, one held-out
    # box track of 20 was lost in round 0 and not later, which alone moved the mean E_t by 0.7 mm).
    rng = _rng(seed, _TRACK, index)
    camera = trial.camera
    frames = read_video(trial.video, n_frames=len(trial.t), width=camera.width, height=camera.height)
    motion = motion_model("poe" if model is not None else "physics", trial.mesh, trial.finger, rng=rng, model=model,
                          trial=trial)
    base_xyz = trial.meta.get("arm", {}).get("base_xyz", [0.0, 0.0, 0.0])
    result = track(frames, camera=camera, mesh=trial.mesh, finger=trial.finger,
                   T_world_finger=trial.T_world_finger, T_world_object_initial=trial.T_world_object_initial,
                   color=np.asarray(trial.meta["object"]["color"], dtype=float), motion=motion,
                   n_particles=particles, rng=rng, joints=trial.joints, base_xyz=base_xyz)
    return result.T_world_object


def _track_as_trial(trial_path: str, seed: int, index: int, round_: int, particles: int, model: str | None,
                    dest: str) -> None:
    """A copy of a training trial whose object.txt is the track: training data that is not ground truth."""
    dest_path = Path(dest)
    if (dest_path / "meta.json").is_file():
        return
    trial = load_trial(trial_path)
    T = _track(trial, seed, index, round_, particles, model)
    meta = {k: v for k, v in trial.meta.items() if k not in ("format", "video", "camera")}
    meta["object_source"] = {"kind": "track", "round": round_, "particles": particles,
                             "motion": "physics" if model is None else "poe+physics"}
    with atomic_directory(dest_path) as tmp:
        write_trial_files(tmp, meta=meta, t=trial.t, T_world_finger=trial.T_world_finger, T_world_object=T,
                          mesh=trial.mesh, joints=trial.joints)


def _track_held_out(trial_path: str, seed: int, index: int, round_: int, particles: int, model: str | None,
                    dest: str) -> None:
    if Path(dest).is_file():
        return
    trial = load_trial(trial_path)
    write_tum(dest, trial.t, _track(trial, seed, index, round_, particles, model),
              header=f"pushtrack bootstrap: track, round {round_}")


def _predict(trial_path: str, seed: int, index: int, round_: int, name: str, model: str | None, dest: str) -> None:
    if Path(dest).is_file():
        return
    from predictors.poe import PoEModel, PoEPredictor
    from predictors.rollout import PhysicsPredictor

    trial = load_trial(trial_path)
    predictor = PhysicsPredictor() if model is None else PoEPredictor(PoEModel.load(model),
                                                                      with_physics=name.endswith("physics"))
    kind = {"physics": 0, "poe": 1, "poe+physics": 2}[name]
    prediction = predictor.predict(trial, rng=_rng(seed, _PREDICT, round_, index, kind))
    write_tum(dest, trial.t, prediction.T_world_object, header=f"pushtrack bootstrap: {name}, round {round_}")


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
