"""A planned wafer transfer simulated segment by segment: the wafer on and off the blade, in-position waits.

:func:`simulate_sequence` runs a :class:`SequenceScenario` (a :class:`~scaralab.sim.Scenario` built on a
:class:`~scaralab.trajectory.TransferPlan`) through the same compiled loop as :func:`~scaralab.sim.simulate`, one
stretch of servo samples at a time. The loop advances the plant state and the controller state in place, so each
stretch starts exactly where the last one stopped; between stretches the runner

* puts the wafer on the blade of the TRUE plant at the first servo sample at which the blade's true z has reached
  the wafer's rest height during a lift (``plan_transfer`` starts a lift ``lift/2`` below it, so the rest height is
  the middle of the lift), and takes it off at the first sample at which z has come down to it during a lower;
  the controller's NOMINAL model gets (or loses) the wafer at the same sample when ``mismatch.payload_known``
  (default), and never otherwise;
* after every segment whose phase is in ``InPosition.after`` holds the reference (the plan's value at the
  segment's end sample, at rest) until every axis is in position: the drive's following error q_ref − q_meas
  inside ±``counts`` encoder counts for ``time`` seconds, counted from the end of the move (the rule of
  :func:`scaralab.analysis.run_metrics`' settling time), or until ``timeout``.

The simulated timeline is the plan's sampled at the servo rate (segment boundaries rounded to servo samples) with
the waits inserted; with no waits and no wafer the run equals ``simulate`` of the plan's trajectory bit for bit
(``tests/test_sequence_sim.py``). The result's last sample lies at the cycle time (the state after the last
segment and its wait); ``metadata["sequence"]`` holds the segment table (sample indices and times of each
segment's start, move end and end), the payload changes are events (``wafer_picked``, ``wafer_placed``).

Exactness limits: the loop restarts its computation-delay line from the controller's latest command, which is the
line's content only for ``Conditions.delay_samples`` ≤ 1 (larger delays are refused), and the drive safety
functions keep per-tick state outside the controller state (refused too).
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, replace

import numpy as np
from pydantic import Field, field_validator

from ..errors import ParameterError, ScaralabError
from ..model.params import pack
from ..model.records import JOINT_NAMES, Payload, Record
from ..trajectory.base import Segment
from ..trajectory.stations import TransferPlan
from . import engine
from .conditions import nominal_robot
from .result import Event, SimulationResult
from .simulate import (
    Engine,
    PreparedRun,
    Scenario,
    SimulationDiverged,
    _limit_events,
    _result,
    divergence_event,
    prepare_run,
    run_metadata,
)

__all__ = [
    "PHASES",
    "TimeoutAction",
    "InPosition",
    "SequenceScenario",
    "InPositionTimeout",
    "simulate_sequence",
    "segment_phase",
    "in_position_flags",
    "first_in_position",
    "hold_samples",
    "MAX_SEQUENCE_DELAY",
]

#: the phases of a transfer segment (the last word of its label, ``"pick foup1:5 / extend"``) and "end" (the last
#: segment of the sequence, whatever its phase)
PHASES = ("approach", "extend", "lift", "lower", "dwell", "retract", "end")
#: the largest computation delay [servo samples] a sequence run continues exactly across a segment boundary
MAX_SEQUENCE_DELAY = 1


class TimeoutAction(str, enum.Enum):
    """What an in-position time-out does."""

    #: record an ``in_position_timeout`` event, flag the segment and go on with the next one
    FLAG = "flag"
    #: stop the run with :class:`InPositionTimeout` (which carries the result up to then)
    ERROR = "error"


class InPosition(Record):
    """The in-position rule a sequence waits for before the next segment.

    counts : half-width of the window, in encoder counts of each axis (its encoder's count, also with ideal sensors)
    time : how long every axis must stay inside [s], counted from the end of the move
    timeout : the longest wait [s]; then ``on_timeout`` decides
    on_timeout : "flag" (event, go on) or "error" (stop the run)
    after : the phases after which the sequence waits (:data:`PHASES`); [] never waits
    """

    counts: float = Field(default=20.0, gt=0.0)
    time: float = Field(default=0.05, ge=0.0)
    timeout: float = Field(default=1.0, gt=0.0)
    on_timeout: TimeoutAction = TimeoutAction.FLAG
    after: tuple[str, ...] = ("extend", "lift", "lower")

    @field_validator("after")
    @classmethod
    def _known_phases(cls, value):
        bad = [p for p in value if p not in PHASES]
        if bad:
            raise ValueError(f"= {list(value)!r}: {bad[0]!r} is not a phase (known: {', '.join(PHASES)})")
        return value


class InPositionTimeout(ScaralabError, RuntimeError):
    """A segment did not come into position within the time-out (``InPosition.on_timeout = "error"``);
    ``result`` holds the run up to the time-out."""

    def __init__(self, message: str, result: SimulationResult):
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class SequenceScenario(Scenario):
    """A :class:`Scenario` whose reference is a planned transfer: ``trajectory`` is ``plan.trajectory``, the blade
    starts empty, the wafer is ``plan.wafer`` (None: no wafer is ever carried) and ``in_position`` is the rule of
    the waits. ``duration`` and ``safety`` must be None (the run lasts the plan plus its waits; the safety
    functions do not continue exactly across segments)."""

    plan: TransferPlan | None = None
    in_position: InPosition = InPosition()

    def __post_init__(self):
        if not isinstance(self.plan, TransferPlan):
            raise ValueError(f"SequenceScenario.plan = {self.plan!r}: must be a TransferPlan (scaralab.plan_transfer)")
        if self.trajectory is not self.plan.trajectory:
            raise ValueError("SequenceScenario.trajectory must be plan.trajectory (the planned transfer)")
        if not isinstance(self.in_position, InPosition):
            raise ValueError(f"SequenceScenario.in_position = {self.in_position!r}: must be an InPosition record")
        check_sequence_scenario(self)


def check_sequence_scenario(scenario: Scenario) -> None:
    """Refuse what a sequence run cannot continue exactly (ParameterError naming the key, the value and the limit)."""
    problems = []
    delay = scenario.conditions.delay_samples
    if delay > MAX_SEQUENCE_DELAY:
        problems.append(
            (
                "conditions.delay_samples",
                f"= {delay!r}: a transfer-sequence run continues the loop exactly across segments only with a "
                f"computation delay of at most {MAX_SEQUENCE_DELAY} servo sample",
            )
        )
    if scenario.safety is not None:
        problems.append(
            (
                "safety",
                "drive safety functions are not supported in a transfer-sequence run (their per-tick state does not "
                "continue across segments): simulate the moves one by one",
            )
        )
    if scenario.duration is not None:
        problems.append(
            ("duration", f"= {scenario.duration!r}: a transfer sequence lasts its plan plus the in-position waits")
        )
    if problems:
        raise ParameterError(problems)


def segment_phase(segment: Segment) -> str:
    """The phase of a transfer segment: the last word of its label (``"pick foup1:5 / lift"`` → ``"lift"``), else
    its kind."""
    word = segment.label.rsplit(" / ", 1)[-1].strip()
    return word if word in PHASES else segment.kind


def hold_samples(hold: float, rate: float) -> int:
    """Servo samples a window must last for a hold of ``hold`` seconds (t_k − t_m ≥ hold, as the metrics count)."""
    return int(math.ceil(hold * rate * (1.0 - 1e-9))) if hold > 0 else 0


def in_position_flags(q_ref: np.ndarray, q_meas: np.ndarray, window: np.ndarray) -> np.ndarray:
    """(T,) True where every axis's |q_ref − q_meas| ≤ its window (T, 4 arrays; window (4,))."""
    return np.all(np.abs(np.asarray(q_ref) - np.asarray(q_meas)) <= window, axis=-1)


def first_in_position(inside: np.ndarray, hold: int) -> tuple[int, int] | None:
    """``(entry, declared)``: the first index ``declared`` at which ``inside`` has been True for ``hold`` samples
    since ``entry`` (inside[entry..declared] all True, declared − entry ≥ hold, entry the start of that run);
    None if it never is."""
    inside = np.asarray(inside, bool)
    if inside.size == 0:
        return None
    idx = np.arange(inside.size)
    run_start = np.maximum.accumulate(np.where(inside, -1, idx)) + 1
    ok = inside & (idx - run_start >= hold)
    if not ok.any():
        return None
    k = int(np.argmax(ok))
    return int(run_start[k]), k


def _combined(a: Payload, b: Payload) -> Payload:
    """Two payloads on the blade line as one rigid payload (centroid and parallel-axis inertia)."""
    if a.is_empty:
        return b
    m = a.mass + b.mass
    off = (a.mass * a.offset + b.mass * b.offset) / m if m > 0 else 0.0
    inertia = a.inertia + a.mass * (a.offset - off) ** 2 + b.inertia + b.mass * (b.offset - off) ** 2
    return Payload(mass=m, offset=off, inertia=inertia)


class _Chunks:
    """Consecutive stretches of servo samples through the loop, the plant and controller state carried in place."""

    def __init__(self, run: PreparedRun, engine_kind: Engine):
        self.run = run
        self.x = run.x
        self.state = run.state
        self.engine_kind = engine_kind
        self.loop = engine.compiled_loop(run.model, run.law) if engine_kind is Engine.COMPILED else None
        self.pos = 0  # servo samples done
        self.recs: list[np.ndarray] = []
        self.refs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.fail = np.zeros(4)
        self.wall = 0.0

    def advance(self, ref_q, ref_qd, ref_qdd, pt, p_nom) -> int:
        """Run ``len(ref_q)`` samples from ``pos`` with these reference rows, true plant ``pt`` and nominal model
        ``p_nom``; returns the samples recorded (fewer on divergence: then ``fail`` is set, its tick global)."""
        run = self.run
        n = ref_q.shape[0]
        if n == 0:
            return 0
        refs = tuple(np.ascontiguousarray(a, dtype=float) for a in (ref_q, ref_qd, ref_qdd))
        k0 = self.pos * run.ratio
        dist = run.dist[k0 : k0 + n * run.ratio]
        rec = np.zeros((n, engine.N_CH, 4))
        fail = np.zeros(4)
        # fmt: off
        args = (pt, run.pl, run.plant, run.cfg, run.gains, p_nom, self.state, self.x, *refs, dist, run.ratio,
                run.substeps, run.delay, run.h, run.runaway, rec, fail)
        # fmt: on
        wall = time.perf_counter()
        if self.loop is not None:
            with engine.first_compile(self.loop):  # two processes needing it at once compile it once
                done = int(self.loop(*args, run.model, False, *engine.no_safety_arrays()))
        else:
            safe = engine.is_safety_model(run.model)
            done = int(engine.run_loop(*args, run.model, safe, run.law, False, *engine.no_safety_arrays()))
        self.wall += time.perf_counter() - wall
        self.recs.append(rec[:done])
        self.refs.append(tuple(a[:done] for a in refs))
        if fail[0] != engine.STATUS_OK:
            fail[1] += k0
            self.fail = fail
        self.pos += done
        return done

    @property
    def diverged(self) -> bool:
        return self.fail[0] != engine.STATUS_OK

    def snapshot(self):
        return self.x.copy(), self.state.copy(), self.pos, len(self.recs)

    def restore(self, snap) -> None:
        x, state, pos, n = snap
        self.x[:] = x
        self.state[:] = state
        self.pos = pos
        del self.recs[n:]
        del self.refs[n:]
        self.fail = np.zeros(4)

    def measured(self) -> np.ndarray:
        """The encoder reading of the present state (what the loop's next sample will see)."""
        quant = self.run.plant[:, engine.PL_QUANT]
        q = self.x[:4]
        return np.where(quant > 0, np.floor(q / np.where(quant > 0, quant, 1.0)) * quant, q)

    def series(self):
        rec = np.concatenate(self.recs) if self.recs else np.zeros((0, engine.N_CH, 4))
        refs = [np.concatenate([r[i] for r in self.refs]) if self.refs else np.zeros((0, 4)) for i in range(3)]
        return rec, refs


def _rest(q: np.ndarray, n: int):
    """``n`` reference rows standing still at ``q``."""
    return np.tile(q, (n, 1)), np.zeros((n, 4)), np.zeros((n, 4))


def simulate_sequence(scenario: SequenceScenario, *, engine_kind: Engine = Engine.COMPILED) -> SimulationResult:
    """Run the transfer ``scenario`` segment by segment (module docstring); the result's ``metadata["sequence"]``
    holds the segment table, its events the wafer's pick-up and set-down.

    Raises :class:`SimulationDiverged` or, with ``on_timeout = "error"``, :class:`InPositionTimeout`, each with the
    partial result attached.
    """
    if not isinstance(scenario, SequenceScenario):
        raise ValueError(f"scenario = {type(scenario).__name__}: simulate_sequence needs a SequenceScenario")
    if not isinstance(engine_kind, Engine):
        raise ValueError(f"engine_kind = {engine_kind!r}: must be an Engine member")
    check_sequence_scenario(scenario)
    plan, rule = scenario.plan, scenario.in_position
    robot, cfg_s, mismatch = scenario.robot, scenario.servo, scenario.mismatch
    rate = cfg_s.servo_rate_hz
    segments = plan.segments
    bounds = [int(round(s.t_start * rate)) for s in segments] + [int(round(plan.cycle_time * rate))]
    phases = [segment_phase(s) for s in segments]
    waits_after = [p in rule.after or (i == len(segments) - 1 and "end" in rule.after) for i, p in enumerate(phases)]
    timeout_n = max(int(round(rule.timeout * rate)), 1)
    hold_n = hold_samples(rule.time, rate)
    n_max = bounds[-1] + 1 + sum(waits_after) * (timeout_n + 1)

    # the arrays of one plain run as long as the longest possible sequence (reference, disturbance, settled state)
    base = Scenario(
        robot=robot,
        trajectory=plan.trajectory,
        servo=cfg_s,
        conditions=scenario.conditions,
        mismatch=mismatch,
        duration=n_max / rate,
        seed=scenario.seed,
        name=scenario.name,
        nominal=scenario.nominal,
        spec=scenario.spec,
    )
    run = prepare_run(base)
    pt_empty, p_nom_empty = run.pt, run.p_nom
    wafer = None if plan.wafer is None else plan.wafer.payload(robot)
    pt_loaded, p_nom_loaded = pt_empty, p_nom_empty
    if wafer is not None:
        loaded = robot.with_payload(_combined(robot.payload, wafer))
        cond = scenario.conditions
        pt_loaded, pl, _, model = engine.plant_arrays(
            loaded, friction=cond.friction, ideal_sensors=cond.ideal_sensors, ideal_current=cfg_s.ideal_current_loop
        )
        assert pl == run.pl and model == run.model  # the payload changes the mechanics only
        if mismatch.payload_known:
            if scenario.nominal is not None:
                nominal_loaded = scenario.nominal.with_payload(_combined(scenario.nominal.payload, wafer))
            else:  # the same random factors as the empty blade's nominal model: a fresh generator from the seed
                nominal_loaded = nominal_robot(loaded, mismatch, np.random.default_rng(scenario.seed))
            p_nom_loaded = pack(nominal_loaded)
    window = rule.counts * np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(robot.drives.as_tuple())])

    ch = _Chunks(run, engine_kind)
    pt, p_nom, on_blade = pt_empty, p_nom_empty, False
    events: list[Event] = []
    table: list[dict] = []

    def stop_if_diverged():
        if ch.diverged:
            raise _Stop()

    try:
        for i, seg in enumerate(segments):
            b0, b1 = bounds[i], bounds[i + 1]
            start = ch.pos
            lag = start - b0  # sim sample = plan sample + lag
            rows = (run.ref_q[b0:b1], run.ref_qd[b0:b1], run.ref_qdd[b0:b1])
            contact = None
            if wafer is not None and seg.kind == "lift" and b1 > b0:
                z0 = float(plan.trajectory.sample(seg.t_start).q[3])
                z1 = float(plan.trajectory.sample(seg.t_end).q[3])
                rising = z1 > z0
                if rising == on_blade:
                    raise ScaralabError(
                        f"segment {seg.label!r}: a Z move {'up' if rising else 'down'} with the blade "
                        f"{'loaded' if on_blade else 'empty'} is neither a pick nor a place"
                    )
                rest = 0.5 * (z0 + z1)
                snap = ch.snapshot()
                done = ch.advance(*rows, pt, p_nom)
                z = np.append(ch.recs[-1][:, engine.CH_Q, 3], ch.x[3] if not ch.diverged else np.nan)
                crossed = np.flatnonzero(z >= rest if rising else z <= rest)
                if crossed.size and crossed[0] <= done:
                    k = int(crossed[0])
                    if k < b1 - b0:
                        ch.restore(snap)
                        ch.advance(*(r[:k] for r in rows), pt, p_nom)
                        stop_if_diverged()
                    contact = (start + k, float(z[k]), True)
                else:
                    stop_if_diverged()
                    contact = (ch.pos, float(ch.x[3]), False)  # not reached: taken at the end of the move
                on_blade = rising
                pt = pt_loaded if on_blade else pt_empty
                p_nom = p_nom_loaded if on_blade else p_nom_empty
                n_c, z_c, reached = contact
                verb = "picked" if on_blade else "placed"
                how = (
                    f"the blade reached the wafer's rest height z = {rest:.6g} m"
                    if reached
                    else f"the blade had not reached the wafer's rest height z = {rest:.6g} m by the end of the "
                    "move: taken at its end"
                )
                model_note = "the controller's model " + ("too" if mismatch.payload_known else "does not know it")
                events.append(
                    Event(
                        f"wafer_{verb}",
                        n_c / rate,
                        "z",
                        z_c,
                        f"{wafer.mass * 1e3:.4g} g wafer {'on' if on_blade else 'off'} the blade ({how}); "
                        f"true plant from this sample, {model_note}",
                    )
                )
                if ch.pos < start + (b1 - b0):
                    k = ch.pos - start
                    ch.advance(*(r[k:] for r in rows), pt, p_nom)
            else:
                ch.advance(*rows, pt, p_nom)
            stop_if_diverged()
            move_end = ch.pos
            entry = declared = None
            timed_out = False
            if waits_after[i]:
                hold_q = run.ref_q[b1] if b1 < run.ref_q.shape[0] else run.ref_q[-1]
                flags = [bool(in_position_flags(hold_q, ch.measured(), window))]
                found = first_in_position(np.array(flags), hold_n)
                size = max(hold_n + 1, 32)
                while found is None and len(flags) <= timeout_n:
                    n = min(size, timeout_n + 1 - len(flags))
                    snap = ch.snapshot()
                    done = ch.advance(*_rest(hold_q, n), pt, p_nom)
                    new = in_position_flags(hold_q, ch.recs[-1][1:, engine.CH_QM], window).tolist()
                    if not ch.diverged:
                        new.append(bool(in_position_flags(hold_q, ch.measured(), window)))
                    found = first_in_position(np.array(flags + new), hold_n)
                    if found is not None and found[1] - (len(flags) - 1) < done:
                        # declared inside this stretch: run it again up to that sample only (exact continuation)
                        ch.restore(snap)
                        ch.advance(*_rest(hold_q, found[1] - (len(flags) - 1)), pt, p_nom)
                    stop_if_diverged()
                    flags += new
                    size *= 2
                if found is not None:
                    entry, declared = move_end + found[0], move_end + found[1]
                else:
                    timed_out = True
                    err = np.abs(hold_q - ch.measured()) / window * rule.counts
                    j = int(np.argmax(err))
                    msg = (
                        f"segment {seg.label!r} not in position {rule.timeout:g} s after its move: {JOINT_NAMES[j]} "
                        f"following error {err[j]:.4g} counts, window ±{rule.counts:g} counts for {rule.time:g} s"
                    )
                    events.append(Event("in_position_timeout", ch.pos / rate, JOINT_NAMES[j], float(err[j]), msg))
                    if rule.on_timeout is TimeoutAction.ERROR:
                        table.append(_row(seg, phases[i], start, move_end, ch.pos, lag, rate, True, None, None, True))
                        raise _Stop(msg)
            table.append(
                _row(seg, phases[i], start, move_end, ch.pos, lag, rate, waits_after[i], entry, declared, timed_out)
            )
        # the final sample: the state at the cycle time, the reference at rest at the plan's end
        end_q = run.ref_q[bounds[-1]] if bounds[-1] < run.ref_q.shape[0] else run.ref_q[-1]
        ch.advance(*_rest(end_q, 1), pt, p_nom)
        stop_if_diverged()
    except _Stop as stop:
        message = stop.args[0] if stop.args else None
        result = _build(scenario, run, ch, events, table, bounds, rate, engine_kind, wafer, partial=True)
        if message is not None:
            raise InPositionTimeout(message, result) from None
        ev = divergence_event(ch.fail, run.h, run.runaway)
        raise SimulationDiverged(ev.detail, replace(result, events=result.events + (ev,))) from None
    return _build(scenario, run, ch, events, table, bounds, rate, engine_kind, wafer, partial=False)


