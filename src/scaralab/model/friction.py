"""LuGre friction parameters from a robot's sliding friction: the rule behind the documented defaults.

The LuGre model (``Friction.model = "lugre"``, Canudas de Wit, Olsson, Åström, Lischinsky, IEEE TAC 40(3) 1995)
needs two numbers the sliding friction curve does not give: the bristle stiffness σ0 and the micro-damping σ1.
:func:`with_lugre_friction` derives them by a stated rule, so a robot without pre-sliding measurements gets values
whose origin is on record (docs/simulation.md, "Friction models"):

* σ0 = (coulomb + stribeck) / δ: the bristles slip at the breakaway level after the pre-sliding displacement δ.
  Steel junctions show 1–5 µm of pre-sliding (Armstrong-Hélouvry, Dupont, Canudas de Wit, Automatica 30(7) 1994);
  the LuGre paper's own example has 1.5 N / 1e5 N/m = 15 µm. At the pitch radius of a direct-drive arm bearing
  (about 0.1 m) a few µm is 10–50 µrad: the default δ is 20 µrad on the rotary axes (13 counts of a 4·10⁶-count
  encoder) and 5 µm on the Z guide.
* σ1 = 2·ζ_b·√(σ0·M_jj(q)): the bristle mode of the bare axis (its spring σ0 against its inertia M_jj at the pose
  ``q``, default the extended pose, where M_jj is largest) gets the damping ratio ζ_b. The pre-sliding regime is an
  elastic deformation of the rolling contacts, whose damping is structural: a few per cent (default ζ_b = 0.05),
  not the critical or half-critical damping (σ1 = √σ0 for 1 kg in the LuGre paper) often chosen for numerical
  convenience — that choice would put hundreds of N·m·s/rad of damping at rest again, the very artefact of the
  smoothed model this one replaces.
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import mass_matrix
from .records import JOINT_NAMES, Robot

__all__ = ["with_lugre_friction", "rescaled_bristles", "PRESLIDING_DISPLACEMENT", "BRISTLE_DAMPING_RATIO"]

#: default pre-sliding displacement δ per axis: 20 µrad on the rotary axes, 5 µm on Z (see the module)
PRESLIDING_DISPLACEMENT: tuple[float, float, float, float] = (20e-6, 20e-6, 20e-6, 5e-6)
#: default damping ratio of the bare axis' bristle mode (structural damping of the rolling contacts)
BRISTLE_DAMPING_RATIO = 0.05


def with_lugre_friction(
    robot: Robot,
    *,
    presliding_displacement=PRESLIDING_DISPLACEMENT,
    damping_ratio: float = BRISTLE_DAMPING_RATIO,
    pose=(0.0, 0.0, 0.0, 0.0),
) -> Robot:
    """``robot`` with every axis' friction switched to the LuGre model, σ0 and σ1 by the module's rule.

    ``presliding_displacement``: δ per axis (4 values, rad or m; > 0); ``damping_ratio``: ζ_b (>= 0); ``pose``: the
    q at which M_jj is taken (default extended). The sliding curve (viscous, coulomb, stribeck, stribeck_velocity)
    is kept; an axis without Coulomb friction cannot have LuGre friction and is refused.
    """
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: LuGre friction needs the drives' friction data")
    delta = np.asarray(presliding_displacement, float).ravel()
    if delta.shape != (4,) or not np.all(np.isfinite(delta)) or np.any(delta <= 0.0):
        raise ValueError(f"presliding_displacement = {presliding_displacement!r}: must be 4 finite values > 0")
    if not (math.isfinite(damping_ratio) and damping_ratio >= 0.0):
        raise ValueError(f"damping_ratio = {damping_ratio!r}: must be finite and >= 0")
    m = np.diag(mass_matrix(robot, np.asarray(pose, float)))
    data = robot.to_dict()
    for j, name in enumerate(JOINT_NAMES):
        f = data["drives"][name]["friction"]
        if f.get("coulomb", 0.0) <= 0.0:
            raise ValueError(f"drives.{name}.friction.coulomb = {f.get('coulomb', 0.0)!r}: LuGre friction needs > 0")
        s0 = (f["coulomb"] + f.get("stribeck", 0.0)) / delta[j]
        f.update(model="lugre", bristle_stiffness=float(s0),
                 bristle_damping=float(2.0 * damping_ratio * math.sqrt(s0 * m[j])))  # fmt: skip
    return Robot.from_dict(data)


def rescaled_bristles(friction, breakaway: float) -> dict:
    """The LuGre bristle parameters of ``friction`` (a LuGre :class:`~scaralab.model.records.Friction`) for a new
    breakaway level F_c + F_s = ``breakaway`` by the module's rule, its pre-sliding displacement δ = (F_c + F_s)/σ0
    and its bristle damping ratio kept: σ0 = breakaway/δ, σ1 ∝ √σ0 (the same axis, so the same M_jj). A level of
    0 leaves nothing that sticks: the smoothed model (with no Coulomb friction, viscous friction alone). The fields
    to update, as a dict."""
    if breakaway <= 0.0:
        return {"model": "smoothed", "bristle_stiffness": None, "bristle_damping": None}
    s0 = breakaway * friction.bristle_stiffness / (friction.coulomb + friction.stribeck)
    s1 = friction.bristle_damping * math.sqrt(s0 / friction.bristle_stiffness)
    return {"bristle_stiffness": s0, "bristle_damping": s1}
