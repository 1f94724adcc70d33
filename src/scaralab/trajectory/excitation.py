"""Optimal excitation for identification: the Fourier trajectory that makes the base-parameter regressor best
conditioned, within the robot's limits.

:func:`design_excitation` stacks the regressor Y(q, q̇, q̈) (:func:`scaralab.model.regressor.base_regressor`, τ = Y·β)
over S samples of one period, (4·S, 15), and minimises its condition number over the Fourier coefficients
(Swevers et al. 1997) with SLSQP, subject to the position, velocity, acceleration and torque limits of every axis
scaled by ``margin``.

**Which condition number.** The raw regressor mixes units (a column of accelerations, one of ones for the Z axis'
static load, rows in N·m and in N), so its condition number changes with the units chosen and says little about
how well each parameter is determined. The objective is therefore the condition number of the *relative* regressor
W·Y·D: rows divided by each axis' effort limit (torque noise taken proportional to the drive's range) and columns
multiplied by the nominal |β| (each column is then the torque share of its parameter, and the singular values bound
the *relative* precision of the estimates — the friction columns, small in torque, weigh as much as the inertias in
relative terms). A β entry that is zero (friction of a robot without drives, a wafer link without mass) falls back
to the value whose largest effect inside the limits is 1 % of its drive's effort. Both condition numbers, raw and
relative, are reported (``ConditionScaling`` picks which one is minimised).

The optimiser sees a coarse grid (``samples`` per period, default 16 per harmonic); afterwards every limit is
checked on a dense grid (1 ms or 4000 points per period, whichever is finer). A limit that the dense grid finds
above ``margin`` tightens that limit by the excess and the design is solved again from where it stopped (at most
three times); what is left is reported in ``ExcitationDesign.within_margin``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from ..errors import ParameterError
from ..model.records import JOINT_NAMES, Robot
from ..model.regressor import N_BASE, base_parameters, base_regressor
from .base import NDOF
from .fourier import FourierTrajectory, rest_basis
from .limits import joint_limit_arrays

__all__ = [
    "ConditionScaling",
    "ExcitationDesign",
    "design_excitation",
    "excitation_utilisation",
    "regressor_condition",
    "relative_scales",
    "EXCITATION_QUANTITIES",
]

#: the limits an excitation is designed within, in report order
EXCITATION_QUANTITIES = ("position", "velocity", "acceleration", "torque")
_RESOLVES = 3


class ConditionScaling(Enum):
    """Which condition number :func:`design_excitation` minimises (both are reported)."""

    #: cond(Y): the stacked regressor in SI units
    RAW = "raw"
    #: cond(W·Y·D): rows over each axis' effort limit, columns times the nominal |β| (relative precision)
    RELATIVE = "relative"


@dataclass(frozen=True)
class ExcitationDesign:
    """The outcome of :func:`design_excitation`.

    trajectory : the excitation (``periods`` periods of the optimised series)
    condition, condition_raw : condition numbers reached, relative (W·Y·D) and raw (Y), over the optimiser's grid
    initial_condition, initial_condition_raw : the same for the start point of the winning optimisation
    scaling : the objective that was minimised
    utilisation : quantity → per-axis peak/limit on the dense grid (position: |q − mid|/half-range, as
        :func:`~scaralab.trajectory.check_limits` reports it); each should be <= ``margin``
    margin : the fraction of every limit the design was allowed
    success, status, iterations : the optimiser's verdict, message and iterations (the winning start, last solve)
    starts, resolves : multi-starts tried; re-solves after the dense check found a limit above the margin
    column_scales : D, (15,), the parameter scales of the relative regressor; row_scales : W, (4,)
    seed, samples, elapsed_s : the seed, the optimiser's samples per period, wall time of the design
    """

    trajectory: FourierTrajectory
    robot: Robot = field(repr=False)
    condition: float
    condition_raw: float
    initial_condition: float
    initial_condition_raw: float
    scaling: ConditionScaling
    utilisation: dict[str, tuple[float, ...]]
    margin: float
    success: bool
    status: str
    iterations: int
    starts: int
    resolves: int
    column_scales: np.ndarray = field(repr=False)
    row_scales: np.ndarray = field(repr=False)
    seed: int
    samples: int
    elapsed_s: float

    @property
    def within_margin(self) -> bool:
        """Every peak on the dense grid at most ``margin`` of its limit."""
        return all(v <= self.margin * (1 + 1e-9) for vals in self.utilisation.values() for v in vals)

    @property
    def within_limits(self) -> bool:
        """Every peak on the dense grid at most its limit."""
        return all(v <= 1.0 + 1e-9 for vals in self.utilisation.values() for v in vals)

    @property
    def objective(self) -> float:
        """The condition number that was minimised."""
        return self.condition if self.scaling is ConditionScaling.RELATIVE else self.condition_raw


def _limits(robot: Robot):
    lo, hi, vmax, amax, emax = joint_limit_arrays(robot)
    return 0.5 * (lo + hi), 0.5 * (hi - lo), vmax, amax, emax


def relative_scales(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(W (4,), D (15,)): row weights 1/effort limit per axis and column scales |β| of the relative regressor.

    A zero β_k gets the value whose largest effect inside the robot's limits is 1 % of its drive's effort (peak of
    |Y_jk| over 256 fixed states within the position, velocity and acceleration limits)."""
    mid, half, vmax, amax, emax = _limits(robot)
    beta = np.abs(base_parameters(robot))
    d = beta.copy()
    if np.any(beta == 0):
        rng = np.random.default_rng(20240601)  # fixed: the scales must not depend on a design's seed
        u = rng.uniform(-1.0, 1.0, size=(3, 256, NDOF))
        y = np.abs(base_regressor(robot, mid + half * u[0], vmax * u[1], amax * u[2])).max(axis=0)  # (4, 15)
        for k in np.flatnonzero(beta == 0):
            rows = y[:, k] > 0
            d[k] = 0.01 * float(np.min(emax[rows] / y[rows, k])) if np.any(rows) else 1.0
    return 1.0 / emax, d


