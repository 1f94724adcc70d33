"""A drive log: what identification reads (times, joint positions, joint torques), in arrays.

Files are read by :func:`scaralab.io.drive_log.load_drive_log` (CSV, Parquet, a scaralab result); this module holds
the record and its checks only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..model.records import JOINT_NAMES, Robot

__all__ = [
    "DriveLog",
    "log_from_result",
    "torque_constants",
    "check_positions",
    "check_speeds",
    "check_efforts",
    "POSITION_TOLERANCE",
    "SPEED_TOLERANCE",
    "EFFORT_TOLERANCE",
]

#: how far [fraction of the joint's range] a log's position may lie outside the nominal robot's joint limits
#: before the log is refused: encoder rounding and a limit switch's travel, not a unit error (degrees are 57×)
POSITION_TOLERANCE = 0.02
#: how far [fraction of the limit] a log's speed may exceed the nominal robot's speed limits: a tracking
#: overshoot and the filtered derivative's ripple (measured: under 1 %), not a unit error (degrees are 57×)
SPEED_TOLERANCE = 0.2
#: how far [fraction of the limit] a log's torque (or current) may exceed the nominal robot's effort limit (its
#: drive's peak current): a current sensor's noise, not a unit error (mA are 1000×; measured peaks in the
#: excitation runs: 0.76 of the limit at most)
EFFORT_TOLERANCE = 0.2


@dataclass(frozen=True)
class DriveLog:
    """Samples of a run: ``t`` (T,) [s], uniformly spaced; ``q`` (T, 4) [rad, m] and ``tau`` (T, 4) [N·m, N] in
    scaralab's order (θS, θE, θW, z); ``source`` says where each axis's torque came from ("tau", or "current"
    converted with a torque constant), ``name`` the log's origin (a file)."""

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    source: tuple[str, ...] = ("tau",) * 4
    name: str = "log"
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        t = np.asarray(self.t, float)
        q = np.asarray(self.q, float)
        tau = np.asarray(self.tau, float)
        problems = _problems(t, q, tau, self.source)
        if problems:
            raise named_problems(self.name, problems)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "tau", tau)

    @property
    def dt(self) -> float:
        """The sampling period [s]."""
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0] + self.dt)


def named_problems(name: str, problems: list[tuple[str, str]]) -> ParameterError:
    """The problems of the log ``name``, its name said once: ``log.csv: q_z = …``, or ``log.csv: 2 problems:``
    and one line each."""
    if len(problems) == 1:
        return ParameterError([(f"{name}: {problems[0][0]}", problems[0][1])])
    return ParameterError([(name, str(ParameterError(problems)))])


def num(x, digits: int = 6) -> str:
    """A number as a message shows it: ``12.345``, ``nan``, ``-inf`` (never ``np.float64(12.345)``), to
    ``digits`` significant digits."""
    return f"{float(x):.{digits}g}"


def _column(quantity: str, j: int, source) -> str:
    if quantity == "tau" and j < len(source) and source[j] == "current":
        return f"current_{JOINT_NAMES[j]}"
    return f"{quantity}_{JOINT_NAMES[j]}"


def _problems(t: np.ndarray, q: np.ndarray, tau: np.ndarray, source) -> list[tuple[str, str]]:
    """What is wrong with the samples, as (column, message) pairs; empty when nothing is."""
    problems = []
    if t.ndim != 1:
        return [("t", f"has shape {t.shape}: one time per sample (a 1-D array)")]
    if t.size < 16:
        n = t.size
        return [("t", f"holds {n} sample{'' if n == 1 else 's'}: a log needs at least 16 samples")]
    for name, a in (("q", q), ("tau", tau)):
        if a.shape != (t.size, 4):
            problems.append((name, f"has shape {a.shape}: expected ({t.size}, 4), axes {', '.join(JOINT_NAMES)}"))
        elif not np.all(np.isfinite(a)):
            k, j = np.argwhere(~np.isfinite(a))[0]
            unit = _unit(name, j, source)
            problems.append(
                (
                    _column(name, j, source),
                    f"= {num(a[k, j])} {unit} at t = {num(t[k])} s (sample {k}): must be finite",
                )
            )
    if problems:
        return problems
    if not np.all(np.isfinite(t)):
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        return [("t", f"= {num(t[k])} s at sample {k}: every time must be finite")]
    dt = np.diff(t)
    if np.any(dt < 0):
        k = int(np.flatnonzero(dt < 0)[0])
        why = f"= {num(t[k + 1])} s at sample {k + 1} follows {num(t[k])} s: the samples are out of order"
        return [("t", f"{why} (sort the log by t)")]
    if np.any(dt == 0):
        k = int(np.flatnonzero(dt == 0)[0])
        return [("t", f"= {num(t[k])} s repeats at samples {k} and {k + 1}: drop the duplicated sample")]
    step = float(np.median(dt))
    if np.max(np.abs(dt - step)) > 1e-6 * step + 1e-12:
        k = int(np.argmax(np.abs(dt - step)))
        why = f"step {num(dt[k], 10)} s at t = {num(t[k])} s differs from the median step {num(step, 10)} s"
        return [("t", f"{why}: the log must be sampled uniformly (resample it first)")]
    return problems


