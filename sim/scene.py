"""The pybullet push scene: a small table, the Katana with its finger, one object, the camera.

Each :class:`PushScene` owns one DIRECT pybullet client; keep it on one thread.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
from sim._pybullet import pb

from predictors.io import config_path
from predictors.errors import BadInput
from predictors.se3 import invert_transform, pq_from_transform, transform_from_pq
from predictors.io import read_yaml_mapping
from sim import katana
from sim.camera import PybulletCamera, camera_from_config
from sim.objects import ObjectSpec
from sim.worlds import WorldProfile


SCENE_SECTIONS = ("table", "arm", "finger", "camera", "trial", "push")


def load_scene_config(path: str | os.PathLike | None = None) -> dict:
    """configs/scene.yaml (or another file of the same shape).

    Raises:
        BadInput: the file is missing, is not YAML, or lacks a section.
    """
    path = Path(path or config_path("scene.yaml"))
    cfg = read_yaml_mapping(path, what="scene configuration")
    for section in SCENE_SECTIONS:
        if not isinstance(cfg.get(section), dict):
            raise BadInput(path, f"missing section {section!r}")
    trial = cfg["trial"]
    for key, kind in (("rate_hz", (int, float)), ("steps", int)):
        value = trial.get(key)
        if isinstance(value, bool) or not isinstance(value, kind) or not math.isfinite(value) or value <= 0:
            raise BadInput(path, f"trial.{key} must be a positive {'integer' if kind is int else 'number'},"
                                 f" got {value!r}")
    return cfg


def finger_from_config(cfg: dict) -> katana.FingerSpec:
    f = cfg["finger"]
    return katana.FingerSpec(tip_radius=float(f["tip_radius"]), rod_radius=float(f["rod_radius"]),
                             rod_length=float(f["rod_length"]))


class PushScene:
    """One pybullet world with the arm, the table and one object.

    Args:
        world: the physics profile.
        obj: the object.
        cfg: configs/scene.yaml as a dict.
        finger: the finger; from ``cfg`` when None.
    """

    def __init__(self, world: WorldProfile, obj: ObjectSpec, cfg: dict, *,
                 finger: katana.FingerSpec | None = None) -> None:
        self.world, self.obj, self.cfg = world, obj, cfg
        self.finger = finger or finger_from_config(cfg)
        self.camera = camera_from_config(cfg["camera"])
        self.pb_camera = PybulletCamera(self.camera, cfg["camera"]["near"], cfg["camera"]["far"])
        self.client = pb.connect(pb.DIRECT)
        self._files = tempfile.TemporaryDirectory(prefix="pushtrack-scene-")
        self._urdf = Path(self._files.name) / "katana.urdf"
        self._urdf.write_text(katana.urdf_from_katana(self.finger))
        self._mesh_file = Path(self._files.name) / "object.obj"
        obj.mesh.export(self._mesh_file)
        # the inertial frame in the object (mesh) frame: pybullet reports poses of this frame
        self.p_object_com = obj.geometric_center + world.com_offset(obj.name)
        self.T_object_com = transform_from_pq(self.p_object_com, np.array([0.0, 0.0, 0.0, 1.0]))
        self.arm = self.table = self.body = -1
        self.background = self._render_table()

    def close(self) -> None:
        if self.client >= 0:
            pb.disconnect(self.client)
            self.client = -1
        self._files.cleanup()

    def __enter__(self) -> "PushScene":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- building -------------------------------------------------------------------------------------

    def build(self, T_world_object: np.ndarray, q_arm: np.ndarray) -> None:
        """Reset the simulation and place the object and the arm.

        Args:
            T_world_object: array, shape (4, 4), the object (mesh) frame's pose.
            q_arm: array, shape (5,), the arm's joint angles.
        """
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -self.world.gravity, physicsClientId=c)
        pb.setPhysicsEngineParameter(fixedTimeStep=1.0 / self.world.physics_hz,
                                     numSolverIterations=int(self.cfg["trial"]["solver_iterations"]),
                                     deterministicOverlappingPairs=1, physicsClientId=c)
        self._build_table()
        self._build_arm(q_arm)
        self._build_object(T_world_object)

    def _table_geometry(self) -> tuple[list[float], list[float]]:
        t = self.cfg["table"]
        half = [t["size"][0] / 2, t["size"][1] / 2, t["size"][2] / 2]
        return half, [*t["center_xy"], -half[2]]

    def _render_table(self) -> np.ndarray:
        """The table seen by the camera, alone: it never moves, so it is drawn once and composited.

        Filling the table costs TinyRenderer about half of each frame; compositing gives the same image but
        for a few edge pixels (5 of 76800 in the frame we compared).
        """
        half, centre = self._table_geometry()
        client = pb.connect(pb.DIRECT)
        try:
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[*self.cfg["table"]["color"], 1],
                                       physicsClientId=client)
            pb.createMultiBody(0, -1, vis, basePosition=centre, physicsClientId=client)
            return self.pb_camera.render(client)[0]
        finally:
            pb.disconnect(client)

    def _build_table(self) -> None:
        c = self.client
        half, centre = self._table_geometry()
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        self.table = pb.createMultiBody(0, col, -1, basePosition=centre, physicsClientId=c)
        # invisible (pybullet would draw the collision box): the camera composites self.background instead
        pb.changeVisualShape(self.table, -1, rgbaColor=[1, 1, 1, 0], physicsClientId=c)
        pb.changeDynamics(self.table, -1, lateralFriction=self.world.ground_friction,
                          restitution=self.world.restitution, rollingFriction=0.0, spinningFriction=0.0,
                          physicsClientId=c)

    def _build_arm(self, q_arm: np.ndarray) -> None:
        c = self.client
        self.arm = pb.loadURDF(str(self._urdf), basePosition=self.cfg["arm"]["base_xyz"], useFixedBase=True,
                               physicsClientId=c)
        self.arm_joints = list(range(5))
        self.finger_link = 5
        for j, q in zip(self.arm_joints, q_arm):
            pb.resetJointState(self.arm, j, float(q), physicsClientId=c)
        for link in range(-1, pb.getNumJoints(self.arm, physicsClientId=c)):
            friction = self.world.finger_friction if link == self.finger_link else 0.3
            pb.changeDynamics(self.arm, link, lateralFriction=friction, restitution=self.world.restitution,
                              physicsClientId=c)
        # the base stands on the table: never let the two fight
        pb.setCollisionFilterPair(self.arm, self.table, -1, -1, 0, physicsClientId=c)
        pb.setCollisionFilterPair(self.arm, self.table, 0, -1, 0, physicsClientId=c)

    def _collision_shape(self) -> int:
        c, obj = self.client, self.obj
        com = self.p_object_com
        if obj.primitive in ("box", "boxes"):
            return pb.createCollisionShapeArray(
                [pb.GEOM_BOX] * len(obj.boxes), halfExtents=[[s / 2 for s in b.size] for b in obj.boxes],
                collisionFramePositions=[list(np.asarray(b.center) - com) for b in obj.boxes], physicsClientId=c)
        if obj.primitive == "cylinder":
            return pb.createCollisionShape(pb.GEOM_CYLINDER, radius=obj.radius, height=obj.height,
                                           collisionFramePosition=list(-com), physicsClientId=c)
        # a dynamic mesh body collides as its convex hull in Bullet
        return pb.createCollisionShape(pb.GEOM_MESH, fileName=str(self._mesh_file), collisionFramePosition=list(-com),
                                       physicsClientId=c)

    def _build_object(self, T_world_object: np.ndarray) -> None:
        c, obj = self.client, self.obj
        # pybullet's base frame is the inertial frame: shapes are placed relative to the centre of mass
        vis = pb.createVisualShape(pb.GEOM_MESH, fileName=str(self._mesh_file), rgbaColor=[*obj.color, 1],
                                   visualFramePosition=list(-self.p_object_com), physicsClientId=c)
        p, quat = pq_from_transform(T_world_object @ self.T_object_com)
        self.body = pb.createMultiBody(obj.mass * self.world.mass_scale, self._collision_shape(), vis,
                                       basePosition=p.tolist(), baseOrientation=quat.tolist(), physicsClientId=c)
        pb.changeDynamics(self.body, -1, lateralFriction=1.0, restitution=1.0,
                          rollingFriction=self.world.rolling_friction, spinningFriction=self.world.spinning_friction,
                          physicsClientId=c)

    # -- running --------------------------------------------------------------------------------------

    def command_joints(self, q: np.ndarray) -> None:
        """Position-control the arm's joints towards ``q`` (array, shape (5,))."""
        a = self.cfg["arm"]
        pb.setJointMotorControlArray(self.arm, self.arm_joints, pb.POSITION_CONTROL, targetPositions=list(q),
                                     forces=[a["joint_force"]] * 5, positionGains=[a["position_gain"]] * 5,
                                     physicsClientId=self.client)

    def step(self) -> None:
        pb.stepSimulation(physicsClientId=self.client)

    def object_pose(self) -> np.ndarray:
        """``T_world_object`` of the mesh frame (not pybullet's inertial frame), array, shape (4, 4)."""
        p, quat = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return transform_from_pq(np.array(p), np.array(quat)) @ invert_transform(self.T_object_com)

    def finger_pose(self) -> np.ndarray:
        """``T_world_finger`` read back from the simulation, array, shape (4, 4)."""
        state = pb.getLinkState(self.arm, self.finger_link, computeForwardKinematics=True, physicsClientId=self.client)
        return transform_from_pq(np.array(state[4]), np.array(state[5]))

    def joint_angles(self) -> np.ndarray:
        """The arm's joint angles, array, shape (5,)."""
        return np.array([s[0] for s in pb.getJointStates(self.arm, self.arm_joints, physicsClientId=self.client)])

    def arm_touches_object(self) -> bool:
        return len(pb.getClosestPoints(self.arm, self.body, 0.002, physicsClientId=self.client)) > 0

    def render(self, *, segmentation: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """The camera's view: rgb, array, shape (H, W, 3), uint8, and optionally the segmentation mask."""
        return self.pb_camera.render(self.client, segmentation=segmentation, background=self.background)
