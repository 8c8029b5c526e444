"""The minimum-energy expert's constants (configs/predictors/physics.yaml) and their reader."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from predictors.errors import BadInput
from predictors.io import config_path, dataclass_from_mapping, read_yaml_mapping


FIT_FORMAT = "pushtrack-physics-fit/1"  # the ``fitted.format`` of a file written by pushtrack fit
# the constants pushtrack fit estimates (predictors/physics/fit.py): what a physics file given to the tracker
# brings to its expert over configs/tracking.yaml's physics: section (tracker.tracking.tracker_physics_config)
FITTED_KEYS = ("C_f", "C_ff", "C_a", "kT", "com_offset", "support_rim")
# support_rim's range: at ±8 the pressure's mean distance from the patch's centre (the moment it resists per unit of
# force) is 0.61 and 1.44 of the uniform pressure's on a rectangle, near the family's limits, 0.57 (a disc pressed in
# the middle) and 1.46 (a ring at the rim); ±1 reaches 0.78 and 1.24 only (docs/physics.md)
SUPPORT_RIM_RANGE = (-8.0, 8.0)
FRICTION_NORM_MAX = 4.0  # the friction's power mean: 1 is Coulomb's sum, 2 the quadratic limit surface's form


def check_fitted_object(config: "PhysicsConfig", trial: Any) -> None:
    """Refuse a fitted configuration on a trial of another object than the one it was fitted on.

    Args:
        config: the configuration.
        trial: a ``predictors.formats.trial.Trial``.

    Raises:
        BadInput: naming the trial's meta.json.
    """
    object_name = trial.meta["object"].get("name", "")
    if config.fitted_object is not None and config.fitted_object != object_name:
        raise BadInput(trial.path / "meta.json", f"is a push of {object_name!r}, but the physics configuration was"
                       f" fitted on {config.fitted_object!r} (its centre of mass and support pressure are that"
                       " object's)")


@dataclass(frozen=True)
class DEConfig:
    """Differential evolution settings (eq. 12)."""

    population: int = 24
    generations: int = 20
    F: float = 0.6
    CR: float = 0.9
    tol: float = 1e-7
    translation_window: float = 0.004
    rotation_window: float = 0.06
    polish: int = 0


@dataclass(frozen=True)
class LocalConfig:
    """The deterministic solver (predictors/physics/solver.py): damped Newton steps on the energy smoothed
    by a width that shrinks geometrically from ``smoothing_start`` to ``smoothing_end`` (metres) over
    ``smoothing_stages`` stages, at most ``iterations`` steps each; ``tie``: an energy difference this small
    keeps the earlier candidate (zero motion first)."""

    smoothing_start: float = 1e-3
    smoothing_end: float = 1e-8
    smoothing_stages: int = 6
    iterations: int = 20
    tie: float = 1e-8

    def smoothing(self) -> tuple[float, ...]:
        """The smoothing widths, metres, largest first."""
        n = self.smoothing_stages
        if n == 1:
            return (self.smoothing_end,)
        ratio = self.smoothing_end / self.smoothing_start
        return tuple(self.smoothing_start * ratio ** (i / (n - 1)) for i in range(n))


@dataclass(frozen=True)
class SamplingConfig:
    """Importance resampling of motions around the minimum (``--samples K``)."""

    proposals: int = 48
    translation_sigma: float = 0.0015
    rotation_sigma: float = 0.02


@dataclass(frozen=True)
class PhysicsConfig:
    """The expert's constants; see configs/predictors/physics.yaml for units and how they were set."""

    n_particles: int = 256
    surface_fraction: float = 0.5
    gravity: float = 9.81
    C_a: float = 1.0
    C_g: float = 1.0
    C_f: float = 4.0
    C_r: float = 1000.0
    kT: float = 0.01
    finger_margin: float = 0.003
    ground_contact: float = 0.002
    ground_margin: float = 0.0
    friction_tangential: bool = True
    friction_norm: float = 1.0  # eq. 16's mean over V_f as a power mean with this exponent (energy.friction_energy)
    C_ff: float = 1.0
    finger_contact: float = 0.002
    acceleration: str = "rms"
    finger_model: str = "particles"
    particle_placement: str = "even"
    solver: str = "local"
    local: LocalConfig = field(default_factory=LocalConfig)
    de: DEConfig = field(default_factory=DEConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    # the centre of mass and the table's support (docs/physics.md, "Fitting the constants"): None is the
    # particles' centroid with a uniform support; else metres from the mesh's volume centroid, object frame
    com_offset: tuple[float, float, float] | None = None
    support_rim: float = 0.0  # the support pressure's radial slope (predictors.physics.energy.support_weights)
    fitted_object: str | None = None  # a fitted file's object (its ``fitted.object``): used on that object only

    def replace(self, **changes: Any) -> "PhysicsConfig":
        """A copy with some top-level fields changed."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return PhysicsConfig(**values)


def load_physics_config(path: str | os.PathLike | None = None, *, overrides: dict[str, Any] | None = None,
                        overrides_from: str | os.PathLike | None = None) -> PhysicsConfig:
    """Read the expert's constants.

    Args:
        path: a YAML file; configs/predictors/physics.yaml when None.
        overrides: keys that replace the file's (``de``, ``local`` and ``sampling`` merge key by key), e.g. the
            tracker's ``physics:`` section.
        overrides_from: the file the overrides came from, for error messages.

    Raises:
        BadInput: missing file, malformed YAML, unknown keys or invalid values.
    """
    where = Path(path) if path is not None else config_path("predictors", "physics.yaml")
    raw = dict(read_yaml_mapping(where, what="physics configuration"))
    if overrides:
        where = Path(overrides_from) if overrides_from is not None else where
        for key, value in overrides.items():
            if key in ("de", "local", "sampling") and isinstance(value, dict) and isinstance(raw.get(key), dict):
                raw[key] = {**raw[key], **value}
            else:
                raw[key] = value
    com_offset = raw.pop("com_offset", None)
    if com_offset is not None:
        if (not isinstance(com_offset, list) or len(com_offset) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                           for v in com_offset)):
            raise BadInput(where, f"com_offset must be null or a list of 3 numbers (metres), got {com_offset!r}")
        com_offset = tuple(float(v) for v in com_offset)
    rim = raw.pop("support_rim", 0.0)
    lo, hi = SUPPORT_RIM_RANGE
    if isinstance(rim, bool) or not isinstance(rim, (int, float)) or not lo <= rim <= hi:
        raise BadInput(where, f"support_rim must be a number in [{lo:g}, {hi:g}], got {rim!r}")
    fitted = raw.pop("fitted", None)
    if fitted is not None:
        if not isinstance(fitted, dict) or fitted.get("format") != FIT_FORMAT:
            found = fitted.get("format") if isinstance(fitted, dict) else fitted
            raise BadInput(where, f"is a fitted file of another format ({found!r}; this version reads {FIT_FORMAT!r}):"
                                  " fit it again with pushtrack fit")
        if not isinstance(fitted.get("object"), str):
            raise BadInput(where, "fitted.object must name the object it was fitted on")
    de = dataclass_from_mapping(DEConfig, raw.pop("de", None), where, prefix="de.")
    local = dataclass_from_mapping(LocalConfig, raw.pop("local", None), where, prefix="local.")
    sampling = dataclass_from_mapping(SamplingConfig, raw.pop("sampling", None), where, prefix="sampling.")
    config = dataclass_from_mapping(PhysicsConfig, raw, where,
                                    exclude=frozenset({"com_offset", "support_rim", "fitted_object"}))
    if config.kT <= 0:
        raise BadInput(where, "kT must be positive")
    if config.acceleration not in ("sum", "rms"):
        raise BadInput(where, f"acceleration must be 'sum' (eq. 14) or 'rms', got {config.acceleration!r}")
    if config.finger_model not in ("particles", "surface"):
        raise BadInput(where, f"finger_model must be 'particles' (eq. 17 over the particles) or 'surface', "
                              f"got {config.finger_model!r}")
    if not 1.0 <= config.friction_norm <= FRICTION_NORM_MAX:
        raise BadInput(where, f"friction_norm must be in [1, {FRICTION_NORM_MAX:g}], got {config.friction_norm}")
    if config.friction_norm != 1.0 and not config.friction_tangential:
        raise BadInput(where, "friction_norm other than 1 needs friction_tangential: true")
    if not 0.0 <= config.surface_fraction <= 1.0:
        raise BadInput(where, f"surface_fraction must be in [0, 1], got {config.surface_fraction}")
    if config.particle_placement not in ("even", "random"):
        raise BadInput(where, f"particle_placement must be 'even' (deterministic) or 'random', "
                              f"got {config.particle_placement!r}")
    if config.solver not in ("local", "de"):
        raise BadInput(where, f"solver must be 'local' (deterministic) or 'de' (differential evolution), "
                              f"got {config.solver!r}")
    if not 0.0 < local.smoothing_end <= local.smoothing_start:
        raise BadInput(where, "local.smoothing_end must be positive and at most local.smoothing_start")
    return config.replace(de=de, local=local, sampling=sampling, com_offset=com_offset, support_rim=float(rim),
                          fitted_object=None if fitted is None else fitted["object"])
