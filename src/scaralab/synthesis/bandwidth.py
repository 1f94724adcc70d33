"""Closed-loop bandwidths of the cascade and of computed torque, and computed-torque gains matched to the cascade.

Both loops are modelled on one rigid axis of inertia J (the diagonal M_jj at a design pose: the inertia an axis
sees while the others hold), with an ideal current loop and continuous time. The bandwidth is the −3 dB frequency
of the complementary sensitivity T = L/(1 + L) (reference position → position, feedback alone, no feedforward):

* cascade: L = PID(s) · [PI(s)·K_t/(J s) / (1 + PI(s)·K_t/(J s))] · 1/s, the D term with its first-order filter;
* computed torque with an exact model: L = (K_d s + K_p)/s², so T = (K_d s + K_p)/(s² + K_d s + K_p).

With ζ = 1 the computed-torque bandwidth is about 2.49·ωn, so ωn = 60 rad/s already has T's bandwidth of
149 rad/s; the Table 2 cascade's is 127–153 rad/s on the paper robot (``tests/test_synthesis.py`` pins both).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
from scipy.optimize import brentq

from ..control.servo import AxisCascadeGains, AxisPD, CascadeGains, ComputedTorqueGains
from ..model.dynamics import mass_matrix
from ..model.records import JOINT_NAMES, Robot

__all__ = ["cascade_open_loop", "cascade_bandwidth", "pd_bandwidth", "matched_pd", "matched_computed_torque"]


def _positive(name: str, value: float, unit: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} = {value!r} {unit}: must be a finite number > 0")
    return v


def cascade_open_loop(gains: AxisCascadeGains, inertia: float, torque_constant: float) -> ct.TransferFunction:
    """Open position loop L(s) of the cascade on a rigid axis (ideal current loop)."""
    j = _positive("inertia", inertia, "kg·m²")
    kt = _positive("torque_constant", torque_constant, "N·m/A")
    s = ct.tf("s")
    pid = gains.position_p + gains.position_i / s + gains.position_d * s / (gains.derivative_filter * s + 1)
    pi = gains.speed_p + gains.speed_i / s
    speed_loop = ct.feedback(pi * kt / (j * s), 1)
    return ct.minreal(pid * speed_loop / s, verbose=False)


def cascade_bandwidth(gains: AxisCascadeGains, inertia: float, torque_constant: float) -> float:
    """−3 dB bandwidth [rad/s] of the cascade's closed position loop (feedback only) on a rigid axis."""
    return float(ct.bandwidth(ct.feedback(cascade_open_loop(gains, inertia, torque_constant), 1)))


def pd_bandwidth(natural_frequency: float, damping: float = 1.0) -> float:
    """−3 dB bandwidth [rad/s] of T = (K_d s + K_p)/(s² + K_d s + K_p), K_p = ωn², K_d = 2ζωn (closed form)."""
    wn = _positive("natural_frequency", natural_frequency, "rad/s")
    z = _positive("damping", damping, "")
    # with x = (ω/ωn)²: |T|² = (1 + 4ζ²x)/((1 − x)² + 4ζ²x) = ½  ⇔  x² − 2(1 + 2ζ²)x − 1 = 0
    a = 1.0 + 2.0 * z * z
    x = a + math.sqrt(a * a + 1.0)
    return wn * math.sqrt(x)


def matched_pd(bandwidth: float, *, damping: float = 1.0) -> AxisPD:
    """The computed-torque PD whose closed loop has the −3 dB ``bandwidth`` [rad/s] at damping ``damping``."""
    bw = _positive("bandwidth", bandwidth, "rad/s")
    ratio = pd_bandwidth(1.0, damping)
    wn = brentq(lambda w: pd_bandwidth(w, damping) - bw, bw / ratio / 2, bw / ratio * 2, xtol=1e-12)
    return AxisPD(natural_frequency=wn, damping=damping)


def matched_computed_torque(
    robot: Robot, cascade: CascadeGains, q, *, damping: float = 1.0
) -> tuple[ComputedTorqueGains, dict[str, float]]:
    """Computed-torque gains matched axis by axis to the cascade's closed-loop bandwidth at pose ``q``.

    Each axis' inertia is M_jj(q) of ``robot`` (rotor included), its torque constant the robot's. Returns the gains
    and the matched bandwidths [rad/s] per axis name.
    """
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: matching needs the torque constants")
    m = mass_matrix(robot, np.asarray(q, float))
    pds, bws = {}, {}
    for j, (name, g, drive) in enumerate(zip(JOINT_NAMES, cascade.as_tuple(), robot.drives.as_tuple())):
        bws[name] = cascade_bandwidth(g, float(m[j, j]), drive.motor.torque_constant)
        pds[name] = matched_pd(bws[name], damping=damping)
    return ComputedTorqueGains(**pds), bws