def _unit(quantity: str, j: int, source) -> str:
    if quantity == "q":
        return "m" if JOINT_NAMES[j] == "z" else "rad"
    if j < len(source) and source[j] == "current":
        return "A"
    return "N" if JOINT_NAMES[j] == "z" else "N·m"


def torque_constants(nominal: Robot) -> np.ndarray:
    """The nominal robot's torque constants (4,) [N·m/A, N/A]: what a drive converts its currents with."""
    if nominal.drives is None:
        raise ParameterError(
            [("robot.drives", "the log gives currents, but the nominal robot has no drives to convert them (K_t)")]
        )
    return np.array([d.motor.torque_constant for d in nominal.drives.as_tuple()])


def _deg(j: int) -> bool:
    return JOINT_NAMES[j] != "z"


def check_positions(log: DriveLog, nominal: Robot) -> None:
    """Refuse a log whose positions leave the nominal robot's joint limits by more than
    :data:`POSITION_TOLERANCE` of the range, naming the column, the value, the limits and the likely cause."""
    problems = []
    for j, lim in enumerate(nominal.limits.as_tuple()):
        lo, hi = lim.position
        slack = POSITION_TOLERANCE * (hi - lo)
        x = log.q[:, j]
        excess = np.maximum(lo - x, x - hi)
        k = int(np.argmax(excess))
        if excess[k] <= slack:
            continue
        axis, unit = JOINT_NAMES[j], "rad" if _deg(j) else "m"
        scale, cause = (np.pi / 180, "in degrees") if _deg(j) else (1e-3, "in millimetres")
        fits = bool(np.all((x * scale >= lo - slack) & (x * scale <= hi + slack)))
        # a unit's factor (57, 1000) shows beyond a turn (2π rad) or beyond a metre; nearer, an offset is as likely
        if fits and np.max(np.abs(x)) > (2 * np.pi if _deg(j) else 1.0):
            why = f"positions {cause}? The log's positions are in {unit}"
        elif fits:
            why = f"positions {cause}, or another zero than scaralab's (docs/conventions.md)?"
        else:
            why = f"a zero or sign convention other than scaralab's (docs/conventions.md), or limits.{axis}.position"
        problems.append(
            (
                f"q_{axis}",
                f"= {num(x[k])} {unit} at t = {num(log.t[k])} s: outside the joint limits [{num(lo)}, {num(hi)}] "
                f"{unit} of {nominal.name} (limits.{axis}.position); {why}",
            )
        )
    if problems:
        raise named_problems(log.name, problems)


