"""The tracker's settings (configs/tracking.yaml, a section per concern) and an object's calibration
(configs/objects/NAME.yaml's ``calibration:`` section).

Each dataclass's defaults are the shipped values (the schema the reader checks a file against);
configs/tracking.yaml says what each value means and how to set it, docs/track.md how the shipped ones
were chosen.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from predictors.errors import BadInput
from predictors.io import config_path, dataclass_from_mapping, read_yaml_mapping
from tracker.spin.quasi_static import LIMITS as SPIN_LIMITS

SPIN_MODELS = ("quasi_static", "energy", "simulated")
RETRY_FITS = ("iou", "iou_and_shading", "log_likelihood")


@dataclass(frozen=True)
class FilterSettings:
    """The particle filter (tracker/filter.py).

    Attributes:
        resample_fraction: resample when the effective sample size falls below this share of the particles.
        retry_iou_drop: propose a step again, wider, when its best particle's IoU falls this far below the
            median of the last ``retry_window`` informative frames' best.
        retry_fit: what that compares: ``iou``, the best particle's silhouette IoU; ``iou_and_shading``, the
            IoU plus the shading term over the sharpness; or ``log_likelihood``, its log-likelihood over the
            sharpness (the crease term included).
        retry_window: informative frames in that median.
        retry_spreads: the widening factors of the retries, tried in turn.
        retry_simulated: retry first around one simulated step, where the motion model has a simulator.
        retry_while_falling: try every retry, whatever the fit, while the object tips or falls.
    """

    resample_fraction: float = 0.5
    retry_iou_drop: float = 0.04
    retry_fit: str = "iou"
    retry_window: int = 10
    retry_spreads: tuple[float, ...] = (3.0, 9.0)
    retry_simulated: bool = True
    retry_while_falling: bool = False


@dataclass(frozen=True)
class ObservationSettings:
    """Segmentation and the silhouette likelihood (tracker/observation/).

    Attributes:
        sharpness: log-likelihood per unit of silhouette IoU.
        erosions: one-pixel erosions of each rendered silhouette.
        max_chroma_distance, min_saturation, min_value, min_neighbours: which pixels have the object's
            colour (``tracker.observation.segmentation.object_mask_from_rgb``).
        min_pixels: fewer object pixels make a frame uninformative.
        occluder_dilation: pixels by which the drawn arm and finger are grown.
    """

    sharpness: float = 40.0
    erosions: int = 1
    max_chroma_distance: float = 0.18
    min_saturation: int = 40
    min_value: int = 25
    min_neighbours: int = 3
    min_pixels: int = 12
    occluder_dilation: int = 2


@dataclass(frozen=True)
class CreaseSettings:
    """The internal-edge term of the likelihood (tracker/observation/creases.py).

    Attributes:
        weight: nats per pixel of mean crease distance; 0 leaves the term out.
        min_angle_deg: degrees: edges whose faces meet at a smaller angle are no creases.
        spacing: metres between samples along a crease.
        canny_low, canny_high: the image edges' detector thresholds.
        cap: pixels: distances are truncated here.
        prior_samples: samples at ``cap / 2`` added to every pose's mean.
    """

    weight: float = 4.0
    min_angle_deg: float = 30.0
    spacing: float = 0.002
    canny_low: int = 20
    canny_high: int = 50
    cap: float = 4.0
    prior_samples: float = 4.0


@dataclass(frozen=True)
class ShadingSettings:
    """The shading term of the likelihood (tracker/observation/shading.py).

    Attributes:
        weight: nats per grey level of mean deviation from each visible plane's mean brightness; 0 leaves the
            term out.
        cap: grey levels: deviations are truncated here.
        prior_samples: samples at ``cap / 2`` added to every pose's mean.
        spacing: metres between the surface's samples.
    """

    weight: float = 0.0
    cap: float = 30.0
    prior_samples: float = 4.0
    spacing: float = 0.004


@dataclass(frozen=True)
class MotionSettings:
    """How the physics motion model proposes (tracker/motion.py ``PhysicsMotion``).

    Attributes:
        expert_points: the Boltzmann expert's object points.
        de_population, de_generations: the per-step search for the mean particle's most likely motion.
        candidates: candidate motions per particle and step.
        sigma_horizontal, sigma_vertical: metres per step, the proposal's spread per world axis.
        sigma_rotation: radians per step, about the vertical axis.
        sigma_tilt: radians per step, about each horizontal axis.
        own_motion_fraction: share of the candidates drawn around each particle's own last motion.
    """

    expert_points: int = 128
    de_population: int = 16
    de_generations: int = 10
    candidates: int = 6
    sigma_horizontal: float = 0.0015
    sigma_vertical: float = 0.0005
    sigma_rotation: float = 0.015
    sigma_tilt: float = 0.015
    own_motion_fraction: float = 0.0


@dataclass(frozen=True)
class RandomWalkSettings:
    """The constant-velocity random walk (``--motion cv``, tracker/motion.py ``ConstantVelocityMotion``).

    Attributes:
        sigma_translation: metres per step, per axis.
        sigma_rotation: radians per step, per axis.
    """

    sigma_translation: float = 0.002
    sigma_rotation: float = 0.02


@dataclass(frozen=True)
class SimulationSettings:
    """One simulated step of the push as a proposal (tracker/simulation.py, tracker/motion.py).

    Attributes:
        world: the world profile simulated in (a name or path, as sim.step.world_from_spec takes).
        tipping_tilt_deg: degrees: the simulated branch is proposed when the estimate, or the expert's most
            likely next pose, lies this far off every face of the object's convex hull.
        share: the share of the particles proposed around the simulated step then (0: never).
        speed_spread: those particles' simulated motion scaled by 1 + speed_spread u, u uniform in [0, 1].
    """

    world: str = "virtual"
    tipping_tilt_deg: float = 3.0
    share: float = 0.5
    speed_spread: float = 1.0


@dataclass(frozen=True)
class TippingSettings:
    """The tip about the support edge nearest the push as a proposal (tracker/tipping.py).

    Attributes:
        share: the share of the particles proposed around the tip (0: never).
        slack: the tip is proposed while mu h > (1 - slack) b (mu: the expert's table friction; h: the
            push's height; b: the centre of mass's lever about the edge).
        support_band: metres: hull vertices this close to the lowest one are the support.
        max_angle: radians: the largest tip per step searched.
        angles: grid points of that search.
    """

    share: float = 0.25
    slack: float = 0.35
    support_band: float = 0.002
    max_angle: float = 0.1
    angles: int = 20


@dataclass(frozen=True)
class RelocationSettings:
    """The filter's search of a badly explained frame (tracker/relocation.py, tracker/filter.py).

    Attributes:
        share: the share of the particles proposed around the pose the search finds (0: never search).
        samples, iterations, elite, sigma_tilt, sigma_yaw, sigma_shift, fall_steps, fall_max_angle_deg,
            fall_reach, fall_yaw_deg: the search (``tracker.relocation.RelocationSearch``).
    """

    share: float = 0.5
    samples: int = 200
    iterations: int = 3
    elite: float = 0.1
    sigma_tilt: float = 0.35
    sigma_yaw: float = 0.15
    sigma_shift: float = 0.01
    fall_steps: int = 0
    fall_max_angle_deg: float = 120.0
    fall_reach: float = 0.04
    fall_yaw_deg: float = 20.0


@dataclass(frozen=True)
class SpinSettings:
    """A rotationally symmetric object's unobservable spin (tracker/spin/).

    Attributes:
        condition: give the spin its most likely value given the rest of the estimated motion.
        model: ``quasi_static``, ``energy`` or ``simulated`` (configs/tracking.yaml).
        limits: ``cone`` or ``mean``: how quasi_static chooses a standing object's spin.
        finger_mu: the finger's friction coefficient, for whether the finger sticks (``cone``).
        standing_tilt_deg: degrees: an axis this close to the vertical stands, this close to the horizontal lies.
        lying_exit_deg: degrees: a lying object lies until its axis rises this far above the horizontal.
        search_window, search_points: the expert's spin search (radians about the estimate's spin; points
            per grid).
        symmetry_points, symmetry_tolerance: the test for a symmetry axis.
        outline_points, outline_band: the standing object's support outline (points; metres).
        moment_reach, moment_grid: the zero-moment spin's search (radians per step about the current
            spin; grid points).
    """

    condition: bool = True
    model: str = "simulated"
    limits: str = "cone"
    finger_mu: float = 0.25
    standing_tilt_deg: float = 5.0
    lying_exit_deg: float = 15.0
    search_window: float = 0.06
    search_points: int = 25
    symmetry_points: int = 4000
    symmetry_tolerance: float = 0.03
    outline_points: int = 72
    outline_band: float = 0.001
    moment_reach: float = 0.3
    moment_grid: int = 1201


@dataclass(frozen=True)
class TrackingSettings:
    """Everything configs/tracking.yaml sets.

    Attributes:
        filter, observation, creases, shading, motion, constant_velocity, simulation, tipping, relocation, spin: the
            sections.
        physics: keys replacing configs/predictors/physics.yaml's for the filter's expert.
        source: the file these came from (for the expert's error messages).
    """

    filter: FilterSettings = field(default_factory=FilterSettings)
    observation: ObservationSettings = field(default_factory=ObservationSettings)
    creases: CreaseSettings = field(default_factory=CreaseSettings)
    shading: ShadingSettings = field(default_factory=ShadingSettings)
    motion: MotionSettings = field(default_factory=MotionSettings)
    constant_velocity: RandomWalkSettings = field(default_factory=RandomWalkSettings)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    tipping: TippingSettings = field(default_factory=TippingSettings)
    relocation: RelocationSettings = field(default_factory=RelocationSettings)
    spin: SpinSettings = field(default_factory=SpinSettings)
    physics: dict[str, Any] = field(default_factory=dict)
    source: str | None = None


_SECTIONS = {"filter": FilterSettings, "observation": ObservationSettings, "creases": CreaseSettings,
             "shading": ShadingSettings,
             "motion": MotionSettings, "constant_velocity": RandomWalkSettings, "simulation": SimulationSettings,
             "tipping": TippingSettings, "relocation": RelocationSettings, "spin": SpinSettings}
# counts whose shipped value is positive but for which 0 is meaningful (no erosion, no dilation)
_MAY_BE_ZERO = {"observation": ("erosions", "occluder_dilation"), "relocation": ("fall_steps",)}


def load_tracking_settings(path: str | os.PathLike | None = None) -> TrackingSettings:
    """Read the tracker's settings.

    Args:
        path: a YAML file; configs/tracking.yaml when None.

    Raises:
        BadInput: missing file, malformed YAML, unknown keys or invalid values.
    """
    where = Path(path) if path is not None else config_path("tracking.yaml")
    raw = dict(read_yaml_mapping(where, what="tracking configuration"))
    physics = raw.pop("physics", None) or {}
    if not isinstance(physics, dict):
        raise BadInput(where, "physics must be a mapping of configs/predictors/physics.yaml keys")
    for key in raw:
        if key not in _SECTIONS:
            raise BadInput(where, f"unknown key {key} (sections: {', '.join([*_SECTIONS, 'physics'])})")
    sections = {name: _section(cls, raw.get(name), where, name) for name, cls in _SECTIONS.items()}
    settings = TrackingSettings(**sections, physics=physics, source=str(where))
    _check(settings, where)
    return settings


def _section(cls: type, raw: Any, where: Path, name: str) -> Any:
    """One section, read with dataclass_from_mapping, plus the values it cannot check (lists, counts that
    may be zero)."""
    if raw is None:
        return cls()
    if not isinstance(raw, dict):
        raise BadInput(where, f"{name} must be a mapping")
    raw = dict(raw)
    extra: dict[str, Any] = {}
    for key in _MAY_BE_ZERO.get(name, ()):
        if key in raw:
            value = raw.pop(key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise BadInput(where, f"{name}.{key} must be a non-negative integer, got {value!r}")
            extra[key] = value
    if cls is FilterSettings and "retry_spreads" in raw:
        value = raw.pop("retry_spreads")
        ok = isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                             and math.isfinite(v) and v > 0 for v in value)
        if not ok:
            raise BadInput(where, f"{name}.retry_spreads must be a list of positive numbers, got {value!r}")
        extra["retry_spreads"] = tuple(float(v) for v in value)
    return dataclasses.replace(dataclass_from_mapping(cls, raw, where, prefix=f"{name}."), **extra)


def _check(s: TrackingSettings, where: Path) -> None:
    """The ranges dataclass_from_mapping does not know."""
    bounded = [("filter.resample_fraction", s.filter.resample_fraction, 1.0),
               ("motion.own_motion_fraction", s.motion.own_motion_fraction, 1.0),
               ("simulation.share", s.simulation.share, 1.0),
               ("relocation.share", s.relocation.share, 1.0),
               ("tipping.share", s.tipping.share, 1.0),
               ("tipping.slack", s.tipping.slack, 1.0),
               ("relocation.elite", s.relocation.elite, 1.0),
               ("simulation.tipping_tilt_deg", s.simulation.tipping_tilt_deg, 90.0),
               ("spin.symmetry_tolerance", s.spin.symmetry_tolerance, 1.0),
               ("observation.min_saturation", s.observation.min_saturation, 255),
               ("observation.min_value", s.observation.min_value, 255),
               ("observation.min_neighbours", s.observation.min_neighbours, 9),
               ("spin.standing_tilt_deg", s.spin.standing_tilt_deg, 90.0),
               ("spin.lying_exit_deg", s.spin.lying_exit_deg, 90.0)]
    for key, value, most in bounded:
        if value > most:
            raise BadInput(where, f"{key} must be in [0, {most}], got {value}")
    at_least = [("observation.sharpness", s.observation.sharpness, 1e-12, "positive"),
                ("spin.search_points", s.spin.search_points, 2, "at least 2"),
                ("spin.moment_grid", s.spin.moment_grid, 2, "at least 2"),
                ("spin.outline_points", s.spin.outline_points, 3, "at least 3")]
    for key, value, least, what in at_least:
        if value < least:
            raise BadInput(where, f"{key} must be {what}, got {value}")
    if s.creases.canny_low > s.creases.canny_high:
        raise BadInput(where, f"creases.canny_low ({s.creases.canny_low}) must not exceed creases.canny_high"
                              f" ({s.creases.canny_high})")
    if s.filter.retry_fit not in RETRY_FITS:
        raise BadInput(where, f"filter.retry_fit must be one of {', '.join(RETRY_FITS)}, got {s.filter.retry_fit!r}")
    if s.spin.model not in SPIN_MODELS:
        raise BadInput(where, f"spin.model must be one of {', '.join(SPIN_MODELS)}, got {s.spin.model!r}")
    if s.spin.limits not in SPIN_LIMITS:
        raise BadInput(where, f"spin.limits must be one of {', '.join(SPIN_LIMITS)}, got {s.spin.limits!r}")


@dataclass(frozen=True)
class ObjectCalibration:
    """What was measured of one object for the tracker: configs/objects/NAME.yaml's ``calibration:``.

    Attributes:
        centre_of_mass: metres, the centre of mass minus the geometric centre, in the object frame.
        source: how and from what it was measured.
        path: the object's file.
    """

    centre_of_mass: tuple[float, float, float]
    source: str
    path: str


def load_object_calibration(name: str) -> ObjectCalibration | None:
    """The calibration of the built-in object ``name`` (configs/objects/NAME.yaml).

    Returns:
        None when ``name`` is no built-in object or its file has no ``calibration:`` section.

    Raises:
        BadInput: a malformed calibration section.
    """
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        return None
    where = config_path("objects", f"{name}.yaml")
    return read_object_calibration(where) if where.is_file() else None


def read_object_calibration(path: str | os.PathLike) -> ObjectCalibration | None:
    """The ``calibration:`` section of an object spec (a configs/objects/ YAML file), or None without one.

    Raises:
        BadInput: a missing or malformed file, or a malformed section.
    """
    where = Path(path)
    raw = read_yaml_mapping(where, what="object spec").get("calibration")
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise BadInput(where, "calibration must be a mapping with centre_of_mass and source")
    unknown = sorted(set(raw) - {"centre_of_mass", "source"})
    if unknown:
        raise BadInput(where, f"unknown key calibration.{unknown[0]}")
    value = raw.get("centre_of_mass")
    ok = isinstance(value, list) and len(value) == 3 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok:
        raise BadInput(where, f"calibration.centre_of_mass must be [x, y, z] in metres, got {value!r}")
    source = raw.get("source")
    if not isinstance(source, str) or not source.strip():
        raise BadInput(where, "calibration.source must say how the calibration was measured")
    return ObjectCalibration(tuple(float(v) for v in value), source, str(where))