class _Stop(Exception):
    """Internal: the run stops (divergence, or an in-position time-out with ``on_timeout = "error"``)."""


def _row(seg, phase, start, move_end, end, lag, rate, checked, entry, declared, timed_out) -> dict:
    return {
        "label": seg.label,
        "phase": phase,
        "kind": seg.kind,
        "carrying": bool(seg.carrying),
        "plan_start_s": float(seg.t_start),
        "plan_duration_s": float(seg.duration),
        "start": int(start),
        "move_end": int(move_end),
        "end": int(end),
        "start_s": start / rate,
        "move_end_s": move_end / rate,
        "end_s": end / rate,
        "wait_s": (end - move_end) / rate,
        "lag_samples": int(lag),
        "settle_checked": bool(checked),
        "in_position_entry": None if entry is None else int(entry),
        "in_position": None if declared is None else int(declared),
        "timed_out": bool(timed_out),
    }


def _build(scenario, run, ch, events, table, bounds, rate, engine_kind, wafer, *, partial) -> SimulationResult:
    rec, (ref_q, ref_qd, ref_qdd) = ch.series()
    n = rec.shape[0]
    t = np.arange(n) / rate
    events = sorted(list(_limit_events(rec, t, run.gains)) + list(events), key=lambda e: e.time)
    plan = scenario.plan
    grip = plan.wafer
    cycle = (n - 1) / rate if not partial and n else n / rate
    move_end = table[-1]["move_end_s"] if table else 0.0
    sequence = {
        "steps": [s.label for s in plan.steps],
        "wafer": None
        if grip is None
        else {
            "diameter": grip.diameter,
            "mass": wafer.mass,
            "friction": grip.friction,
            "vacuum_pressure": grip.vacuum_pressure,
            "pad_area": grip.pad_area,
        },
        "payload_known": bool(scenario.mismatch.payload_known),
        "in_position": scenario.in_position.model_dump(mode="json"),
        "hold_samples": hold_samples(scenario.in_position.time, rate),
        "planned_cycle_time_s": float(plan.cycle_time),
        "planned_samples": int(bounds[-1]),
        "cycle_time_s": cycle,
        "plan_violations": [str(v) for v in plan.report.violations],
        "segments": table,
    }
    metadata = run_metadata(run, engine_kind.value, ch.wall, partial=partial)
    metadata.update({"duration": cycle, "move_time": move_end, "sequence": sequence})
    return _result(rec, t, ref_q, ref_qd, ref_qdd, events, metadata, {})
