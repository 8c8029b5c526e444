"""The Katana 6M180 (5 axes) with one rigid finger: kinematics, closed-form IK and our own URDF.

Numbers from the Katana 6M180's published dimensions, masses and joint limits. Zero pose: the arm stretched along the base's +x at the height of J2.
Axes at zero: J1 +z, J2 −y, J3 −y, J4 +y, J5 −x, so the tool pitch (elevation of the forearm axis) is
q2 + q3 − q4 and a finger pointing straight down has q4 = q2 + q3 + π/2.

The finger frame has its origin at the tip sphere's centre and its z axis along the rod, pointing back
towards the flange (predictors.formats.trial.FingerGeometry).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from predictors.se3 import transform_from_rotation_translation

J2_HEIGHT = 0.2015
UPPER_ARM = 0.190  # J2 → J3
FOREARM = 0.139  # J3 → J4
WRIST_TO_FLANGE = 0.1883  # J4 → flange face, along the roll axis
ROLL_LINK = 0.066  # length of link 5, ending at the flange
J4_TO_J5 = WRIST_TO_FLANGE - ROLL_LINK

JOINT_NAMES = ("j1_pan", "j2_shoulder", "j3_elbow", "j4_wrist_pitch", "j5_wrist_roll")
LOWER = np.array([-3.0255, -0.1352, -2.2218, -2.0333, -2.9932])
UPPER = np.array([2.8911, 2.1686, 2.0542, 1.8761, 2.8710])
MAX_SPEED = np.array([2.21, 1.19, 1.19, 2.21, 2.21])

# mass (kg), and the collision box (size) or cylinder (radius, length) of each link (docs/design.md, "The arm")
LINK_MASS = {"base": 1.405, "link1": 0.748, "link2": 0.802, "link3": 0.792, "link4": 0.692, "link5": 0.256}


@dataclass(frozen=True)
class FingerSpec:
    """The rigid finger on the flange: a rod with a sphere tip."""

    tip_radius: float = 0.015
    rod_radius: float = 0.0025
    rod_length: float = 0.10

    @property
    def flange_to_tip(self) -> float:
        """Distance from the flange face to the tip sphere's centre along the roll axis."""
        return self.rod_length


