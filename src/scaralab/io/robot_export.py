"""A robot record as URDF and MJCF, for ROS tools, Pinocchio, MuJoCo and the like (``docs/interop.md``).

Both files describe the same rigid-body tree, the one scaralab's dynamics model::

    base ─z (prismatic, +z)─ carriage ─shoulder─ upper_arm ─elbow─ forearm ─wrist─ blade ─┬─ payload (fixed)
                                                                                          └─ tool (fixed, massless)

- Joint frames: every axis is vertical (+z), q = 0 is the arm extended along +x (``docs/conventions.md``); the
  elbow axis sits R1 along the upper arm, the wrist axis R2 along the forearm, the tool point R3 along the blade.
  The joint coordinates are scaralab's: θS absolute, θE and θW relative, z the carriage height.
- Masses: each link's mass at its centroid (L_i along the link); the payload its own body at its offset on the
  blade (the tools fold it into the blade, as scaralab does); the carriage carries what the Z drive lifts besides
  the links and the payload: ``z_axis.moving_mass`` − Σ link masses, plus the Z forcer mass (``drives.z.motor.
  rotor_inertia``, which scaralab adds to the Z axis's mass and weight).
- Inertias: the centroidal inertia about the vertical axis of each link plus the rotor inertia of the motor that
  turns it (a direct-drive rotor is fixed to its link and turns with it: scaralab adds it to the link, so the export
  does too; not as a joint "armature", which would add it to the diagonal of M only). The out-of-plane moments
  are not part of the model and never enter the dynamics (every joint axis is vertical and the carriage does not
  rotate); the files give each link those of a thin plate in the horizontal plane (I_xx = I_yy = I_zz / 2), which
  meets the triangle inequality MuJoCo requires, and the carriage those of a 0.1 m cube of its mass.
- Limits: position, velocity and effort of each joint (MJCF: joint ``range`` and a motor per joint with its effort
  as ``ctrlrange``); gravity m/s² along −z in the MJCF ``option`` (URDF has no gravity: set the tool's own).
- Not exported: joint friction (scaralab's smooth Coulomb–Stribeck–viscous law has no counterpart in either
  format), the motors' electrics and the encoders — the files are the rigid-body plant only.

The tests (``tests/test_crosscheck.py``) load both files in Pinocchio and MuJoCo and compare their mass matrix,
inverse and forward dynamics and forward kinematics with scaralab's to 1e-12.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .._files import atomic_write_text
from ..errors import ConfigFileError, ParameterError
from ..model.records import JOINT_NAMES, Robot

__all__ = ["to_urdf", "to_mjcf", "save_urdf", "save_mjcf", "Body", "rigid_bodies", "EXPORT_JOINTS"]

#: joint names in tree order (base to tool), as both files name them
EXPORT_JOINTS = ("z", "shoulder", "elbow", "wrist")

#: side of the cube whose out-of-plane moments the carriage gets (it never rotates: they never matter) [m]
CARRIAGE_SIZE = 0.1


@dataclass(frozen=True)
class Body:
    """One body of the exported tree: its joint to ``parent`` at ``origin`` (x along the parent's link line) [m],
    its mass [kg] at ``com`` (x in its own frame) [m] and its principal moments (I_xx, I_yy, I_zz) [kg·m²].
    ``joint`` is "prismatic", "revolute" or "fixed"."""

    name: str
    parent: str
    joint_name: str
    joint: str
    origin: float
    mass: float
    com: float
    inertia: tuple[float, float, float]


def _plate(izz: float) -> tuple[float, float, float]:
    return (0.5 * izz, 0.5 * izz, izz)


def rigid_bodies(robot: Robot) -> tuple[Body, ...]:
    """The exported tree of ``robot`` (see the module): carriage, upper_arm, forearm, blade, payload (if any), tool."""
    if not isinstance(robot, Robot):
        raise TypeError(f"robot must be a scaralab Robot record, not {type(robot).__name__}")
    s, e, w = robot.links.as_tuple()
    j1, j2, j3, jz = robot.rotor_inertias()
    carriage = robot.z_axis.moving_mass - (s.mass + e.mass + w.mass) + jz
    cube = carriage * CARRIAGE_SIZE**2 / 6.0
    bodies = [
        Body("carriage", "base", "z", "prismatic", 0.0, carriage, 0.0, (cube, cube, cube)),
        Body("upper_arm", "carriage", "shoulder", "revolute", 0.0, s.mass, s.com, _plate(s.inertia + j1)),
        Body("forearm", "upper_arm", "elbow", "revolute", s.length, e.mass, e.com, _plate(e.inertia + j2)),
        Body("blade", "forearm", "wrist", "revolute", e.length, w.mass, w.com, _plate(w.inertia + j3)),
    ]
    p = robot.payload
    if not p.is_empty:
        bodies.append(Body("payload", "blade", "payload_mount", "fixed", p.offset, p.mass, 0.0, _plate(p.inertia)))
    bodies.append(Body("tool", "blade", "tool_point", "fixed", w.length, 0.0, 0.0, (0.0, 0.0, 0.0)))
    return tuple(bodies)


def _f(x: float) -> str:
    """A float written so that it reads back to the same double."""
    return repr(float(x))


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _limit(robot: Robot, joint: str):
    return getattr(robot.limits, joint)


def to_urdf(robot: Robot) -> str:
    """``robot`` as a URDF document (a string; :func:`save_urdf` writes it to a file)."""
    bodies = rigid_bodies(robot)
    out = [
        '<?xml version="1.0"?>',
        f"<!-- {_comment(robot)} -->",
        f"<robot name={quoteattr(robot.name)}>",
        '  <link name="base"/>',
    ]
    for b in bodies:
        out.append(f'  <link name="{b.name}">')
        if b.mass > 0.0 or any(b.inertia):
            ixx, iyy, izz = b.inertia
            out += [
                "    <inertial>",
                f'      <origin xyz="{_vec(b.com, 0, 0)}" rpy="0 0 0"/>',
                f'      <mass value="{_f(b.mass)}"/>',
                f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>',
                "    </inertial>",
            ]
        out += _urdf_visual(robot, b)
        out.append("  </link>")
        out.append(f'  <joint name="{b.joint_name}" type="{b.joint}">')
        out.append(f'    <parent link="{b.parent}"/>')
        out.append(f'    <child link="{b.name}"/>')
        out.append(f'    <origin xyz="{_vec(b.origin, 0, 0)}" rpy="0 0 0"/>')
        if b.joint != "fixed":
            lim = _limit(robot, b.joint_name)
            lo, hi = lim.position
            out.append('    <axis xyz="0 0 1"/>')
            bounds = f'lower="{_f(lo)}" upper="{_f(hi)}"'
            out.append(f'    <limit {bounds} effort="{_f(lim.effort)}" velocity="{_f(lim.velocity)}"/>')
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


def _link_length(robot: Robot, body: str) -> float | None:
    """The length of the link a body is (None: not a link)."""
    link = {"upper_arm": robot.links.shoulder, "forearm": robot.links.elbow, "blade": robot.links.wrist}.get(body)
    return None if link is None else link.length


def _urdf_visual(robot: Robot, b: Body) -> list[str]:
    """A plain box along each link (visual only: no collision geometry, no effect on the dynamics)."""
    r = _link_length(robot, b.name)
    if r is None:
        return []
    return [
        "    <visual>",
        f'      <origin xyz="{_vec(r / 2, 0, 0)}" rpy="0 0 0"/>',
        f'      <geometry><box size="{_vec(r, 0.04, 0.02)}"/></geometry>',
        "    </visual>",
    ]


def to_mjcf(robot: Robot, *, timestep: float = 6.25e-5) -> str:
    """``robot`` as an MJCF (MuJoCo) model (a string; :func:`save_mjcf` writes it to a file).

    ``timestep`` [s]: the model's integration step (default: scaralab's base tick, a 4 kHz servo with a 4× current
    loop); the integrator is RK4, contacts are off, and each joint has a motor (gear 1, ``ctrlrange`` its effort).

    MuJoCo refuses a moving body without mass or inertia: a carriage of zero mass (``z_axis.moving_mass`` equal to
    the links' masses, no forcer) or a link with zero centroidal and rotor inertia raises :class:`ParameterError`.
    """
    if not (isinstance(timestep, (int, float)) and math.isfinite(timestep) and timestep > 0):
        raise ParameterError([("timestep", f"= {timestep!r} s: must be a finite number > 0")])
    bodies = rigid_bodies(robot)
    problems = []
    for b in bodies:
        if b.joint == "fixed":
            continue
        if b.mass <= 0.0:
            problems.append(
                (
                    "z_axis.moving_mass",
                    f"leaves the carriage {b.mass!r} kg: MuJoCo needs a positive mass for every moving body "
                    "(the Z axis's moving mass must exceed the links' masses, or the Z motor have a forcer mass)",
                )
            )
        elif b.inertia[2] <= 0.0:
            problems.append(
                (
                    f"links.{b.joint_name}.inertia",
                    "= 0 kg·m² with no rotor inertia: MuJoCo needs a positive inertia for every moving body",
                )
            )
    if problems:
        raise ParameterError(problems)
    g = robot.gravity
    lines = [
        f"<!-- {_comment(robot)} -->",
        f"<mujoco model={quoteattr(robot.name)}>",
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{_f(timestep)}" gravity="{_vec(0, 0, -g)}" integrator="RK4">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <default>",
        '    <geom contype="0" conaffinity="0" rgba="0.6 0.65 0.7 1"/>',
        "  </default>",
        "  <worldbody>",
    ]
    children: dict[str, list[Body]] = {}
    for b in bodies:
        children.setdefault(b.parent, []).append(b)

    def emit(b: Body, depth: int) -> None:
        pad = "  " * depth
        if b.name == "tool":
            lines.append(f'{pad}<site name="tool" pos="{_vec(b.origin, 0, 0)}" size="0.005"/>')
            return
        lines.append(f'{pad}<body name="{b.name}" pos="{_vec(b.origin, 0, 0)}">')
        if b.joint != "fixed":
            lo, hi = _limit(robot, b.joint_name).position
            kind = "slide" if b.joint == "prismatic" else "hinge"
            lines.append(f'{pad}  <joint name="{b.joint_name}" type="{kind}" axis="0 0 1" range="{_vec(lo, hi)}"/>')
        lines.append(
            f'{pad}  <inertial pos="{_vec(b.com, 0, 0)}" mass="{_f(b.mass)}" diaginertia="{_vec(*b.inertia)}"/>'
        )
        length = _link_length(robot, b.name)
        if length is not None:
            lines.append(f'{pad}  <geom type="capsule" fromto="0 0 0 {_f(length)} 0 0" size="0.02"/>')
        for c in children.get(b.name, []):
            emit(c, depth + 1)
        lines.append(f"{pad}</body>")

    for b in children["base"]:
        emit(b, 2)
    lines.append("  </worldbody>")
    lines.append("  <actuator>")
    for name in EXPORT_JOINTS:
        e = _limit(robot, name).effort
        lines.append(f'    <motor name="{name}" joint="{name}" gear="1" ctrlrange="{_vec(-e, e)}"/>')
    lines.append("  </actuator>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def _comment(robot: Robot) -> str:
    order = ", ".join(JOINT_NAMES)
    return (
        f"{robot.name}: exported by scaralab (rigid bodies only: no friction, motors or encoders). scaralab orders "
        f"q as ({order}); the tree orders the joints z, shoulder, elbow, wrist. Rotor inertias are in the link "
        "inertias; the payload is its own body on the blade."
    ).replace("--", "-")


def _save(path: str | os.PathLike, text: str, suffixes: tuple[str, ...], what: str) -> Path:
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise ConfigFileError(str(path), f"a {what} file must end in {' or '.join(suffixes)}")
    return atomic_write_text(path, text)


def save_urdf(robot: Robot, path: str | os.PathLike) -> Path:
    """Write :func:`to_urdf` of ``robot`` to ``path`` (.urdf or .xml), atomically."""
    return _save(path, to_urdf(robot), (".urdf", ".xml"), "URDF")


def save_mjcf(robot: Robot, path: str | os.PathLike, *, timestep: float = 6.25e-5) -> Path:
    """Write :func:`to_mjcf` of ``robot`` to ``path`` (.xml or .mjcf), atomically."""
    return _save(path, to_mjcf(robot, timestep=timestep), (".xml", ".mjcf"), "MJCF")
