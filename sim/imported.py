"""The engine baseline's "imported" world: a real planar push (MIT push, Omnipush, Zhou's logs) in pybullet.

An imported trial has no arm: its finger is a probe, a vertical cylinder whose axis follows finger.txt.
What each choice does was measured on the pushes of Zhou et al.'s logs (docs/import.md, "The engine on
imported trials"):

- the ground is a thick box whose top is z = 0;
- the object is one link whose frame is the mesh's, with meta.json's mass at the mesh's centroid and the
  mesh's inertia; it stands on a small sphere at each support corner, and its walls, the outline's convex
  parts, stay just clear of the ground (sim/footprint.py);
- the ground is compliant: a spring of 1e5 N/m and a damper of 300 N s/m at each contact (about critical for
  a quarter of a 1 kg object; it sinks 0.02 mm), so that how the weight is shared among the corners is
  determinate — with rigid contacts Bullet's solver shared it out differently at each step size;
- the probe is a cylinder body held by a fixed constraint whose pivot is moved along finger.txt (linear
  between its samples) before every physics step, correcting its whole offset each step (Bullet's default
  left it 4 steps behind its path); it does not collide with the ground;
- collision margins: 0.1 mm on the ground and the probe; pybullet gives a URDF's convex mesh a margin of 1 mm
  outside it, so the probe is 1 mm thinner than the real one: its axis then meets the object grown by the
  real probe's radius exactly, corners included (contact begins within 0.02 mm of the true gap);
- the solver runs its 100 iterations to the end (Bullet's 50, stopped at a residual of 1e-7, moved the final
  positions 0.04 mm a push);
- friction: Bullet multiplies two bodies' coefficients, so the object carries 1 and the ground and the
  probe the trial's meta.json ``friction.ground`` / ``friction.probe``, else those of
  configs/predictors/engine_imported.yaml; keys of ``--engine-config`` replace both.

Each prediction owns one DIRECT pybullet client and its temporary files; keep it on one thread.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import trimesh

from predictors.errors import BadInput
from predictors.formats.trial import Trial
from predictors.io import config_path, dataclass_from_mapping, read_yaml_mapping
from predictors.predictor import Prediction
from predictors.se3 import invert_transform, pq_from_transform, transform_from_pq
from sim._pybullet import pb
from sim.footprint import SMOOTH_SUPPORT_CORNERS, NotAPrism, footprint_of, support_corners, wall_pieces

#: A probe whose axis leans more than this from the vertical is not modelled (the datasets never tilt it).
MAX_PROBE_TILT = math.radians(1.0)
#: How far the walls stay above the ground, so that only the support spheres touch it (the compliant ground
#: lets a 1 kg object sink 0.02-0.03 mm and tilt a little under the probe).
WALL_CLEARANCE = 2e-4
#: The radius of the sphere the object stands on at each support corner (centred on the corner, so it
#: reaches 0.2 mm beyond the outline: inside the walls' 1 mm mesh margin, never touched by the probe).
SUPPORT_RADIUS = 2e-4
#: The collision margin pybullet gives a URDF's convex mesh, outside the mesh (measured with getClosestPoints).
URDF_MESH_MARGIN = 0.001
#: The thinnest probe modelled (radius, m): the probe is made URDF_MESH_MARGIN thinner and keeps 0.5 mm.
MIN_PROBE_RADIUS = 0.0015


@dataclass(frozen=True)
class ImportedWorld:
    """The constants of the imported world (configs/predictors/engine_imported.yaml)."""

    physics_hz: float = 240.0
    solver_iterations: int = 100
    solver_residual_threshold: float = 1e-12
    gravity: float = 9.81
    ground_friction: float = 0.3
    probe_friction: float = 0.25
    collision_margin: float = 0.0001
    ground_thickness: float = 0.1
    ground_size: float = 1.0
    probe_mass: float = 1.0
    probe_max_force: float = 1000.0
    constraint_erp: float = 1.0
    restitution: float = 0.0
    smooth_support_corners: int = SMOOTH_SUPPORT_CORNERS
    ground_contact_stiffness: float = 1.0e5
    ground_contact_damping: float = 300.0


def _positive(world: ImportedWorld, where: str | os.PathLike) -> ImportedWorld:
    for key in ("physics_hz", "collision_margin", "ground_thickness", "ground_size", "probe_mass",
                "probe_max_force"):
        if not getattr(world, key) > 0:
            raise BadInput(where, f"{key} must be positive, got {getattr(world, key)}")
    for key in ("ground_contact_stiffness", "ground_contact_damping"):
        if not getattr(world, key) >= 0:
            raise BadInput(where, f"{key} must be 0 (rigid) or positive, got {getattr(world, key)}")
    if world.physics_hz < 60:
        raise BadInput(where, f"physics_hz must be at least 60, got {world.physics_hz}")
    if world.smooth_support_corners < 3:
        raise BadInput(where, f"smooth_support_corners must be at least 3, got {world.smooth_support_corners}")
    if world.constraint_erp > 1:
        raise BadInput(where, f"constraint_erp must be at most 1, got {world.constraint_erp}")
    return world


def load_imported_world(path: str | os.PathLike | None = None) -> tuple[ImportedWorld, frozenset[str]]:
    """The shipped constants, with those of ``path`` (``--engine-config``) in their place.

    Returns:
        The constants, and the keys ``path`` set (they also replace a trial's own friction).

    Raises:
        BadInput: the file is missing, not YAML, has an unknown key or a bad value.
    """
    shipped = config_path("predictors", "engine_imported.yaml")
    world = dataclass_from_mapping(ImportedWorld, read_yaml_mapping(shipped, what="engine configuration"), shipped)
    if path is None:
        return _positive(world, shipped), frozenset()
    raw = read_yaml_mapping(path, what="engine configuration")
    given = dataclass_from_mapping(ImportedWorld, raw, path)
    world = replace(world, **{key: getattr(given, key) for key in raw})
    return _positive(world, path), frozenset(raw)


def trial_friction(trial: Trial, world: ImportedWorld, overridden: frozenset[str]) -> tuple[float, float]:
    """Ground and probe friction for a trial: ``--engine-config``'s, else meta.json's ``friction.ground`` /
    ``friction.probe``, else the shipped defaults.

    Raises:
        BadInput: meta.json's friction is not a mapping of non-negative numbers.
    """
    friction = trial.meta.get("friction", {})
    where = trial.path / "meta.json"
    if not isinstance(friction, dict):
        raise BadInput(where, "friction must be an object with ground and/or probe coefficients")
    values = []
    for name in ("ground", "probe"):
        key = f"{name}_friction"
        value = friction.get(name)
        if key in overridden or value is None:
            values.append(getattr(world, key))
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise BadInput(where, f"friction.{name} must be a non-negative number, got {value!r}")
        values.append(float(value))
    return values[0], values[1]


def probe_path(trial: Trial, hz: float) -> tuple[np.ndarray, int]:
    """The probe's axis centre at every physics step, linear between finger.txt's samples.

    Returns:
        p_world_probe: array, shape (T * n + 1, 3). n: physics steps per trial step (the physics runs at
        n / dt Hz, the nearest to ``hz`` that puts a trial step on a physics step).

    Raises:
        BadInput: the probe is not a cylinder, is no thicker than 1.5 mm in radius, or its axis leans more
            than 1 degree.
    """
    where = trial.path / "meta.json"
    if trial.finger.shape != "cylinder":
        raise BadInput(where, f"the engine's imported world drives a cylindrical probe; finger.shape is"
                              f" {trial.finger.shape!r}")
    if trial.finger.radius <= MIN_PROBE_RADIUS:
        raise BadInput(where, f"the engine's imported world models a probe thicker than {MIN_PROBE_RADIUS * 1000:g}"
                              f" mm in radius (it is made 1 mm thinner for Bullet's mesh margin); finger.radius is"
                              f" {trial.finger.radius * 1000:g} mm")
    tilt = np.arccos(np.clip(trial.T_world_finger[:, 2, 2], -1.0, 1.0))
    if tilt.max() > MAX_PROBE_TILT:
        raise BadInput(trial.path / "finger.txt", f"the engine's imported world drives a vertical probe; at step"
                                                  f" {int(tilt.argmax())} its axis leans {math.degrees(tilt.max()):.1f}"
                                                  " degrees")
    n = max(1, round(trial.dt * hz))
    p = trial.T_world_finger[:, :3, 3]
    s = np.arange(trial.steps * n + 1) / n
    k = np.minimum(np.floor(s).astype(int), trial.steps - 1)
    a = (s - k)[:, None]
    return (1 - a) * p[k] + a * p[k + 1], n


def _urdf_inertial(mesh: trimesh.Trimesh, mass: float) -> str:
    com = mesh.center_mass
    inertia = mesh.moment_inertia * (mass / mesh.mass)  # about the centroid, in the mesh's axes
    return (f'<inertial><origin xyz="{com[0]:.9g} {com[1]:.9g} {com[2]:.9g}"/><mass value="{mass:.9g}"/>'
            f'<inertia ixx="{inertia[0, 0]:.9g}" ixy="{inertia[0, 1]:.9g}" ixz="{inertia[0, 2]:.9g}"'
            f' iyy="{inertia[1, 1]:.9g}" iyz="{inertia[1, 2]:.9g}" izz="{inertia[2, 2]:.9g}"/></inertial>')


def object_urdf(mesh: trimesh.Trimesh, mass: float, directory: Path, *, where: str | os.PathLike,
                smooth_corners: int = SMOOTH_SUPPORT_CORNERS) -> Path:
    """A URDF of the object: one link whose frame is the mesh's, standing on spheres at its support corners.

    A vertical prism stands on a sphere of SUPPORT_RADIUS at each of its support corners (sim/footprint.py),
    bottom at the prism's; its walls, the outline's convex parts, stay WALL_CLEARANCE clear of the ground.
    Any other convex mesh is one convex piece that touches the ground itself.

    Raises:
        BadInput: a mesh that is neither a vertical prism nor convex.
    """
    collisions = []
    try:
        footprint = footprint_of(mesh)
    except NotAPrism as exc:
        if not mesh.is_convex:
            raise BadInput(where, f"the engine's imported world builds a vertical prism (a footprint extruded"
                                  f" along z) or a convex mesh; this mesh is neither ({exc})") from None
        mesh.export(directory / "piece_0.obj")
        collisions.append('<collision><geometry><mesh filename="piece_0.obj"/></geometry></collision>')
    else:
        for i, corners in enumerate(wall_pieces(footprint)):
            vertices = np.vstack([np.column_stack([corners, np.full(len(corners), z)])
                                  for z in (footprint.z_min + WALL_CLEARANCE, footprint.z_max)])
            trimesh.convex.convex_hull(vertices).export(directory / f"piece_{i}.obj")
            collisions.append(f'<collision><geometry><mesh filename="piece_{i}.obj"/></geometry></collision>')
        z = footprint.z_min + SUPPORT_RADIUS
        for x, y in support_corners(footprint, smooth_corners):
            collisions.append(f'<collision><origin xyz="{x:.9g} {y:.9g} {z:.9g}"/><geometry>'
                              f'<sphere radius="{SUPPORT_RADIUS:.9g}"/></geometry></collision>')
    urdf = directory / "object.urdf"
    urdf.write_text(f'<?xml version="1.0"?>\n<robot name="object"><link name="object">{_urdf_inertial(mesh, mass)}'
                    + "".join(collisions) + "</link></robot>\n")
    return urdf


def _ground_urdf(directory: Path, world: ImportedWorld) -> Path:
    urdf = directory / "ground.urdf"
    side, thick = world.ground_size, world.ground_thickness
    urdf.write_text('<?xml version="1.0"?>\n<robot name="ground"><link name="ground"><inertial><mass value="0"/>'
                    '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><collision>'
                    f'<geometry><box size="{side:.9g} {side:.9g} {thick:.9g}"/></geometry></collision></link></robot>\n')
    return urdf


class ImportedEnginePredictor:
    """Open-loop prediction of an imported trial by replaying its probe in pybullet.

    Args:
        world: the constants; ``overridden`` names those that replace a trial's own friction.
    """

    name = "engine"

    def __init__(self, world: ImportedWorld | None = None, *, overridden: frozenset[str] = frozenset()) -> None:
        if world is None:
            world, overridden = load_imported_world()
        self.world, self.overridden = world, overridden

    def predict(self, trial: Trial, *, rng: np.random.Generator, samples: int = 0) -> Prediction:
        w = self.world
        mass = trial.meta["object"].get("mass")
        if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not math.isfinite(mass) or mass <= 0:
            raise BadInput(trial.path / "meta.json", f"object.mass must be a positive number to simulate it, got {mass!r}")
        ground_friction, probe_friction = trial_friction(trial, w, self.overridden)
        p_probe, n = probe_path(trial, w.physics_hz)
        T = np.empty((trial.steps + 1, 4, 4))
        T[0] = trial.T_world_object_initial
        with tempfile.TemporaryDirectory(prefix="pushtrack-imported-") as tmp:
            urdf = object_urdf(trial.mesh, float(mass), Path(tmp), where=trial.path / trial.meta["object"]["mesh"],
                               smooth_corners=w.smooth_support_corners)
            client = pb.connect(pb.DIRECT)
            try:
                scene = _Scene(client, w, urdf, _ground_urdf(Path(tmp), w), trial, ground_friction, probe_friction,
                               physics_hz=n / trial.dt, p_probe_start=p_probe[0])
                for step in range(1, trial.steps + 1):
                    for i in range(n * (step - 1) + 1, n * step + 1):
                        scene.drive_probe(p_probe[i])
                        pb.stepSimulation(physicsClientId=client)
                    T[step] = scene.object_pose()
            finally:
                pb.disconnect(client)
        return Prediction(T, np.repeat(T[None], samples, axis=0) if samples > 0 else None)


class _Scene:
    """The bodies of one imported-world simulation in ``client``."""

    def __init__(self, client: int, w: ImportedWorld, object_urdf_path: Path, ground_urdf_path: Path,
                 trial: Trial, ground_friction: float, probe_friction: float, *, physics_hz: float,
                 p_probe_start: np.ndarray) -> None:
        self.client, self.w = client, w
        c = client
        pb.setGravity(0, 0, -w.gravity, physicsClientId=c)
        # SAT: a convex mesh that is not a prism (one piece on the ground) touches down at a face's corners at
        # once (GJK adds one point a step)
        pb.setPhysicsEngineParameter(fixedTimeStep=1.0 / physics_hz, numSolverIterations=int(w.solver_iterations),
                                     solverResidualThreshold=w.solver_residual_threshold,
                                     deterministicOverlappingPairs=1, enableSAT=1, erp=w.constraint_erp,
                                     physicsClientId=c)
        p0 = trial.T_world_object_initial[:3, 3]
        self.ground = pb.loadURDF(str(ground_urdf_path), basePosition=[p0[0], p0[1], -w.ground_thickness / 2],
                                  useFixedBase=True, flags=pb.URDF_INITIALIZE_SAT_FEATURES, physicsClientId=c)
        pb.changeDynamics(self.ground, -1, lateralFriction=ground_friction, restitution=w.restitution,
                          collisionMargin=w.collision_margin, physicsClientId=c)
        if w.ground_contact_stiffness > 0:
            pb.changeDynamics(self.ground, -1, contactStiffness=w.ground_contact_stiffness,
                              contactDamping=w.ground_contact_damping, physicsClientId=c)
        self.body = pb.loadURDF(str(object_urdf_path), flags=pb.URDF_INITIALIZE_SAT_FEATURES | pb.URDF_USE_INERTIA_FROM_FILE,
                                physicsClientId=c)
        info = pb.getDynamicsInfo(self.body, -1, physicsClientId=c)
        # pybullet poses a URDF base by its inertial frame (the centroid, principal axes): keep the offset
        self.T_object_inertial = transform_from_pq(np.array(info[3]), np.array(info[4]))
        p, q = pq_from_transform(trial.T_world_object_initial @ self.T_object_inertial)
        pb.resetBasePositionAndOrientation(self.body, p.tolist(), q.tolist(), physicsClientId=c)
        # pybullet gives a URDF's convex mesh a margin of 1 mm outside it, which changeDynamics reaches only
        # when the mesh is the link's one shape at the link's origin: set that one to 1 mm as well, so that
        # every piece is grown by 1 mm, and make the probe 1 mm thinner (tests/test_engine_imported.py)
        pb.changeDynamics(self.body, -1, lateralFriction=1.0, restitution=w.restitution, rollingFriction=0.0,
                          spinningFriction=0.0, collisionMargin=URDF_MESH_MARGIN, physicsClientId=c)
        col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=trial.finger.radius - URDF_MESH_MARGIN,
                                      height=trial.finger.length, physicsClientId=c)
        self.probe = pb.createMultiBody(w.probe_mass, col, -1, basePosition=list(p_probe_start), physicsClientId=c)
        pb.changeDynamics(self.probe, -1, lateralFriction=probe_friction, restitution=w.restitution,
                          collisionMargin=w.collision_margin, physicsClientId=c)
        pb.setCollisionFilterPair(self.probe, self.ground, -1, -1, 0, physicsClientId=c)
        self.constraint = pb.createConstraint(self.probe, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                              list(p_probe_start), physicsClientId=c)
        pb.changeConstraint(self.constraint, maxForce=w.probe_max_force, physicsClientId=c)

    def drive_probe(self, p_world: np.ndarray) -> None:
        pb.changeConstraint(self.constraint, jointChildPivot=list(p_world), maxForce=self.w.probe_max_force,
                            physicsClientId=self.client)

    def object_pose(self) -> np.ndarray:
        """``T_world_object`` of the mesh frame, array, shape (4, 4)."""
        p, q = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return transform_from_pq(np.array(p), np.array(q)) @ invert_transform(self.T_object_inertial)
