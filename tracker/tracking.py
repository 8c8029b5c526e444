"""Tracking a pushed object through a video: segmentation → particle filter → a track per frame."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from predictors.formats.trial import Camera, FingerGeometry
from tracker.filter import ParticleFilter, Relocation
from tracker.observation.creases import CreaseLikelihood
from tracker.observation.likelihood import SilhouetteLikelihood
from tracker.observation.shading import ShadingLikelihood, brightness_from_rgb
from tracker.motion import MotionModel
from tracker.relocation import RelocationSearch
from tracker.settings import TrackingSettings, load_object_calibration, load_tracking_settings
from tracker.observation.segmentation import OccluderRenderer, Segmenter
from tracker.observation.silhouette import SilhouetteRenderer

if TYPE_CHECKING:  # (predictors.physics loads the compiled kernels: imported where it is used)
    from predictors.physics import PhysicsConfig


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
        retries: array, shape (T+1,), int: how many times each step was proposed again.
        relocated: array, shape (T+1,), bool: the step kept particles from a search of the frame.
    """

    T_world_object: np.ndarray
    ess: np.ndarray
    informative: np.ndarray
    best_iou: np.ndarray
    spread: np.ndarray
    particles: np.ndarray | None = None
    weights: np.ndarray | None = None
    retries: np.ndarray | None = None
    relocated: np.ndarray | None = None

    def confidence(self) -> np.ndarray:
        """A per-step confidence in [0, 1]: the best IoU where the frame was informative, else 0. Shape (T+1,)."""
        return np.where(self.informative, self.best_iou, 0.0)


@dataclass
class TrackStep:
    """What :func:`track` hands to ``on_step`` after each frame: enough to draw the frame while the filter runs.

    The arrays are the filter's own, valid during the call: copy what you keep.

    Attributes:
        k: the step (1..T).
        T_world_object: array, shape (4, 4), the estimate (the weighted mean pose).
        T_world_particles: array, shape (N, 4, 4), the particles before resampling (the estimate's).
        weights: array, shape (N,), their normalised weights.
        ess: the effective sample size after weighting.
        informative: the frame carried information about the object.
        confidence: the best particle's visible-pixel IoU where informative, else 0 (:meth:`Track.confidence`).
        spread: metres, the particles' weighted RMS distance from the estimate.
        object_mask: array, shape (H, W), bool, the pixels segmented as the object's, or None open-loop.
        unknown: array, shape (H, W), bool, the pixels the arm and finger hide, or None open-loop.
    """

    k: int
    T_world_object: np.ndarray
    T_world_particles: np.ndarray
    weights: np.ndarray
    ess: float
    informative: bool
    confidence: float
    spread: float
    object_mask: np.ndarray | None = None
    unknown: np.ndarray | None = None


