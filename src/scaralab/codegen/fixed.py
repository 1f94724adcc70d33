"""Fixed-point arithmetic of the exported laws: 32-bit Q formats, the integer operations the C uses, what each
fixed-point law is (:class:`FixedLaw`, :func:`fixed_law`: the cascade here, computed torque in :mod:`.fixed_ct`),
and two emulators of the cascade (``independent``, ``decoupled_feedforward``) as simulator controllers — one in
double that records every internal signal, one in the integer arithmetic of the fixed-point C, operation for
operation. The sensing and the current loop of both emulators are every fixed-point law's.

A signal in format Q(m).n (``m = 31 − n`` integer bits besides the sign) is the int32 ``round(x · 2ⁿ)``: its range
is ±2^m, its resolution (LSB) 2⁻ⁿ; ``n`` may exceed 31 (a small signal, such as an integral of the position error,
in a word of fine resolution). Every signal and gain of an axis has its own ``n``. The operations, the same here
(on NumPy arrays: :func:`shift`, :func:`to_fixed`; on the emulators' Python ints: ``_shift1``, ``_from1``, checked
against them and against exact integer arithmetic) and in ``codegen/fixed_ops.c``:

- a product ``k · x`` to format ``n_t``: the int64 product shifted right by ``n_k + n_x − n_t`` with rounding half
  up (add 2^(s−1), arithmetic shift), or left by the difference with saturation (:func:`shift`);
- a sum: the terms, each aligned to the result's format, added in int64, then saturated to int32 once (a
  saturation is an *overflow*, counted per signal by the emulator);
- a real number in (an input, the float part's result): ``floor(x · 2ⁿ + 0.5)``, saturated; out: ``v · 2⁻ⁿ``.

The cascade is the law's (``control/laws/cascade.py``) with two rearrangements that a drive makes: the D filter as
``df ← α df + β (e − e⁻)`` (α = T_f/(T_f+T), β = K_d/(T_f+T)) and the velocity estimate as ``ŵ ← (1−α_v) ŵ +
(α_v/T) Δq``. The inverse-dynamics feedforward of ``decoupled_feedforward`` stays in double (the split of a motion
controller computing the feedforward torque in floating point and a drive running the cascade in fixed point): its
torque τ_ff is computed in double from the reference and the (dequantised) filtered acceleration and enters the
fixed-point cascade as the current τ_ff/K_t, rounded to the feedforward current's format.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.laws.base import LawCapabilityMissing
from ..control.laws.cascade import G_AFF, G_DEC, G_KPD, G_KPI, G_KPP, G_KVI, G_KVP, G_TF, G_VFF
from ..control.layout import (
    C_ACC_ALPHA,
    C_ANTI_WINDUP,
    C_DT_CURRENT,
    C_DT_SERVO,
    C_IDEAL_CURRENT,
    C_VEL_ALPHA,
    C_VEL_MEASURED,
    G_EMFF,
    G_IMAX,
    G_KCI,
    G_KCP,
    G_KE,
    G_KT,
    G_VMAX,
    G_WMAX,
)
from ..model.kernels import inverse_dynamics_scalars
from ..sim.engine import PL_QUANT
from ..sim.outside import ServoOutput
from .errors import ExportError

__all__ = [
    "FIXED_LAWS",
    "SIGNALS",
    "GAINS",
    "FIELD_FORMAT",
    "Design",
    "DoubleCascade",
    "FixedCascade",
    "Pair",
    "shift",
    "to_fixed",
    "to_real",
    "check_law",
    "fixed_law",
    "FixedLaw",
    "CASCADE_FIXED",
    "COMMON_GAINS",
    "I32_MIN",
    "I32_MAX",
    "MAX_FRAC",
]

I32_MIN, I32_MAX = -(2**31), 2**31 - 1
#: |a term| is clipped to 2⁶⁰ before a sum of at most four (far beyond int32, so the sum still saturates; no
#: int64 overflow)
BIG = 2**60
#: the finest format offered: Q(−29).60
MAX_FRAC = 60

#: the laws with a fixed-point export (computed torque with its PID or state-space outer loop: :mod:`.fixed_ct`)
FIXED_LAWS = ("independent", "decoupled_feedforward", "computed_torque")

#: the signals of one axis: name, unit (rotary axes; the Z axis' in m), what it is, and whether its resolution is
#: measured against the encoder count ("position") or against its own peak
SIGNALS = (
    ("q", "rad", "absolute position: encoder reading and reference (input)", "position"),
    ("qd_ref", "rad/s", "reference velocity (input)", "signal"),
    ("qdd_ref", "rad/s^2", "reference acceleration (input)", "signal"),
    ("qd_meas", "rad/s", "measured velocity (input; only with a velocity sensor)", "signal"),
    ("dq", "rad", "encoder difference per servo sample", "position"),
    ("west", "rad/s", "velocity estimate (state)", "signal"),
    ("accf", "rad/s^2", "low-passed reference acceleration (state)", "signal"),
    ("e", "rad", "position error", "position"),
    ("de", "rad", "position-error difference (the D term's input)", "position"),
    ("df", "rad/s", "filtered derivative term (state)", "signal"),
    ("ip", "rad s", "position-loop integral (state)", "signal"),
    ("w", "rad/s", "speed command before its limit", "signal"),
    ("ev", "rad/s", "speed error", "signal"),
    ("iff", "A", "feedforward current (tau_ff/K_t from the float feedforward, plus k_aff accf)", "signal"),
    ("iv", "rad", "speed-loop integral (state)", "signal"),
    ("i", "A", "current command before its limit", "signal"),
    ("imeas", "A", "measured current (input of the current loop)", "signal"),
    ("ierr", "A", "current error", "signal"),
    ("ic", "A s", "current-loop integral (state)", "signal"),
    ("u", "V", "voltage command before its limit", "signal"),
)
SIGNAL_NAMES = tuple(s[0] for s in SIGNALS)
_CURRENT_LOOP = ("imeas", "ierr", "ic", "u")

#: the constants every fixed-point law has: the sensing's and the current loop's
COMMON_GAINS = (
    ("dt", "servo period [s]"),
    ("wa", "velocity estimate: 1 - alpha_v [-]"),
    ("wb", "velocity estimate: alpha_v / T [1/s]"),
    ("aa0", "acceleration filter: 1 - alpha_a [-]"),
    ("aa", "acceleration filter: alpha_a [-]"),
    ("kcp", "current P [V/A]"),
    ("kci", "current I [V/(A s)]"),
    ("dtc", "current-loop period [s]"),
    ("kemf", "back-EMF feedforward emff K_e [V s/rad]"),
)
#: the cascade's fixed-point constants: name and meaning (then :data:`COMMON_GAINS`)
GAINS = (
    ("kpp", "position P [1/s]"),
    ("kpi", "position I [1/s^2]"),
    ("al", "D filter pole T_f/(T_f + T) [-]"),
    ("be", "D gain K_d/(T_f + T) [1/s]"),
    ("vff", "velocity feedforward fraction [-]"),
    ("kvp", "speed P [A s/rad]"),
    ("kvi", "speed I [A/rad]"),
    ("aff", "acceleration feedforward [A s^2/rad]"),
    *COMMON_GAINS,
)
#: the limits: name, the signal in whose format it is held, meaning
LIMITS = (("wmax", "w", "speed command limit [rad/s]"), ("imax", "i", "current command limit [A]"),
          ("vmax", "u", "voltage limit [V]"))  # fmt: skip

#: the law's state slots and the signal format each is held in (init: 0/1; tauff: double, the float feedforward)
FIELD_FORMAT = {"qprev": "q", "west": "west", "accf": "accf", "ic": "ic", "icmd": "i", "ip": "ip", "eprev": "e",
                "df": "df", "iv": "iv"}  # fmt: skip


@dataclass(frozen=True)
class FixedLaw:
    """What the fixed-point export knows of one law (:func:`fixed_law`): its signals (:data:`SIGNALS`' rows), its
    constants (name, meaning) and limits (name, signal, meaning), the format of each state slot, its C file, the
    floating-point part of the design (``split``, None: fixed point throughout), the law's own constants from a
    prepared run (``values``), its two emulators (``double``: records every signal; ``fixed``: the integer
    arithmetic on a :class:`Design`) and the loops' response to one encoder count (``count_floor``)."""

    name: str
    signals: tuple
    gains: tuple
    limits: tuple
    field_format: dict
    c_file: Path
    split: Callable
    values: Callable
    double: Callable
    fixed: Callable
    count_floor: Callable
    #: the law's state-space blocks of a prepared run on a design's formats (per axis a
    #: :class:`~scaralab.codegen.fixed_ss.FixedBlock` or None), and the signals that are their states (``x0``, …)
    blocks: Callable | None = None
    block_states: tuple = ()

    @property
    def signal_names(self) -> tuple[str, ...]:
        return tuple(s[0] for s in self.signals)

    def unit(self, name: str) -> str:
        return next(s[1] for s in self.signals if s[0] == name)

    def meaning(self, name: str) -> str:
        return next(s[2] for s in self.signals if s[0] == name)


def fixed_law(name: str) -> FixedLaw:
    """The fixed-point export of law ``name`` (one of :data:`FIXED_LAWS`)."""
    if name == "computed_torque":
        from .fixed_ct import COMPUTED_TORQUE_FIXED

        return COMPUTED_TORQUE_FIXED
    return CASCADE_FIXED


def check_law(scenario) -> FixedLaw:
    """Refuse a law without a fixed-point export (:class:`LawCapabilityMissing`, naming it; the disturbance
    observer among them, naming its Q-filter) and a speed loop with a gain schedule (its scale M̂_jj(q)/J_s is not
    part of the fixed-point cascade); computed torque's state-space outer loops are checked when a design's formats
    are known (the order and the quantised poles: :func:`~scaralab.codegen.fixed_ct.check_outer_loops`,
    :class:`~scaralab.codegen.fixed_ss.FixedBlock`). The law's :class:`FixedLaw`."""
    law = scenario.servo.control_law
    if law.name not in FIXED_LAWS:
        what = f"the fixed-point export covers {', '.join(FIXED_LAWS)}"
        if law.name == "dob":
            what = ("its disturbance observer (the Q-filter sections and the nominal-inertia inversion) has no "
                    f"fixed-point arithmetic; {what} (export the observer in double or float32)")  # fmt: skip
        raise LawCapabilityMissing(law.name, "fixed-point C export", what)
    spec = fixed_law(law.name)
    if spec is CASCADE_FIXED:
        for j, cg in enumerate(scenario.servo.cascade.as_tuple()):
            if cg.speed_schedule_inertia is not None:
                raise ExportError(
                    f"servo.cascade axis {j} speed_schedule_inertia = {cg.speed_schedule_inertia!r}: the fixed-point "
                    "export has no speed-loop gain schedule (export in double or float32)"
                )
    else:
        from .fixed_ct import check_outer_loops

        check_outer_loops(scenario)
    return spec


# ------------------------------------------------------------------------------------------------ the integer ops


def shift(v: np.ndarray, s: np.ndarray) -> np.ndarray:
    """int64 ``v`` (per axis) moved by ``s`` fraction bits: s > 0 right with rounding half up (s > 62: 0), s < 0
    left (by at most 62), the result clipped to ±2⁶⁰ (``sl_fx_shift`` in C): an operand aligned to a finer format
    may exceed int32 (the difference of two large speeds in the speed error's format); the sum saturates once."""
    return Shifter(s)(np.asarray(v, np.int64))


class Shifter:
    """:func:`shift` by a fixed ``s`` per axis (the formats fix every operation's shift), its masks precomputed."""

    def __init__(self, s):
        s = np.asarray(s, np.int64)
        self.s = s
        right = (s >= 0) & (s <= 62)
        self.sr = np.where(right, s, 0)
        self.add = np.where(s > 0, np.int64(1) << np.where(right & (s > 0), s - 1, 0), 0)
        self.left = s < 0
        self.has_left = bool(self.left.any())
        self.m = np.minimum(np.where(self.left, -s, 0), 62)
        self.hi = np.int64(BIG) >> self.m
        self.zero = s > 62
        self.has_zero = bool(self.zero.any())

    def __call__(self, v: np.ndarray) -> np.ndarray:
        r = (v + self.add) >> self.sr
        if self.has_left:
            lv = np.where(v > self.hi, _BIG, np.where(v < -self.hi, _NBIG, v << self.m))
            r = np.where(self.left, lv, r)
        if self.has_zero:
            r = np.where(self.zero, 0, r)
        return np.minimum(np.maximum(r, _NBIG), _BIG)


_BIG, _NBIG = np.int64(BIG), np.int64(-BIG)
_MAX, _MIN = np.int64(I32_MAX), np.int64(I32_MIN)


def to_fixed(x: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Real ``x`` in the format of ``n`` fraction bits: floor(x · 2ⁿ + 0.5), saturated to int32; NaN → 0
    (``sl_fx_from`` in C)."""
    y = np.floor(np.ldexp(np.asarray(x, float), np.asarray(n, np.int64)) + 0.5)
    y = np.where(np.isnan(y), 0.0, np.minimum(np.maximum(y, float(I32_MIN)), float(I32_MAX)))
    return y.astype(np.int64)


def to_real(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """int ``v`` of ``n`` fraction bits as a real number (exact in double)."""
    return np.ldexp(np.asarray(v, float), -np.asarray(n, np.int64))


def gain_format(value: float) -> tuple[int, int]:
    """A constant as (int32, fraction bits): the finest format (n ≤ 62) that holds it; zero is (0, 31)."""
    v = float(value)
    if v == 0.0:
        return 0, 31
    if not math.isfinite(v):
        raise ExportError(f"constant {v!r}: not finite: no fixed-point format holds it")
    n = min(62, 30 - math.floor(math.log2(abs(v))))
    while abs(math.floor(v * 2.0**n + 0.5)) > I32_MAX:
        n -= 1
    if n < -31:
        raise ExportError(f"constant {v!r}: beyond 2^62, no 32-bit format holds it")
    return int(math.floor(v * 2.0**n + 0.5)), n


# ------------------------------------------------------------------------------------------------ the design


def common_values(run) -> dict[str, np.ndarray]:
    """The constants of :data:`COMMON_GAINS` from a prepared run, per axis."""
    cfg, g = run.cfg, run.gains
    dt, dtc = cfg[C_DT_SERVO], cfg[C_DT_CURRENT]
    av, aa = cfg[C_VEL_ALPHA], cfg[C_ACC_ALPHA]
    ones = np.ones(4)
    return {
        "dt": dt * ones,
        "wa": (1.0 - av) * ones,
        "wb": (av / dt) * ones,
        "aa0": (1.0 - aa) * ones,
        "aa": aa * ones,
        "kcp": g[:, G_KCP],
        "kci": g[:, G_KCI],
        "dtc": dtc * ones,
        "kemf": g[:, G_EMFF] * g[:, G_KE],
    }


def _cascade_values(run) -> dict[str, np.ndarray]:
    g, dt = run.gains, run.cfg[C_DT_SERVO]
    return {
        "kpp": g[:, G_KPP],
        "kpi": g[:, G_KPI],
        "al": g[:, G_TF] / (g[:, G_TF] + dt),
        "be": g[:, G_KPD] / (g[:, G_TF] + dt),
        "vff": g[:, G_VFF],
        "kvp": g[:, G_KVP],
        "kvi": g[:, G_KVI],
        "aff": g[:, G_AFF],
    }


#: the integrators whose input may have a dead band: the input signal of each (the position error, the speed error)
DEADBAND_INPUTS = ("e", "ev")


def deadbands(spec: FixedLaw, frac, value, count, on: bool) -> dict[str, np.ndarray]:
    """The integrators' input dead bands of a design, per input signal (:data:`DEADBAND_INPUTS` the law has) the
    threshold per axis in that signal's format: the position integral stops while |e| is at most one encoder count,
    the speed integral while |ev| is at most the velocity estimate's step for one count (count · α_v/T); −1 (none)
    everywhere unless ``on``. A remedy for the standstill hunting by encoder counts (docs/codegen.md, "Fixed
    point"), and a change of the law: the double law integrates every error."""
    c = np.asarray(count, float)
    step = {"e": c, "ev": c * value["wb"]}
    out = {}
    for name in DEADBAND_INPUTS:
        if name in spec.signal_names:
            out[name] = to_fixed(step[name], frac[name]) if on else np.full(4, -1, np.int64)
    return out


@dataclass(frozen=True)
class Design:
    """The fixed-point design of a prepared run: per signal the fraction bits per axis (``frac``), per constant
    its int32 values and fraction bits (``k``, ``nk``) and real values (``value``), the limits in their signals'
    formats, the double constants of the float part (``kt``), the configuration flags (``decouple``: the float
    inverse dynamics runs: the feedforward of ``decoupled_feedforward``, computed torque's model) and the law's
    :class:`FixedLaw` (``spec``)."""

    frac: dict[str, np.ndarray]
    k: dict[str, np.ndarray]
    nk: dict[str, np.ndarray]
    value: dict[str, np.ndarray]
    limit: dict[str, np.ndarray]
    limit_value: dict[str, np.ndarray]
    kt: np.ndarray
    measured: bool
    ideal_current: bool
    anti_windup: bool
    decouple: bool
    spec: FixedLaw = None  # type: ignore[assignment]  # set by Design.of
    #: the integrators' input dead bands (:func:`deadbands`), per integrator input signal its threshold per axis in
    #: the signal's format (−1: none; the default, the law's own integrators)
    deadband: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    #: the law's state-space blocks per axis (:class:`~scaralab.codegen.fixed_ss.FixedBlock`, None: none), their
    #: poles checked (computed torque's state-space outer loop; empty for the other laws)
    blocks: tuple = ()

    @property
    def has_deadband(self) -> bool:
        return any(np.any(v >= 0) for v in self.deadband.values())

    @classmethod
    def of(cls, run, frac: dict[str, np.ndarray], *, integrator_deadband: bool = False) -> "Design":
        cfg, g = run.cfg, run.gains
        spec = fixed_law(run.scenario.servo.control_law.name)
        values = {**spec.values(run), **common_values(run)}
        k, nk = {}, {}
        for name, vals in values.items():
            pairs = [gain_format(v) for v in vals]
            k[name] = np.array([p[0] for p in pairs], np.int64)
            nk[name] = np.array([p[1] for p in pairs], np.int64)
        frac = {name: np.asarray(frac[name], np.int64) for name in spec.signal_names}
        limit, limit_value = {}, {}
        for name, sig, _ in spec.limits:
            lv = g[:, {"wmax": G_WMAX, "imax": G_IMAX, "vmax": G_VMAX}[name]]
            limit_value[name] = np.asarray(lv, float)
            limit[name] = np.minimum(to_fixed(lv, frac[sig]), I32_MAX)
        decouple = spec is not CASCADE_FIXED or bool(g[0, G_DEC] != 0.0)
        value = {n: np.asarray(v, float) for n, v in values.items()}
        db = deadbands(spec, frac, value, run.plant[:, PL_QUANT], integrator_deadband)
        blocks = tuple(spec.blocks(run, frac)) if spec.blocks is not None else ()
        return cls(
            frac, k, nk, value, limit, limit_value,
            np.asarray(g[:, G_KT], float), bool(cfg[C_VEL_MEASURED] != 0.0), bool(cfg[C_IDEAL_CURRENT] != 0.0),
            bool(cfg[C_ANTI_WINDUP] != 0.0), decouple, spec, db, blocks,
        )  # fmt: skip

    @property
    def block_order(self) -> int:
        """The highest order of the design's state-space blocks (0: none)."""
        return max((b.order for b in self.blocks if b is not None), default=0)

    def signals(self) -> tuple[str, ...]:
        """The signals this design computes (no measured velocity without a sensor, no encoder difference with
        one, no current-loop signals with an ideal current loop, no block states beyond the blocks' highest order)."""
        out = []
        for name in self.spec.signal_names:
            if name == "qd_meas" and not self.measured or name == "dq" and self.measured:
                continue
            if name in _CURRENT_LOOP and self.ideal_current:
                continue
            if name in self.spec.block_states and self.spec.block_states.index(name) >= self.block_order:
                continue
            out.append(name)
        return tuple(out)


# ------------------------------------------------------------------------------------------------ the emulators


class _Recording:
    """What both emulators share: the prepared run's arrays and the record of every signal, per tick. The
    emulators compute per axis on Python floats and ints (a servo tick is some hundred scalar operations: on
    arrays of four, NumPy's per-call cost would be most of the advisor's time, benchmarks/bench_codegen.py)."""

    def _start(self, run) -> None:
        self.cfg, self.gains, self.p_nom = run.cfg, run.gains, run.p_nom
        self.ref = tuple(a.tolist() for a in (run.ref_q, run.ref_qd, run.ref_qdd))
        self.spec = fixed_law(run.scenario.servo.control_law.name)
        self.rec = {name: [] for name in self.spec.signal_names}
        self.out = {"current": [], "model_torque": [], "voltage": []}
        self.g = {name: run.gains[:, idx].tolist() for name, idx in _GAIN_SLOTS.items()}
        self.g.update(self._law_gains(run.gains))

    def _law_gains(self, gains) -> dict[str, list[float]]:
        return {name: gains[:, idx].tolist() for name, idx in _CASCADE_SLOTS.items()}

    def _tau(self, n, accf) -> list[float]:
        if not self.decouple:
            return [0.0, 0.0, 0.0, 0.0]
        rq, rqd, _ = self.ref
        return list(inverse_dynamics_scalars(self.p_nom, rq[n][1], rq[n][2], rqd[n][0], rqd[n][1], rqd[n][2],
                                             accf[0], accf[1], accf[2], accf[3]))  # fmt: skip

    def _real(self, name: str, v) -> np.ndarray:
        return np.array(v, float).reshape(-1, 4)

    def records(self) -> dict[str, np.ndarray]:
        """Each signal over the run (n_ticks, 4) in SI units: servo signals per servo sample, the current loop's
        per current-loop tick; and the commands ``current``, ``model_torque``, ``voltage``."""
        out = {name: self._real(name, v) for name, v in self.rec.items()}
        out.update({name: np.array(v, float).reshape(-1, 4) for name, v in self.out.items()})
        return out


#: the common layout's gains the emulators read, and the cascade's
_GAIN_SLOTS = {"kt": G_KT, "imax": G_IMAX, "vmax": G_VMAX, "wmax": G_WMAX, "kcp": G_KCP, "kci": G_KCI,
               "emff": G_EMFF, "ke": G_KE}  # fmt: skip
_CASCADE_SLOTS = {"tf": G_TF, "kpd": G_KPD, "kpp": G_KPP, "kpi": G_KPI, "vff": G_VFF, "kvp": G_KVP, "kvi": G_KVI,
                  "aff": G_AFF}  # fmt: skip
_AXES = range(4)


def _against1(u, lim, err, aw: bool) -> bool:
    """saturated_against on scalars."""
    return aw and ((u > lim and err >= 0) or (u < -lim and err <= 0))


def _clip1(x, lim):
    return lim if x > lim else (-lim if x < -lim else x)


class DoubleCascade(_Recording):
    """The cascade in double, the law's operations in the law's order (equal to its compiled step: tests), as an
    :class:`~scaralab.sim.outside.OutsideController` that records every internal signal (:data:`SIGNALS`). The
    sensing and the current loop are every fixed-point law's (:class:`~scaralab.codegen.fixed_ct.
    DoubleComputedTorque` inherits them)."""

    def reset(self, run) -> None:
        self._start(run)
        s, lay = run.state, run.scenario.servo.control_law.layout
        self.st = {name: [float(x) for x in s[:, lay.s(name)]] for name in (*self.spec.field_format, "init", "tauff")}
        cfg = self.cfg
        self.measured, self.ideal = cfg[C_VEL_MEASURED] != 0.0, cfg[C_IDEAL_CURRENT] != 0.0
        self.aw, self.decouple = bool(cfg[C_ANTI_WINDUP] != 0.0), bool(self.gains[0, G_DEC] != 0.0)
        self.dt, self.av, self.aa = float(cfg[C_DT_SERVO]), float(cfg[C_VEL_ALPHA]), float(cfg[C_ACC_ALPHA])
        self.dtc = float(cfg[C_DT_CURRENT])

    def _sense(self, n, q_meas, qd_meas, eprev: bool):
        """The sensing (blocks.sense): the velocity estimate and the filtered acceleration, with the first
        sample's start (``eprev``: the law's previous position error too). The measured position and the
        reference position of the sample (lists)."""
        st, r = self.st, self.rec
        dt, av, aa = self.dt, self.av, self.aa
        qm, qr, qddr = q_meas.tolist(), self.ref[0][n], self.ref[2][n]
        qdm = qd_meas.tolist()
        init, qprev, west, accf = st["init"], st["qprev"], st["west"], st["accf"]
        for j in _AXES:
            if init[j] == 0.0:
                qprev[j] = qm[j]
                west[j] = qdm[j] if self.measured else 0.0
                accf[j] = qddr[j]
                if eprev:
                    st["eprev"][j] = qr[j] - qm[j]
                init[j] = 1.0
            if self.measured:
                west[j] = qdm[j]
            else:
                west[j] = west[j] + av * ((qm[j] - qprev[j]) / dt - west[j])
            accf[j] = accf[j] + aa * (qddr[j] - accf[j])
        if self.measured:
            r["qd_meas"].extend(qdm)
        else:
            r["dq"].extend([qm[j] - qprev[j] for j in _AXES])
        st["qprev"] = qm
        r["q"].extend([max(abs(qm[j]), abs(qr[j])) for j in _AXES])
        r["qdd_ref"].extend(qddr)
        r["west"].extend(west)
        r["accf"].extend(accf)
        return qm, qr

    def _out(self) -> ServoOutput:
        st = self.st
        self.out["current"].extend(st["icmd"])
        self.out["model_torque"].extend(st["tauff"])
        return ServoOutput(np.array(st["icmd"]), np.array(st["west"]), np.array(st["tauff"]))

    def servo(self, n, q_meas, qd_meas) -> ServoOutput:
        st, g, r, dt, aw = self.st, self.g, self.rec, self.dt, self.aw
        qm, qr = self._sense(n, q_meas, qd_meas, True)
        qdr = self.ref[1][n]
        tau = self._tau(n, st["accf"])
        ip, df, iv, eprev = st["ip"], st["df"], st["iv"], st["eprev"]
        west, accf, icmd = st["west"], st["accf"], st["icmd"]
        for j in _AXES:
            e = qr[j] - qm[j]
            de = e - eprev[j]
            df[j] = (g["tf"][j] * df[j] + g["kpd"][j] * de) / (g["tf"][j] + dt)
            eprev[j] = e
            w = g["kpp"][j] * e + g["kpi"][j] * ip[j] + df[j] + g["vff"][j] * qdr[j]
            wl = g["wmax"][j]
            wc = _clip1(w, wl)
            if not _against1(w, wl, e, aw):
                ip[j] = ip[j] + e * dt
            ev = wc - west[j]
            iff = tau[j] / g["kt"][j] + g["aff"][j] * accf[j]
            i = g["kvp"][j] * ev + g["kvi"][j] * iv[j] + iff
            il = g["imax"][j]
            icmd[j] = _clip1(i, il)
            if not _against1(i, il, ev, aw):
                iv[j] = iv[j] + ev * dt
            for name, v in (("qd_ref", qdr[j]), ("e", e), ("de", de), ("df", df[j]), ("ip", ip[j]), ("w", w),
                            ("ev", ev), ("iff", iff), ("iv", iv[j]), ("i", i)):  # fmt: skip
                r[name].append(v)
        st["tauff"] = tau
        return self._out()

    def current(self, i_cmd, i_meas) -> np.ndarray:
        if self.ideal:
            self.out["voltage"].extend((0.0, 0.0, 0.0, 0.0))
            return np.zeros(4)
        st, g, r, aw, dtc = self.st, self.g, self.rec, self.aw, self.dtc
        ic, west = st["ic"], st["west"]
        icl, iml = i_cmd.tolist(), i_meas.tolist()
        out = [0.0, 0.0, 0.0, 0.0]
        for j in _AXES:
            err = icl[j] - iml[j]
            u = g["kcp"][j] * err + g["kci"][j] * ic[j] + g["emff"][j] * g["ke"][j] * west[j]
            vl = g["vmax"][j]
            out[j] = _clip1(u, vl)
            if not _against1(u, vl, err, aw):
                ic[j] = ic[j] + err * dtc
            r["ierr"].append(err)
            r["ic"].append(ic[j])
            r["u"].append(u)
        r["imeas"].extend(iml)
        self.out["voltage"].extend(out)
        return np.array(out)


_B = BIG


def _shift1(v: int, s: int) -> int:
    """:func:`shift` on one Python int (``sl_fx_shift``)."""
    if s > 0:
        if s > 62:
            return 0
        r = (v + (1 << (s - 1))) >> s
        return _B if r > _B else (-_B if r < -_B else r)
    if s == 0:
        return _B if v > _B else (-_B if v < -_B else v)
    m = -s if s > -62 else 62
    hi = _B >> m
    return _B if v > hi else (-_B if v < -hi else v << m)


def _from1(x: float, scale: float) -> int:
    """:func:`to_fixed` on one float, ``scale`` = 2ⁿ (``sl_fx_from``)."""
    y = x * scale + 0.5
    if y != y:
        return 0
    if y >= 2147483647.0:
        return I32_MAX
    if y < -2147483647.0:
        return I32_MIN
    return math.floor(y)


class FixedCascade(_Recording):
    """The cascade in the integer arithmetic of the fixed-point C (``codegen/fixed_cascade.c``), operation for
    operation, on Python ints (the int64 intermediates exactly, clipped as the C clips them), as an
    :class:`~scaralab.sim.outside.OutsideController` on a :class:`Design`. Records every signal (dequantised) and
    counts its overflows per axis (``overflows``, with the first tick of each in ``first``). The sensing and the
    current loop (``codegen/fixed_common.c``) are every fixed-point law's (:class:`~scaralab.codegen.fixed_ct.
    FixedComputedTorque` inherits them)."""

    def __init__(self, design: Design):
        self.d = design

    def reset(self, run) -> None:
        self._start(run)
        d = self.d
        self.measured, self.ideal, self.aw, self.decouple = d.measured, d.ideal_current, d.anti_windup, d.decouple
        s, lay = run.state, run.scenario.servo.control_law.layout
        self.st = {f: to_fixed(s[:, lay.s(f)], d.frac[sig]).tolist() for f, sig in d.spec.field_format.items()}
        self.st["init"] = [1 if x != 0.0 else 0 for x in s[:, lay.s("init")]]
        self.tauff = s[:, lay.s("tauff")].astype(float).copy()
        names = d.spec.signal_names
        self.over = {name: [0, 0, 0, 0] for name in names}
        self.first_tick = {name: [-1, -1, -1, -1] for name in names}
        self.tick = {"servo": 0, "current": 0}
        f, nk = d.frac, d.nk
        # the shifts of every operation, fixed by the formats, per axis
        sh = {
            "qe": f["q"] - f["e"], "qdq": f["q"] - f["dq"],
            "west_a": f["west"] + nk["wa"] - f["west"], "west_b": f["dq"] + nk["wb"] - f["west"],
            "accf_a": f["accf"] + nk["aa0"] - f["accf"], "accf_b": f["qdd_ref"] + nk["aa"] - f["accf"],
            "ie_i": f["i"] - f["ierr"], "ie_m": f["imeas"] - f["ierr"],
            "u_e": f["ierr"] + nk["kcp"] - f["u"], "u_ic": f["ic"] + nk["kci"] - f["u"],
            "u_w": f["west"] + nk["kemf"] - f["u"], "ic": f["ierr"] + nk["dtc"] - f["ic"],
            "qdm": f["qd_meas"] - f["west"], **self._law_shifts(f, nk),
        }  # fmt: skip
        self.sh = {name: [int(x) for x in v] for name, v in sh.items()}
        self.k = {name: [int(x) for x in v] for name, v in d.k.items()}
        self.scale = {name: [2.0 ** int(x) for x in v] for name, v in f.items()}
        self.unscale = {name: [2.0 ** -int(x) for x in v] for name, v in f.items()}
        self.lim = {name: [int(x) for x in v] for name, v in d.limit.items()}
        self.kt = d.kt.tolist()
        self.db = {name: [int(x) for x in v] for name, v in d.deadband.items()}
        # the current loop's constants per axis, in the order it reads them (it runs four times per servo tick)
        if not self.ideal:
            sh, k, sc = self.sh, self.k, self.scale
            self.cur = [(sc["i"][j], sc["imeas"][j], sh["ie_i"][j], sh["ie_m"][j], k["kcp"][j], sh["u_e"][j],
                         k["kci"][j], sh["u_ic"][j], k["kemf"][j], sh["u_w"][j], self.lim["vmax"][j], k["dtc"][j],
                         sh["ic"][j], self.unscale["u"][j]) for j in _AXES]  # fmt: skip

    @property
    def overflows(self) -> dict[str, np.ndarray]:
        """Per signal the saturations of its format per axis on the run so far."""
        return {name: np.array(v, np.int64) for name, v in self.over.items()}

    @property
    def first(self) -> dict[str, np.ndarray]:
        """Per signal and axis the tick (servo or current loop) of its first saturation (−1: none)."""
        return {name: np.array(v, np.int64) for name, v in self.first_tick.items()}

    def _law_shifts(self, f, nk) -> dict[str, np.ndarray]:
        return {
            "ede": f["e"] - f["de"], "df_a": f["df"] + nk["al"] - f["df"], "df_b": f["de"] + nk["be"] - f["df"],
            "w_e": f["e"] + nk["kpp"] - f["w"], "w_ip": f["ip"] + nk["kpi"] - f["w"], "w_df": f["df"] - f["w"],
            "w_qd": f["qd_ref"] + nk["vff"] - f["w"], "ip": f["e"] + nk["dt"] - f["ip"],
            "ev_w": f["w"] - f["ev"], "ev_west": f["west"] - f["ev"], "iff_a": f["accf"] + nk["aff"] - f["iff"],
            "i_ev": f["ev"] + nk["kvp"] - f["i"], "i_iv": f["iv"] + nk["kvi"] - f["i"], "i_iff": f["iff"] - f["i"],
            "iv": f["ev"] + nk["dt"] - f["iv"],
        }  # fmt: skip

    def _sat(self, name: str, j: int, v: int, which: str) -> int:
        if v > I32_MAX:
            self._overflow(name, j, which)
            return I32_MAX
        if v < I32_MIN:
            self._overflow(name, j, which)
            return I32_MIN
        return v

    def _overflow(self, name: str, j: int, which: str) -> None:
        self.over[name][j] += 1
        if self.first_tick[name][j] < 0:
            self.first_tick[name][j] = self.tick[which]

    def _real(self, name: str, v) -> np.ndarray:
        return np.ldexp(np.array(v, float).reshape(-1, 4), -self.d.frac[name])

    def _sense(self, n, q_meas, qd_meas, eprev: bool):
        """The sensing in fixed point (``sl_fx_sense``); the measured and reference positions in the position's
        format (lists of ints)."""
        st, sh, k, sc, r = self.st, self.sh, self.k, self.scale, self.rec
        self.tick["servo"] = n
        rq, _, rqdd = self.ref
        qml, qrl, qddl = q_meas.tolist(), rq[n], rqdd[n]
        qdl = qd_meas.tolist()
        init, qprev, west, accf = st["init"], st["qprev"], st["west"], st["accf"]
        qm, qr = [0, 0, 0, 0], [0, 0, 0, 0]
        sat = self._sat
        for j in _AXES:
            qm[j] = m = _from1(qml[j], sc["q"][j])
            qr[j] = _from1(qrl[j], sc["q"][j])
            qddr = _from1(qddl[j], sc["qdd_ref"][j])
            if init[j] == 0:
                qprev[j] = m
                west[j] = _from1(qdl[j], sc["west"][j]) if self.measured else 0
                accf[j] = _from1(qddl[j], sc["accf"][j])
                if eprev:
                    st["eprev"][j] = sat("e", j, _shift1(qr[j] - m, sh["qe"][j]), "servo")
                init[j] = 1
            if self.measured:
                qdm = _from1(qdl[j], sc["qd_meas"][j])
                west[j] = sat("west", j, _shift1(qdm, sh["qdm"][j]), "servo")
                r["qd_meas"].append(qdm)
            else:
                dq = sat("dq", j, _shift1(m - qprev[j], sh["qdq"][j]), "servo")
                west[j] = sat("west", j, _shift1(west[j] * k["wa"][j], sh["west_a"][j])
                              + _shift1(dq * k["wb"][j], sh["west_b"][j]), "servo")  # fmt: skip
                r["dq"].append(dq)
            qprev[j] = m
            accf[j] = sat("accf", j, _shift1(accf[j] * k["aa0"][j], sh["accf_a"][j])
                          + _shift1(qddr * k["aa"][j], sh["accf_b"][j]), "servo")  # fmt: skip
            r["q"].append(max(abs(m), abs(qr[j])))
            r["qdd_ref"].append(qddr)
        r["west"].extend(west)
        r["accf"].extend(accf)
        return qm, qr

    def _out(self, tau) -> ServoOutput:
        u = self.unscale
        self.tauff = np.array(tau, float)
        icmd = [self.st["icmd"][j] * u["i"][j] for j in _AXES]
        self.out["current"].extend(icmd)
        self.out["model_torque"].extend(tau)
        return ServoOutput(np.array(icmd), np.array([self.st["west"][j] * u["west"][j] for j in _AXES]),
                           self.tauff.copy())  # fmt: skip

    def servo(self, n, q_meas, qd_meas) -> ServoOutput:
        st, sh, k, sc, r, aw, sat = self.st, self.sh, self.k, self.scale, self.rec, self.aw, self._sat
        qm, qr = self._sense(n, q_meas, qd_meas, True)
        qdl = self.ref[1][n]
        accf, west, ip, df, iv = st["accf"], st["west"], st["ip"], st["df"], st["iv"]
        eprev, icmd = st["eprev"], st["icmd"]
        tau = self._tau(n, [accf[j] * self.unscale["accf"][j] for j in _AXES])
        wlim, ilim = self.lim["wmax"], self.lim["imax"]
        dbe, dbv = self.db["e"], self.db["ev"]
        for j in _AXES:
            qdr = _from1(qdl[j], sc["qd_ref"][j])
            e = sat("e", j, _shift1(qr[j] - qm[j], sh["qe"][j]), "servo")
            de = sat("de", j, _shift1(e - eprev[j], sh["ede"][j]), "servo")
            df[j] = sat("df", j, _shift1(df[j] * k["al"][j], sh["df_a"][j]) + _shift1(de * k["be"][j], sh["df_b"][j]),
                        "servo")  # fmt: skip
            eprev[j] = e
            w = sat("w", j, _shift1(e * k["kpp"][j], sh["w_e"][j]) + _shift1(ip[j] * k["kpi"][j], sh["w_ip"][j])
                    + _shift1(df[j], sh["w_df"][j]) + _shift1(qdr * k["vff"][j], sh["w_qd"][j]), "servo")  # fmt: skip
            wl = wlim[j]
            wc = _clip1(w, wl)
            if not _against1(w, wl, e, aw) and abs(e) > dbe[j]:
                ip[j] = sat("ip", j, ip[j] + _shift1(e * k["dt"][j], sh["ip"][j]), "servo")
            ev = sat("ev", j, _shift1(wc, sh["ev_w"][j]) - _shift1(west[j], sh["ev_west"][j]), "servo")
            iff = sat("iff", j, _from1(tau[j] / self.kt[j], sc["iff"][j])
                      + _shift1(accf[j] * k["aff"][j], sh["iff_a"][j]), "servo")  # fmt: skip
            i = sat("i", j, _shift1(ev * k["kvp"][j], sh["i_ev"][j]) + _shift1(iv[j] * k["kvi"][j], sh["i_iv"][j])
                    + _shift1(iff, sh["i_iff"][j]), "servo")  # fmt: skip
            il = ilim[j]
            icmd[j] = _clip1(i, il)
            if not _against1(i, il, ev, aw) and abs(ev) > dbv[j]:
                iv[j] = sat("iv", j, iv[j] + _shift1(ev * k["dt"][j], sh["iv"][j]), "servo")
            for name, v in (("qd_ref", qdr), ("e", e), ("de", de), ("df", df[j]), ("ip", ip[j]), ("w", w),
                            ("ev", ev), ("iff", iff), ("iv", iv[j]), ("i", i)):  # fmt: skip
                r[name].append(v)
        return self._out(tau)

    def current(self, i_cmd, i_meas) -> np.ndarray:
        if self.ideal:
            self.out["voltage"].extend((0.0, 0.0, 0.0, 0.0))
            return np.zeros(4)
        st, r, aw, sat, sh1 = self.st, self.rec, self.aw, self._sat, _shift1
        ic, west = st["ic"], st["west"]
        icl, iml = i_cmd.tolist(), i_meas.tolist()
        out = [0.0, 0.0, 0.0, 0.0]
        r_im, r_err, r_ic, r_u = r["imeas"], r["ierr"], r["ic"], r["u"]
        for j, (sci, scm, s_i, s_m, kcp, s_e, kci, s_c, kemf, s_w, vl, dtc, s_ic, un) in enumerate(self.cur):
            im = _from1(iml[j], scm)
            err = sat("ierr", j, sh1(_from1(icl[j], sci), s_i) - sh1(im, s_m), "current")
            u = sat("u", j, sh1(err * kcp, s_e) + sh1(ic[j] * kci, s_c) + sh1(west[j] * kemf, s_w), "current")
            out[j] = (vl if u > vl else (-vl if u < -vl else u)) * un
            if not (aw and ((u > vl and err >= 0) or (u < -vl and err <= 0))):
                ic[j] = sat("ic", j, ic[j] + sh1(err * dtc, s_ic), "current")
            r_im.append(im)
            r_err.append(err)
            r_ic.append(ic[j])
            r_u.append(u)
        self.tick["current"] += 1
        self.out["voltage"].extend(out)
        return np.array(out)


class Pair:
    """Two controllers on the same inputs: ``driver``'s commands drive the plant, ``observer`` runs beside it on a
    copy of the initial state (an :class:`~scaralab.sim.outside.OutsideController`)."""

    def __init__(self, driver, observer):
        self.driver, self.observer = driver, observer

    def reset(self, run) -> None:
        self.observer.reset(dataclasses.replace(run, state=run.state.copy()))
        self.driver.reset(run)

    def servo(self, n, q_meas, qd_meas) -> ServoOutput:
        out = self.driver.servo(n, q_meas, qd_meas)
        self.observer.servo(n, q_meas.copy(), qd_meas.copy())
        return out

    def current(self, i_cmd, i_meas) -> np.ndarray:
        v = self.driver.current(i_cmd, i_meas)
        self.observer.current(np.array(i_cmd, float), np.array(i_meas, float))
        return v


def cascade_count_floor(design: Design, count: np.ndarray, run) -> dict[str, np.ndarray]:
    """Per signal the cascade's response to one encoder count of position error (and of velocity estimate): the
    least range a format must hold, since the fixed-point run moves an axis by a count where the double run may
    hold it still."""
    v = design.value
    c = np.asarray(count, float)
    west = v["wb"] * c
    w = (v["kpp"] + v["be"]) * c
    ev = w + west
    i = v["kvp"] * ev
    return {"dq": c, "e": c, "de": c, "df": v["be"] * c, "ip": v["dt"] * c, "west": west, "w": w, "ev": ev,
            "iv": v["dt"] * ev, **current_loop_floor(v, i, west)}  # fmt: skip


def current_loop_floor(v: dict[str, np.ndarray], i: np.ndarray, west: np.ndarray) -> dict[str, np.ndarray]:
    """The current loop's share of a count floor, for a current command ``i`` and a velocity estimate ``west``."""
    return {"i": i, "ierr": i, "ic": v["dtc"] * i, "u": v["kcp"] * i + v["kemf"] * west}


#: the split of ``decoupled_feedforward``'s export: what stays in floating point
CASCADE_SPLIT = (
    "mixed design: the inverse-dynamics feedforward torque in double (a motion controller's floating-point share), "
    "the cascade and the current loop in 32-bit fixed point (the drive's)"
)

CASCADE_FIXED = FixedLaw(
    name="cascade",
    signals=SIGNALS,
    gains=GAINS,
    limits=LIMITS,
    field_format=FIELD_FORMAT,
    c_file=Path(__file__).with_name("fixed_cascade.c"),
    split=lambda design: CASCADE_SPLIT if design.decouple else None,
    values=_cascade_values,
    double=DoubleCascade,
    fixed=FixedCascade,
    count_floor=cascade_count_floor,
)
