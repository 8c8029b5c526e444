"""The filter's motion model for ``--motion poe``: the learned product of experts joined with physics (eq. 20).

The transition density of a particle is p_Boltzmann(q)^(1/temperature) × p_local(q) × Π_k p_env,k(q): the
learned global expert is replaced by the Boltzmann expert, as in the paper's "sim physics" predictor
(predictors.poe.PoEPredictor with ``with_physics``). It is sampled as :class:`tracker.motion.PhysicsMotion`
samples the Boltzmann density alone: candidates around the physics optimum and each particle's own last
motion, kept by importance resampling.

Approximation: the learned experts' frames and neighbours are found once per step, at the weighted mean
particle, and every particle's candidates are scored against them about the mean's centroid. The particles
lie within millimetres of one another while tracking, so the frames they would each give differ little, and
the neighbour search (the costly part) runs once per step instead of once per particle.
"""

from __future__ import annotations

import numpy as np
import trimesh

from predictors.physics import PhysicsExpert
from predictors.poe import PoEModel, PoEPredictor
from predictors.se3 import average_transforms, invert_transform
from predictors.formats.trial import FingerGeometry
from tracker.motion import Particles, PhysicsMotion


class ProductMotion(PhysicsMotion):
    """Physics × learned experts as the transition density.

    Args:
        physics: the Boltzmann expert.
        model: the learned experts (``pushtrack learn``).
        mesh: the object's mesh.
        finger: the finger geometry.
        **kwargs: passed to :class:`PhysicsMotion` (candidates per particle, proposal spread).
    """

    def __init__(self, physics: PhysicsExpert, model: PoEModel, mesh: trimesh.Trimesh, finger: FingerGeometry,
                 **kwargs) -> None:
        super().__init__(physics, physics.p_object_centroid, **kwargs)
        self.predictor = PoEPredictor(model, with_physics=True, physics_config=physics.config)
        settings = self.predictor.settings
        self.temperature = settings.temperature
        self.T_object_patch = self.predictor.patches(mesh)
        self.mesh, self.finger = mesh, finger
        self._step = None
        self._c_mean = np.zeros(3)

    def propose(self, particles: Particles, T_world_finger: np.ndarray, T_world_finger_next: np.ndarray, *,
                rng: np.random.Generator, spread: float = 1.0,
                q_centre: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        T_mean = average_transforms(particles.T_world_object, particles.weight)
        T_mean_prev = average_transforms(particles.T_world_object_prev, particles.weight)
        self._step = self.predictor.experts_at(T_mean, T_world_finger[:3, 3], T_world_finger_next[:3, 3],
                                               mesh=self.mesh, finger=self.finger, T_object_patch=self.T_object_patch,
                                               T_in_prev=T_mean @ invert_transform(T_mean_prev))
        self._c_mean = T_mean[:3, :3] @ self.p_object_centre + T_mean[:3, 3]
        return super().propose(particles, T_world_finger, T_world_finger_next, rng=rng, spread=spread,
                               q_centre=q_centre)

    def _log_density(self, particles: Particles, T_mean: np.ndarray, T_world_finger: np.ndarray,
                     T_world_finger_next: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Eq. 20 for every particle's candidates, array, shape (N, K)."""
        physics = super()._log_density(particles, T_mean, T_world_finger, T_world_finger_next, q) / self.temperature
        n, k = q.shape[:2]
        learned = self._step.log_density(q.reshape(n * k, 6), self._c_mean).reshape(n, k)
        return physics + learned
