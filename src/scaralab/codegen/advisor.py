"""The fixed-point format advisor: Q formats for every internal signal of a fixed-point law (the cascade, computed
torque with the PID or a state-space outer loop: :data:`~scaralab.codegen.fixed.FIXED_LAWS`) from a simulated run,
checked by emulating the integer arithmetic of the fixed-point C in the closed loop (docs/codegen.md, "Fixed point").

:func:`advise_formats` runs the scenario twice on scaralab's plant (:func:`scaralab.sim.outside.
simulate_with_plant`):

1. the double emulator as the controller, recording every signal (:class:`~scaralab.codegen.fixed.DoubleCascade`,
   :class:`~scaralab.codegen.fixed_ct.DoubleComputedTorque`): it is the law's compiled step bit for bit (tests), so
   this is the law's own closed-loop run (the double run);
2. the proposed formats' integer emulation as the controller (:class:`~scaralab.codegen.fixed.FixedCascade`,
   :class:`~scaralab.codegen.fixed_ct.FixedComputedTorque`: the
   arithmetic of the fixed-point C bit for bit: tests), with the double emulator beside it on the same inputs.

Per signal and axis the format holds ``margin`` times the peak of run 1 (the finest 32-bit Q format whose range
covers it), and at least the joint's travel (the absolute position) and the loops' response to one encoder count
(the position error and what the gains make of it); run 2 gives the quantisation error (|fixed − double| on the
same inputs), the overflows (saturations of the format), and, in the part of the run where the reference is at rest,
whether the fixed-point arithmetic causes a limit cycle. The commands' largest difference from the double step on
the same inputs is the bound the back-to-back run of the exported C is held to.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..model.records import JOINT_NAMES
from ..sim import engine
from ..sim.outside import EnginePlant, simulate_with_plant
from ..sim.simulate import prepare_run
from .constants import scenario_digest
from .errors import ExportError, FormatError
from .fixed import MAX_FRAC, SIGNALS, Design, DoubleCascade, FixedCascade, Pair, check_law
from .fixed_ct import CT_SIGNALS

__all__ = [
    "SignalAdvice",
    "FormatAdvice",
    "advise_formats",
    "check_formats",
    "check_design",
    "propose_format",
    "COMMANDS_FIXED",
]

#: the commands of the back-to-back comparison and the emulator's record names
COMMANDS_FIXED = ("current", "model_torque", "voltage")
_UNIT = {s[0]: s[1] for s in (*SIGNALS, *CT_SIGNALS)}
_KIND = {s[0]: s[3] for s in (*SIGNALS, *CT_SIGNALS)}
#: a limit cycle: in the second half of the rest window the fixed-point run's peak-to-peak exceeds the double run's
#: by this factor plus this many LSB
LIMIT_CYCLE_FACTOR, LIMIT_CYCLE_LSB = 1.5, 4


def _unit(name: str, axis: int) -> str:
    return _UNIT[name].replace("rad", "m") if axis == 3 else _UNIT[name]


def propose_format(peak: float, margin: float) -> int:
    """The fraction bits n of the finest Q(31−n).n that holds ``margin`` × ``peak`` (n ≤ MAX_FRAC; a signal that
    is zero throughout gets Q0.31)."""
    r = float(margin) * float(peak)
    if r == 0.0:
        return 31
    n = min(MAX_FRAC, 31 - math.ceil(math.log2(r)))
    while (2**31 - 1) * 2.0**-n < r:
        n -= 1
    return n


@dataclass(frozen=True)
class SignalAdvice:
    """One signal of one axis: its peak on the double run, the margin, the range the format was sized for
    (``sized``: margin × the peak, or the floors: the joint's travel for the position, the loops' response to one
    encoder count, the fixed-point run's own peak where it was larger), the proposed format (``frac`` bits,
    ``format`` as Qm.n, its ``range`` and ``lsb``), the quantisation error (max |fixed − double| on the same
    inputs, in SI and in LSB), the overflows on the fixed-point run, and the limit-cycle verdict (None: the run has
    no rest window to judge it in) with the peak-to-peak of both runs there and of the double emulator on the
    fixed-point run's inputs (``rest_ptp_same_inputs``), which gives the cycle's cause (:attr:`limit_cycle_cause`)."""

    name: str
    axis: str
    unit: str
    meaning: str
    peak: float
    margin: float
    sized: float
    frac: int
    quantisation_error: float
    overflows: int
    limit_cycle: bool | None
    rest_ptp_double: float
    rest_ptp_fixed: float
    rest_ptp_same_inputs: float = math.nan

    @property
    def limit_cycle_cause(self) -> str | None:
        """Of a limit cycle: ``"arithmetic"`` where the double law on the fixed-point run's own measurements does
        not cycle so (the fixed-point peak-to-peak above 1.5 × its plus 4 LSB: the integer arithmetic makes it),
        ``"loop"`` where it does (the law itself, fed those encoder counts, commands the same cycle: the loop
        hunts by encoder counts, and the double closed loop may or may not settle where the fixed one does not);
        None without a limit cycle."""
        if not self.limit_cycle:
            return None
        arith = self.rest_ptp_fixed > LIMIT_CYCLE_FACTOR * self.rest_ptp_same_inputs + LIMIT_CYCLE_LSB * self.lsb
        return "arithmetic" if arith else "loop"

    @property
    def format(self) -> str:
        return f"Q{31 - self.frac}.{self.frac}"

    @property
    def range(self) -> float:
        return (2**31 - 1) * 2.0**-self.frac

    @property
    def lsb(self) -> float:
        return 2.0**-self.frac

    @property
    def quantisation_error_lsb(self) -> float:
        return self.quantisation_error / self.lsb


@dataclass(frozen=True)
class FormatAdvice:
    """The advisor's result (:func:`advise_formats`): per signal and axis a :class:`SignalAdvice`; the design the
    export uses (``design``, the formats as fraction bits per axis in ``frac``); per command the largest |fixed −
    double| / peak on the same inputs (``command_bound``, the back-to-back bound); the peak tracking error per axis
    of the double and the fixed-point runs and the difference in encoder counts (``tracking_cost_counts``); the
    rest window judged for limit cycles [s] and per axis what happens there (``standstill``: see
    :meth:`standstill_text`); what it was computed from."""

    scenario: str
    digest: str
    duration: float
    margin: float
    signals: tuple[SignalAdvice, ...]
    frac: dict[str, np.ndarray]
    design: Design
    command_bound: dict[str, float]
    peak_error_double: np.ndarray
    peak_error_fixed: np.ndarray
    count: np.ndarray
    rest_window: float
    standstill: tuple[dict, ...] = ()

    @property
    def tracking_cost_counts(self) -> np.ndarray:
        """Per axis (peak error fixed − double) / encoder count (NaN where the encoder is ideal)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.count > 0, (self.peak_error_fixed - self.peak_error_double) / self.count, np.nan)

    @property
    def overflows(self) -> int:
        return int(sum(s.overflows for s in self.signals))

    @property
    def limit_cycles(self) -> tuple[SignalAdvice, ...]:
        return tuple(s for s in self.signals if s.limit_cycle)

    def signal(self, name: str, axis: str | int) -> SignalAdvice:
        axis = JOINT_NAMES[axis] if isinstance(axis, int) else axis
        for s in self.signals:
            if s.name == name and s.axis == axis:
                return s
        raise KeyError(f"no signal {name!r} of the {axis} in the advice")

    def table(self, axes: tuple[str, ...] | None = None) -> list[dict]:
        """One row per signal and axis (``axes``: only those): name, axis, unit, peak, margin, format, range,
        LSB, quantisation error (SI and LSB), overflows, limit cycle (yes / no / n/a) and the peak-to-peak of the
        double and the fixed-point runs it was judged by."""
        rows = []
        for s in self.signals:
            if axes is not None and s.axis not in axes:
                continue
            rows.append({
                "signal": s.name, "axis": s.axis, "unit": s.unit, "peak": s.peak, "margin": s.margin, "sized": s.sized,
                "format": s.format, "range": s.range, "lsb": s.lsb, "quantisation_error": s.quantisation_error,
                "quantisation_error_lsb": s.quantisation_error_lsb, "overflows": s.overflows,
                "limit_cycle": "n/a" if s.limit_cycle is None else (f"yes ({s.limit_cycle_cause})" if s.limit_cycle
                                                                     else "no"),
                "rest_ptp_double": s.rest_ptp_double, "rest_ptp_fixed": s.rest_ptp_fixed,
                "rest_ptp_same_inputs": s.rest_ptp_same_inputs,
            })  # fmt: skip
        return rows

    def standstill_text(self) -> str:
        """Per axis, over the second half of the rest window: the position's peak-to-peak in encoder counts and how
        often it changes, the current command's peak-to-peak in the double run, the fixed-point run and the double
        law on the fixed-point run's inputs, and the cause of a limit cycle (:attr:`SignalAdvice.
        limit_cycle_cause`: ``arithmetic`` if any signal of the axis has it, else ``loop``; ``none``)."""
        if not self.standstill:
            return "no rest window: no standstill to judge"
        head = ("| axis | position p-p [counts] | position changes [1/s] | current p-p, double run [A] | fixed run [A] "
                "| double law on the fixed run's inputs [A] | limit cycle |")  # fmt: skip
        lines = [head, "|" + "---|" * 7]
        for r in self.standstill:
            lines.append(
                f"| {r['axis']} | {r['position_ptp_counts']:.3g} | {r['position_changes_per_s']:.4g} | "
                f"{r['current_ptp_double']:.3g} | {r['current_ptp_fixed']:.3g} | {r['current_ptp_same_inputs']:.3g} | "
                f"{r['cause']} |"
            )
        return "\n".join(lines)

    def text(self, axes: tuple[str, ...] | None = None) -> str:
        """The table as aligned text (a Markdown table)."""
        head = (
            "| signal | axis | unit | peak | margin | format | range | LSB | quant. error | in LSB | overflows "
            "| limit cycle |"
        )
        lines = [head, "|" + "---|" * 12]
        for r in self.table(axes):
            lines.append(
                f"| {r['signal']} | {r['axis']} | {r['unit']} | {r['peak']:.3g} | {r['margin']:g} | {r['format']} | "
                f"{r['range']:.3g} | {r['lsb']:.3g} | {r['quantisation_error']:.3g} | "
                f"{r['quantisation_error_lsb']:.3g} | {r['overflows']} | {r['limit_cycle']} |"
            )
        return "\n".join(lines)


