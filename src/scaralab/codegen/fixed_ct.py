"""Fixed point for computed torque with the PID outer loop (``control/laws/computed_torque.py``): its signals, its
constants, its two emulators and its C (``codegen/fixed_computed_torque.c``), on the arithmetic, the sensing and
the current loop every fixed-point law shares (:mod:`.fixed`).

Per axis, in fixed point (each signal in its own Q format, :mod:`.advisor`)::

    e = q_d − q_m,  ė = q̇_d − ω̂,  v = K_p e + K_d ė + K_i ∫e,  a = ā_d + v
    i* = sat(τ / K̂_t, i_max)          (∫e held while i* saturates against e, with anti-windup)

and in double — the split: an FPU's share, as a drive with a floating-point unit computes it — the nominal
inverse dynamics τ = M̂(q_m) a + ĉ(q_m, ω̂) + ĝ (trigonometric functions, products of inertia terms) on the
dequantised position, velocity estimate and acceleration command, and its division by K̂_t; τ/K̂_t enters the
fixed-point part rounded to the current command's format (``i``, whose saturation counts as an overflow). The
state-space (H∞) outer loop is refused (:func:`check_outer_loops`, naming the axis and the block).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..control.laws.base import LawCapabilityMissing
from ..control.laws.computed_torque import G_CTD, G_CTI, G_CTP
from ..control.layout import C_DT_SERVO, G_IMAX, G_KT
from ..model.dynamics import mass_matrix
from ..model.kernels import inverse_dynamics_scalars
from ..model.records import JOINT_NAMES
from ..sim.outside import ServoOutput
from .fixed import (
    COMMON_GAINS,
    I32_MAX,
    I32_MIN,
    SIGNALS,
    DoubleCascade,
    FixedCascade,
    FixedLaw,
    _against,
    current_loop_floor,
    to_fixed,
    to_real,
)

__all__ = [
    "CT_SIGNALS",
    "CT_GAINS",
    "CT_SPLIT",
    "DoubleComputedTorque",
    "FixedComputedTorque",
    "check_outer_loops",
    "COMPUTED_TORQUE_FIXED",
]

_SENSING = {s[0]: s for s in SIGNALS}
#: the signals of one axis (as :data:`~scaralab.codegen.fixed.SIGNALS`): the sensing's, the outer loop's, the
#: current command and the current loop's
CT_SIGNALS = (
    *(_SENSING[n] for n in ("q", "qd_ref", "qdd_ref", "qd_meas", "dq", "west", "accf")),
    ("e", "rad", "position error", "position"),
    ("ed", "rad/s", "velocity error qd_ref - west", "signal"),
    ("ip", "rad s", "position-error integral (state)", "signal"),
    ("v", "rad/s^2", "outer-loop output K_p e + K_d ed + K_i ip", "signal"),
    ("acc", "rad/s^2", "acceleration command accf + v (into the float inverse dynamics)", "signal"),
    ("i", "A", "current command tau/K_t from the float inverse dynamics, before its limit", "signal"),
    *(_SENSING[n] for n in ("imeas", "ierr", "ic", "u")),
)
#: the constants: the outer loop's, then the sensing's and the current loop's
CT_GAINS = (("kp", "outer loop P [1/s^2]"), ("kd", "outer loop D [1/s]"), ("ki", "outer loop I [1/s^3]"),
            *COMMON_GAINS)  # fmt: skip
CT_LIMITS = (("imax", "i", "current command limit [A]"), ("vmax", "u", "voltage limit [V]"))
CT_FIELD_FORMAT = {"qprev": "q", "west": "west", "accf": "accf", "ic": "ic", "icmd": "i", "ip": "ip"}
#: what stays in floating point
CT_SPLIT = (
    "mixed design: the nominal inverse dynamics M(q) (accf + v) + c(q, west) + g and tau / K_t in double (an FPU's "
    "share), the sensing, the PID outer loop, the current limit and the current loop in 32-bit fixed point"
)


def check_outer_loops(scenario) -> None:
    """Refuse a state-space outer loop (:class:`~scaralab.control.laws.LawCapabilityMissing`, naming the law, the
    axis and the block's order): the fixed-point export covers the PID outer loop (and a static gain block, which
    is one)."""
    for j, loop in enumerate(scenario.servo.outer.as_tuple()):
        if loop is not None and loop.order > 0:
            label = f" ({loop.label})" if getattr(loop, "label", None) else ""
            raise LawCapabilityMissing(
                "computed_torque",
                "fixed-point C export of a state-space outer loop",
                f"the outer loop of the {JOINT_NAMES[j]} is a state-space block of order {loop.order}{label}: the "
                "fixed-point export has the PID outer loop only (export this design in double or float32)",
            )


def _values(run) -> dict[str, np.ndarray]:
    g = run.gains
    return {"kp": g[:, G_CTP], "kd": g[:, G_CTD], "ki": g[:, G_CTI]}


def _count_floor(design, count: np.ndarray, run) -> dict[str, np.ndarray]:
    """Computed torque's response to one encoder count of position error and of velocity estimate: the outer loop's
    acceleration through the nominal inertia at the start pose into a current."""
    v = design.value
    c = np.asarray(count, float)
    west = v["wb"] * c
    acc = np.abs(v["kp"]) * c + np.abs(v["kd"]) * west
    i = np.abs(np.diag(mass_matrix(run.nominal, run.x[:4]))) * acc / np.abs(design.kt)
    return {"dq": c, "e": c, "ed": west, "ip": v["dt"] * c, "west": west, "v": acc, "acc": acc,
            **current_loop_floor(v, i, west)}  # fmt: skip


class DoubleComputedTorque(DoubleCascade):
    """Computed torque with the PID outer loop in double, the law's operations in the law's order (equal to its
    compiled step: tests), recording every signal (:data:`CT_SIGNALS`); the sensing and the current loop are
    :class:`~scaralab.codegen.fixed.DoubleCascade`'s."""

    def servo(self, n, q_meas, qd_meas) -> ServoOutput:
        st, g, r = self.st, self.gains, self.rec
        dt = self.cfg[C_DT_SERVO]
        qm, qr = self._sense(n, q_meas, qd_meas, False)
        qdr = self.ref[1][n]
        w = st["west"]
        e = qr - qm
        ed = qdr - w
        v = g[:, G_CTP] * e + g[:, G_CTD] * ed + g[:, G_CTI] * st["ip"]
        acc = st["accf"] + v
        tau = np.array(inverse_dynamics_scalars(self.p_nom, qm[1], qm[2], w[0], w[1], w[2], *acc), float)
        i = tau / g[:, G_KT]
        st["icmd"] = np.clip(i, -g[:, G_IMAX], g[:, G_IMAX])
        st["ip"] = np.where(_against(i, g[:, G_IMAX], e, self.aw), st["ip"], st["ip"] + e * dt)
        st["tauff"] = tau
        for name, x in (("qd_ref", qdr), ("e", e), ("ed", ed), ("v", v), ("acc", acc), ("ip", st["ip"]), ("i", i)):
            r[name].append(np.array(x, float))
        return self._out()


