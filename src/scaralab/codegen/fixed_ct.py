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
from ..model.dynamics import mass_matrix
from ..model.kernels import inverse_dynamics_scalars
from ..model.records import JOINT_NAMES
from ..sim.outside import ServoOutput
from .fixed import (
    _AXES,
    COMMON_GAINS,
    SIGNALS,
    DoubleCascade,
    FixedCascade,
    FixedLaw,
    _against1,
    _clip1,
    _from1,
    _shift1,
    current_loop_floor,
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

    def _law_gains(self, gains) -> dict[str, list[float]]:
        return {"kp": gains[:, G_CTP].tolist(), "kd": gains[:, G_CTD].tolist(), "ki": gains[:, G_CTI].tolist()}

    def servo(self, n, q_meas, qd_meas) -> ServoOutput:
        st, g, r, dt, aw = self.st, self.g, self.rec, self.dt, self.aw
        qm, qr = self._sense(n, q_meas, qd_meas, False)
        qdr = self.ref[1][n]
        w, ip, icmd = st["west"], st["ip"], st["icmd"]
        e = [qr[j] - qm[j] for j in _AXES]
        ed = [qdr[j] - w[j] for j in _AXES]
        v = [g["kp"][j] * e[j] + g["kd"][j] * ed[j] + g["ki"][j] * ip[j] for j in _AXES]
        acc = [st["accf"][j] + v[j] for j in _AXES]
        tau = list(inverse_dynamics_scalars(self.p_nom, qm[1], qm[2], w[0], w[1], w[2], *acc))
        for j in _AXES:
            i = tau[j] / g["kt"][j]
            il = g["imax"][j]
            icmd[j] = _clip1(i, il)
            if not _against1(i, il, e[j], aw):
                ip[j] = ip[j] + e[j] * dt
            for name, x in (("qd_ref", qdr[j]), ("e", e[j]), ("ed", ed[j]), ("v", v[j]), ("acc", acc[j]),
                            ("ip", ip[j]), ("i", i)):  # fmt: skip
                r[name].append(x)
        st["tauff"] = tau
        return self._out()


class FixedComputedTorque(FixedCascade):
    """Computed torque with the PID outer loop in the integer arithmetic of ``codegen/fixed_computed_torque.c``,
    operation for operation (the inverse dynamics in double: see the module); the sensing, the current loop, the
    records and the overflow counts are :class:`~scaralab.codegen.fixed.FixedCascade`'s."""

    def _law_gains(self, gains) -> dict[str, list[float]]:
        return {}

    def _law_shifts(self, f, nk) -> dict[str, np.ndarray]:
        return {
            "ed_r": f["qd_ref"] - f["ed"], "ed_w": f["west"] - f["ed"], "v_e": f["e"] + nk["kp"] - f["v"],
            "v_ed": f["ed"] + nk["kd"] - f["v"], "v_ip": f["ip"] + nk["ki"] - f["v"], "acc_a": f["accf"] - f["acc"],
            "acc_v": f["v"] - f["acc"], "ip": f["e"] + nk["dt"] - f["ip"],
        }  # fmt: skip

    def servo(self, n, q_meas, qd_meas) -> ServoOutput:
        st, sh, k, sc, un, r, aw, sat = self.st, self.sh, self.k, self.scale, self.unscale, self.rec, self.aw, self._sat
        qm, qr = self._sense(n, q_meas, qd_meas, False)
        qdl = self.ref[1][n]
        west, accf, ip, icmd = st["west"], st["accf"], st["ip"], st["icmd"]
        e, acc_d = [0, 0, 0, 0], [0.0, 0.0, 0.0, 0.0]
        for j in _AXES:
            qdr = _from1(qdl[j], sc["qd_ref"][j])
            e[j] = sat("e", j, _shift1(qr[j] - qm[j], sh["qe"][j]), "servo")
            ed = sat("ed", j, _shift1(qdr, sh["ed_r"][j]) - _shift1(west[j], sh["ed_w"][j]), "servo")
            v = sat("v", j, _shift1(e[j] * k["kp"][j], sh["v_e"][j]) + _shift1(ed * k["kd"][j], sh["v_ed"][j])
                    + _shift1(ip[j] * k["ki"][j], sh["v_ip"][j]), "servo")  # fmt: skip
            acc = sat("acc", j, _shift1(accf[j], sh["acc_a"][j]) + _shift1(v, sh["acc_v"][j]), "servo")
            acc_d[j] = acc * un["acc"][j]
            for name, x in (("qd_ref", qdr), ("e", e[j]), ("ed", ed), ("v", v), ("acc", acc)):
                r[name].append(x)
        wd = [west[j] * un["west"][j] for j in range(3)]
        tau = list(inverse_dynamics_scalars(self.p_nom, qm[1] * un["q"][1], qm[2] * un["q"][2], *wd, *acc_d))
        ilim = self.lim["imax"]
        for j in _AXES:
            x = tau[j] / self.kt[j]
            i = _from1(x, sc["i"][j])
            y = x * sc["i"][j] + 0.5
            if y >= 2147483648.0 or y < -2147483648.0:  # the float part's current beyond the format: saturated
                self._overflow("i", j, "servo")
            il = ilim[j]
            icmd[j] = _clip1(i, il)
            if not _against1(i, il, e[j], aw) and abs(e[j]) > self.db["e"][j]:
                ip[j] = sat("ip", j, ip[j] + _shift1(e[j] * k["dt"][j], sh["ip"][j]), "servo")
            r["ip"].append(ip[j])
            r["i"].append(i)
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
