"""The minimum-energy (Boltzmann) expert of section III (eq. 12-19): needs no training.

The public surface: :class:`PhysicsExpert` and its constants (:class:`PhysicsConfig`,
:func:`load_physics_config`). The work terms are in :mod:`predictors.physics.energy`, the particles in
:mod:`predictors.physics.particles`, the finger's surface contact in :mod:`predictors.physics.finger_contact`.
"""

from predictors.physics.config import DEConfig, LocalConfig, PhysicsConfig, SamplingConfig, load_physics_config
from predictors.physics.expert import PhysicsExpert

__all__ = ["DEConfig", "LocalConfig", "PhysicsConfig", "PhysicsExpert", "SamplingConfig", "load_physics_config"]
