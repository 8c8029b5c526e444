"""Recording random push trials into a set in the trial format (docs/design.md, the trial format)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from predictors.sweep import DirectoryData, Piece, Sweep, pack_directory, write_directory
from predictors.errors import BadInput
from predictors.io import read_json
from predictors.formats.trial import FingerGeometry, write_trial_files
from sim import katana
from sim.objects import ObjectSpec
from sim.push import PushPlan, progress_profile, sample_push
from sim.scene import PushScene
from predictors.formats.video import write_video
from sim.worlds import WorldProfile


@dataclass
class Recording:
    """What one simulated push produced.

    Attributes:
        t: array, shape (T+1,).
        T_world_finger: array, shape (T+1, 4, 4), read back from the simulation.
        T_world_object: array, shape (T+1, 4, 4), the mesh frame's pose.
        joints: array, shape (T+1, 5).
        frames: T+1 RGB frames, or None.
        tracking_error: the largest distance between the planned and the simulated tip, metres.
    """

    t: np.ndarray
    T_world_finger: np.ndarray
    T_world_object: np.ndarray
    joints: np.ndarray
    frames: list[np.ndarray] | None
    tracking_error: float


def simulate_push(scene: PushScene, plan: PushPlan, *, video: bool,
                  on_sample: Callable[[int, PushScene], None] | None = None) -> Recording | None:
    """Run one push: settle the object, then drive the tip along the plan with joint position control.

    Args:
        scene: the scene (rebuilt for this push).
        plan: the push.
        video: render a frame at every sample.
        on_sample: called with (step, scene) at every sample, e.g. to inspect the simulation.

    Returns:
        The recording, or None when the arm touches the object before the push (draw another plan).
    """
    cfg = scene.cfg
    hz, rate, steps = scene.world.physics_hz, cfg["trial"]["rate_hz"], int(cfg["trial"]["steps"])
    per_sample = int(round(hz / rate))
    if abs(per_sample * rate - hz) > 1e-6:
        raise BadInput("physics_hz", f"must be a multiple of the sample rate {rate} Hz, got {hz}")
    n_physics = per_sample * steps
    duration = steps / rate
    base = np.asarray(cfg["arm"]["base_xyz"], dtype=float)
    tau = np.arange(n_physics + 1) / hz
    p_world_tip = plan.start + np.outer(progress_profile(tau / duration), plan.end - plan.start)
    q_plan, ok = katana.joints_from_tip(p_world_tip - base, plan.pitch, scene.finger)
    if not ok.all():
        return None
    scene.build(plan.T_world_object, q_plan[0])
    if scene.arm_touches_object():
        return None
    scene.command_joints(q_plan[0])
    for _ in range(int(round(cfg["trial"]["settle_s"] * hz))):
        scene.step()

    t = np.arange(steps + 1) / rate
    T_finger = np.empty((steps + 1, 4, 4))
    T_object = np.empty((steps + 1, 4, 4))
    joints = np.empty((steps + 1, 5))
    frames: list[np.ndarray] | None = [] if video else None

    def sample(k: int) -> None:
        T_finger[k], T_object[k], joints[k] = scene.finger_pose(), scene.object_pose(), scene.joint_angles()
        if frames is not None:
            frames.append(scene.render()[0])
        if on_sample is not None:
            on_sample(k, scene)

    sample(0)
    for k in range(1, steps + 1):
        for i in range(per_sample * (k - 1) + 1, per_sample * k + 1):
            scene.command_joints(q_plan[i])
            scene.step()
        sample(k)
    planned = p_world_tip[::per_sample]
    error = float(np.max(np.linalg.norm(T_finger[:, :3, 3] - planned, axis=1)))
    return Recording(t, T_finger, T_object, joints, frames, error)


def check_output_dir(out: str | os.PathLike) -> Path:
    """Make sure a set can be written to ``out`` (creating it), before any work starts.

    Raises:
        BadInput: ``out`` is a file or cannot be written.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInput(out, "exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except (PermissionError, FileExistsError, NotADirectoryError, OSError) as exc:
        raise BadInput(out, f"cannot write there: {exc.strerror or exc}") from None
    return out


def is_set(out: str | os.PathLike) -> bool:
    """Whether every visible entry of ``out`` is a trial directory (a set ``record`` may add to)."""
    out = Path(out)
    entries = [p for p in out.iterdir() if not p.name.startswith(".")]
    return all(p.is_dir() and (p / "meta.json").is_file() for p in entries)


def check_set_matches(out: str | os.PathLike, *, obj: ObjectSpec, world: WorldProfile, cfg: dict, seed: int,
                      video: bool) -> None:
    """Refuse to add trials to a set whose trials were recorded otherwise (another seed, object, world,
    rate, length or video), which would mix them silently.

    Raises:
        BadInput: naming the first trial that differs and how.
    """
    want = {"seed": int(seed), "world": world.name, "object": obj.name, "dt": 1.0 / cfg["trial"]["rate_hz"],
            "steps": int(cfg["trial"]["steps"]), "video": bool(video)}
    for path in sorted(Path(out).iterdir()):
        if path.name.startswith(".") or not path.is_dir():
            continue
        meta = read_json(path / "meta.json")
        have = {"seed": meta.get("seed"), "world": meta.get("world"),
                "object": (meta.get("object") or {}).get("name") if isinstance(meta, dict) else None,
                "dt": meta.get("dt"), "steps": meta.get("steps"), "video": "video" in meta}
        differ = [f"{k} {have[k]!r} (this run: {want[k]!r})" for k in want
                  if not (have[k] == want[k] or (k == "dt" and isinstance(have[k], float)
                                                  and abs(have[k] - want[k]) < 1e-12))]
        if differ:
            raise BadInput(out, f"already holds trials recorded otherwise ({path.name}: {', '.join(differ)});"
                                " record into another directory")


def record_trial(obj: ObjectSpec, world: WorldProfile, cfg: dict, *, seed: int, index: int,
                 video: bool) -> DirectoryData:
    """Simulate trial ``index`` of a set and return its files as data (one piece of :func:`record_set`).

    Trial i draws from ``default_rng(SeedSequence(seed, spawn_key=(i,)))`` in a scene of its own, so it is
    the same trial whichever process, machine or set records it.

    Raises:
        RuntimeError: every drawn push touched the object before it started.
    """
    with PushScene(world, obj, cfg) as scene:
        finger = FingerGeometry(shape="sphere_rod", tip_radius=scene.finger.tip_radius,
                                rod_radius=scene.finger.rod_radius, rod_length=scene.finger.rod_length)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
        for _ in range(int(cfg["push"]["max_draws"])):
            plan = sample_push(rng, obj, cfg, scene.finger, base_xyz=np.asarray(cfg["arm"]["base_xyz"]))
            recording = simulate_push(scene, plan, video=video)
            if recording is not None:
                break
        else:
            raise RuntimeError(f"trial {index}: every drawn push touched the object before starting")
        meta = {
            "dt": 1.0 / cfg["trial"]["rate_hz"], "steps": int(cfg["trial"]["steps"]),
            "world": world.name, "seed": int(seed), "trial_index": index,
            "object": {"name": obj.name, "mesh": "object.obj", "mass": obj.mass,
                       "color": list(obj.color), "source": obj.source},
            "finger": finger.to_meta(),
            "arm": {"model": "katana_6m180", "base_xyz": list(cfg["arm"]["base_xyz"]),
                    "joints": list(katana.JOINT_NAMES)},
            "push": {**plan.to_meta(), "finger_tracking_error_max": recording.tracking_error},
        }
        if video:
            meta["camera"] = scene.camera.to_meta()
            meta["video"] = "video.mp4"
    with tempfile.TemporaryDirectory(prefix="pushtrack-record-") as tmp:
        folder = Path(tmp) / f"trial_{index:04d}"
        folder.mkdir()
        write_trial_files(folder, meta=meta, t=recording.t, T_world_finger=recording.T_world_finger,
                          T_world_object=recording.T_world_object, mesh=obj.mesh, joints=recording.joints)
        if video:
            write_video(folder / "video.mp4", recording.frames, fps=cfg["trial"]["rate_hz"])
        return pack_directory(folder)


def record_set(out: str | os.PathLike, obj: ObjectSpec, world: WorldProfile, cfg: dict, *, trials: int,
               seed: int, video: bool = True, on_trial: Callable[[int, Path], None] | None = None,
               first_index: int = 0, sweep: Sweep | None = None) -> list[Path]:
    """Simulate ``trials`` random pushes and write each as ``OUT/trial_NNNN`` atomically.

    Each trial is a piece of a sweep (:func:`record_trial`), recorded wherever ``sweep`` runs its pieces
    and written here as it arrives; trial i is the same trial however the set is recorded.

    Args:
        out: the set's directory.
        obj: the object.
        world: the world profile.
        cfg: configs/scene.yaml as a dict.
        trials: how many.
        seed: the seed.
        video: render the camera and write video.mp4.
        on_trial: called with (index, path) after each trial is written, in the order they finish.
        first_index: the index of the first trial (to extend a set).
        sweep: where the trials are recorded (default: in this process, one after another).

    Returns:
        The trial directories, in index order.
    """
    if trials < 1:
        raise BadInput("trials", f"must be at least 1, got {trials}")
    out = check_output_dir(out)
    indices = range(first_index, first_index + trials)
    pieces = [Piece(f"record {obj.name} ({world.name}) trial_{index:04d}", _record_piece,
                    (obj, world, cfg, seed, index, video)) for index in indices]

    def write(i: int, piece: Piece, data: DirectoryData) -> None:
        path = write_directory(data, out / data.name)
        if on_trial is not None:
            on_trial(indices[i], path)

    sweep = sweep if sweep is not None else Sweep(jobs=1)
    sweep.run(pieces, on_done=write)
    return [out / f"trial_{index:04d}" for index in indices]


def _record_piece(obj: ObjectSpec, world: WorldProfile, cfg: dict, seed: int, index: int,
                  video: bool) -> DirectoryData:
    """:func:`record_trial` with positional arguments, as a sweep calls its pieces."""
    return record_trial(obj, world, cfg, seed=seed, index=index, video=video)