def track(frames: list[np.ndarray | None] | None, *, camera: Camera | None, mesh: trimesh.Trimesh,
          finger: FingerGeometry, T_world_finger: np.ndarray, T_world_object_initial: np.ndarray,
          color: np.ndarray, motion: MotionModel, n_particles: int, rng: np.random.Generator,
          joints: np.ndarray | None = None, base_xyz: np.ndarray | None = None, sharpness: float | None = None,
          log_particles: bool = False, on_step: Callable[[TrackStep], None] | None = None,
          renderer: SilhouetteRenderer | None = None, settings: TrackingSettings | None = None) -> Track:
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
        sharpness: the likelihood's log-likelihood per unit IoU, instead of the settings'
            (``pushtrack track --sharpness``).
        log_particles: keep every step's particles.
        on_step: called with each frame's :class:`TrackStep` once the frame is done (the live viewer's
            hook; it runs on the filter's thread, between frames).
        renderer: draws the particles' silhouettes (default: :class:`SilhouetteRenderer`; the benchmark
            passes its pybullet baseline).
        settings: the filter's, the observation's, the crease and shading terms' settings (default:
            configs/tracking.yaml).

    Returns:
        The :class:`Track`.
    """
    s = settings if settings is not None else load_tracking_settings()
    sharpness = s.observation.sharpness if sharpness is None else float(sharpness)
    n = len(T_world_finger)
    f = s.filter
    relocation = None
    if frames is not None and s.relocation.share > 0:
        r = s.relocation
        hull = mesh.convex_hull
        relocation = Relocation(RelocationSearch(samples=r.samples, iterations=r.iterations, elite=r.elite,
                                                 sigma_tilt=r.sigma_tilt, sigma_yaw=r.sigma_yaw,
                                                 sigma_shift=r.sigma_shift, fall_steps=r.fall_steps,
                                                 fall_max_angle=float(np.radians(r.fall_max_angle_deg)),
                                                 fall_reach=r.fall_reach,
                                                 fall_yaw=float(np.radians(r.fall_yaw_deg))),
                                np.asarray(hull.vertices, dtype=float), r.share,
                                # one normal per plane of the hull (a box's face is two triangles)
                                np.unique(np.round(np.asarray(hull.face_normals, dtype=float), 6), axis=0))
    # the retry compares the best particle's IoU (with the shading term in IoU units), or its log-likelihood
    # over the sharpness (filter.retry_fit)
    margin = f.retry_iou_drop * (sharpness if f.retry_fit == "log_likelihood" else 1.0)
    pf = ParticleFilter(motion, T_world_object_initial, n_particles=n_particles, rng=rng,
                        resample_fraction=f.resample_fraction, retry_margin=margin,
                        retry_spreads=f.retry_spreads, retry_window=f.retry_window,
                        retry_simulated=f.retry_simulated, relocation=relocation,
                        retry_while_falling=f.retry_while_falling)
    likelihood = segmenter = None
    if frames is not None:
        o, c = s.observation, s.creases
        renderer = renderer if renderer is not None else SilhouetteRenderer(mesh, camera, erosions=o.erosions)
        creases = None
        if c.weight > 0:
            creases = CreaseLikelihood(mesh, camera, weight=c.weight, cap=c.cap, prior_samples=c.prior_samples,
                                       min_angle=np.radians(c.min_angle_deg), spacing=c.spacing,
                                       canny_low=c.canny_low, canny_high=c.canny_high)
        shading = None
        if s.shading.weight > 0:
            h = s.shading
            shading = ShadingLikelihood(mesh, camera, weight=h.weight, cap=h.cap, prior_samples=h.prior_samples,
                                        spacing=h.spacing)
        likelihood = SilhouetteLikelihood(renderer, sharpness=sharpness, creases=creases, shading=shading)
        occluders = OccluderRenderer(camera, finger, base_xyz=base_xyz if joints is not None else None)
        segmenter = Segmenter(camera, color, max_chroma_distance=o.max_chroma_distance,
                              min_saturation=o.min_saturation, min_value=o.min_value,
                              min_neighbours=o.min_neighbours, min_pixels=o.min_pixels,
                              dilate=o.occluder_dilation, occluders=occluders,
                              edge_map=None if creases is None else creases.edge_distance,
                              brightness_map=None if shading is None else brightness_from_rgb)
    out = np.empty((n, 4, 4))
    out[0] = np.asarray(T_world_object_initial, dtype=float)
    ess = np.full(n, float(n_particles))
    informative = np.zeros(n, bool)
    best_iou = np.zeros(n)
    spread = np.zeros(n)
    retries = np.zeros(n, int)
    relocated = np.zeros(n, bool)
    particles = np.empty((n, n_particles, 4, 4)) if log_particles else None
    weights = np.empty((n, n_particles)) if log_particles else None
    if log_particles:
        particles[0], weights[0] = pf.particles.T_world_object, pf.particles.weight
    for k in range(1, n):
        log_likelihood = observation = None
        if segmenter is not None:
            observation = segmenter.observe(frames[k], T_world_finger[k], None if joints is None else joints[k])
            if observation.informative:
                score = {"iou": likelihood.log_likelihood_and_iou, "iou_and_shading": likelihood.log_likelihood_and_fit,
                         "log_likelihood": likelihood.log_likelihood}[f.retry_fit]
                log_likelihood = lambda T, obs=observation, score=score: score(T, obs)  # noqa: E731
        result = pf.step(T_world_finger[k - 1], T_world_finger[k], log_likelihood)
        out[k] = result.T_world_object
        ess[k], informative[k], spread[k] = result.ess, result.informative, result.spread
        retries[k], relocated[k] = result.retries, result.relocated
        if result.informative:
            best_iou[k] = likelihood.iou(result.T_world_object_best[None], observation)[0]
        if log_particles:
            # the particles before resampling, with their weights, are what the estimate came from
            particles[k], weights[k] = pf.last_weighted
        if on_step is not None:
            T_particles, w = pf.last_weighted
            on_step(TrackStep(k, out[k], T_particles, w, float(ess[k]), bool(informative[k]),
                              float(best_iou[k]) if informative[k] else 0.0, float(spread[k]),
                              None if observation is None else observation.object_mask,
                              None if observation is None else observation.unknown))
    return Track(out, ess, informative, best_iou, spread, particles, weights, retries, relocated)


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

        frames = read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width, height=trial.camera.height,
                            exact=True)
    return track(frames, camera=trial.camera, mesh=trial.mesh, finger=trial.finger,
                 T_world_finger=trial.T_world_finger, T_world_object_initial=trial.T_world_object_initial,
                 color=np.asarray(trial.meta["object"]["color"]), motion=motion, n_particles=n_particles, rng=rng,
                 joints=trial.joints, base_xyz=trial.meta["arm"]["base_xyz"])


MOTIONS = ("physics", "poe", "cv")


def tracker_physics_config(settings: TrackingSettings | None = None,
                           physics: PhysicsConfig | None = None) -> PhysicsConfig:
    """The filter's Boltzmann expert's constants (eq. 13-18), a ``predictors.physics.PhysicsConfig``.

    Without ``physics``: configs/predictors/physics.yaml with the keys of configs/tracking.yaml's
    ``physics:`` section replacing its own. With ``physics`` (``track --physics-config FILE``, a fitted file or
    any physics configuration): FILE's configuration with the keys that the ``physics:`` section sets
    replaced by the tracker's values, except the constants a fit estimates
    (``predictors.physics.config.FITTED_KEYS``: C_f, C_ff, C_a, kT, com_offset, support_rim), which stay
    FILE's. So the file brings the object's and the table's physics, and the tracker keeps what it needs to
    follow a video: its finger model (surface contact), its contact distance and its search (differential
    evolution with its window and polish); docs/track.md, "A physics configuration of one's own".

    Args:
        settings: the tracking settings (default: configs/tracking.yaml).
        physics: the given configuration, or None.

    Raises:
        BadInput: a bad key or value in the ``physics:`` section (naming the settings' file).
    """
    import dataclasses

    from predictors.physics import load_physics_config
    from predictors.physics.config import FITTED_KEYS

    s = settings if settings is not None else load_tracking_settings()
    tracker = load_physics_config(overrides=s.physics, overrides_from=s.source)
    if physics is None:
        return tracker
    changes = {}
    for key, value in s.physics.items():
        if key in FITTED_KEYS:
            continue
        if key in ("de", "local", "sampling") and isinstance(value, dict):  # merged key by key, as the loader does
            ours = getattr(tracker, key)
            changes[key] = dataclasses.replace(getattr(physics, key), **{k: getattr(ours, k) for k in value})
        else:
            changes[key] = getattr(tracker, key)
    return physics.replace(**changes)


def motion_model(kind: str, mesh: trimesh.Trimesh, finger: FingerGeometry, *, rng: np.random.Generator,
                 model: str | None = None, settings: TrackingSettings | None = None, trial=None,
                 physics: PhysicsConfig | None = None) -> MotionModel:
    """The filter's motion model by name.

    Given a trial with its arm's joints, the physics motion models get one simulated step of its push
    (:func:`trial_simulation`) as a second branch of their proposal while the object tips or falls
    (``simulation`` of the settings), and for the filter's retry. A mesh with a symmetry axis gets a spin
    model (tracker/spin/) for the spin about it, which no silhouette shows: ``spin.model`` of the settings,
    where ``simulated`` needs the trial's object to carry a calibrated centre of mass and falls back to
    ``quasi_static`` otherwise.

    Args:
        kind: ``physics`` (the Boltzmann expert, eq. 18), ``poe`` (with the learned experts of ``model``),
            or ``cv`` (the constant-velocity random walk baseline).
        mesh: the object's mesh.
        finger: the finger geometry.
        rng: draws the expert's points.
        model: a saved model (.npz), for ``poe``.
        settings: the proposal, the simulation's, the spin models' and the expert's settings (default:
            configs/tracking.yaml).
        trial: the trial being tracked (``predictors.formats.trial.Trial``), for the simulated step, which
            simulates its object, arm and finger; without it, or without its joints, there is no simulated
            branch and the spin is ``quasi_static``.
        physics: a physics configuration of one's own (``predictors.physics.PhysicsConfig``, e.g. a
            fitted file's), combined with the tracker's by :func:`tracker_physics_config`; None: the
            tracker's own.

    Raises:
        BadInput: an unknown kind, ``poe`` without what it needs, a bad configuration, or ``physics`` fitted
            on another object than the trial's.
    """
    import dataclasses

    from predictors.errors import BadInput
    from tracker.motion import ConstantVelocityMotion, PhysicsMotion, SimulatedBranch
    from tracker.simulation import support_normals_from_mesh

    s = settings if settings is not None else load_tracking_settings()
    if kind == "cv":
        walk = s.constant_velocity
        return ConstantVelocityMotion(np.asarray(mesh.center_mass), sigma_translation=walk.sigma_translation,
                                      sigma_rotation=walk.sigma_rotation)
    if kind not in ("physics", "poe"):
        raise BadInput("motion", f"must be one of {', '.join(MOTIONS)}, got {kind!r}")
    if kind == "physics" and model is not None:
        raise BadInput("model", "only the poe motion model takes learned experts")
    if kind == "poe" and model is None:
        raise BadInput("model", "the poe motion model needs the learned experts (train them with pushtrack learn)")
    from predictors.physics import PhysicsExpert
    from predictors.physics.config import check_fitted_object

    if physics is not None and trial is not None:
        check_fitted_object(physics, trial)
    m = s.motion
    config = tracker_physics_config(s, physics)
    config = config.replace(de=dataclasses.replace(config.de, population=m.de_population,
                                                   generations=m.de_generations))
    expert = PhysicsExpert(mesh, finger, config=config, rng=rng, n_particles=m.expert_points)
    simulation, calibrated = trial_simulation(mesh, trial, s)
    spin = _spin_model(expert, mesh, finger, config, s, simulation if calibrated else None) \
        if s.spin.condition else None
    branch = None
    if simulation is not None:
        branch = SimulatedBranch(simulation, support_normals_from_mesh(mesh),
                                 tilt=float(np.radians(s.simulation.tipping_tilt_deg)), share=s.simulation.share,
                                 speed_spread=s.simulation.speed_spread)
    tipping = None
    if s.tipping.share > 0:
        from tracker.tipping import TippingBranch

        t = s.tipping
        tipping = TippingBranch(np.asarray(mesh.convex_hull.vertices, dtype=float),
                                np.asarray(mesh.center_mass, dtype=float), mu=config.C_f / config.gravity,
                                slack=t.slack, band=t.support_band, max_angle=t.max_angle, angles=t.angles,
                                share=t.share)
    proposal = dict(n_candidates=m.candidates, sigma_translation=(m.sigma_horizontal, m.sigma_horizontal,
                                                                  m.sigma_vertical),
                    sigma_rotation=(m.sigma_tilt, m.sigma_tilt, m.sigma_rotation),
                    own_motion_fraction=m.own_motion_fraction, spin=spin, simulated=branch,
                    tipping=tipping)
    if kind == "poe":
        from predictors.poe import PoEModel
        from tracker.poe_motion import ProductMotion

        return ProductMotion(expert, PoEModel.load(model), mesh, finger, **proposal)
    return PhysicsMotion(expert, expert.p_object_centroid, **proposal)


def _spin_model(expert, mesh: trimesh.Trimesh, finger: FingerGeometry, config, s: TrackingSettings, simulation):
    """The spin model of a mesh with a symmetry axis (``spin.model``), or None for a mesh without one;
    ``simulation`` (a calibrated object's) simulates the standing spin with ``spin.model: simulated``."""
    from tracker.spin.symmetry import SpinConditioner, symmetry_axis_from_mesh

    p = s.spin
    # the test points are part of the object's geometry, not of the run: their own fixed seed
    axis = symmetry_axis_from_mesh(mesh, rng=np.random.default_rng(0), points=p.symmetry_points,
                                   tolerance=p.symmetry_tolerance)
    if axis is None:
        return None
    centre = np.asarray(mesh.center_mass, dtype=float)
    spin = SpinConditioner(expert, axis, centre, window=p.search_window, points=p.search_points)
    if p.model == "energy":
        return spin
    from predictors.physics.finger_contact import FingerContact
    from tracker.spin.quasi_static import QuasiStaticSpin

    contact = expert.surface_contact if expert.surface_contact is not None else FingerContact(mesh, finger)
    spin = QuasiStaticSpin(mesh, axis, centre, contact, spin, mu=config.C_f / config.gravity, finger_mu=p.finger_mu,
                           limits=p.limits, contact_gap=config.finger_contact,
                           tilt_limit=np.radians(p.standing_tilt_deg), lying_exit=np.radians(p.lying_exit_deg),
                           outline_points=p.outline_points, outline_band=p.outline_band,
                           moment_reach=p.moment_reach, moment_grid=p.moment_grid)
    if p.model == "simulated" and simulation is not None:
        from tracker.spin.simulated import SimulatedSpin

        return SimulatedSpin(mesh, spin, simulation)
    return spin


def trial_simulation(mesh: trimesh.Trimesh, trial, settings: TrackingSettings):
    """One simulated step of the trial's push from any pose (``tracker.simulation.TrialSimulation``), and
    whether its object's centre of mass is calibrated; (None, False) when there is nothing to simulate.

    The one place the tracker builds a simulator (``sim.step.StepSimulator``, in the world
    ``simulation.world``). It needs the trial's joints. The object is the trial's own
    (``sim.objects.object_for_trial``: a built-in object's collision shapes when the trial's mesh is that
    object's, else the mesh as its convex hull) with its centre of mass where the world puts it — the
    mis-tuned ``virtual`` world: at the geometric centre — unless the object carries a calibration
    (configs/objects/NAME.yaml's ``calibration:``, accepted only when the trial's mesh is that built-in
    object's), whose centre of mass then replaces it.

    Raises:
        BadInput: ``simulation.world`` is not a world profile, a malformed calibration, or an object that
            cannot be simulated.
    """
    if trial is None or trial.joints is None:
        return None, False
    sim_settings = settings.simulation
    if sim_settings.share <= 0 and not settings.filter.retry_simulated and settings.spin.model != "simulated":
        return None, False  # nothing would use it
    import dataclasses

    from predictors.errors import BadInput
    from sim.objects import object_for_trial
    from sim.step import StepSimulator, world_from_spec
    from tracker.simulation import TrialSimulation

    try:
        world = world_from_spec(sim_settings.world)
    except ValueError as exc:
        raise BadInput(settings.source or "configs/tracking.yaml", f"simulation.world: {exc}") from None
    name = str(trial.meta["object"]["name"])
    calibration = None
    if object_for_trial(trial).primitive != "mesh":  # the built-in object a calibration would be of
        calibration = load_object_calibration(name)
    if calibration is not None:
        world = dataclasses.replace(world, com_offsets={**world.com_offsets,
                                                        name: np.asarray(calibration.centre_of_mass, dtype=float)})
    try:
        simulator = StepSimulator(world, trial)
    except ValueError as exc:
        raise BadInput(trial.path, str(exc)) from None
    return TrialSimulation(simulator, mesh, trial.T_world_finger, trial.joints), calibration is not None
