"""One step of a push, simulated from a given object pose and velocity.

The tracker takes a standing symmetric object's spin, which no silhouette shows, from such a step
(tracker/spin/simulated.py, built by tracker/tracking.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from predictors.se3 import pq_from_transform
from sim._pybullet import pb
from sim.objects import object_for_trial
from sim.scene import PushScene, load_scene_config
from sim.worlds import WorldProfile, load_world


def world_from_spec(spec: str) -> WorldProfile:
    """A world profile by name or path, with an optional centre-of-mass variant.

    Args:
        spec: ``WORLD`` (``real``, ``virtual`` or a profile's path), ``WORLD:com-on-axis`` (every centre of
            mass at the geometric centre), ``WORLD:com-of-OTHER`` (OTHER's centres of mass) or
            ``WORLD:com-OBJECT=X,Y,Z`` (OBJECT's centre of mass X, Y, Z metres from its geometric centre, in
            its frame; the others as in WORLD).
    """
    name, _, option = spec.partition(":")
    world = load_world(name)
    if option.startswith("com-") and "=" in option:
        obj, _, values = option[len("com-"):].partition("=")
        try:
            offset = np.array([float(v) for v in values.split(",")])
        except ValueError:
            offset = np.zeros(0)
        if not obj or offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ValueError(f"{spec}: com-OBJECT=X,Y,Z needs an object name and three finite numbers")
        return dataclasses.replace(world, com_offsets={**world.com_offsets, obj: offset})
    if option == "com-on-axis":
        return dataclasses.replace(world, com_offsets={}, com_seed=None, com_offset_radius=0.0)
    if option.startswith("com-of-"):
        other = load_world(option[len("com-of-"):])
        return dataclasses.replace(world, com_offsets=other.com_offsets, com_seed=other.com_seed,
                                   com_offset_radius=other.com_offset_radius)
    if option:
        raise ValueError(f"{spec}: unknown option {option!r} (com-on-axis, com-of-WORLD)")
    return world


class StepSimulator:
    """One step of a trial's push in a world, started wherever it is asked to start.

    The arm follows the trial's recorded joints, so the finger moves as it did; the object starts at a
    given pose with the velocity of a given previous pose.

    Args:
        world: the world profile to simulate in.
        trial: the trial (``predictors.formats.trial.Trial``, with joints.txt); its ground truth is never read.

    Raises:
        ValueError: no joints.txt.
        BadInput: an object it cannot build (``sim.objects.object_for_trial``).
    """

    def __init__(self, world: WorldProfile, trial) -> None:
        if trial.joints is None:
            raise ValueError(f"{trial.path}: simulating its steps needs joints.txt")
        self.dt = float(trial.meta["dt"])
        self.substeps = int(round(world.physics_hz * self.dt))
        cfg = load_scene_config()
        base = trial.meta.get("arm", {}).get("base_xyz")
        if base is not None:  # where this trial's arm stood
            cfg = {**cfg, "arm": {**cfg["arm"], "base_xyz": [float(v) for v in base]}}
        self.scene = PushScene(world, object_for_trial(trial), cfg)
        self.scene.build(trial.T_world_object_initial, trial.joints[0])

    def close(self) -> None:
        self.scene.close()

    def step(self, T_world_object_prev: np.ndarray, T_world_object: np.ndarray, q_arm: np.ndarray,
             q_arm_next: np.ndarray) -> np.ndarray:
        """The object's pose one step after ``T_world_object``, array, shape (4, 4).

        Args:
            T_world_object_prev, T_world_object: array, shape (4, 4), the poses one step apart that give
                the starting velocity, and the starting pose.
            q_arm, q_arm_next: array, shape (5,), the arm's joints at the start and the end of the step.
        """
        scene, c = self.scene, self.scene.client
        T_world_com = T_world_object @ scene.T_object_com
        T_world_com_prev = T_world_object_prev @ scene.T_object_com
        p, quat = pq_from_transform(T_world_com)
        pb.resetBasePositionAndOrientation(scene.body, p.tolist(), quat.tolist(), physicsClientId=c)
        v = (T_world_com[:3, 3] - T_world_com_prev[:3, 3]) / self.dt
        w = Rotation.from_matrix(T_world_com[:3, :3] @ T_world_com_prev[:3, :3].T).as_rotvec() / self.dt
        pb.resetBaseVelocity(scene.body, v.tolist(), w.tolist(), physicsClientId=c)
        for j, (a, b) in enumerate(zip(q_arm, q_arm_next)):
            pb.resetJointState(scene.arm, j, float(a), float((b - a) / self.dt), physicsClientId=c)
        for i in range(1, self.substeps + 1):
            scene.command_joints(q_arm + (q_arm_next - q_arm) * i / self.substeps)
            scene.step()
        return scene.object_pose()
