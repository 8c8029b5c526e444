"""Everything the viewer draws, per step, as plain arrays: built and checked without a browser or viser.

:func:`new_viewer_scene` holds what every view has: the table, the arm placed from joints.txt with the numpy
kinematics (no pybullet), the ground truth, the camera and its video frames. :func:`build_viewer_scene` adds
the finished files to it (prediction, samples, track and its confidence, particle log), checked against the
trial (``BadInput`` naming the file); the live views (pushtrack/viewer/live.py) add the same layers empty
(NaN) and fill them step by step as the filter or the predictor runs, with the ``set_*`` methods. E_t (eq. 21,
predictors.metrics) is measured where ground truth exists.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from predictors.errors import BadInput
from predictors.io import config_path
from predictors.se3 import transform_from_rotation_translation
from predictors.formats.confidence import confidence_path, read_confidence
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
COLORS = {"ground truth": GROUND_TRUTH_COLOR, "prediction": PREDICTION_COLOR, "track": TRACK_COLOR}
# the particles' brightness: the lightest particle at PARTICLE_DIMMEST of the full colour, the heaviest at 1
# (the square root of the weight relative to the heaviest: the weights of a sharp likelihood span decades)
PARTICLE_DIMMEST = 0.3
# the segmentation drawn over the video frame: the object's pixels, and those the arm and finger hide
SEGMENT_OBJECT, SEGMENT_HIDDEN = 1, 2
SEGMENT_COLORS = {SEGMENT_OBJECT: ((0, 230, 255), 0.6), SEGMENT_HIDDEN: ((255, 255, 255), 0.45)}  # RGB, opacity


@dataclass
class Trajectory:
    """One object trajectory to show.

    Attributes:
        name: ``"ground truth"``, ``"prediction"`` or ``"track"``.
        T_world_object: array, shape (T+1, 4, 4); NaN at the steps a live run has not reached.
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
    """The scene, per step. A live run's layers hold NaN at the steps it has not reached.

    Attributes:
        trial: the trial.
        t: array, shape (T+1,), seconds.
        table_size: array, shape (3,), metres; its top is z = 0.
        T_world_table: array, shape (4, 4), the table's centre.
        table_color: RGB 0-255.
        T_world_links: link → array, shape (T+1, 4, 4), or {} when the trial has no joints.txt.
        arm_shapes: the arm's primitives (empty without joints).
        T_world_finger: array, shape (T+1, 4, 4), from finger.txt.
        camera: the camera the video was taken with (the trial's, or ``pushtrack track --camera``), or None.
        trajectories: ground truth first (when present), then prediction, then track.
        samples: array, shape (K, T+1, 4, 4), or None.
        sample_error: array, shape (K, T+1), E_t of every sample, or None.
        particles: array, shape (T+1, N, 3), float32, the particles' object origins, or None.
        particle_weights: array, shape (T+1, N), their weights (each row sums to 1), or None.
        frames: array, shape (T+1, H, W, 3), uint8 RGB, or None.
        segmentation: array, shape (T+1, H, W), uint8: SEGMENT_OBJECT where the tracker saw the object's
            colour, SEGMENT_HIDDEN where the arm and finger hid the view, else 0; or None.
        ess: array, shape (T+1,), the filter's effective sample size per frame, or None.
        confidence: array, shape (T+1,), the filter's confidence per frame in [0, 1], or None.
        p_object_points: array, shape (M, 3), the object points E_t is measured on (None without ground truth).
    """

    trial: Trial
    t: np.ndarray
    table_size: np.ndarray
    T_world_table: np.ndarray
    table_color: tuple[int, int, int]
    T_world_links: dict[str, np.ndarray]
    arm_shapes: list[ArmShape]
    T_world_finger: np.ndarray
    camera: Camera | None = None
    trajectories: list[Trajectory] = field(default_factory=list)
    samples: np.ndarray | None = None
    sample_error: np.ndarray | None = None
    particles: np.ndarray | None = None
    particle_weights: np.ndarray | None = None
    frames: np.ndarray | None = None
    segmentation: np.ndarray | None = None
    ess: np.ndarray | None = None
    confidence: np.ndarray | None = None
    p_object_points: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def finger(self) -> FingerGeometry:
        return self.trial.finger

    def trajectory(self, name: str) -> Trajectory | None:
        return next((tr for tr in self.trajectories if tr.name == name), None)

    @property
    def truth(self) -> np.ndarray | None:
        """The ground truth, array, shape (T+1, 4, 4), or None."""
        tr = self.trajectory("ground truth")
        return None if tr is None else tr.T_world_object

    # --- adding layers (finished files, or empty ones for a live run) ------------------------------------------
    def add_trajectory(self, name: str, T_world_object: np.ndarray, *, source: Path | None = None) -> Trajectory:
        """Add a prediction or a track (``name``), with its E_t when there is ground truth.

        Args:
            name: ``"prediction"`` or ``"track"``.
            T_world_object: array, shape (T+1, 4, 4); NaN rows for the steps still to come.
            source: the file it came from.
        """
        T_world_object = np.array(T_world_object, dtype=float)
        error = None
        if self.truth is not None:
            error = np.full(len(T_world_object), np.nan)
            known = np.isfinite(T_world_object).all(axis=(1, 2))
            if known.any():
                error[known] = errors_and_ranges(T_world_object[known], self.truth[known], self.p_object_points)[0]
        trajectory = Trajectory(name, T_world_object, COLORS[name], error, source)
        self.trajectories.append(trajectory)
        return trajectory

    def add_samples(self, poses: np.ndarray) -> None:
        """Add a prediction's samples, array, shape (K, T+1, 4, 4) (NaN where still to come), with their E_t."""
        self.samples = np.array(poses, dtype=float)
        if self.truth is not None:
            self.sample_error = errors_of_samples(self.samples, self.truth, self.p_object_points)

    def add_particles(self, p_world_particles: np.ndarray, weights: np.ndarray) -> None:
        """Add the particles' origins, array, shape (T+1, N, 3), and their weights, array, shape (T+1, N)."""
        self.particles = np.asarray(p_world_particles, dtype=np.float32)
        self.particle_weights = np.asarray(weights, dtype=float)

    def add_filter(self, ess: np.ndarray, confidence: np.ndarray) -> None:
        """Add the filter's effective sample size and confidence, arrays, shape (T+1,)."""
        self.ess, self.confidence = np.array(ess, dtype=float), np.array(confidence, dtype=float)

    # --- filling them as a live run goes -----------------------------------------------------------------------
    def set_pose(self, name: str, k: int, T_world_object: np.ndarray) -> None:
        """Step ``k`` of the trajectory ``name``, array, shape (4, 4), and its E_t."""
        tr = self.trajectory(name)
        tr.T_world_object[k] = T_world_object
        if tr.error is not None:
            tr.error[k] = errors_of_samples(tr.T_world_object[None, k:k + 1], self.truth[k:k + 1],
                                            self.p_object_points)[0, 0]

    def set_samples(self, k: int, poses: np.ndarray, index: np.ndarray) -> None:
        """Step ``k`` of the samples ``index``, array, shape (M,): their poses, array, shape (M, 4, 4)."""
        self.samples[index, k] = poses
        if self.sample_error is not None:
            self.sample_error[index, k] = errors_of_samples(self.samples[index, k:k + 1], self.truth[k:k + 1],
                                                            self.p_object_points)[:, 0]

    def set_particles(self, k: int, T_world_particles: np.ndarray, weights: np.ndarray) -> None:
        """Frame ``k``'s particles, array, shape (N, 4, 4), and weights, array, shape (N,)."""
        self.particles[k] = T_world_particles[:, :3, 3]
        self.particle_weights[k] = weights

    def set_filter(self, k: int, *, ess: float, confidence: float) -> None:
        self.ess[k], self.confidence[k] = ess, confidence

    def set_segmentation(self, k: int, object_mask: np.ndarray | None, hidden: np.ndarray | None) -> None:
        """Frame ``k``'s segmentation: the object's pixels and the hidden ones, arrays, shape (H, W), bool."""
        codes = self.segmentation[k]
        codes[:] = 0
        if hidden is not None:
            codes[hidden] = SEGMENT_HIDDEN
        if object_mask is not None:
            codes[object_mask] = SEGMENT_OBJECT