def _needed_lsb(name: str, peak: float, count: float, min_bits: int) -> float:
    if _KIND[name] == "position" and count > 0:
        return count / 8.0
    # a signal below the finest format's range needs no more than its resolution
    return max(peak * 2.0**-min_bits, 2.0**-MAX_FRAC) if peak > 0 else math.inf


def _rest_window(run) -> slice | None:
    moving = (np.abs(run.ref_qd) > 0).any(axis=1) | (np.abs(run.ref_qdd) > 0).any(axis=1)
    idx = np.flatnonzero(moving)
    start = 0 if idx.size == 0 else idx[-1] + 1
    if run.n_servo - start < 200:  # under 200 servo samples at rest: nothing to judge a limit cycle by
        return None
    return slice(start, run.n_servo)


def _short(scenario, duration):
    sc = dataclasses.replace(scenario, safety=None)
    if duration is not None:
        if not (isinstance(duration, (int, float)) and duration > 0):
            raise ExportError(f"duration = {duration!r} s: must be a number > 0")
        sc = dataclasses.replace(sc, duration=float(duration))
    return sc


def advise_formats(
    scenario,
    *,
    margin: float = 2.0,
    min_bits: int = 16,
    duration: float | None = None,
    integrator_deadband: bool = False,
) -> FormatAdvice:
    """Q formats for the fixed-point export of ``scenario``'s law (see the module): the run's (or the first
    ``duration`` seconds') peak of every signal times ``margin`` (≥ 1) in the finest 32-bit format that holds it.
    Refused: a law without a fixed-point export (:class:`~scaralab.control.laws.LawCapabilityMissing`, naming it),
    a margin below 1, and a signal no 32-bit format holds at the needed resolution (:class:`FormatError` naming
    the signal: the LSB must be at most an eighth of an encoder count for positions and position errors, else
    ``2^-min_bits`` of the signal's peak). ``integrator_deadband``: the design's integrators stop while their input
    is within one encoder count (:func:`~scaralab.codegen.fixed.deadbands`; a change of the law, off by default):
    the remedy for a standstill hunting by encoder counts, whose cost the advice then reports against the law."""
    spec = check_law(scenario)
    if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 1.0):
        raise ExportError(f"margin = {margin!r}: must be a number >= 1 (the format's range over the observed peak)")
    sc = _short(scenario, duration)
    run = prepare_run(sc)
    count = run.plant[:, engine.PL_QUANT].copy()
    ref = spec.double()
    # the double emulator drives the plant: it is the compiled step bit for bit (tests), so this is the double run
    res_d = simulate_with_plant(sc, EnginePlant(sc), controller=ref)
    rd = ref.records()
    observed = {name: (np.max(np.abs(rd[name]), axis=0) if rd[name].size else np.zeros(4))
                for name in spec.signal_names}  # fmt: skip
    sizing = {name: v.copy() for name, v in observed.items()}
    for name, floor in spec.count_floor(Design.of(run, _formats(spec, sizing, margin, count, min_bits)), count,
                                        run).items():  # fmt: skip
        sizing[name] = np.maximum(
            sizing[name], floor
        )  # a position error moves by a count, whatever the double run held
    travel = np.array([max(abs(lo), abs(hi)) for lo, hi in (getattr(sc.robot.limits, n).position for n in JOINT_NAMES)])
    sizing["q"] = np.maximum(sizing["q"], travel / margin)  # the absolute position word holds the joint's travel
    design = Design.of(run, _formats(spec, sizing, margin, count, min_bits), integrator_deadband=integrator_deadband)
    advice, fixed_peaks = _assess(sc, run, design, margin, rd, res_d, count, observed, sizing)
    # the fixed-point run's quantisation noise can exceed a signal the double run holds near zero (a settled
    # axis' speed error): then the formats hold margin × the larger of the two runs' peaks (a saturated signal's
    # peak times 4), up to three times more
    for _ in range(3):
        over = {n for n in design.signals() if np.any(fixed_peaks[n] * margin > _range(design.frac[n]))}
        if not over:
            break
        for n in over:
            grow = np.where(advice_overflows(advice, n) > 0, 4.0, 1.0)
            sizing[n] = np.maximum(sizing[n], fixed_peaks[n] * grow)
        design = Design.of(run, _formats(spec, sizing, margin, count, min_bits),
                           integrator_deadband=integrator_deadband)  # fmt: skip
        advice, fixed_peaks = _assess(sc, run, design, margin, rd, res_d, count, observed, sizing)
    return advice


