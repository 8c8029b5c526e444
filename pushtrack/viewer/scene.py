"""Everything the viewer draws, per step, as plain arrays: built and checked without a browser or viser.

:func:`build_viewer_scene` reads a trial and the optional prediction, samples, track and particle log,
checks them against the trial (``BadInput`` naming the file), places the arm's links from joints.txt with
the numpy kinematics (no pybullet), reads the video frames and computes E_t (eq. 21, predictors.metrics) where
ground truth exists.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from predictors.io import config_path
from predictors.se3 import transform_from_rotation_translation
from predictors.formats.particle_log import read_particle_log
from predictors.formats.samples import read_samples
from predictors.formats.trial import Camera, FingerGeometry, Trial, load_trial
from predictors.formats.tum import read_tum
from predictors.formats.video import read_video
from predictors.metrics import POINTS_SEED, errors_and_ranges, metric_points

# RGB 0-255
GROUND_TRUTH_COLOR = (255, 140, 0)  # orange
PREDICTION_COLOR = (40, 190, 60)  # green
TRACK_COLOR = (30, 100, 240)  # blue
PARTICLE_COLOR = (200, 40, 220)  # magenta: apart from the three trajectories and the table


@dataclass
class Trajectory:
    """One object trajectory to show.

    Attributes:
        name: ``"ground truth"``, ``"prediction"`` or ``"track"``.
        T_world_object: array, shape (T+1, 4, 4).
        color: RGB, 0-255.
        error: array, shape (T+1,), E_t in metres against the ground truth, or None.
        source: the file it came from.
    """

    name: str
    T_world_object: np.ndarray
    color: tuple[int, int, int]
    error: np.ndarray | None = None
    source: Path | None = None


@dataclass
class ArmShape:
    """One primitive of an arm link (sim.katana.link_visuals), placed on its link."""

    link: str
    kind: str
    size: tuple[float, ...]
    T_link_shape: np.ndarray  # array, shape (4, 4)
    color: tuple[int, int, int]


@dataclass
class ViewerScene:
    """The scene, per step.

    Attributes:
        trial: the trial.
        t: array, shape (T+1,), seconds.
        table_size: array, shape (3,), metres; its top is z = 0.
        T_world_table: array, shape (4, 4), the table's centre.
        table_color: RGB 0-255.
        T_world_links: link → array, shape (T+1, 4, 4), or {} when the trial has no joints.txt.
        arm_shapes: the arm's primitives (empty without joints).
        T_world_finger: array, shape (T+1, 4, 4), from finger.txt.
        trajectories: ground truth first (when present), then prediction, then track.
        samples: array, shape (K, T+1, 4, 4), or None.
        sample_error: array, shape (K, T+1), E_t of every sample, or None.
        particles: array, shape (T+1, N, 3), float32, the particles' object origins, or None.
        particle_weights: array, shape (T+1, N), their weights (each row sums to 1), or None.
        frames: array, shape (T+1, H, W, 3), uint8 RGB, or None.
    """

    trial: Trial
    t: np.ndarray
    table_size: np.ndarray
    T_world_table: np.ndarray
    table_color: tuple[int, int, int]
    T_world_links: dict[str, np.ndarray]
    arm_shapes: list[ArmShape]
    T_world_finger: np.ndarray
    trajectories: list[Trajectory] = field(default_factory=list)
    samples: np.ndarray | None = None
    sample_error: np.ndarray | None = None
    particles: np.ndarray | None = None
    particle_weights: np.ndarray | None = None
    frames: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def camera(self) -> Camera | None:
        return self.trial.camera

    @property
    def finger(self) -> FingerGeometry:
        return self.trial.finger

    def trajectory(self, name: str) -> Trajectory | None:
        return next((tr for tr in self.trajectories if tr.name == name), None)


def _rgb255(color) -> tuple[int, int, int]:
    return tuple(int(round(255 * float(c))) for c in color[:3])


def _table_from_config() -> tuple[np.ndarray, np.ndarray, tuple[int, int, int]]:
    table = yaml.safe_load(config_path("scene.yaml").read_text())["table"]
    size = np.asarray(table["size"], dtype=float)
    T = transform_from_rotation_translation(np.eye(3), np.array([*table["center_xy"], -size[2] / 2]))
    return size, T, _rgb255(table["color"])


def _arm(trial: Trial) -> tuple[dict[str, np.ndarray], list[ArmShape]]:
    from sim import katana  # numpy kinematics and the URDF's shapes; no pybullet

    if trial.joints is None or trial.joints.shape[1] != 5 or trial.finger.shape != "sphere_rod":
        return {}, []
    finger = katana.FingerSpec(tip_radius=trial.finger.tip_radius, rod_radius=trial.finger.rod_radius,
                               rod_length=trial.finger.rod_length)
    base = np.asarray(trial.meta.get("arm", {}).get("base_xyz", (0.0, 0.0, 0.0)), dtype=float)
    T_world_base = transform_from_rotation_translation(np.eye(3), base)
    T_world_links = {name: T_world_base @ T for name, T in katana.link_poses_from_joints(trial.joints, finger).items()}
    shapes = [ArmShape(link, v.kind, tuple(v.size), v.T_link_visual, _rgb255(v.rgba))
              for link, visuals in katana.link_visuals(finger).items() for v in visuals]
    return T_world_links, shapes


def errors_of_samples(T_world_samples: np.ndarray, T_world_truth: np.ndarray, p_object_points: np.ndarray, *,
                      chunk: int = 8) -> np.ndarray:
    """E_t (eq. 21) of many trajectories: what ``predictors.metrics.errors_and_ranges`` gives for each, faster.

    The displacement of point p is (R_s - R_t) p + (t_s - t_t): one product per pose instead of two point sets
    (2.6 times faster for 100 samples), a few samples at a time to bound the memory.

    Args:
        T_world_samples: array, shape (K, T+1, 4, 4).
        T_world_truth: array, shape (T+1, 4, 4).
        p_object_points: array, shape (N, 3).

    Returns:
        array, shape (K, T+1), metres.
    """
    out = []
    for i in range(0, len(T_world_samples), chunk):
        dR = T_world_samples[i:i + chunk, :, :3, :3] - T_world_truth[:, :3, :3]
        dt = T_world_samples[i:i + chunk, :, :3, 3] - T_world_truth[:, :3, 3]
        d = np.matmul(dR, p_object_points.T) + dt[..., None]  # (k, T+1, 3, N)
        out.append(np.sqrt(np.einsum("ktin,ktin->ktn", d, d)).mean(axis=-1))
    return np.concatenate(out)


def _ground_truth(trial: Trial) -> np.ndarray | None:
    """The whole object.txt (the viewer is an evaluation tool), or None when it holds only the initial pose
    or, as an imported real log may, the pose at a few steps only (meta.json ground_truth_steps)."""
    if not trial.has_ground_truth or not trial.ground_truth_complete:
        return None
    _, T = read_tum(trial.path / "object.txt")
    return None if len(T) == 1 else trial.ground_truth()


def build_viewer_scene(trial: str | os.PathLike | Trial, *, prediction: str | os.PathLike | None = None,
                       samples: str | os.PathLike | None = None, track: str | os.PathLike | None = None,
                       particles: str | os.PathLike | None = None, video: bool = True,
                       seed: int = POINTS_SEED) -> ViewerScene:
    """Read a trial and what to show with it.

    Args:
        trial: the trial directory (or a loaded trial).
        prediction: a TUM prediction with T+1 poses.
        samples: the samples file of a prediction (predictors.formats.samples).
        track: a TUM track with T+1 poses.
        particles: the tracker's particle log (predictors.formats.particle_log).
        video: read the video frames (when the trial has a video).
        seed: seeds the object points E_t is measured on (default: the evaluation's, predictors.metrics).

    Returns:
        The scene.

    Raises:
        BadInput: a missing or malformed file, or one that does not fit the trial.
    """
    trial = trial if isinstance(trial, Trial) else load_trial(trial)
    n = trial.steps + 1
    table_size, T_world_table, table_color = _table_from_config()
    T_world_links, arm_shapes = _arm(trial)
    scene = ViewerScene(trial=trial, t=trial.t, table_size=table_size, T_world_table=T_world_table,
                        table_color=table_color, T_world_links=T_world_links, arm_shapes=arm_shapes,
                        T_world_finger=trial.T_world_finger)
    truth = _ground_truth(trial)
    p_object_points = metric_points(trial.mesh, seed=seed) if truth is not None else None

    def error(T: np.ndarray) -> np.ndarray | None:
        return None if truth is None else errors_and_ranges(T, truth, p_object_points)[0]

    if truth is not None:
        scene.trajectories.append(Trajectory("ground truth", truth, GROUND_TRUTH_COLOR,
                                             source=trial.path / "object.txt"))
    if prediction is not None:
        _, T = read_tum(prediction, n=n)
        scene.trajectories.append(Trajectory("prediction", T, PREDICTION_COLOR, error(T), Path(prediction)))
    if track is not None:
        _, T = read_tum(track, n=n)
        scene.trajectories.append(Trajectory("track", T, TRACK_COLOR, error(T), Path(track)))
    if samples is not None:
        scene.samples = read_samples(samples, n=n)
        if truth is not None:
            scene.sample_error = errors_of_samples(scene.samples, truth, p_object_points)
    if particles is not None:
        log = read_particle_log(particles, t=trial.t)
        scene.particles = log.p_world_particles.astype(np.float32)
        scene.particle_weights = log.weights
    if video and trial.video is not None:
        scene.frames = np.stack(read_video(trial.video, n_frames=n, width=trial.camera.width,
                                           height=trial.camera.height))
    return scene