def regressor_condition(y: np.ndarray, row_scales=None, column_scales=None) -> float:
    """Condition number σ_max/σ_min of a stacked regressor ``y`` (..., 4, 15) → (4·S, 15), optionally weighted
    W·Y·D; ``inf`` when it is rank deficient."""
    y = np.asarray(y, float)
    if row_scales is not None:
        y = y * np.asarray(row_scales, float)[:, None]
    if column_scales is not None:
        y = y * np.asarray(column_scales, float)
    s = np.linalg.svd(y.reshape(-1, y.shape[-1]), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def excitation_utilisation(robot: Robot, traj, *, dt: float | None = None) -> dict[str, tuple[float, ...]]:
    """Per-axis peak/limit of position (|q − mid|/half-range), |q̇|, |q̈| and |τ| (τ = Y·β: rigid body plus viscous
    and Coulomb friction) of ``traj`` on a dense grid (default 1 ms or 4000 points per period or move)."""
    mid, half, vmax, amax, emax = _limits(robot)
    period = getattr(traj, "period", traj.duration)
    if dt is None:
        dt = min(1e-3, period / 4000.0) if period > 0 else 1e-3
    s = traj.sample(traj._dense_times(dt))
    tau = base_regressor(robot, s.q, s.qd, s.qdd) @ base_parameters(robot)
    out = {
        "position": np.abs(s.q - mid) / half,
        "velocity": np.abs(s.qd) / vmax,
        "acceleration": np.abs(s.qdd) / amax,
        "torque": np.abs(tau) / emax,
    }
    return {k: tuple(float(x) for x in v.max(axis=0)) for k, v in out.items()}


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError([(name, f"= {value!r}: must be an integer >= {minimum}")])
    return int(value)


def _check_number(name: str, value, unit: str, *, lo: float, hi: float = math.inf, lo_open=True) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError([(name, f"= {value!r}: must be a finite number{unit}")])
    v = float(value)
    below = v <= lo if lo_open else v < lo
    if not math.isfinite(v) or below or v > hi:
        rng = f"{'>' if lo_open else '>='} {lo:g}" + (f" and <= {hi:g}" if math.isfinite(hi) else "")
        raise ParameterError([(name, f"= {v!r}{unit}: must be a finite number {rng}")])
    return v


class _Problem:
    """The design problem on the coarse grid: x (dimensionless, 8·(N−1)) → coefficients, states, regressor."""

    def __init__(self, robot, q0, n, omega, samples, margins, scaling):
        self.robot = robot
        self.q0 = q0
        self.n = n
        self.mid, self.half, self.vmax, self.amax, self.emax = _limits(robot)
        self.beta = base_parameters(robot)
        self.w, self.d = relative_scales(robot)
        self.scaling = scaling
        self.margins = margins  # (4 quantities, 4 axes): fraction of each limit allowed
        ba, bb = rest_basis(n)
        k = np.arange(1, n + 1, dtype=float)
        kw = omega * k
        t = np.arange(samples) / samples * (2 * math.pi / omega)
        ang = t[:, None] * kw[None, :]
        c, s = np.cos(ang), np.sin(ang)
        # per axis: a = va·Ba·α, b = vb·Bb·β; the states are linear in (α, β): (S, N−1) blocks
        self.va = self.vmax.copy()
        self.vb = self.amax / omega
        self.ba, self.bb = ba, bb
        self.gq = (s / kw) @ ba, -(c / kw) @ bb
        self.gqd = c @ ba, s @ bb
        self.gqdd = -(s * kw) @ ba, (c * kw) @ bb
        self.m = n - 1
        self.nx = 2 * NDOF * self.m
        self.samples = samples
        self.reset()

    def coefficients(self, x):
        x = np.asarray(x, float).reshape(NDOF, 2, self.m)
        a = self.va[:, None] * (x[:, 0] @ self.ba.T)
        b = self.vb[:, None] * (x[:, 1] @ self.bb.T)
        return a, b

    def states(self, X):
        """X (P, nx) → q, q̇, q̈ each (P, S, 4)."""
        X = X.reshape(X.shape[0], NDOF, 2, self.m)
        xa = (X[:, :, 0, :] * self.va[:, None]).transpose(0, 2, 1)  # (P, m, 4)
        xb = (X[:, :, 1, :] * self.vb[:, None]).transpose(0, 2, 1)

        def lin(g):
            return g[0] @ xa + g[1] @ xb

        return self.q0 + lin(self.gq), lin(self.gqd), lin(self.gqdd)

    def _values(self, X):
        """(log cond, constraints) at each row of X: (P,), (P, 16·S); constraints 1 − (value/allowed)² >= 0."""
        p = X.shape[0]
        q, qd, qdd = self.states(X)
        y = base_regressor(self.robot, q, qd, qdd)  # (P, S, 4, 15)
        tau = y @ self.beta  # (P, S, 4)
        if self.scaling is ConditionScaling.RELATIVE:
            y = y * self.w[:, None] * self.d
        y = y.reshape(p, -1, N_BASE)
        # eigenvalues of the Gram matrix: σ² (cond² stays far inside double precision for cond < 1e6)
        lam = np.linalg.eigvalsh(np.swapaxes(y, 1, 2) @ y)
        with np.errstate(divide="ignore", invalid="ignore"):
            logc = 0.5 * (np.log(lam[:, -1]) - np.log(np.maximum(lam[:, 0], 0.0)))
        u = np.concatenate(
            [
                ((q - self.mid) / self.half / self.margins[0]).reshape(p, -1),
                (qd / self.vmax / self.margins[1]).reshape(p, -1),
                (qdd / self.amax / self.margins[2]).reshape(p, -1),
                (tau / self.emax / self.margins[3]).reshape(p, -1),
            ],
            axis=1,
        )
        return logc, 1.0 - u**2

    def _point(self, x):
        key = np.asarray(x, float).tobytes()
        if key != self._point_key:
            logc, g = self._values(np.asarray(x, float)[None])
            self._point_key, self._point_val = key, (float(logc[0]), g[0])
        return self._point_val

    def _derivatives(self, x):
        """Forward differences of the objective and the constraints, all perturbations in one batch."""
        key = np.asarray(x, float).tobytes()
        if key != self._deriv_key:
            x = np.asarray(x, float)
            h = 1e-6
            logc, g = self._values(np.vstack([x, x + h * np.eye(self.nx)]))
            self._deriv_key, self._deriv_val = key, ((logc[1:] - logc[0]) / h, ((g[1:] - g[0]) / h).T)
        return self._deriv_val

    def reset(self):
        self._point_key = self._deriv_key = None

    def fun(self, x):
        return self._point(x)[0]

    def jac(self, x):
        return self._derivatives(x)[0]

    def cons(self, x):
        return self._point(x)[1]

    def cons_jac(self, x):
        return self._derivatives(x)[1]

    def conditions(self, x) -> tuple[float, float]:
        """(relative, raw) condition numbers at x on the coarse grid."""
        q, qd, qdd = self.states(np.asarray(x, float)[None])
        y = base_regressor(self.robot, q[0], qd[0], qdd[0])
        return regressor_condition(y, self.w, self.d), regressor_condition(y)

    def kinematic_peak(self, x) -> float:
        q, qd, qdd = self.states(np.asarray(x, float)[None])
        return max(
            float(np.max(np.abs(q - self.mid) / self.half / self.margins[0])),
            float(np.max(np.abs(qd) / self.vmax / self.margins[1])),
            float(np.max(np.abs(qdd) / self.amax / self.margins[2])),
        )


def design_excitation(
    robot: Robot,
    *,
    duration: float = 10.0,
    harmonics: int = 5,
    base_hz: float | None = None,
    periods: int = 1,
    center=None,
    seed: int = 0,
    margin: float = 0.9,
    samples: int | None = None,
    starts: int = 4,
    max_iterations: int = 200,
    scaling: ConditionScaling = ConditionScaling.RELATIVE,
) -> ExcitationDesign:
    """The Fourier excitation of ``robot`` with the smallest regressor condition number within its limits.

    duration : length of one period [s] when ``base_hz`` is not given (base_hz = 1/duration)
    harmonics : N >= 2 harmonics per axis (the rest constraints leave 2·(N−1) free coefficients per axis)
    base_hz : fundamental frequency [Hz]; given, it wins over ``duration``
    periods : periods the trajectory plays (the condition number of one period is that of any whole number)
    center : (4,) mean position of each axis [rad, m]; default the middle of each position range
    seed : seeds the multi-start (the design is deterministic for a seed)
    margin : fraction (0, 1] of every position half-range, velocity, acceleration and effort limit allowed
    samples : samples per period the optimiser sees (default 16·harmonics, at least 48)
    starts : random starts; the best feasible optimum wins
    scaling : the condition number minimised (module docstring); both are reported

    Raises :class:`~scaralab.errors.ParameterError` for a bad input (naming it, its value and the rule).
    """
    from scipy.optimize import minimize

    t0 = time.perf_counter()
    if not isinstance(scaling, ConditionScaling):
        names = ", ".join(m.name for m in ConditionScaling)
        raise ParameterError([("scaling", f"= {scaling!r}: must be a ConditionScaling member ({names})")])
    harmonics = _check_int("harmonics", harmonics, 2)
    periods = _check_int("periods", periods, 1)
    seed = _check_int("seed", seed, 0)
    starts = _check_int("starts", starts, 1)
    max_iterations = _check_int("max_iterations", max_iterations, 1)
    margin = _check_number("margin", margin, "", lo=0.0, hi=1.0)
    if base_hz is None:
        duration = _check_number("duration", duration, " s", lo=0.0)
        base_hz = 1.0 / duration
    else:
        base_hz = _check_number("base_hz", base_hz, " Hz", lo=0.0)
    min_samples = max(4 * harmonics, 16)
    samples = max(16 * harmonics, 48) if samples is None else _check_int("samples", samples, min_samples)
    mid, half, vmax, amax, emax = _limits(robot)
    if center is None:
        q0 = mid.copy()
    else:
        try:
            q0 = np.array(center, dtype=float)
        except (TypeError, ValueError):
            q0 = None
        if q0 is None or q0.shape != (NDOF,) or not np.all(np.isfinite(q0)):
            raise ParameterError([("center", f"= {center!r}: must be 4 finite numbers (θS, θE, θW, z) [rad, m]")])
        for j, name in enumerate(JOINT_NAMES):
            lo, hi = mid[j] - margin * half[j], mid[j] + margin * half[j]
            if not lo < q0[j] < hi:
                unit = "m" if j == 3 else "rad"
                raise ParameterError(
                    [
                        (
                            f"center.{j}",
                            f"({name}) = {q0[j]:.6g} {unit}: must lie inside the position limits shrunk by the "
                            f"margin, ({lo:.6g}, {hi:.6g}) {unit}",
                        )
                    ]
                )
    omega = 2 * math.pi * base_hz
    margins = np.full((4, NDOF), margin)
    prob = _Problem(robot, q0, harmonics, omega, samples, margins, scaling)
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(starts):
        x0 = rng.standard_normal(prob.nx)
        x0 *= 0.5 / prob.kinematic_peak(x0)  # start at half of the tightest kinematic limit
        res = _solve(minimize, prob, x0, max_iterations)
        feasible = bool(np.min(prob.cons(res.x)) >= -1e-6)
        score = (not feasible, float(res.fun) if np.isfinite(res.fun) else math.inf)
        if best is None or score < best[0]:
            best = (score, x0, res)
    _, x0, res = best
    initial = prob.conditions(x0)
    resolves = 0
    while True:
        a, b = prob.coefficients(res.x)
        traj = FourierTrajectory(q0, a, b, base_hz=base_hz, periods=periods)
        util = excitation_utilisation(robot, traj.with_periods(1))
        ratio = np.array([util[qn] for qn in EXCITATION_QUANTITIES]) / margin  # (4, 4)
        if resolves >= _RESOLVES or np.all(ratio <= 1.0 + 1e-9):
            break
        # tighten each limit the dense grid found exceeded by its excess (a little more) and solve on from there
        over = ratio > 1.0 + 1e-9
        prob.margins = np.where(over, prob.margins / (ratio * 1.002), prob.margins)
        prob.reset()
        x_scaled = res.x * min(1.0, 1.0 / float(np.max(ratio)))
        res = _solve(minimize, prob, x_scaled, max_iterations)
        resolves += 1
    cond, cond_raw = prob.conditions(res.x)
    return ExcitationDesign(
        trajectory=traj,
        robot=robot,
        condition=cond,
        condition_raw=cond_raw,
        initial_condition=initial[0],
        initial_condition_raw=initial[1],
        scaling=scaling,
        utilisation=util,
        margin=margin,
        success=bool(res.success),
        status=str(res.message),
        iterations=int(res.nit),
        starts=starts,
        resolves=resolves,
        column_scales=prob.d.copy(),
        row_scales=prob.w.copy(),
        seed=seed,
        samples=samples,
        elapsed_s=time.perf_counter() - t0,
    )


def _solve(minimize, prob: _Problem, x0, max_iterations: int):
    return minimize(
        prob.fun,
        x0,
        jac=prob.jac,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": prob.cons, "jac": prob.cons_jac}],
        options={"maxiter": max_iterations, "ftol": 1e-7},
    )
