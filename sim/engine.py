"""The ``engine`` baseline: replay the trial's finger motion in a pybullet scene of the **virtual** world.

This is the paper's "PhysX" role: a physics engine set up as well as a user could without the real
object's parameters (configs/worlds/virtual.yaml: guessed friction, centre of mass at the geometric
centre, masses weighed heavy, some bounce). The predictor reads only what docs/design.md allows a predictor: meta.json
(object name and mass, finger, arm base), object.obj, finger.txt and the initial object pose.

A trial whose finger is a cylindrical probe (an imported real push: no arm) is replayed in the "imported"
world instead (sim/imported.py): the Katana's trials are predicted exactly as before.
"""

from __future__ import annotations

import os

import numpy as np

from predictors.errors import BadInput
from predictors.predictor import OnStep, Prediction, RolloutStep, report_copies, report_trajectory
from predictors.formats.trial import Trial
from sim import katana
from sim.objects import object_for_trial
from sim.scene import PushScene, load_scene_config
from sim.worlds import WorldProfile, load_world


def finger_pitch(T_world_finger: np.ndarray) -> np.ndarray:
    """The forearm's elevation from finger poses (the rod runs along the finger's +z towards the flange).

    Args:
        T_world_finger: array, shape (..., 4, 4).

    Returns:
        array, shape (...): −π/2 when the finger points straight down.
    """
    z = np.asarray(T_world_finger)[..., :3, 2]
    return np.arctan2(-z[..., 2], np.hypot(z[..., 0], z[..., 1]))


class EnginePredictor:
    """Open-loop prediction by physics simulation in the virtual world.

    Args:
        world: the world profile; ``virtual`` when None.
        scene_cfg: configs/scene.yaml as a dict; the shipped one when None.
        imported_config: the imported world's constants (``--engine-config``); the shipped ones when None.
    """

    name = "engine"

    def __init__(self, *, world: WorldProfile | None = None, scene_cfg: dict | None = None,
                 imported_config: str | os.PathLike | None = None) -> None:
        from sim.imported import ImportedEnginePredictor, load_imported_world

        self.world = world or load_world("virtual")
        self.cfg = scene_cfg or load_scene_config()
        imported, overridden = load_imported_world(imported_config)
        self.imported = ImportedEnginePredictor(imported, overridden=overridden)

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0,
                on_step: OnStep | None = None) -> Prediction:
        if trial.finger.shape == "cylinder":  # a real push's probe: no arm to drive
            prediction = self.imported.predict(trial, rng=rng, samples=samples)
            report_trajectory(on_step, prediction.T_world_object)
            report_copies(on_step, prediction.T_world_object, samples)
            return prediction
        if trial.finger.shape != "sphere_rod":
            raise BadInput(trial.path / "meta.json", "the engine baseline needs the Katana's sphere_rod finger")
        obj = object_for_trial(trial)
        finger = katana.FingerSpec(tip_radius=trial.finger.tip_radius, rod_radius=trial.finger.rod_radius,
                                   rod_length=trial.finger.rod_length)
        base = np.asarray(trial.meta.get("arm", {}).get("base_xyz", self.cfg["arm"]["base_xyz"]), dtype=float)
        hz = self.world.physics_hz
        per_sample = int(round(hz * trial.dt))
        n = trial.steps + 1
        # the tip between samples: linear in position, the pitch of the nearer sample
        s = np.arange(per_sample * (n - 1) + 1) / per_sample
        k = np.minimum(np.floor(s).astype(int), n - 2)
        a = (s - k)[:, None]
        p_tip = (1 - a) * trial.T_world_finger[k, :3, 3] + a * trial.T_world_finger[k + 1, :3, 3]
        pitch = finger_pitch(trial.T_world_finger)[np.rint(s).astype(int)]
        q_plan, _ = katana.joints_from_tip(p_tip - base, pitch, finger)
        T = np.empty((n, 4, 4))
        T[0] = trial.T_world_object_initial
        with PushScene(self.world, obj, self.cfg, finger=finger) as scene:
            scene.build(trial.T_world_object_initial, q_plan[0])
            for step in range(1, n):
                for i in range(per_sample * (step - 1) + 1, per_sample * step + 1):
                    scene.command_joints(q_plan[i])
                    scene.step()
                T[step] = scene.object_pose()
                if on_step is not None:
                    on_step(RolloutStep(step, T_world_object=T[step]))
        report_copies(on_step, T, samples)  # one deterministic simulation: its samples are copies of it
        return Prediction(T, np.repeat(T[None], samples, axis=0) if samples > 0 else None)