class FixedComputedTorque(FixedCascade):
    """Computed torque with the PID outer loop in the integer arithmetic of ``codegen/fixed_computed_torque.c``,
    operation for operation (the inverse dynamics in double: see the module); the sensing, the current loop, the
    records and the overflow counts are :class:`~scaralab.codegen.fixed.FixedCascade`'s."""

    def _law_shifts(self, f, nk) -> dict[str, np.ndarray]:
        return {
            "ed_r": f["qd_ref"] - f["ed"], "ed_w": f["west"] - f["ed"], "v_e": f["e"] + nk["kp"] - f["v"],
            "v_ed": f["ed"] + nk["kd"] - f["v"], "v_ip": f["ip"] + nk["ki"] - f["v"], "acc_a": f["accf"] - f["acc"],
            "acc_v": f["v"] - f["acc"], "ip": f["e"] + nk["dt"] - f["ip"],
        }  # fmt: skip

    def _from(self, name: str, x: np.ndarray, n: np.ndarray) -> np.ndarray:
        """A real number from the float part in ``name``'s format, its saturation counted as an overflow."""
        y = np.floor(np.ldexp(x, n) + 0.5)
        over = (y > I32_MAX) | (y < I32_MIN)
        if over.any():
            self._overflow(name, over, "servo")
        return to_fixed(x, n)

    def servo(self, n, q_meas, qd_meas) -> ServoOutput:
        d, st, sh, k = self.d, self.st, self.sh, self.d.k
        f = d.frac
        qm, qr = self._sense(n, q_meas, qd_meas, False)
        qdr = to_fixed(self.ref[1][n], f["qd_ref"])
        e = self._sat("e", sh["qe"](qr - qm), "servo")
        ed = self._sat("ed", sh["ed_r"](qdr) - sh["ed_w"](st["west"]), "servo")
        v = self._sat("v", sh["v_e"](e * k["kp"]) + sh["v_ed"](ed * k["kd"]) + sh["v_ip"](st["ip"] * k["ki"]),
                      "servo")  # fmt: skip
        acc = self._sat("acc", sh["acc_a"](st["accf"]) + sh["acc_v"](v), "servo")
        qd, wd, ad = to_real(qm, f["q"]), to_real(st["west"], f["west"]), to_real(acc, f["acc"])
        tau = np.array(inverse_dynamics_scalars(self.p_nom, qd[1], qd[2], wd[0], wd[1], wd[2], *ad), float)
        i = self._from("i", tau / d.kt, f["i"])
        il = d.limit["imax"]
        st["icmd"] = np.minimum(np.maximum(i, -il), il)
        grow = ~_against(i, il, e, self.aw)
        st["ip"] = np.where(grow, self._sat("ip", st["ip"] + sh["ip"](e * k["dt"]), "servo", grow), st["ip"])
        for name, x in (("qd_ref", qdr), ("e", e), ("ed", ed), ("v", v), ("acc", acc), ("ip", st["ip"]), ("i", i)):
            self._rec(name, x)
        return self._out(tau)


COMPUTED_TORQUE_FIXED = FixedLaw(
    name="computed_torque",
    signals=CT_SIGNALS,
    gains=CT_GAINS,
    limits=CT_LIMITS,
    field_format=CT_FIELD_FORMAT,
    c_file=Path(__file__).with_name("fixed_computed_torque.c"),
    split=lambda design: CT_SPLIT,
    values=_values,
    double=DoubleComputedTorque,
    fixed=FixedComputedTorque,
    count_floor=_count_floor,
)