def _rot_x(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(np.shape(a) + (3, 3))
    R[..., 0, 0] = 1
    R[..., 1, 1], R[..., 1, 2], R[..., 2, 1], R[..., 2, 2] = c, -s, s, c
    return R


def _rot_y(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(np.shape(a) + (3, 3))
    R[..., 1, 1] = 1
    R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2] = c, s, -s, c
    return R


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(np.shape(a) + (3, 3))
    R[..., 2, 2] = 1
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    return R


def _joint(R: np.ndarray, x: float = 0.0, z: float = 0.0) -> np.ndarray:
    p = np.zeros(R.shape[:-2] + (3,))
    p[..., 0], p[..., 2] = x, z
    return transform_from_rotation_translation(R, p)


def link_poses_from_joints(q: np.ndarray, finger: FingerSpec = FingerSpec()) -> dict[str, np.ndarray]:
    """Forward kinematics: the frame of every link in the arm's base frame.

    The link frames are those of our URDF (:func:`urdf_from_katana`), so a viewer can place the URDF's
    geometry with them.

    Args:
        q: array, shape (..., 5), joint angles.
        finger: the finger.

    Returns:
        ``{"base", "link1", ..., "link5", "finger"}`` → array, shape (..., 4, 4), ``T_base_link``.
    """
    q = np.asarray(q, dtype=float)
    eye = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
    T = {"base": eye}
    T["link1"] = _joint(_rot_z(q[..., 0]), z=J2_HEIGHT)
    T["link2"] = T["link1"] @ _joint(_rot_y(-q[..., 1]))
    T["link3"] = T["link2"] @ _joint(_rot_y(-q[..., 2]), x=UPPER_ARM)
    T["link4"] = T["link3"] @ _joint(_rot_y(q[..., 3]), x=FOREARM)
    T["link5"] = T["link4"] @ _joint(_rot_x(-q[..., 4]), x=J4_TO_J5)
    T["finger"] = T["link5"] @ _joint(_rot_y(np.full(q.shape[:-1], -np.pi / 2)), x=ROLL_LINK + finger.flange_to_tip)
    return T


def tip_from_joints(q: np.ndarray, finger: FingerSpec = FingerSpec()) -> np.ndarray:
    """Fingertip pose ``T_base_finger``.

    Args:
        q: array, shape (..., 5).

    Returns:
        array, shape (..., 4, 4).
    """
    return link_poses_from_joints(q, finger)["finger"]


def joints_from_tip(p_base_tip: np.ndarray, pitch: float | np.ndarray,
                    finger: FingerSpec = FingerSpec()) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form inverse kinematics for tip position and tool pitch (the Katana's 5 axes allow no more).

    Prefers the elbow-up solution and falls back to elbow-down when that is outside the joint limits.

    Args:
        p_base_tip: array, shape (N, 3), target tip centres in the base frame.
        pitch: the forearm's elevation, scalar or array of shape (N,): −π/2 points the finger straight down.
        finger: the finger.

    Returns:
        q: array, shape (N, 5) (q5 = 0). ok: array of bool, shape (N,): reachable within the joint limits.
    """
    p = np.atleast_2d(np.asarray(p_base_tip, dtype=float))
    pitch = np.broadcast_to(np.asarray(pitch, dtype=float), p.shape[:1])
    q1 = np.arctan2(p[:, 1], p[:, 0])
    reach = WRIST_TO_FLANGE + finger.flange_to_tip
    r = np.hypot(p[:, 0], p[:, 1]) - reach * np.cos(pitch)
    z = p[:, 2] - J2_HEIGHT - reach * np.sin(pitch)
    d2 = r**2 + z**2
    c3 = (d2 - UPPER_ARM**2 - FOREARM**2) / (2 * UPPER_ARM * FOREARM)
    in_reach = np.abs(c3) <= 1.0
    c3 = np.clip(c3, -1.0, 1.0)
    best_q = np.zeros((len(p), 5))
    best_ok = np.zeros(len(p), dtype=bool)
    for sign in (-1.0, 1.0):  # elbow up first: q3 < 0 bends the forearm below the upper arm's line
        q3 = sign * np.arccos(c3)
        q2 = np.arctan2(z, r) - np.arctan2(FOREARM * np.sin(q3), UPPER_ARM + FOREARM * np.cos(q3))
        q4 = q2 + q3 - pitch
        q = np.stack([q1, q2, q3, q4, np.zeros_like(q1)], axis=1)
        ok = in_reach & np.all((q >= LOWER) & (q <= UPPER), axis=1)
        take = ok & ~best_ok
        best_q[take] = q[take]
        best_ok |= ok
    still = ~best_ok
    best_q[still] = np.clip(np.stack([q1, np.zeros_like(q1), np.zeros_like(q1), np.zeros_like(q1),
                                      np.zeros_like(q1)], axis=1)[still], LOWER, UPPER)
    return best_q, best_ok


def _inertia_box(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return m * (sy**2 + sz**2) / 12, m * (sx**2 + sz**2) / 12, m * (sx**2 + sy**2) / 12


def _inertia_cylinder(m: float, r: float, length: float) -> tuple[float, float, float]:
    side = m * (3 * r**2 + length**2) / 12
    return side, side, m * r**2 / 2


def _inertial(m: float, xyz: tuple[float, float, float], ixyz: tuple[float, float, float]) -> str:
    x, y, z = xyz
    ixx, iyy, izz = ixyz
    return (f'<inertial><origin xyz="{x:.5f} {y:.5f} {z:.5f}"/><mass value="{m}"/>'
            f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>')


# the URDF's materials, RGBA in [0, 1]
MATERIALS = {"housing": (0.22, 0.23, 0.26, 1.0), "flange": (0.55, 0.56, 0.58, 1.0), "finger": (0.78, 0.78, 0.74, 1.0)}


@dataclass(frozen=True)
class LinkVisual:
    """One primitive shape of a link, placed in the link's frame (a URDF ``<visual>``; the collision is the same).

    Attributes:
        kind: ``"box"``, ``"cylinder"`` (about its z axis, centred) or ``"sphere"``.
        size: box ``(x, y, z)``; cylinder ``(radius, length)``; sphere ``(radius,)``, metres.
        xyz: the shape's origin in the link frame.
        rpy: the shape's roll, pitch, yaw in the link frame (URDF convention).
        material: a key of :data:`MATERIALS`.
        digits: decimals the URDF prints the size with, or None for Python's shortest repr.
    """

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    material: str = "housing"
    digits: int | None = 3

    @property
    def rgba(self) -> tuple[float, float, float, float]:
        return MATERIALS[self.material]

    @property
    def T_link_visual(self) -> np.ndarray:
        """The shape's pose in the link frame, array, shape (4, 4) (URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll))."""
        r, p, y = self.rpy
        return transform_from_rotation_translation(_rot_z(y) @ _rot_y(p) @ _rot_x(r), np.asarray(self.xyz, float))


def link_visuals(finger: FingerSpec = FingerSpec()) -> dict[str, list[LinkVisual]]:
    """The primitive shapes of every link of our URDF, from its published data (docs/design.md, "The arm"):
    the one source for the URDF and the viewer.

    Args:
        finger: the finger on the flange.

    Returns:
        link name (as in :func:`link_poses_from_joints`) → its shapes in the link frame.
    """
    rod = finger.rod_length
    return {
        "base": [LinkVisual("cylinder", (0.055, 0.138), (0, 0, 0.069))],
        "link1": [LinkVisual("box", (0.092, 0.135, 0.115), (0, 0, -0.011))],
        "link2": [LinkVisual("box", (0.230, 0.050, 0.119), (UPPER_ARM / 2, 0, 0))],
        "link3": [LinkVisual("box", (0.196, 0.076, 0.163), (FOREARM / 2, 0, 0))],
        "link4": [LinkVisual("box", (0.160, 0.076, 0.150), (J4_TO_J5 / 2, 0, 0))],
        "link5": [LinkVisual("cylinder", (0.025, ROLL_LINK), (ROLL_LINK / 2, 0, 0), (0, np.pi / 2, 0), "flange")],
        # the finger's sizes are the user's numbers: printed as given
        "finger": [LinkVisual("sphere", (finger.tip_radius,), (0, 0, 0), material="finger", digits=None),
                   LinkVisual("cylinder", (finger.rod_radius, rod), (0, 0, rod / 2), material="finger", digits=None)],
    }


def _geometry_xml(visual: LinkVisual) -> str:
    f = (lambda v: f"{v}") if visual.digits is None else (lambda v: f"{v:.{visual.digits}f}")
    if visual.kind == "box":
        return f'<box size="{" ".join(f(v) for v in visual.size)}"/>'
    if visual.kind == "cylinder":
        return f'<cylinder radius="{f(visual.size[0])}" length="{f(visual.size[1])}"/>'
    return f'<sphere radius="{f(visual.size[0])}"/>'


def _shape(visual: LinkVisual) -> str:
    xyz, rpy = visual.xyz, visual.rpy
    origin = f'<origin xyz="{xyz[0]:.5f} {xyz[1]:.5f} {xyz[2]:.5f}" rpy="{rpy[0]:.6f} {rpy[1]:.6f} {rpy[2]:.6f}"/>'
    geometry = _geometry_xml(visual)
    return (f"<visual>{origin}<geometry>{geometry}</geometry><material name=\"{visual.material}\"/></visual>"
            f"<collision>{origin}<geometry>{geometry}</geometry></collision>")


def _link_inertial(name: str, shapes: list[LinkVisual], finger: FingerSpec) -> str:
    if name == "finger":  # a light rod: the tip sphere's mass is negligible
        rod = finger.rod_length
        return _inertial(0.02, (0, 0, rod / 2), _inertia_cylinder(0.02, finger.rod_radius, rod))
    shape, m = shapes[0], LINK_MASS[name]
    ixyz = _inertia_box(m, *shape.size) if shape.kind == "box" else _inertia_cylinder(m, *shape.size)
    return _inertial(m, shape.xyz, ixyz)


def urdf_from_katana(finger: FingerSpec = FingerSpec()) -> str:
    """Our URDF of the Katana 6M180 with one rigid finger, written from its published data (docs/design.md,
    "The arm"; shapes: :func:`link_visuals`).

    Args:
        finger: the finger on the flange.

    Returns:
        The URDF text.
    """
    half_pi = np.pi / 2
    links = {name: "".join(_shape(v) for v in shapes) + _link_inertial(name, shapes, finger)
             for name, shapes in link_visuals(finger).items()}
    joints = [
        ("j1_pan", "base", "link1", (0, 0, J2_HEIGHT), (0, 0, 0), (0, 0, 1)),
        ("j2_shoulder", "link1", "link2", (0, 0, 0), (0, 0, 0), (0, -1, 0)),
        ("j3_elbow", "link2", "link3", (UPPER_ARM, 0, 0), (0, 0, 0), (0, -1, 0)),
        ("j4_wrist_pitch", "link3", "link4", (FOREARM, 0, 0), (0, 0, 0), (0, 1, 0)),
        ("j5_wrist_roll", "link4", "link5", (J4_TO_J5, 0, 0), (0, 0, 0), (-1, 0, 0)),
    ]
    parts = ['<?xml version="1.0"?>', '<robot name="katana_6m180_finger">']
    parts += [f'<material name="{name}"><color rgba="{" ".join(f"{c:g}" for c in rgba)}"/></material>'
              for name, rgba in MATERIALS.items()]
    for name, body in links.items():
        parts.append(f'<link name="{name}">{body}</link>')
    for i, (name, parent, child, xyz, rpy, axis) in enumerate(joints):
        parts.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
            f'<limit lower="{LOWER[i]}" upper="{UPPER[i]}" effort="60" velocity="{MAX_SPEED[i]}"/></joint>')
    parts.append(f'<joint name="finger_mount" type="fixed"><parent link="link5"/><child link="finger"/>'
                 f'<origin xyz="{ROLL_LINK + finger.flange_to_tip} 0 0" rpy="0 {-half_pi} 0"/></joint>')
    parts.append("</robot>")
    return "\n".join(parts) + "\n"