def _range(frac) -> np.ndarray:
    return (2**31 - 1) * np.ldexp(1.0, -np.asarray(frac, np.int64))


def advice_overflows(advice: FormatAdvice, name: str) -> np.ndarray:
    """Per axis the overflows of signal ``name`` on the advice's fixed-point run."""
    return np.array([advice.signal(name, j).overflows for j in range(4)])


def _formats(spec, peaks, margin, count, min_bits) -> dict[str, np.ndarray]:
    frac = {}
    for name in spec.signal_names:
        fr = np.array([propose_format(p, margin) for p in peaks[name]], np.int64)
        for j in range(4):
            need = _needed_lsb(name, peaks[name][j], count[j], min_bits)
            if 2.0 ** -fr[j] > need:
                raise FormatError(
                    f"signal {name} of the {JOINT_NAMES[j]}: peak {peaks[name][j]:.4g} {_unit(name, j)} × margin "
                    f"{margin:g} needs Q{31 - fr[j]}.{fr[j]} (LSB {2.0 ** -fr[j]:.3g}), coarser than the needed "
                    f"resolution {need:.3g} {_unit(name, j)}: no 32-bit format holds it (lower the margin)",
                    f"{name} of the {JOINT_NAMES[j]}",
                )
        frac[name] = fr
    return frac


