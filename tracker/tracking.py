"""Tracking a pushed object through a video: segmentation → particle filter → a track per frame."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from predictors.formats.trial import Camera, FingerGeometry
from tracker.filter import ParticleFilter
from tracker.observation.creases import CreaseLikelihood
from tracker.observation.likelihood import SilhouetteLikelihood
from tracker.motion import MotionModel
from tracker.settings import MotionSettings, load_motion_settings
from tracker.observation.segmentation import OccluderRenderer, Segmenter
from tracker.observation.silhouette import SilhouetteRenderer


@dataclass
class Track:
    """A filter's output over a whole video.

    Attributes:
        T_world_object: array, shape (T+1, 4, 4), the weighted mean pose per step (step 0: the initial pose).
        ess: array, shape (T+1,), the effective sample size after weighting.
        informative: array, shape (T+1,), bool: the frame carried information about the object.
        best_iou: array, shape (T+1,), the visible-pixel IoU of the particle the likelihood ranks best (0 when
            uninformative).
        spread: array, shape (T+1,), metres, the particles' weighted RMS distance from the mean.
        particles: array, shape (T+1, N, 4, 4), or None when not logged.
        weights: array, shape (T+1, N), or None.
    """

    T_world_object: np.ndarray
    ess: np.ndarray
    informative: np.ndarray
    best_iou: np.ndarray
    spread: np.ndarray
    particles: np.ndarray | None = None
    weights: np.ndarray | None = None

    def confidence(self) -> np.ndarray:
        """A per-step confidence in [0, 1]: the best IoU where the frame was informative, else 0. Shape (T+1,)."""
        return np.where(self.informative, self.best_iou, 0.0)


def track(frames: list[np.ndarray | None] | None, *, camera: Camera | None, mesh: trimesh.Trimesh,
          finger: FingerGeometry, T_world_finger: np.ndarray, T_world_object_initial: np.ndarray,
          color: np.ndarray, motion: MotionModel, n_particles: int, rng: np.random.Generator,
          joints: np.ndarray | None = None, base_xyz: np.ndarray | None = None, sharpness: float = 40.0,
          log_particles: bool = False, on_step: Callable[[int], None] | None = None,
          renderer: SilhouetteRenderer | None = None, retry_iou_drop: float | None = 0.04,
          crease_weight: float = 4.0) -> Track:
    """Run the particle filter over the frames (or open-loop when ``frames`` is None).

    Args:
        frames: T+1 RGB frames (array, shape (H, W, 3), uint8; None for a missing frame), or None to run
            open-loop (no observation at all).
        camera: the camera (needed with frames).
        mesh: the object's mesh.
        finger: the finger geometry.
        T_world_finger: array, shape (T+1, 4, 4).
        T_world_object_initial: array, shape (4, 4).
        color: array, shape (3,), the object's RGB in [0, 1].
        motion: the motion model.
        n_particles: particles.
        rng: the random generator.
        joints: array, shape (T+1, 5), the arm's joint angles, to mask the arm; None to mask the finger only.
        base_xyz: array, shape (3,), the arm base in the world (with joints).
        sharpness: the likelihood's log-likelihood per unit IoU.
        log_particles: keep every step's particles.
        on_step: called with the step index after each step.
        renderer: draws the particles' silhouettes (default: :class:`SilhouetteRenderer`; the benchmark
            passes its pybullet baseline).
        retry_iou_drop: propose a step again, wider, when its best IoU falls this far below the recent
            frames' (:class:`tracker.filter.ParticleFilter`'s retry); None never retries.
        crease_weight: nats per pixel of the internal-edge term (tracker/creases.py); 0: silhouette only.

    Returns:
        The :class:`Track`.
    """
    n = len(T_world_finger)
    pf = ParticleFilter(motion, T_world_object_initial, n_particles=n_particles, rng=rng,
                        retry_margin=None if retry_iou_drop is None else sharpness * retry_iou_drop)
    likelihood = segmenter = None
    if frames is not None:
        renderer = renderer if renderer is not None else SilhouetteRenderer(mesh, camera)
        creases = CreaseLikelihood(mesh, camera, weight=crease_weight) if crease_weight > 0 else None
        likelihood = SilhouetteLikelihood(renderer, sharpness=sharpness, creases=creases)
        occluders = OccluderRenderer(camera, finger, base_xyz=base_xyz if joints is not None else None)
        segmenter = Segmenter(camera, color, occluders=occluders, edges=creases is not None)
    out = np.empty((n, 4, 4))
    out[0] = np.asarray(T_world_object_initial, dtype=float)
    ess = np.full(n, float(n_particles))
    informative = np.zeros(n, bool)
    best_iou = np.zeros(n)
    spread = np.zeros(n)
    particles = np.empty((n, n_particles, 4, 4)) if log_particles else None
    weights = np.empty((n, n_particles)) if log_particles else None
    if log_particles:
        particles[0], weights[0] = pf.particles.T_world_object, pf.particles.weight
    for k in range(1, n):
        log_likelihood = None
        if segmenter is not None:
            observation = segmenter.observe(frames[k], T_world_finger[k], None if joints is None else joints[k])
            if observation.informative:
                log_likelihood = lambda T, obs=observation: likelihood.log_likelihood(T, obs)  # noqa: E731
        result = pf.step(T_world_finger[k - 1], T_world_finger[k], log_likelihood)
        out[k] = result.T_world_object
        ess[k], informative[k], spread[k] = result.ess, result.informative, result.spread
        if result.informative:
            best_iou[k] = likelihood.iou(result.T_world_object_best[None], observation)[0]
        if log_particles:
            # the particles before resampling, with their weights, are what the estimate came from
            particles[k], weights[k] = pf.last_weighted
        if on_step is not None:
            on_step(k)
    return Track(out, ess, informative, best_iou, spread, particles, weights)


def track_trial(trial, motion: MotionModel, *, n_particles: int, rng: np.random.Generator,
                frames: list[np.ndarray | None] | None = None) -> Track:
    """Track a recorded trial with :func:`track`, given what the trial holds: its camera, object, finger,
    arm joints and initial pose.

    Args:
        trial: the trial (``predictors.formats.trial.Trial``, with video and joints).
        motion: the motion model.
        n_particles: particles.
        rng: the random generator.
        frames: the frames to track (default: the trial's own video).

    Returns:
        The :class:`Track`.
    """
    if frames is None:
        from predictors.formats.video import read_video

        frames = read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width, height=trial.camera.height)
    return track(frames, camera=trial.camera, mesh=trial.mesh, finger=trial.finger,
                 T_world_finger=trial.T_world_finger, T_world_object_initial=trial.T_world_object_initial,
                 color=np.asarray(trial.meta["object"]["color"]), motion=motion, n_particles=n_particles, rng=rng,
                 joints=trial.joints, base_xyz=trial.meta["arm"]["base_xyz"])


MOTIONS = ("physics", "poe", "cv")


def motion_model(kind: str, mesh: trimesh.Trimesh, finger: FingerGeometry, *, rng: np.random.Generator,
                 model: str | None = None, settings: MotionSettings | None = None, trial=None) -> MotionModel:
    """The filter's motion model by name.

    Args:
        kind: ``physics`` (the Boltzmann expert, eq. 18), ``poe`` (with the learned experts of ``model``),
            or ``cv`` (the constant-velocity random walk baseline).
        mesh: the object's mesh.
        finger: the finger geometry.
        rng: draws the expert's points.
        model: a saved model (.npz), for ``poe``.
        settings: the proposal and the expert's constants (default: configs/tracking.yaml).
        trial: the trial being tracked (``predictors.formats.trial.Trial``), for ``spin_model: simulated``, which
            simulates its object, arm and finger; without it, or without its joints, that falls back to
            ``quasi_static``.

    Raises:
        BadInput: an unknown kind, ``poe`` without what it needs, or a bad configuration.
    """
    import dataclasses

    from predictors.errors import BadInput
    from tracker.motion import ConstantVelocityMotion, PhysicsMotion

    if kind == "cv":
        return ConstantVelocityMotion(np.asarray(mesh.center_mass))
    if kind not in ("physics", "poe"):
        raise BadInput("--motion", f"must be one of {', '.join(MOTIONS)}, got {kind!r}")
    if kind == "physics" and model is not None:
        raise BadInput("--model", "only --motion poe takes a model")
    if kind == "poe" and model is None:
        raise BadInput("--model", "--motion poe needs the learned experts (train them with pushtrack learn)")
    from predictors.physics import PhysicsExpert, load_physics_config

    s = settings if settings is not None else load_motion_settings()
    config = load_physics_config(overrides=s.physics, overrides_from=s.source)
    config = config.replace(de=dataclasses.replace(config.de, population=s.de_population,
                                                   generations=s.de_generations))
    expert = PhysicsExpert(mesh, finger, config=config, rng=rng, n_particles=s.expert_points)
    spin = None
    if s.condition_spin:
        from tracker.spin.symmetry import SpinConditioner, symmetry_axis_from_mesh

        # the test points are part of the object's geometry, not of the run: their own fixed seed
        axis = symmetry_axis_from_mesh(mesh, rng=np.random.default_rng(0))
        if axis is not None:
            centre = np.asarray(mesh.center_mass, dtype=float)
            spin = SpinConditioner(expert, axis, centre)
            if s.spin_model in ("quasi_static", "simulated"):
                from predictors.physics.finger_contact import FingerContact
                from tracker.spin.quasi_static import QuasiStaticSpin

                contact = expert.surface_contact if expert.surface_contact is not None else FingerContact(mesh, finger)
                spin = QuasiStaticSpin(mesh, axis, centre, contact, spin, mu=config.C_f / config.gravity,
                                       finger_mu=s.finger_mu, limits=s.spin_limits,
                                       contact_gap=config.finger_contact)
            if s.spin_model == "simulated":
                spin = _simulated_spin(spin, mesh, trial, s) or spin
    proposal = dict(n_candidates=s.candidates, sigma_translation=(s.sigma_horizontal, s.sigma_horizontal,
                                                                  s.sigma_vertical),
                    sigma_rotation=(s.sigma_tilt, s.sigma_tilt, s.sigma_rotation), own_motion_fraction=s.own_motion_fraction, spin=spin)
    if kind == "poe":
        from predictors.poe import PoEModel
        from tracker.poe_motion import ProductMotion

        return ProductMotion(expert, PoEModel.load(model), mesh, finger, **proposal)
    return PhysicsMotion(expert, expert.p_object_centroid, **proposal)


def _simulated_spin(base, mesh: trimesh.Trimesh, trial, settings: MotionSettings):
    """``base`` with the standing spin simulated (tracker/simulated_spin.py), or None when the trial cannot
    be simulated: none given, no joints, or an object without a calibrated centre of mass.

    Raises:
        BadInput: ``spin_world`` is not a world profile, or the trial's object cannot be simulated.
    """
    if trial is None or trial.joints is None:
        return None
    name = str(trial.meta["object"]["name"])
    if name not in settings.centres_of_mass:
        return None
    import dataclasses

    from predictors.errors import BadInput
    from sim.step import StepSimulator, world_from_spec
    from tracker.spin.simulated import SimulatedSpin

    try:
        world = world_from_spec(settings.spin_world)
    except ValueError as exc:
        raise BadInput(settings.source or "configs/tracking.yaml", f"spin_world: {exc}") from None
    world = dataclasses.replace(world, com_offsets={**world.com_offsets,
                                                    name: np.asarray(settings.centres_of_mass[name], dtype=float)})
    try:
        simulator = StepSimulator(world, trial)
    except ValueError as exc:
        raise BadInput(trial.path, str(exc)) from None
    return SimulatedSpin(mesh, base, simulator, trial.T_world_finger, trial.joints)
