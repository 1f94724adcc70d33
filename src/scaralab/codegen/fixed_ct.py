"""Fixed point for computed torque with the PID or a state-space outer loop (``control/laws/computed_torque.py``):
its signals, its constants, its two emulators and its C (``codegen/fixed_computed_torque.c``), on the arithmetic,
the sensing and the current loop every fixed-point law shares (:mod:`.fixed`).

Per axis, in fixed point (each signal in its own Q format, :mod:`.advisor`)::

    e = q_d − q_m,  ė = q̇_d − ω̂,  v = K_p e + K_d ė + K_i ∫e,  a = ā_d + v
    i* = sat(τ / K̂_t, i_max)          (∫e held while i* saturates against e, with anti-windup)

and in double — the split: an FPU's share, as a drive with a floating-point unit computes it — the nominal
inverse dynamics τ = M̂(q_m) a + ĉ(q_m, ω̂) + ĝ (trigonometric functions, products of inertia terms) on the
dequantised position, velocity estimate and acceleration command, and its division by K̂_t; τ/K̂_t enters the
fixed-point part rounded to the current command's format (``i``, whose saturation counts as an overflow).

A state-space (H∞) outer loop ``v = C x + D (e, ė)``, ``x ← A x + B (e, ė)`` replaces the PID on its axis, in
fixed point (:mod:`.fixed_ss`: each state x_i in its own format, the signal ``x<i>``; rows summed in chunks without
128-bit integers; its quantised poles checked, refused naming the law, the axis and the block); it advances exactly
when the law's does (the current not saturated against the error).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..control.laws.base import LawCapabilityMissing
from ..control.laws.computed_torque import (
    G_CTD,
    G_CTI,
    G_CTP,
    G_OUTER_N,
    G_SS_A,
    G_SS_B,
    G_SS_C,
    G_SS_D,
    OUTER_MAX_ORDER,
    S_OUTER,
)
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
    to_fixed,
)
from .fixed_ss import FixedBlock

__all__ = [
    "CT_SIGNALS",
    "CT_GAINS",
    "CT_SPLIT",
    "DoubleComputedTorque",
    "FixedComputedTorque",
    "check_outer_loops",
    "CT_BLOCK_STATES",
    "block_matrices",
    "outer_blocks",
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
    *((f"x{i}", "-", f"state {i} of the state-space outer loop (the design's units)", "signal")
      for i in range(OUTER_MAX_ORDER)),
)  # fmt: skip
#: the signals that are the state-space outer loop's states
CT_BLOCK_STATES = tuple(f"x{i}" for i in range(OUTER_MAX_ORDER))
#: the constants: the outer loop's, then the sensing's and the current loop's
CT_GAINS = (("kp", "outer loop P [1/s^2]"), ("kd", "outer loop D [1/s]"), ("ki", "outer loop I [1/s^3]"),
            *COMMON_GAINS)  # fmt: skip
CT_LIMITS = (("imax", "i", "current command limit [A]"), ("vmax", "u", "voltage limit [V]"))
CT_FIELD_FORMAT = {"qprev": "q", "west": "west", "accf": "accf", "ic": "ic", "icmd": "i", "ip": "ip"}
#: what stays in floating point
CT_SPLIT = (
    "mixed design: the nominal inverse dynamics M(q) (accf + v) + c(q, west) + g and tau / K_t in double (an FPU's "
    "share), the sensing, the PID or state-space outer loop, the current limit and the current loop in 32-bit fixed "
    "point"
)


def check_outer_loops(scenario) -> None:
    """Refuse a state-space outer loop of an order beyond the law's OUTER_MAX_ORDER (:class:`~scaralab.control.
    laws.LawCapabilityMissing`, naming the law, the axis and the block; the law itself holds no more, so only a
    block built past the law's checks meets it). A block of any lower order is exported in fixed point; its
    quantised poles are checked where the formats are known (:func:`outer_blocks`)."""
    for j, loop in enumerate(scenario.servo.outer.as_tuple()):
        if loop is not None and loop.order > OUTER_MAX_ORDER:
            raise LawCapabilityMissing(
                "computed_torque",
                "fixed-point C export of a state-space outer loop",
                f"the outer loop of the {JOINT_NAMES[j]} is a state-space block of order {loop.order}"
                f"{_label(loop)}: the fixed-point rows hold at most {OUTER_MAX_ORDER} states",
            )


def _label(loop) -> str:
    return f" ({loop.label})" if getattr(loop, "label", None) else ""


def block_matrices(gains: np.ndarray, j: int):
    """Axis ``j``'s state-space outer loop as the law packed it: (A, B, C, D) with B and D on (e, ė), or None."""
    n = int(gains[j, G_OUTER_N])
    if n == 0:
        return None
    g = gains[j]
    a = g[G_SS_A : G_SS_A + OUTER_MAX_ORDER * OUTER_MAX_ORDER].reshape(OUTER_MAX_ORDER, OUTER_MAX_ORDER)[:n, :n]
    b = g[G_SS_B : G_SS_B + 2 * OUTER_MAX_ORDER].reshape(OUTER_MAX_ORDER, 2)[:n]
    return a.copy(), b.copy(), g[G_SS_C : G_SS_C + n].copy(), g[G_SS_D : G_SS_D + 2].copy()


def outer_blocks(run, frac) -> tuple:
    """Per axis the state-space outer loop in fixed point on the formats ``frac`` (the states' x<i>, the inputs'
    e and ed, the output's v), its poles checked (:meth:`~scaralab.codegen.fixed_ss.FixedBlock.check_poles`,
    refused naming the law, the axis and the block), or None (the PID)."""
    loops = run.scenario.servo.outer.as_tuple()
    out = []
    for j in range(4):
        abcd = block_matrices(run.gains, j)
        if abcd is None:
            out.append(None)
            continue
        n = len(abcd[0])
        where = f"computed_torque outer loop of the {JOINT_NAMES[j]}{_label(loops[j])}"
        blk = FixedBlock.quantise(
            *abcd,
            nx=[int(frac[f"x{i}"][j]) for i in range(n)],
            n_in=[int(frac["e"][j]), int(frac["ed"][j])],
            nv=int(frac["v"][j]),
            where=where,
        )
        blk.check_poles(where)
        out.append(blk)
    return tuple(out)  # fmt: skip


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
    states = {name: np.zeros(4) for name in CT_BLOCK_STATES}
    for j in range(4):  # a state-space outer loop: its output's and its states' response to the count
        abcd = block_matrices(run.gains, j)
        if abcd is not None:
            a, b, cc, d = abcd
            acc[j] = abs(d[0]) * c[j] + abs(d[1]) * west[j]
            for i, bi in enumerate(b):
                states[f"x{i}"][j] = abs(bi[0]) * c[j] + abs(bi[1]) * west[j]
    i = np.abs(np.diag(mass_matrix(run.nominal, run.x[:4]))) * acc / np.abs(design.kt)
    return {"dq": c, "e": c, "ed": west, "ip": v["dt"] * c, "west": west, "v": acc, "acc": acc, **states,
            **current_loop_floor(v, i, west)}  # fmt: skip


class DoubleComputedTorque(DoubleCascade):
    """Computed torque with the PID or state-space outer loop in double, the law's operations in the law's order
    (equal to its compiled step: tests), recording every signal (:data:`CT_SIGNALS`); the sensing and the current
    loop are :class:`~scaralab.codegen.fixed.DoubleCascade`'s."""

    def _law_gains(self, gains) -> dict[str, list[float]]:
        return {"kp": gains[:, G_CTP].tolist(), "kd": gains[:, G_CTD].tolist(), "ki": gains[:, G_CTI].tolist()}

    def reset(self, run) -> None:
        super().reset(run)
        # the state-space outer loops as the law packed them (Python floats, the law's order of operations)
        self.ss = [None if m is None else tuple(np.asarray(x).tolist() for x in m)
                   for m in (block_matrices(run.gains, j) for j in _AXES)]  # fmt: skip
        self.x = [[] if m is None else run.state[j, S_OUTER : S_OUTER + len(m[0])].tolist()
                  for j, m in enumerate(self.ss)]  # fmt: skip

    def _v(self, j, e, ed, ip) -> float:
        g, m = self.g, self.ss[j]
        if m is None:
            return g["kp"][j] * e + g["kd"][j] * ed + g["ki"][j] * ip
        _, _, c, d = m
        y = d[0] * e + d[1] * ed  # statespace_output
        for ci, xi in zip(c, self.x[j]):
            y += ci * xi
        return y

    def _advance(self, j, e, ed) -> None:
        a, b, _, _ = self.ss[j]
        x = self.x[j]
        nxt = []
        for row, bi in zip(a, b):  # statespace_advance
            acc = bi[0] * e + bi[1] * ed
            for aik, xk in zip(row, x):
                acc += aik * xk
            nxt.append(acc)
        self.x[j] = nxt

    def _record_states(self) -> None:
        r = self.rec
        for i, name in enumerate(CT_BLOCK_STATES):
            r[name].extend(x[i] if i < len(x) else 0 for x in self.x)

    def servo(self, n, q_meas, qd_meas) -> ServoOutput:
        st, g, r, dt, aw = self.st, self.g, self.rec, self.dt, self.aw
        qm, qr = self._sense(n, q_meas, qd_meas, False)
        qdr = self.ref[1][n]
        w, ip, icmd = st["west"], st["ip"], st["icmd"]
        e = [qr[j] - qm[j] for j in _AXES]
        ed = [qdr[j] - w[j] for j in _AXES]
        v = [self._v(j, e[j], ed[j], ip[j]) for j in _AXES]
        acc = [st["accf"][j] + v[j] for j in _AXES]
        tau = list(inverse_dynamics_scalars(self.p_nom, qm[1], qm[2], w[0], w[1], w[2], *acc))
        for j in _AXES:
            i = tau[j] / g["kt"][j]
            il = g["imax"][j]
            icmd[j] = _clip1(i, il)
            if not _against1(i, il, e[j], aw):
                ip[j] = ip[j] + e[j] * dt
                if self.ss[j] is not None:  # the block advances exactly when the integral does
                    self._advance(j, e[j], ed[j])
            for name, x in (("qd_ref", qdr[j]), ("e", e[j]), ("ed", ed[j]), ("v", v[j]), ("acc", acc[j]),
                            ("ip", ip[j]), ("i", i)):  # fmt: skip
                r[name].append(x)
        st["tauff"] = tau
        self._record_states()
        return self._out()


class FixedComputedTorque(FixedCascade):
    """Computed torque with the PID or state-space outer loop in the integer arithmetic of
    ``codegen/fixed_computed_torque.c``, operation for operation (the inverse dynamics in double: see the module);
    the sensing, the current loop, the records and the overflow counts are
    :class:`~scaralab.codegen.fixed.FixedCascade`'s."""

    def _law_gains(self, gains) -> dict[str, list[float]]:
        return {}

    def reset(self, run) -> None:
        super().reset(run)
        d = self.d
        self.blocks = d.blocks if d.blocks else (None,) * 4
        # the blocks' states from the law's (a settled start), each in its format
        self.x = [[] if b is None else to_fixed(run.state[j, S_OUTER : S_OUTER + b.order], b.nx).tolist()
                  for j, b in enumerate(self.blocks)]  # fmt: skip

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
        e, eds, acc_d = [0, 0, 0, 0], [0, 0, 0, 0], [0.0, 0.0, 0.0, 0.0]
        for j in _AXES:
            qdr = _from1(qdl[j], sc["qd_ref"][j])
            e[j] = sat("e", j, _shift1(qr[j] - qm[j], sh["qe"][j]), "servo")
            eds[j] = ed = sat("ed", j, _shift1(qdr, sh["ed_r"][j]) - _shift1(west[j], sh["ed_w"][j]), "servo")
            blk = self.blocks[j]
            if blk is None:
                v = sat("v", j, _shift1(e[j] * k["kp"][j], sh["v_e"][j]) + _shift1(ed * k["kd"][j], sh["v_ed"][j])
                        + _shift1(ip[j] * k["ki"][j], sh["v_ip"][j]), "servo")  # fmt: skip
            else:  # the state-space outer loop (sl_fx_ss_output)
                v, over = blk.output(self.x[j], e[j], ed)
                if over:
                    self._overflow("v", j, "servo")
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
            against = _against1(i, il, e[j], aw)
            if not against and abs(e[j]) > self.db["e"][j]:
                ip[j] = sat("ip", j, ip[j] + _shift1(e[j] * k["dt"][j], sh["ip"][j]), "servo")
            blk = self.blocks[j]
            if blk is not None and not against:  # the block advances when the law's does (sl_fx_ss_advance)
                self.x[j], over = blk.advance(self.x[j], e[j], eds[j])
                for s, o in enumerate(over):
                    if o:
                        self._overflow(CT_BLOCK_STATES[s], j, "servo")
            r["ip"].append(ip[j])
            r["i"].append(i)
        for s, name in enumerate(CT_BLOCK_STATES):
            r[name].extend(x[s] if s < len(x) else 0 for x in self.x)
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
    blocks=outer_blocks,
    block_states=CT_BLOCK_STATES,
)