def check_speeds(log: DriveLog, nominal: Robot, qd: np.ndarray, t: np.ndarray, *, raw=None) -> None:
    """Refuse a log whose speeds ``qd`` (N, 4) [rad/s, m/s] at times ``t`` (N,) [s] — the processed log's —
    exceed the nominal robot's speed limits by more than :data:`SPEED_TOLERANCE`, naming the column, the peak,
    the limit and the likely cause. ``raw`` (4,): the log's own peak speeds (finite differences); when they are
    within the limits, the processing made the excess (a period that is not the log's) and the message says so."""
    problems = []
    for j, lim in enumerate(nominal.limits.as_tuple()):
        v = np.abs(qd[:, j])
        k = int(np.argmax(v))
        if v[k] <= (1 + SPEED_TOLERANCE) * lim.velocity:
            continue
        axis, unit = JOINT_NAMES[j], "rad/s" if _deg(j) else "m/s"
        scale, cause = (np.pi / 180, "in degrees") if _deg(j) else (1e-3, "in millimetres")
        if raw is not None and raw[j] <= (1 + SPEED_TOLERANCE) * lim.velocity:
            why = (
                f"the log's own finite differences peak at {num(raw[j])} {unit}, within it: the processing made "
                "the excess (a period that is not the log's, whose Fourier series jumps at each period's end?)"
            )
        elif v[k] * scale <= (1 + SPEED_TOLERANCE) * lim.velocity and v[k] > 2 * lim.velocity:
            why = f"positions {cause}? The log's positions are in {'rad' if _deg(j) else 'm'}"
        else:
            why = "t in a unit other than s, or the positions in another unit"
        problems.append(
            (
                f"d(q_{axis})/dt",
                f"= {num(qd[k, j])} {unit} at t = {num(t[k])} s: beyond the speed limit {num(lim.velocity)} {unit} "
                f"of {nominal.name} (limits.{axis}.velocity) by more than {100 * SPEED_TOLERANCE:.3g} %; {why}",
            )
        )
    if problems:
        raise named_problems(log.name, problems)


def check_efforts(log: DriveLog, nominal: Robot) -> None:
    """Refuse a log whose torques exceed the nominal robot's effort limits (or, for a log of currents, whose
    currents exceed the drives' peak currents) by more than :data:`EFFORT_TOLERANCE`, naming the column, the
    value, the limit and the likely cause."""
    kt = torque_constants(nominal) if "current" in log.source else None
    problems = []
    for j, lim in enumerate(nominal.limits.as_tuple()):
        axis = JOINT_NAMES[j]
        current = log.source[j] == "current"
        x = log.tau[:, j] / kt[j] if current else log.tau[:, j]
        limit = lim.effort / kt[j] if current else lim.effort
        k = int(np.argmax(np.abs(x)))
        if abs(x[k]) <= (1 + EFFORT_TOLERANCE) * limit:
            continue
        unit = "A" if current else ("N" if axis == "z" else "N·m")
        which = f"peak current {num(limit)} A of drives.{axis}" if current else f"effort limit {num(limit)} {unit}"
        if abs(x[k]) * 1e-3 <= (1 + EFFORT_TOLERANCE) * limit and abs(x[k]) > 100 * limit:
            why = f"{'currents in mA' if current else 'torques in mN·m or mN'}? The log's are in {unit}"
        elif current:
            why = f"another torque constant or current scale than {nominal.name}'s ({num(kt[j])} N·m/A or N/A)"
        else:
            why = "currents in a tau_ column, or another scale"
        problems.append(
            (
                _column("tau", j, log.source),
                f"= {num(x[k])} {unit} at t = {num(log.t[k])} s: beyond the {which} of {nominal.name} by more "
                f"than {100 * EFFORT_TOLERANCE:.3g} %; {why}",
            )
        )
    if problems:
        raise named_problems(log.name, problems)


def log_from_result(result, nominal: Robot, *, current_noise=0.0, rng=None, name: str = "result") -> DriveLog:
    """The drive log of a scaralab run (a :class:`~scaralab.sim.result.SimulationResult`): the encoder positions
    ``q_meas`` and the winding currents, plus white noise of ``current_noise`` [A, per axis or one value] standard
    deviation (a current sensor's), converted to torques with ``nominal``'s torque constants (the drive knows only
    those)."""
    noise = np.broadcast_to(np.asarray(current_noise, float), (4,))
    if not np.all(np.isfinite(noise) & (noise >= 0)):
        raise ParameterError([("current_noise", f"= {current_noise} A: must be finite and >= 0 on every axis")])
    current = np.array(result.current, float)
    if np.any(noise > 0):
        if rng is None:
            raise ParameterError([("rng", "a current noise needs a seeded Generator: rng=np.random.default_rng(seed)")])
        current = current + rng.normal(size=current.shape) * noise
    kt = torque_constants(nominal)
    return DriveLog(np.asarray(result.t, float), np.asarray(result.q_meas, float), current * kt, ("current",) * 4, name)