def check_formats(scenario, design: Design, *, duration: float | None = None) -> tuple[FixedCascade, DoubleCascade]:
    """Run ``design``'s integer emulation as ``scenario``'s controller over its run (or ``duration`` seconds) with
    the double emulator beside it; refused (:class:`FormatError`, naming the first signal, axis and time) if any
    signal overflows its format. The two emulators, for their records."""
    check_design(check_law(scenario), design)
    sc = _short(scenario, duration)
    fx, obs = design.spec.fixed(design), design.spec.double()
    simulate_with_plant(sc, EnginePlant(sc), controller=Pair(fx, obs))
    _refuse_overflow(fx, sc)
    return fx, obs


def check_design(spec, design: Design) -> None:
    """Refuse formats made for another law's fixed-point design than ``spec``'s (:class:`ExportError`)."""
    if design.spec is not spec:
        raise ExportError(
            f"formats: a design of the {design.spec.name} law's signals, but the scenario's law is exported as "
            f"{spec.name}: advise the formats on this scenario"
        )


def _refuse_overflow(fx: FixedCascade, sc) -> None:
    worst = None
    for name, counts in fx.overflows.items():
        for j in range(4):
            if counts[j] > 0:
                t = fx.first[name][j] * (sc.servo.servo_period / (sc.servo.current_loop_ratio if name in
                                                                    ("imeas", "ierr", "ic", "u") else 1))  # fmt: skip
                if worst is None or t < worst[0]:
                    worst = (t, name, j, int(counts[j]))
    if worst is not None:
        t, name, j, k = worst
        rng = (2**31 - 1) * 2.0 ** -int(fx.d.frac[name][j])
        raise FormatError(
            f"signal {name} of the {JOINT_NAMES[j]} overflows its format Q{31 - fx.d.frac[name][j]}."
            f"{fx.d.frac[name][j]} (range ±{rng:.4g} {_unit(name, j)}) at t = {t:.4g} s ({k} saturations on the "
            f"run of '{sc.name}', {sc.run_duration():g} s): advise the formats on this run or with a larger margin",
            f"{name} of the {JOINT_NAMES[j]}",
        )