def particle_colors(weights: np.ndarray) -> np.ndarray:
    """The particles' colours from their weights: PARTICLE_COLOR, brighter the heavier (same hue).

    Args:
        weights: array, shape (N,), non-negative.

    Returns:
        array, shape (N, 3), uint8.
    """
    w = np.nan_to_num(np.asarray(weights, dtype=float), nan=0.0)
    top = w.max() if w.size else 0.0
    relative = np.sqrt(w / top) if top > 0 else np.ones_like(w)
    brightness = PARTICLE_DIMMEST + (1.0 - PARTICLE_DIMMEST) * relative
    return np.round(brightness[:, None] * np.asarray(PARTICLE_COLOR, dtype=float)).astype(np.uint8)


def overlay_segmentation(frame: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """A video frame with its segmentation drawn over it (SEGMENT_COLORS).

    Args:
        frame: array, shape (H, W, 3), uint8 RGB.
        codes: array, shape (H, W), uint8 (SEGMENT_OBJECT, SEGMENT_HIDDEN or 0).

    Returns:
        array, shape (H, W, 3), uint8, a new image.
    """
    out = frame.copy()
    for code, (color, alpha) in SEGMENT_COLORS.items():
        mask = codes == code  # only the segmented pixels are blended: a few percent of the frame
        out[mask] = (frame[mask] * (1.0 - alpha) + np.asarray(color, dtype=float) * alpha + 0.5).astype(np.uint8)
    return out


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
    (2.6 times faster for 100 samples), a few samples at a time to bound the memory. NaN poses give NaN.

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


def new_viewer_scene(trial: str | os.PathLike | Trial, *, camera: Camera | None = None,
                     frames: np.ndarray | list[np.ndarray] | None = None, video: bool = True,
                     seed: int = POINTS_SEED) -> ViewerScene:
    """What every view of a trial shows: the table, the arm, the ground truth, the camera and its video.

    Args:
        trial: the trial directory (or a loaded trial).
        camera: the camera (default: the trial's).
        frames: the video frames, T+1 arrays, shape (H, W, 3), uint8 RGB (default: the trial's video, with
            ``video``).
        video: read the trial's video frames when ``frames`` is not given.
        seed: seeds the object points E_t is measured on (default: the evaluation's, predictors.metrics).

    Raises:
        BadInput: a missing or malformed trial.
    """
    trial = trial if isinstance(trial, Trial) else load_trial(trial)
    n = trial.steps + 1
    table_size, T_world_table, table_color = _table_from_config()
    T_world_links, arm_shapes = _arm(trial)
    camera = camera if camera is not None else trial.camera
    scene = ViewerScene(trial=trial, t=trial.t, table_size=table_size, T_world_table=T_world_table,
                        table_color=table_color, T_world_links=T_world_links, arm_shapes=arm_shapes,
                        T_world_finger=trial.T_world_finger, camera=camera)
    truth = _ground_truth(trial)
    if truth is not None:
        scene.p_object_points = metric_points(trial.mesh, seed=seed)
        scene.trajectories.append(Trajectory("ground truth", truth, GROUND_TRUTH_COLOR,
                                             source=trial.path / "object.txt"))
    if frames is None and video and trial.video is not None and camera is not None:
        frames = read_video(trial.video, n_frames=n, width=camera.width, height=camera.height)
    if frames is not None and camera is not None and all(f is not None for f in frames):
        scene.frames = np.stack(frames)
    return scene


def build_viewer_scene(trial: str | os.PathLike | Trial, *, prediction: str | os.PathLike | None = None,
                       samples: str | os.PathLike | None = None, track: str | os.PathLike | None = None,
                       particles: str | os.PathLike | None = None, video: bool = True,
                       seed: int = POINTS_SEED) -> ViewerScene:
    """Read a trial and the finished files to show with it.

    Args:
        trial: the trial directory (or a loaded trial).
        prediction: a TUM prediction with T+1 poses.
        samples: the samples file of a prediction (predictors.formats.samples).
        track: a TUM track with T+1 poses; its confidence table beside it (TRACK.txt.confidence.txt,
            predictors.formats.confidence), when there is one, gives the filter's plots.
        particles: the tracker's particle log (predictors.formats.particle_log).
        video: read the video frames (when the trial has a video).
        seed: seeds the object points E_t is measured on (default: the evaluation's, predictors.metrics).

    Returns:
        The scene.

    Raises:
        BadInput: a missing or malformed file, or one that does not fit the trial.
    """
    scene = new_viewer_scene(trial, video=video, seed=seed)
    trial, n = scene.trial, scene.steps + 1
    if prediction is not None:
        scene.add_trajectory("prediction", read_tum(prediction, n=n)[1], source=Path(prediction))
    if track is not None:
        scene.add_trajectory("track", read_tum(track, n=n)[1], source=Path(track))
        if confidence_path(track).is_file():
            c = read_confidence(confidence_path(track))
            if len(c.t) != n or not np.allclose(c.t, trial.t, atol=1e-5):
                raise BadInput(confidence_path(track), f"has {len(c.t)} frames, not the trial's {n} time stamps;"
                                                       " is it for this track?")
            scene.add_filter(c.ess, c.confidence)
    if samples is not None:
        scene.add_samples(read_samples(samples, n=n))
    if particles is not None:
        log = read_particle_log(particles, t=trial.t)
        scene.add_particles(log.p_world_particles, log.weights)
    return scene


def _unknown(shape: tuple[int, ...], first: np.ndarray | None = None) -> np.ndarray:
    """An array a live run fills step by step: NaN, but for its first row (step 0, known before the run)."""
    a = np.full(shape, np.nan)
    if first is not None:
        a[0] = first
    return a


def live_track_scene(trial: str | os.PathLike | Trial, *, camera: Camera | None, frames: list[np.ndarray] | None,
                     n_particles: int, seed: int = POINTS_SEED) -> ViewerScene:
    """The scene of a track being made: what :func:`new_viewer_scene` has, and an open-loop prediction, the track,
    the particles, the filter's ESS and confidence and the segmentation, known at step 0 only (the initial pose).

    Args:
        trial: the trial directory (or a loaded trial).
        camera: the camera the video was taken with (default: the trial's).
        frames: the video being tracked, T+1 arrays, shape (H, W, 3), uint8 RGB, or None.
        n_particles: N.
        seed: seeds the object points E_t is measured on.
    """
    scene = new_viewer_scene(trial, camera=camera, frames=frames, video=frames is not None, seed=seed)
    n, T0 = scene.steps + 1, scene.trial.T_world_object_initial
    scene.add_trajectory("prediction", _unknown((n, 4, 4), T0))
    scene.add_trajectory("track", _unknown((n, 4, 4), T0))
    scene.add_particles(_unknown((n, n_particles, 3), T0[:3, 3]), _unknown((n, n_particles), 1.0 / n_particles))
    scene.add_filter(_unknown((n,), float(n_particles)), _unknown((n,), 0.0))
    if scene.frames is not None:
        scene.segmentation = np.zeros(scene.frames.shape[:3], np.uint8)
    return scene


def live_prediction_scene(trial: str | os.PathLike | Trial, *, samples: int = 0,
                          seed: int = POINTS_SEED) -> ViewerScene:
    """The scene of a prediction being made: what :func:`new_viewer_scene` has, and the prediction and its
    ``samples`` known at step 0 only (the initial pose)."""
    scene = new_viewer_scene(trial, seed=seed)
    n, T0 = scene.steps + 1, scene.trial.T_world_object_initial
    scene.add_trajectory("prediction", _unknown((n, 4, 4), T0))
    if samples > 0:
        poses = np.full((samples, n, 4, 4), np.nan)
        poses[:, 0] = T0
        scene.add_samples(poses)
    return scene
