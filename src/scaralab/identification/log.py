"""A drive log: what identification reads (times, joint positions, joint torques), in arrays.

Files are read by :func:`scaralab.io.drive_log.load_drive_log` (CSV, Parquet, a scaralab result); this module holds
the record and its checks only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..model.records import JOINT_NAMES, Robot

__all__ = ["DriveLog", "log_from_result", "torque_constants"]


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
        problems = []
        if t.ndim != 1 or t.size < 16:
            problems.append(("t", f"has shape {t.shape}: a log needs at least 16 samples"))
        for name, a in (("q", q), ("tau", tau)):
            if a.shape != (t.size, 4):
                problems.append((name, f"has shape {a.shape}: expected ({t.size}, 4), axes {', '.join(JOINT_NAMES)}"))
            elif not np.all(np.isfinite(a)):
                k, j = np.argwhere(~np.isfinite(a))[0]
                problems.append((f"{name}_{JOINT_NAMES[j]}", f"is {a[k, j]!r} at t = {t[k]!r} s: must be finite"))
        if not problems:
            if not np.all(np.isfinite(t)):
                problems.append(("t", "holds non-finite times"))
            else:
                dt = np.diff(t)
                step = float(np.median(dt))
                if not step > 0:
                    problems.append(("t", "must increase"))
                elif np.max(np.abs(dt - step)) > 1e-6 * step + 1e-12:
                    k = int(np.argmax(np.abs(dt - step)))
                    problems.append(
                        (
                            "t",
                            f"step {dt[k]!r} s at t = {t[k]!r} s differs from the median step {step!r} s: the log must "
                            "be sampled uniformly (resample it first)",
                        )
                    )
        if problems:
            raise ParameterError([(f"{self.name}: {p}", m) for p, m in problems])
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


def torque_constants(nominal: Robot) -> np.ndarray:
    """The nominal robot's torque constants (4,) [N·m/A, N/A]: what a drive converts its currents with."""
    if nominal.drives is None:
        raise ParameterError(
            [("robot.drives", "the log gives currents, but the nominal robot has no drives to convert them (K_t)")]
        )
    return np.array([d.motor.torque_constant for d in nominal.drives.as_tuple()])


def log_from_result(result, nominal: Robot, *, current_noise=0.0, rng=None, name: str = "result") -> DriveLog:
    """The drive log of a scaralab run (a :class:`~scaralab.sim.result.SimulationResult`): the encoder positions
    ``q_meas`` and the winding currents, plus white noise of ``current_noise`` [A, per axis or one value] standard
    deviation (a current sensor's), converted to torques with ``nominal``'s torque constants (the drive knows only
    those)."""
    noise = np.broadcast_to(np.asarray(current_noise, float), (4,))
    if not np.all(np.isfinite(noise) & (noise >= 0)):
        raise ParameterError([("current_noise", f"= {current_noise!r} A: must be finite and >= 0")])
    current = np.array(result.current, float)
    if np.any(noise > 0):
        if rng is None:
            raise ParameterError([("rng", "a current noise needs a seeded Generator: rng=np.random.default_rng(seed)")])
        current = current + rng.normal(size=current.shape) * noise
    kt = torque_constants(nominal)
    return DriveLog(np.asarray(result.t, float), np.asarray(result.q_meas, float), current * kt, ("current",) * 4, name)