def _assess(sc, run, design, margin, rd, res_d, count, observed, sizing) -> FormatAdvice:
    fx, obs = design.spec.fixed(design), design.spec.double()
    res_f = simulate_with_plant(sc, EnginePlant(sc), controller=Pair(fx, obs))
    rf, ro = fx.records(), obs.records()
    rest = _rest_window(run)
    signals = []
    active = design.signals()
    for name in design.spec.signal_names:
        if name not in active:
            continue
        peaks, sized = observed[name], sizing[name]
        qerr = np.max(np.abs(rf[name] - ro[name]), axis=0) if rf[name].size else np.zeros(4)
        for j in range(4):
            lsb = 2.0 ** -int(design.frac[name][j])
            lc, pd, pf = None, math.nan, math.nan
            if rest is not None:
                sl = rest
                if name in ("imeas", "ierr", "ic", "u"):
                    r = sc.servo.current_loop_ratio
                    sl = slice(rest.start * r, rest.stop * r)
                a, b, c = rd[name][sl, j], rf[name][sl, j], ro[name][sl, j]
                half = (len(a) // 2) if len(a) else 0
                pd, pf, po = float(np.ptp(a[half:])), float(np.ptp(b[half:])), float(np.ptp(c[half:]))
                lc = bool(pf > LIMIT_CYCLE_FACTOR * pd + LIMIT_CYCLE_LSB * lsb)
            signals.append(SignalAdvice(name, JOINT_NAMES[j], _unit(name, j), design.spec.meaning(name),
                                        float(peaks[j]), float(margin), float(margin * sized[j]),
                                        int(design.frac[name][j]), float(qerr[j]), int(fx.overflows[name][j]), lc,
                                        pd, pf, po if rest is not None else math.nan))  # fmt: skip
    bound = {}
    for c in COMMANDS_FIXED:
        a, b = rf[c], ro[c]
        if not a.size:  # no current-loop ticks with an ideal current loop
            bound[c] = 0.0
            continue
        peak = np.max(np.abs(b), axis=0)
        diff = np.max(np.abs(a - b), axis=0)
        rel = np.where(peak > 0, diff / np.where(peak > 0, peak, 1.0), np.where(diff > 0, np.inf, 0.0))
        bound[c] = float(np.max(rel))
    ped = np.max(np.abs(res_d.q_ref - res_d.q), axis=0)
    pef = np.max(np.abs(res_f.q_ref - res_f.q), axis=0)
    nom = run.nominal
    fixed_peaks = {n: np.max(np.abs(rf[n]), axis=0) for n in active if rf[n].size}
    standstill = () if rest is None else _standstill(rest, sc.servo.servo_period, signals, count, rd, rf, ro)
    return FormatAdvice(
        sc.name, scenario_digest(sc, nom), sc.run_duration(), float(margin), tuple(signals), design.frac, design,
        bound, ped, pef, count, 0.0 if rest is None else (rest.stop - rest.start) * sc.servo.servo_period,
        standstill,
    ), fixed_peaks  # fmt: skip


def _standstill(rest: slice, dt: float, signals, count, rd, rf, ro) -> tuple[dict, ...]:
    """Per axis over the second half of the rest window (see :meth:`FormatAdvice.standstill_text`)."""
    half = slice(rest.start + (rest.stop - rest.start) // 2, rest.stop)
    out = []
    for j, axis in enumerate(JOINT_NAMES):
        e = rf["e"][half, j]
        causes = {s.limit_cycle_cause for s in signals if s.axis == axis} - {None}
        out.append({
            "axis": axis,
            "position_ptp_counts": float(np.ptp(e) / count[j]) if count[j] > 0 else math.nan,
            "position_changes_per_s": float(np.count_nonzero(np.diff(e)) / (len(e) * dt)),
            "current_ptp_double": float(np.ptp(rd["current"][half, j])),
            "current_ptp_fixed": float(np.ptp(rf["current"][half, j])),
            "current_ptp_same_inputs": float(np.ptp(ro["current"][half, j])),
            "cause": "arithmetic" if "arithmetic" in causes else ("loop" if causes else "none"),
        })  # fmt: skip
    return tuple(out)
