"""Linear loop analysis of the servo at a pose: open loops, sensitivities, margins and the MIMO coupling.

The model is **discrete-time and exact at the servo sampling instants** (no Padé, no continuous approximation):

* plant, linearised at rest at the pose ``q`` (q̇ = 0, so C(q, q̇)q̇ = 0; gravity is constant on a SCARA and drops
  out): M(q) q̈ = K_t i − F_v q̇ with the *true* robot's M (rotor inertias included), K_t and, if
  ``conditions.friction``, its viscous friction F_v (Coulomb/Stribeck friction is nonlinear — a relay at rest — and
  is left out of the margins; its linearisation at rest, :func:`rest_friction`, is a second evaluation of the
  closed loop's poles: :attr:`LoopAnalysis.friction_held`); windings L di/dt = v − R i − K_e q̇, or τ = K_t i_cmd
  with ``config.ideal_current_loop``;
* the plant is discretised exactly (zero-order hold on the voltage) at the base rate (one current-loop period h),
  the current PI (with back-EMF feedforward, which reads the servo's velocity estimate held over the period) is
  closed at that rate, and the r = ``current_loop_ratio`` ticks of a servo period are lifted into one servo-rate
  step (the current command held: the servo's ZOH) — the engine's order of events, tick by tick;
* each control law's own linear model at the servo rate, as its kernel is written (``ControlLaw.linear_controller``;
  the shipped laws: position PID with the filtered D
  on the error, speed PI, velocity estimate = first-order low-pass of the encoder backward difference (or the
  sampled q̇ with ``conditions.ideal_velocity``), computed torque τ = M̂(q)(ā_d + v) with its PD/PID or state-space
  outer loop, the low-passed reference acceleration, the velocity and acceleration feedforwards, and the
  decoupling feedforward M̂(q)ā_d/K̂_t (a feedforward: it changes the reference response, never the loop), the
  disturbance observer's inverse nominal plant and Q-filter), joined with the plant, sensing, delay and current loop
  by python-control's ``interconnect``;
* the computation delay: ``delay_samples`` servo samples (a shift register on the current command).

Everything is then one linear time-invariant system at the servo rate; its frequency responses are evaluated at
z = e^{jωT} (T the servo period), so the grid stops below the servo Nyquist frequency π/T. Left out: saturations and
anti-windup (small signals), encoder quantisation, Coulomb/Stribeck friction, the variation of M(q) and the
Coriolis terms along a motion (second order at rest), the intersample ripple (responses are those of the samples).

Per axis (:class:`AxisLoop`) the loop is broken at that axis' **command** — the current command of the cascade, the
acceleration command ā_d + v of computed torque (the input of M̂) — with the other three axes' loops closed (the
"loop-at-a-time" margins); ``break_at="position"`` breaks it at the measured position that enters the position
error instead (the cascade's position loop with its speed loop closed, as
:func:`scaralab.synthesis.cascade_open_loop`). The MIMO view (:class:`MimoLoops`) has the singular values of the
sensitivity (I + L)⁻¹ at the command and of the closed loop from the references to the positions, and the coupling
|q_j / q_ref,i|.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..control.laws.base import frequency_response
from ..control.servo import ServoConfig, low_pass_alpha
from ..model.dynamics import mass_matrix
from ..model.records import JOINT_NAMES, Robot
from ..sim.conditions import Conditions, nominal_robot
from ..sim.simulate import Scenario

__all__ = [
    "AxisLoop",
    "MimoLoops",
    "LoopAnalysis",
    "Margins",
    "PoseSweep",
    "loop_analysis",
    "pose_sweep",
    "stability_margins",
    "rest_friction",
    "named_pose",
    "POSES",
    "LEFT_OUT",
]

#: Named poses: folded (elbow 170°, wrist −170°) and extended (q = 0); z = 0.
POSES = {
    "folded": (0.0, math.radians(170.0), -math.radians(170.0), 0.0),
    "extended": (0.0, 0.0, 0.0, 0.0),
}

#: What the linear model leaves out, and why (also in every LoopAnalysis.notes).
LEFT_OUT = (
    "Coulomb/Stribeck friction left out of the margins (nonlinear: a relay at rest); viscous friction included when "
    "conditions.friction, and then the friction's linearisation at rest checked as a second evaluation "
    "(friction_held: stable only because of friction)",
    "saturations (speed, current, voltage) and anti-windup left out (small-signal model)",
    "encoder quantisation and noise left out; Coriolis terms and the change of M(q) along a motion are second order "
    "at rest",
    "responses are those of the servo samples (exact at the sampling instants, no intersample ripple)",
)


def named_pose(pose) -> np.ndarray:
    """``pose`` as q (4,): the names "folded" / "extended", or 3 or 4 numbers (rad, rad, rad[, m])."""
    if isinstance(pose, str):
        key = pose.strip().lower()
        if key not in POSES:
            raise ValueError(f"pose = {pose!r}: must be one of {', '.join(POSES)} or q (4 numbers)")
        return np.array(POSES[key], float)
    q = np.asarray(pose, float).ravel()
    if q.size == 3:
        q = np.append(q, 0.0)
    if q.size != 4 or not np.all(np.isfinite(q)):
        raise ValueError(f"pose = {pose!r}: must be 3 or 4 finite numbers (rad, rad, rad[, m]) or a name")
    return q


# ------------------------------------------------------------------------------------------------ margins


@dataclass(frozen=True)
class Margins:
    """Stability margins of a loop L (negative feedback, 1 + L = 0 the critical point).

    gain_margin : the factor by which the gain can rise before |L| = 1 at a phase crossover (inf: no phase
        crossover with |L| < 1); lower_gain_margin : the factor (< 1) by which it can fall where the loop is
        conditionally stable (NaN: none); phase_margin_deg : the smallest 180° + ∠L over the gain crossovers
        (NaN: no crossover); delay_margin_s : the smallest phase margin [rad] / crossover frequency over all
        crossovers (the extra delay that makes the loop unstable; 0 where a margin is negative);
        crossover_frequency : where the phase margin is attained [rad/s]; crossovers, phase_crossovers: all [rad/s].
    """

    gain_margin: float
    lower_gain_margin: float
    phase_margin_deg: float
    delay_margin_s: float
    crossover_frequency: float
    phase_crossover_frequency: float
    crossovers: tuple[float, ...]
    phase_crossovers: tuple[float, ...]
    notes: tuple[str, ...] = ()

    @property
    def gain_margin_db(self) -> float:
        return 20.0 * math.log10(self.gain_margin) if self.gain_margin > 0 else float("nan")


#: The refinement of the crossings and the peaks evaluates the loop as few times as it can, every crossing of a
#: loop at once: the cost of the studio's loop analysis is the number of frequencies evaluated, not the number of
#: calls (benchmarks/bench_studio.py). A crossing starts from the cubic through the four grid points around its
#: bracket (no evaluation; its error is of the order of the grid step to the fourth, ~10⁻⁸ relative on a 700-point
#: grid), then takes Newton steps with the cubic's slope and secant steps after, kept inside the bracket (a
#: bisection where a step leaves it), until the step is below :data:`ROOT_RTOL` of the frequency: two or three
#: evaluations per crossing where Brent's method took about nine. tests/test_loops.py holds the crossings equal to
#: Brent's to 1e-11 relative on random loops, and the margins of an integrator with delay to its closed form.
ROOT_RTOL = 1e-12
ROOT_ITERATIONS = 40


def _cubic_start(w: np.ndarray, values: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each bracket [w_k, w_k+1] of a sign change of its row of ``values`` (m, len(w)): the root of the cubic
    through the four grid points around it (two or three at a short grid), found by Newton's method on the
    polynomial and kept in the bracket, and the cubic's slope there."""
    n = w.size
    rows = np.arange(k.size)
    i0 = np.clip(k - 1, 0, max(n - 4, 0))
    idx = np.minimum(i0[:, None] + np.arange(min(4, n)), n - 1)
    lo, hi = w[k], w[k + 1]
    flo, fhi = values[rows, k], values[rows, k + 1]
    x = lo - flo * (hi - lo) / (fhi - flo)  # the secant of the bracket
    slope = (fhi - flo) / (hi - lo)
    if idx.shape[1] < 4:
        return x, slope
    # the cubic in t = (x − lo)/(hi − lo) through the four points (a batched Vandermonde solve), Newton on it
    h = hi - lo
    t = (w[idx] - lo[:, None]) / h[:, None]
    coef = np.linalg.solve(t[:, :, None] ** np.arange(4), values[rows[:, None], idx][:, :, None])[:, :, 0]
    tt = (x - lo) / h
    for _ in range(5):
        p = ((coef[:, 3] * tt + coef[:, 2]) * tt + coef[:, 1]) * tt + coef[:, 0]
        dp = (3.0 * coef[:, 3] * tt + 2.0 * coef[:, 2]) * tt + coef[:, 1]
        ok = dp != 0.0
        tt = np.clip(tt - np.where(ok, p / np.where(ok, dp, 1.0), 0.0), 0.0, 1.0)
    dp = (3.0 * coef[:, 3] * tt + 2.0 * coef[:, 2]) * tt + coef[:, 1]
    good = np.isfinite(tt) & np.isfinite(dp) & (dp != 0.0)
    return np.where(good, lo + tt * h, x), np.where(good, dp / h, slope)


def _refine_roots(fun: Callable[[np.ndarray, np.ndarray], np.ndarray], w: np.ndarray, values: np.ndarray,
                  k: np.ndarray) -> np.ndarray:  # fmt: skip
    """Zeros of real functions in the grid brackets [w_k, w_k+1], all refined together (:data:`ROOT_RTOL`; the
    module constants above): root i is a sign change of row i of ``values`` (m, len(w)), the function's values on
    the grid; ``fun(x, i)`` evaluates the functions of roots ``i`` at the frequencies ``x`` (both arrays, the same
    length)."""
    k = np.asarray(k, int)
    if not k.size:
        return np.zeros(0)
    values = np.asarray(values, float)
    rows = np.arange(k.size)
    lo, hi = w[k].copy(), w[k + 1].copy()
    flo, fhi = values[rows, k].copy(), values[rows, k + 1].copy()
    x, slope = _cubic_start(w, values, k)
    prev_x = np.full_like(x, np.nan)
    prev_f = np.full_like(x, np.nan)
    active = np.ones(x.size, bool)
    for _ in range(ROOT_ITERATIONS):
        ia = np.flatnonzero(active)
        if not ia.size:
            break
        fx = np.asarray(fun(x[ia], ia), float)
        xa = x[ia]
        root = fx == 0.0
        left = np.sign(fx) == np.sign(flo[ia])  # the root lies to the right of x
        lo[ia] = np.where(left, xa, lo[ia])
        flo[ia] = np.where(left, fx, flo[ia])
        hi[ia] = np.where(left, hi[ia], xa)
        fhi[ia] = np.where(left, fhi[ia], fx)
        px, pf = prev_x[ia], prev_f[ia]
        sec = np.isfinite(px) & (pf != fx) & (px != xa)
        s_new = np.where(sec, (fx - pf) / np.where(sec, xa - px, 1.0), slope[ia])
        s_new = np.where(s_new != 0.0, s_new, (fhi[ia] - flo[ia]) / (hi[ia] - lo[ia]))
        nxt = xa - fx / s_new
        outside = ~((nxt > lo[ia]) & (nxt < hi[ia]))
        nxt = np.where(outside, 0.5 * (lo[ia] + hi[ia]), nxt)
        done = root | (np.abs(nxt - xa) <= ROOT_RTOL * np.abs(xa)) | (hi[ia] - lo[ia] <= ROOT_RTOL * np.abs(xa))
        prev_x[ia], prev_f[ia], slope[ia] = xa, fx, s_new
        x[ia] = np.where(root, xa, nxt)
        active[ia] = ~done
    return x


def _brackets(values: np.ndarray) -> np.ndarray:
    """Indices k where ``values`` changes sign between grid points k and k + 1."""
    return np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)


def stability_margins(loop: Callable[[np.ndarray], np.ndarray], frequencies) -> Margins:
    """Gain, phase and delay margins of the loop ``loop(ω) -> L(jω)`` (vectorised, ω in rad/s).

    The crossings are bracketed on ``frequencies`` and refined on ``loop`` itself (:func:`_refine_roots`: the gain
    and the phase crossings together), so the margins are exact to ~1e-12 relative wherever the grid separates the
    crossings.
    """
    w = np.asarray(frequencies, float)
    _check_grid(w)
    lw = np.asarray(loop(w), complex)
    return stability_margins_many(lambda x, i: loop(x), w, lw[None, :])[0]


def _check_grid(w: np.ndarray) -> None:
    if w.ndim != 1 or w.size < 2 or np.any(np.diff(w) <= 0) or np.any(w <= 0):
        raise ValueError("frequencies: must be increasing, positive, at least 2 values [rad/s]")


def stability_margins_many(loops: Callable[[np.ndarray, np.ndarray], np.ndarray], frequencies,
                           on_grid: np.ndarray) -> list[Margins]:  # fmt: skip
    """:func:`stability_margins` of m loops at once: ``on_grid`` (m, len(frequencies)) their values on the grid,
    ``loops(x, i)`` loop i[k] at frequency x[k] (arrays of one length). Every loop's crossings are refined together,
    one call of ``loops`` per step for all of them: the studio's four axes come from one evaluation of the 4×4
    loop matrix (:meth:`scaralab.studio.engine.Workbench.loops`)."""
    w = np.asarray(frequencies, float)
    _check_grid(w)
    lw = np.asarray(on_grid, complex)
    m = lw.shape[0]
    owner, kind, brackets = [], [], []
    for j in range(m):
        for is_gain, vals in ((True, np.abs(lw[j]) - 1.0), (False, lw[j].imag)):
            k = _brackets(vals)
            owner += [j] * k.size
            kind += [is_gain] * k.size
            brackets += [(int(x), vals) for x in k]
    owner_a = np.asarray(owner, int)
    gain_a = np.asarray(kind, bool)

    def fun(x: np.ndarray, i: np.ndarray) -> np.ndarray:  # |L| − 1 for a gain crossing, Im L for a phase crossing
        val = np.asarray(loops(x, owner_a[i]), complex)
        return np.where(gain_a[i], np.abs(val) - 1.0, val.imag)

    if brackets:
        grid = np.vstack([v for _, v in brackets])
        roots = _refine_roots(fun, w, grid, np.array([k for k, _ in brackets], int))
    else:
        roots = np.zeros(0)
    per = []
    for j in range(m):
        mag = np.abs(lw[j])
        gc = sorted([float(x) for x, o, g in zip(roots, owner, kind) if o == j and g]
                    + [float(w[i]) for i in np.flatnonzero(mag == 1.0)])  # fmt: skip
        pc = sorted([float(x) for x, o, g in zip(roots, owner, kind) if o == j and not g]
                    + [float(w[i]) for i in np.flatnonzero(lw[j].imag == 0.0)])  # fmt: skip
        per.append((gc, pc))
    # the loops at their crossings: one more call for all
    xs = np.array([x for gc, pc in per for x in gc + pc], float)
    ids = np.array([j for j, (gc, pc) in enumerate(per) for _ in gc + pc], int)
    at = np.asarray(loops(xs, ids), complex) if xs.size else np.zeros(0, complex)
    out, pos = [], 0
    for gc, pc in per:
        l_gc = at[pos : pos + len(gc)]
        l_pc = at[pos + len(gc) : pos + len(gc) + len(pc)]
        pos += len(gc) + len(pc)
        out.append(_margins(gc, l_gc, pc, l_pc))
    return out


def _margins(gc: list[float], l_gc: np.ndarray, pc_all: list[float], l_pc: np.ndarray) -> Margins:
    """The margins from a loop's gain crossings ``gc`` and phase crossings ``pc_all`` and its values there."""
    notes = []
    pcs = [x for x, lx in zip(pc_all, l_pc) if lx.real < 0]
    l_pcs = [lx for lx in l_pc if lx.real < 0]
    pm, dm, wc = float("nan"), float("nan"), float("nan")
    if gc:
        pms = [float(np.angle(-lx, deg=True)) for lx in l_gc]
        k = int(np.argmin(pms))
        pm, wc = pms[k], gc[k]
        dms = [max(p, 0.0) * math.pi / 180.0 / x for p, x in zip(pms, gc)]
        dm = float(min(dms))
        if len(gc) > 1:
            notes.append(f"{len(gc)} gain crossovers: phase margin and delay margin are the smallest over them")
    else:
        notes.append("|L| never crosses 1 on the grid: phase and delay margins undefined (NaN)")
    gm, lgm, wpc = float("inf"), float("nan"), float("nan")
    upper = [(1.0 / abs(lx), x) for x, lx in zip(pcs, l_pcs) if abs(lx) < 1.0]
    lower = [(1.0 / abs(lx), x) for x, lx in zip(pcs, l_pcs) if abs(lx) > 1.0]
    if upper:
        gm, wpc = min(upper)
    else:
        notes.append("no phase crossover with |L| < 1 on the grid: gain margin infinite")
    if lower:
        lgm = max(lower)[0]
        notes.append(f"conditionally stable: the gain may fall by at most {20 * math.log10(lgm):.1f} dB")
    return Margins(
        gain_margin=float(gm),
        lower_gain_margin=float(lgm),
        phase_margin_deg=pm,
        delay_margin_s=dm,
        crossover_frequency=float(wc),
        phase_crossover_frequency=float(wpc),
        crossovers=tuple(gc),
        phase_crossovers=tuple(pcs),
        notes=tuple(notes),
    )


#: A peak is refined by successive parabolic interpolation through the best three points so far, from the grid's
#: best point and its neighbours (a golden-section step where the parabola's vertex leaves the bracket), until the
#: step is below PEAK_XTOL of the frequency, or a small step changes the value by less than PEAK_FTOL. The parabola
#: is fitted to 1/|f|² against ω², where a second-order resonance is exactly a parabola (1/|f|² = (1 − r²)² +
#: 4ζ²r², r = ω/ωn): a lightly damped peak converges in two to five evaluations, where the parabola in |f| against
#: ω took six to ten and scipy's bounded Brent search about twelve. tests/test_loops.py checks the peaks against a
#: resonance's closed form to 1e-12.
PEAK_XTOL = 1e-8
PEAK_FTOL = 1e-13
PEAK_ITERATIONS = 60
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))


class _PeakSearch:
    """The refinement of one peak (above): :meth:`propose` the next frequency² u to evaluate (None: done),
    :meth:`update` with 1/|f|² there."""

    def __init__(self, u: np.ndarray, g: np.ndarray, k: int):
        self.done = False
        self.a, self.b, self.c = u[k - 1], u[k], u[k + 1]
        self.fa, self.fb, self.fc = g[k - 1], g[k], g[k + 1]
        self.pts = [(self.fa, self.a), (self.fb, self.b), (self.fc, self.c)]
        self.n = 0

    def propose(self) -> float:
        (f1, x1), (f2, x2), (f3, x3) = sorted(self.pts)[:3]  # the parabola through the best three
        p = (x1 - x2) ** 2 * (f1 - f3) - (x1 - x3) ** 2 * (f1 - f2)
        q = (x1 - x2) * (f1 - f3) - (x1 - x3) * (f1 - f2)
        v = x1 - 0.5 * p / q if q != 0.0 else math.nan
        a, b, c = self.a, self.b, self.c
        if not (a < v < c) or v == b:  # outside the bracket (a, c) around the best point b: a golden-section step
            v = b + _GOLDEN * (c - b) if c - b > b - a else b - _GOLDEN * (b - a)
        return v

    def update(self, v: float, fv: float) -> None:
        self.pts.append((fv, v))
        self.n += 1
        b, fb = self.b, self.fb
        step = abs(v - b)
        # converged in value: the step is small and changed the best value by less than PEAK_FTOL (the value of a
        # smooth peak is quadratic in the step; rounding makes 1/|f|² flat to ~1e-16 at the top)
        settled = step <= 1e-4 * b and abs(fv - fb) <= PEAK_FTOL * fb
        if fv < fb:
            if v < b:
                self.c, self.fc = b, fb
            else:
                self.a, self.fa = b, fb
            self.b, self.fb = v, fv
        elif v < b:
            self.a, self.fa = v, fv
        else:
            self.c, self.fc = v, fv
        # u = ω²: relative steps double
        self.done = (settled or step <= 2.0 * PEAK_XTOL * b or self.c - self.a <= 2.0 * PEAK_XTOL * self.b
                     or self.n >= PEAK_ITERATIONS)  # fmt: skip


def _peak(fun: Callable[[np.ndarray], np.ndarray], w: np.ndarray, values: np.ndarray) -> float:
    """max |fun| near the grid maximum of ``values``, refined between the neighbouring grid points (above)."""
    return _peaks(lambda x, i: fun(x), w, np.asarray(values, float)[None, :])[0]


def _peaks(fun: Callable[[np.ndarray, np.ndarray], np.ndarray], w: np.ndarray, values: np.ndarray) -> list[float]:
    """:func:`_peak` of m functions at once: ``values`` (m, len(w)) their magnitudes on the grid, ``fun(x, i)``
    function i[k] at x[k]; one call of ``fun`` per step for all of them."""
    w = np.asarray(w, float)
    values = np.asarray(values, float)
    best = [float(np.max(v)) for v in values]
    if w.size < 2:
        return best
    u = w**2
    searches: dict[int, _PeakSearch] = {}
    ends = []
    for j, v in enumerate(values):
        k = int(np.argmax(v))
        if not best[j] > 0.0:
            continue
        if 0 < k < w.size - 1:
            searches[j] = _PeakSearch(u, 1.0 / np.maximum(v, 1e-300) ** 2, k)
        else:
            ends.append((j, k))
    if ends:  # the grid's best point at its end: a bracket is made with the midpoint
        mids = [(0.5 * (w[k] + w[1 if k == 0 else w.size - 2])) for j, k in ends]
        vm = np.abs(np.asarray(fun(np.array(mids), np.array([j for j, _ in ends]))))
        for (j, k), mid, fm in zip(ends, mids, vm):
            best[j] = max(best[j], float(fm))
            if fm <= values[j][k]:
                continue
            kk = 1 if k == 0 else w.size - 2
            uu = np.array(sorted((u[k], mid**2, u[kk])))
            gg = np.array([1.0 / values[j][k] ** 2, 1.0 / fm**2, 1.0 / values[j][kk] ** 2])
            if uu[0] != u[k]:
                gg = gg[::-1]
            searches[j] = _PeakSearch(uu, gg, 1)
    while True:
        active = [j for j, sr in searches.items() if not sr.done]
        if not active:
            break
        vs = [searches[j].propose() for j in active]
        mags = np.abs(np.asarray(fun(np.sqrt(np.array(vs)), np.array(active, int))))
        for j, v, fv in zip(active, vs, mags):
            best[j] = max(best[j], float(fv))
            searches[j].update(v, 1.0 / (float(fv) ** 2) if fv > 0.0 else math.inf)
    return best


def _bandwidth(fun: Callable[[np.ndarray], np.ndarray], dc: float, w: np.ndarray, values: np.ndarray) -> float:
    """First frequency [rad/s] where |fun| falls below |fun(0)|/√2 (NaN: not on the grid)."""
    level = abs(dc) / math.sqrt(2.0)
    below = np.flatnonzero(values < level)
    if not below.size or dc == 0.0:
        return float("nan")
    k = int(below[0])
    if k == 0:
        return float(w[0])
    x = _refine_roots(lambda x, i: np.abs(np.asarray(fun(x))) - level, w, (values - level)[None, :], np.array([k - 1]))
    return float(x[0])


# ------------------------------------------------------------------------------------------------ the model


def _freq(sys, w: np.ndarray, dt: float) -> np.ndarray:
    """C (zI − A)⁻¹ B + D at z = e^{jωT}: (len(w), p, m)."""
    a, b, c, d = sys
    return frequency_response(a, b, c, d, np.exp(1j * np.asarray(w, float) * dt))


@dataclass(frozen=True)
class _Model:
    closed: tuple  # externals qr, qde, qdf, qdd, d (4 each) → outputs q (4), u (4)
    broken: tuple  # externals x (4, the broken signal) → outputs: the returned signal (4)
    dt: float
    poles: np.ndarray


def _ss(a, b, c, d, dt, inputs, outputs, name):
    """A discrete python-control StateSpace with named signals (empty state allowed)."""
    import control as ct  # imported here: python-control takes seconds to import, and the simulator never needs it

    n = np.asarray(a).shape[0] if np.size(a) else 0
    a = np.asarray(a, float).reshape(n, n)
    b = np.asarray(b, float).reshape(n, len(inputs))
    c = np.asarray(c, float).reshape(len(outputs), n)
    d = np.asarray(d, float).reshape(len(outputs), len(inputs))
    return ct.ss(a, b, c, d, dt, inputs=list(inputs), outputs=list(outputs), name=name)


def rest_friction(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(stiffness, damping) per axis (4,) of the Coulomb/Stribeck friction linearised at rest, viscous excluded
    (:meth:`scaralab.model.Friction.rest_linearisation`: the smoothed map acts as a damper of
    (coulomb + stribeck)/smoothing_velocity, LuGre as the bristle spring σ0 with the micro-damping σ1) [N·m/rad,
    N·m·s/rad; N/m, N·s/m on z]."""
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: no friction to linearise")
    lin = np.array([d.friction.rest_linearisation() for d in robot.drives.as_tuple()])
    return lin[:, 0].copy(), lin[:, 1].copy()


def _plant(
    robot: Robot,
    q: np.ndarray,
    config: ServoConfig,
    cond: Conditions,
    nominal: Robot,
    rest: bool = False,
    *,
    torque_input: bool = False,
):
    """The plant lifted to the servo rate: inputs a{j} (the active current command) and, with simulated windings,
    w{j} (the velocity estimate the back-EMF feedforward reads, held over the period); outputs q{j}, qd{j}. With
    ``rest`` (and ``conditions.friction``) the Coulomb/Stribeck friction's linearisation at rest is added
    (:func:`rest_friction`: a spring and a damper per axis); ``rest`` is one flag or one per axis.

    ``torque_input`` adds inputs t{j} (a torque at the joint held over the servo period: the simulator's disturbance
    input) and outputs m{j}, the motor torque K_t·i at the sampling instant (K_t·a with an ideal current loop)."""
    ts, r = config.servo_period, config.current_loop_ratio
    h = config.base_period
    rest = np.broadcast_to(np.asarray(rest, bool), (4,))
    m_true = mass_matrix(robot, q)
    motors = [dd.motor for dd in robot.drives.as_tuple()]
    kt = np.array([m.torque_constant for m in motors])
    ke_nom = np.array([dd.motor.back_emf for dd in nominal.drives.as_tuple()])
    fv = np.array([dd.friction.viscous for dd in robot.drives.as_tuple()]) if cond.friction else np.zeros(4)
    kf = np.zeros(4)
    if np.any(rest) and cond.friction:
        kf, df = rest_friction(robot)
        kf = np.where(rest, kf, 0.0)
        fv = fv + np.where(rest, df, 0.0)
    minv = np.linalg.inv(m_true)
    z4 = np.zeros((4, 4))
    eye = np.eye(4)
    if config.ideal_current_loop:
        ac = np.block([[z4, eye], [-minv @ np.diag(kf), -minv @ np.diag(fv)]])
        bc = np.vstack([z4, minv @ np.diag(kt)])
        if not torque_input:
            phi, gam = _zoh(ac, bc, ts)
            return _ss(phi, gam, np.eye(8), np.zeros((8, 4)), ts, _names("a"), _names("q", "qd"), "plant")
        phi, gam = _zoh(ac, np.hstack([bc, np.vstack([z4, minv])]), ts)
        c = np.vstack([np.eye(8), np.zeros((4, 8))])
        d = np.vstack([np.zeros((8, 8)), np.hstack([np.diag(kt), z4])])
        return _ss(phi, gam, c, d, ts, _names("a", "t"), _names("q", "qd", "m"), "plant")
    res = np.array([m.resistance for m in motors])
    ind = np.array([m.inductance for m in motors])
    ke = np.array([m.back_emf for m in motors])
    ac = np.block(
        [
            [z4, eye, z4],
            [-minv @ np.diag(kf), -minv @ np.diag(fv), minv @ np.diag(kt)],
            [z4, -np.diag(ke / ind), -np.diag(res / ind)],
        ]
    )
    bc = np.vstack([z4, z4, np.diag(1.0 / ind)])
    if torque_input:
        bc = np.hstack([bc, np.vstack([z4, minv, z4])])
    ad, bd = _zoh(ac, bc, h)
    bt = bd[:, 4:]  # the torque input's column (empty without torque_input)
    bd = bd[:, :4]
    cg = config.cascade.as_tuple()
    kcp = np.diag([g.current_p for g in cg])
    kci = np.diag([g.current_i for g in cg])
    emf = np.diag(ke_nom * (1.0 if config.back_emf_feedforward else 0.0))
    sel_i = np.hstack([z4, z4, eye])
    # base tick: v = Kcp (a − i) + Kci ∫ + emf·w ; ∫ ← ∫ + h (a − i); r ticks lifted to one servo step
    f = np.block([[ad - bd @ kcp @ sel_i, bd @ kci], [-h * sel_i, eye]])
    g = np.block([[bd @ kcp, bd @ emf], [h * eye, z4]])
    if torque_input:
        g = np.hstack([g, np.vstack([bt, z4])])
    phi, gam = np.eye(16), np.zeros((16, g.shape[1]))
    for _ in range(r):
        phi, gam = f @ phi, f @ gam + g
    if not torque_input:
        return _ss(phi, gam, np.eye(16)[:8], np.zeros((8, 8)), ts, _names("a", "w"), _names("q", "qd"), "plant")
    c = np.vstack([np.eye(16)[:8], np.hstack([z4, z4, np.diag(kt), z4])])
    return _ss(phi, gam, c, np.zeros((12, 12)), ts, _names("a", "w", "t"), _names("q", "qd", "m"), "plant")


def _delay_line(delay: int, ts: float):
    """The computation delay on the current command c{j} → a{j}: ``delay`` servo samples (a shift register)."""
    if delay == 0:
        return _ss([], [], [], np.eye(4), ts, _names("c"), _names("a"), "delay")
    shift = np.eye(delay, k=-1)
    b1 = np.zeros((delay, 1))
    b1[0, 0] = 1.0
    c1 = np.zeros((1, delay))
    c1[0, -1] = 1.0
    eye = np.eye(4)
    return _ss(np.kron(eye, shift), np.kron(eye, b1), np.kron(eye, c1), np.zeros((4, 4)), ts, _names("c"),
               _names("a"), "delay")  # fmt: skip


def _sensing(config: ServoConfig, cond: Conditions):
    """The velocity estimate w{j} (first-order low-pass of the encoder backward difference of q{j}, or the sampled
    q̇ with an ideal velocity sensor) and the low-passed reference acceleration f{j} from qdd{j}."""
    ts = config.servo_period
    eye = np.eye(4)
    if cond.ideal_velocity:
        vel = _ss([], [], [], eye, ts, _names("qd"), _names("w"), "velocity")
    else:
        av = low_pass_alpha(config.velocity_filter_hz, ts)
        k = av / ts
        a1 = np.array([[1 - av, -k], [0, 0]])
        vel = _ss(np.kron(eye, a1), np.kron(eye, [[k], [1]]), np.kron(eye, [[1 - av, -k]]), k * eye, ts, _names("q"),
                  _names("w"), "velocity")  # fmt: skip
    aa = low_pass_alpha(config.acceleration_filter_hz, ts)
    acc = _ss((1 - aa) * eye, aa * eye, (1 - aa) * eye, aa * eye, ts, _names("qdd"), _names("f"), "acceleration")
    return vel, acc


def _build(config: ServoConfig, robot: Robot, nominal: Robot, q: np.ndarray, cond: Conditions, delay: int, brk: str,
           rest: bool = False):  # fmt: skip
    """The closed loop and the loop broken at ``brk``, joined by python-control's ``interconnect`` from the plant,
    the delay line, the sensing, the law's own linear controller and its command map (c = N (uc + d)). With
    ``rest``: the plant with the friction's linearisation at rest (:func:`_plant`), and the closed loop only (its
    poles; ``broken`` is None)."""
    if robot.drives is None or nominal.drives is None:
        raise ValueError("the robot and its nominal model need drives (motor data) for a loop analysis")
    import control as ct

    ts = config.servo_period
    law = config.control_law
    controller = law.linear_controller(config, nominal, q)
    nmat = np.asarray(law.command_matrix(config, nominal, q), float)
    parts = [_plant(robot, q, config, cond, nominal, rest), _delay_line(delay, ts), *_sensing(config, cond), controller]
    eye = np.eye(4)
    # closed: e = qr − q, c = N (uc + d); outputs q and u = uc + d
    error = _ss([], [], [], np.hstack([eye, -eye]), ts, _names("qr", "q"), _names("e"), "error")
    command = _ss([], [], [], np.block([[nmat, nmat], [eye, eye]]), ts, _names("uc", "d"), _names("c", "u"), "N")
    closed = ct.interconnect(
        [*parts, error, command],
        inplist=_names("qr", "qde", "qdf", "qdd", "d"),
        outlist=_names("q", "u"),
        check_unused=False,
        name="closed",
    )
    if rest:
        a = np.asarray(closed.A, float)
        return _Model(None, None, ts, np.linalg.eigvals(a) if a.size else np.zeros(0))
    if brk == "command":
        error = _ss([], [], [], -eye, ts, _names("q"), _names("e"), "error")
        command = _ss([], [], [], nmat, ts, _names("x"), _names("c"), "N")
        out = _names("uc")
    else:
        error = _ss([], [], [], -eye, ts, _names("x"), _names("e"), "error")
        command = _ss([], [], [], nmat, ts, _names("uc"), _names("c"), "N")
        out = _names("q")
    broken = ct.interconnect([*parts, error, command], inplist=_names("x"), outlist=out, check_unused=False,
                             name="broken")  # fmt: skip
    closed_abcd = tuple(np.asarray(m, float) for m in (closed.A, closed.B, closed.C, closed.D))
    broken_abcd = tuple(np.asarray(m, float) for m in (broken.A, broken.B, broken.C, broken.D))
    poles = np.linalg.eigvals(closed_abcd[0]) if closed_abcd[0].size else np.zeros(0)
    return _Model(closed_abcd, broken_abcd, ts, poles)


def _names(*prefixes: str) -> list[str]:
    return [f"{p}{j}" for p in prefixes for j in range(4)]


def _zoh(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = a, b
    e = scipy.linalg.expm(big * t)
    return e[:n, :n], e[:n, n:]


# ------------------------------------------------------------------------------------------------ results


@dataclass(frozen=True)
class AxisLoop:
    """One axis' loop with the other axes' loops closed (frequencies in rad/s, responses complex).

    open_loop L, sensitivity S = 1/(1 + L), complementary T = L/(1 + L) at the break point;
    reference_response: q/q_ref with the reference's derivatives fed as the controller feeds them (the
    feedforwards included: what a sine sweep of the simulator measures); feedback_response: q/q_ref through the
    error terms only (no velocity, acceleration or decoupling feedforward; computed torque's ė = q̇_d − q̂̇ keeps
    q̇_d) — its −3 dB point is ``bandwidth`` [rad/s]. Margins as in :class:`Margins`; NaN/inf where undefined
    (see ``notes``).
    """

    name: str
    frequencies: np.ndarray
    open_loop: np.ndarray
    sensitivity: np.ndarray
    complementary: np.ndarray
    reference_response: np.ndarray
    feedback_response: np.ndarray
    margins: Margins
    peak_sensitivity: float
    bandwidth: float
    notes: tuple[str, ...] = ()

    @property
    def gain_margin(self) -> float:
        return self.margins.gain_margin

    @property
    def gain_margin_db(self) -> float:
        return self.margins.gain_margin_db

    @property
    def phase_margin_deg(self) -> float:
        return self.margins.phase_margin_deg

    @property
    def delay_margin_s(self) -> float:
        return self.margins.delay_margin_s

    @property
    def crossover_frequency(self) -> float:
        return self.margins.crossover_frequency

    @property
    def bandwidth_hz(self) -> float:
        return self.bandwidth / (2 * math.pi)

    def row(self) -> dict[str, float | str]:
        """The figures of a margins table (gain margin dB, phase margin deg, delay margin ms, M_s, bandwidth Hz)."""
        return {
            "axis": self.name,
            "gain_margin_db": self.gain_margin_db,
            "phase_margin_deg": self.phase_margin_deg,
            "delay_margin_ms": self.delay_margin_s * 1e3,
            "peak_sensitivity": self.peak_sensitivity,
            "bandwidth_hz": self.bandwidth_hz,
            "crossover_hz": self.crossover_frequency / (2 * math.pi),
        }


@dataclass(frozen=True)
class MimoLoops:
    """The coupled loops at the pose.

    open_loop (n, 4, 4): L at the break point (u_out = −L u_in); sensitivity (n, 4, 4): (I + L)⁻¹;
    reference_response (n, 4, 4): [k, j, i] = q_j / q_ref,i (rows outputs, columns inputs, feedforwards as run);
    sensitivity_sv, closed_loop_sv (n, 4): singular values, largest first; coupling (n, 4, 4): [k, i, j] =
    |q_j / q_ref,i| — from axis i's reference to axis j's position (note the order: input first).
    """

    frequencies: np.ndarray
    open_loop: np.ndarray
    sensitivity: np.ndarray
    reference_response: np.ndarray
    sensitivity_sv: np.ndarray
    closed_loop_sv: np.ndarray
    coupling: np.ndarray

    @property
    def sigma_max(self) -> np.ndarray:
        return self.closed_loop_sv[:, 0]

    @property
    def sigma_min(self) -> np.ndarray:
        return self.closed_loop_sv[:, -1]

    @property
    def peak_coupling(self) -> np.ndarray:
        """(4, 4): max over ω of coupling[:, i, j] (from reference i to position j)."""
        return self.coupling.max(axis=0)


@dataclass(frozen=True)
class LoopAnalysis:
    """The linear loop analysis of one servo configuration at one pose (see the module docstring)."""

    q: np.ndarray
    law: str
    break_at: str
    delay_samples: int
    servo_period: float
    axes: dict[str, AxisLoop]
    mimo: MimoLoops
    poles: np.ndarray
    stable: bool
    notes: tuple[str, ...] = field(default=())
    rest_friction_poles: np.ndarray | None = None
    stable_with_rest_friction: bool | None = None

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.poles))) if self.poles.size else 0.0

    @property
    def friction_held(self) -> bool:
        """Stable only because of friction: the closed loop is unstable without the Coulomb/Stribeck friction
        (the analysed model, viscous friction only) and stable with that friction's linearisation at rest added
        (``rest_friction_poles``; :func:`rest_friction`). A simulation with the friction on then holds still where
        the servo alone would not (docs/loop-analysis.md, "Stable only because of friction")."""
        return (not self.stable) and bool(self.stable_with_rest_friction)

    def table(self) -> list[dict[str, float | str | bool]]:
        """One :meth:`AxisLoop.row` per axis, with ``stable`` (the closed loop's): a margin of an unstable loop
        describes no stable loop, and every table that prints one says "unstable" instead; and ``friction_held``
        (:attr:`friction_held`: unstable, but stable with the friction's linearisation at rest)."""
        held = self.friction_held
        return [{**a.row(), "stable": self.stable, "friction_held": held} for a in self.axes.values()]


def _resolve(config, robot, conditions, nominal):
    if isinstance(config, Scenario):
        if robot is not None:
            raise ValueError("robot: give None with a Scenario (its robot is used)")
        sc = config
        nom = sc.nominal or nominal_robot(sc.robot, sc.mismatch, np.random.default_rng(sc.seed))
        return sc.servo, sc.robot, conditions if conditions is not None else sc.conditions, nominal or nom
    if not isinstance(config, ServoConfig):
        raise ValueError(f"config: must be a ServoConfig or a Scenario, not {type(config).__name__}")
    if not isinstance(robot, Robot):
        raise ValueError("robot: a Robot (with drives) is needed with a ServoConfig")
    return config, robot, conditions if conditions is not None else Conditions(), nominal or robot


def default_frequencies(config: ServoConfig, n: int = 700) -> np.ndarray:
    """Log grid from 0.05 Hz to 0.98 of the servo Nyquist frequency [rad/s]."""
    nyq = math.pi / config.servo_period
    return np.logspace(math.log10(2 * math.pi * 0.05), math.log10(0.98 * nyq), n)


def loop_analysis(
    config,
    robot: Robot | None = None,
    pose="folded",
    *,
    conditions: Conditions | None = None,
    frequencies=None,
    nominal: Robot | None = None,
    delay_samples: int | None = None,
    break_at: str = "command",
    friction_check: bool = True,
) -> LoopAnalysis:
    """Linearise the servo loops at rest at ``pose`` and analyse them (discrete-time, exact at the servo samples).

    ``config``: a :class:`ServoConfig` (then ``robot`` is the true robot; ``nominal`` the controller's model,
    default the true one; ``conditions`` default ``Conditions()``), or a :class:`scaralab.sim.Scenario` (its servo,
    robot, conditions and nominal robot — drawn as :func:`scaralab.simulate` draws it; ``robot`` must be None).
    ``pose``: q (3 or 4 numbers) or "folded" / "extended". ``frequencies`` [rad/s]: increasing, below the servo
    Nyquist frequency (default :func:`default_frequencies`). ``delay_samples``: default from the conditions.
    ``break_at``: "command" (the axis' current command; computed torque: its acceleration command) or "position"
    (the measured position entering the position error). ``friction_check``: with ``conditions.friction``, also
    evaluate the closed loop with the friction's linearisation at rest (:attr:`LoopAnalysis.friction_held`; a second
    interconnection, about a quarter of the analysis' time); False: not (the tuner's certificate, which needs the
    loop stable without friction anyway).
    """
    cfg, rob, cond, nom = _resolve(config, robot, conditions, nominal)
    q = named_pose(pose)
    if break_at not in ("command", "position"):
        raise ValueError(f"break_at = {break_at!r}: must be 'command' or 'position'")
    delay = cond.delay_samples if delay_samples is None else int(delay_samples)
    if delay < 0:
        raise ValueError(f"delay_samples = {delay}: must be >= 0")
    w = default_frequencies(cfg) if frequencies is None else np.asarray(frequencies, float)
    nyq = math.pi / cfg.servo_period
    if w.ndim != 1 or w.size < 2 or np.any(np.diff(w) <= 0) or w[0] <= 0 or w[-1] >= nyq:
        raise ValueError(f"frequencies: must be increasing, positive and below the servo Nyquist {nyq:.6g} rad/s")
    model = _build(cfg, rob, nom, q, cond, delay, break_at)
    dt = model.dt
    notes = list(LEFT_OUT)
    if cfg.law == "decoupled_feedforward":
        notes.append(
            "decoupled feedforward: its feedback loops are those of the independent cascade (the inverse-dynamics "
            "feedforward changes the reference response only)"
        )
    stable = bool(model.poles.size == 0 or np.max(np.abs(model.poles)) < 1.0)
    if not stable:
        notes.append("the closed loop is UNSTABLE (a pole outside the unit circle): margins describe no stable loop")
    rest_poles, stable_rest = None, None
    if cond.friction and friction_check:  # the second evaluation: the friction's linearisation at rest added
        kf, df = rest_friction(rob)
        if np.any(kf > 0.0) or np.any(df > 0.0):
            rest_poles = _build(cfg, rob, nom, q, cond, delay, break_at, rest=True).poles
            stable_rest = bool(rest_poles.size == 0 or np.max(np.abs(rest_poles)) < 1.0)
            if not stable and stable_rest:
                notes.append(
                    "STABLE ONLY BECAUSE OF FRICTION: unstable without the Coulomb/Stribeck friction, stable with its "
                    f"linearisation at rest (damping {', '.join(f'{v:.3g}' for v in df)}, stiffness "
                    f"{', '.join(f'{v:.3g}' for v in kf)} per axis): a simulation with friction holds, the servo alone "
                    "does not"
                )
            elif stable and not stable_rest:
                notes.append("the friction's linearisation at rest makes the closed loop unstable (a pole outside the "
                             "unit circle with it)")  # fmt: skip

    # the grid's responses are computed once: the margins, peaks and bandwidths evaluate the loops on the grid
    # ``w`` again and again (identity-checked: a refinement's single frequencies are computed as they come)
    grid: dict = {}

    def lmat(x):
        if x is w and "lm" in grid:
            return grid["lm"]
        return -_freq(model.broken, x, dt)

    grid["lm"] = lmat(w)

    def loop_j(j):
        def f(x):
            if x is w and j in grid:
                return grid[j]
            lm = lmat(x)
            o = [k for k in range(4) if k != j]
            ljj = lm[:, j, j]
            ljo = lm[:, j, o][:, None, :]
            loj = lm[:, o, j][:, :, None]
            loo = lm[:, o][:, :, o]
            corr = ljo @ np.linalg.solve(np.eye(3)[None] + loo, loj)
            out = ljj - corr[:, 0, 0]
            if x is w:
                grid[j] = out
            return out

        return f

    def closed_parts(x):
        hcl = _freq(model.closed, x, dt)
        s = 1j * np.asarray(x, float)[:, None, None]
        hq = hcl[:, :4]
        qr, qde, qdf, qdd, d = (hq[:, :, 4 * k : 4 * k + 4] for k in range(5))
        ref = qr + s * (qde + qdf) + s * s * qdd
        fb = qr + s * qde
        sens = hcl[:, 4:, 16:20]
        return ref, fb, sens

    ref, fb, sens = closed_parts(w)
    ref0, fb0, _ = closed_parts(np.array([0.0]))
    axes = {}
    lm = grid["lm"]
    for j, name in enumerate(JOINT_NAMES):
        fj = loop_j(j)
        lj = fj(w)
        mar = stability_margins(fj, w)
        sj = 1.0 / (1.0 + lj)
        ms = _peak(lambda x, fj=fj: 1.0 / (1.0 + fj(x)), w, np.abs(sj))

        def fbj(x, j=j):
            return closed_parts(x)[1][:, j, j]

        bw = _bandwidth(fbj, abs(fb0[0, j, j]), w, np.abs(fb[:, j, j]))
        an = list(mar.notes)
        if math.isnan(bw):
            an.append("the feedback response does not fall 3 dB below its DC gain on the grid: bandwidth NaN")
        axes[name] = AxisLoop(
            name=name,
            frequencies=w,
            open_loop=lj,
            sensitivity=sj,
            complementary=lj / (1.0 + lj),
            reference_response=ref[:, j, j],
            feedback_response=fb[:, j, j],
            margins=mar,
            peak_sensitivity=ms,
            bandwidth=bw,
            notes=tuple(an),
        )
    sens_sv = np.linalg.svd(sens, compute_uv=False)
    cl_sv = np.linalg.svd(ref, compute_uv=False)
    mimo = MimoLoops(
        frequencies=w,
        open_loop=lm,
        sensitivity=sens,
        reference_response=ref,
        sensitivity_sv=sens_sv,
        closed_loop_sv=cl_sv,
        coupling=np.abs(np.transpose(ref, (0, 2, 1))),
    )
    return LoopAnalysis(
        q=q,
        law=cfg.law,
        break_at=break_at,
        delay_samples=delay,
        servo_period=cfg.servo_period,
        axes=axes,
        mimo=mimo,
        poles=model.poles,
        stable=stable,
        notes=tuple(notes),
        rest_friction_poles=rest_poles,
        stable_with_rest_friction=stable_rest,
    )


# ------------------------------------------------------------------------------------------------ pose sweep


@dataclass(frozen=True)
class PoseSweep:
    """Margins and bandwidths per axis over poses from folded to extended (elbow angle, wrist = −elbow).

    Each field but ``elbow_deg``, ``q``, ``stable`` and ``friction_held`` (:attr:`LoopAnalysis.friction_held` per
    pose) is a dict axis name → array over the poses.
    """

    elbow_deg: np.ndarray
    q: np.ndarray
    gain_margin_db: dict[str, np.ndarray]
    phase_margin_deg: dict[str, np.ndarray]
    delay_margin_ms: dict[str, np.ndarray]
    peak_sensitivity: dict[str, np.ndarray]
    bandwidth_hz: dict[str, np.ndarray]
    crossover_hz: dict[str, np.ndarray]
    stable: np.ndarray
    friction_held: np.ndarray | None = None

    def rows(self) -> list[dict[str, float | str]]:
        """The table: one row per pose and axis."""
        out = []
        for k, e in enumerate(self.elbow_deg):
            for a in JOINT_NAMES:
                out.append(
                    {
                        "elbow_deg": float(e),
                        "axis": a,
                        "gain_margin_db": float(self.gain_margin_db[a][k]),
                        "phase_margin_deg": float(self.phase_margin_deg[a][k]),
                        "delay_margin_ms": float(self.delay_margin_ms[a][k]),
                        "peak_sensitivity": float(self.peak_sensitivity[a][k]),
                        "bandwidth_hz": float(self.bandwidth_hz[a][k]),
                        "crossover_hz": float(self.crossover_hz[a][k]),
                        "stable": bool(self.stable[k]),
                        "friction_held": bool(self.friction_held[k]) if self.friction_held is not None else False,
                    }
                )
        return out


def pose_sweep(config, robot: Robot | None = None, poses=None, **kwargs) -> PoseSweep:
    """:func:`loop_analysis` at each of ``poses`` and its margins per axis.

    ``poses``: elbow angles [deg] (wrist = −elbow, shoulder 0, z 0), an int n (n angles from 170° to 0°, closer
    together towards the extended pose, where the margins fall fastest: 170·(1 − k/(n − 1))²; default 10), or an
    (N, 4) array of q. Other keywords go to :func:`loop_analysis`.
    """
    if poses is None or isinstance(poses, (int, np.integer)):
        n = 10 if poses is None else int(poses)
        if n < 2:
            raise ValueError(f"poses = {poses!r}: at least 2 poses")
        poses = 170.0 * (1.0 - np.arange(n) / (n - 1)) ** 2
    arr = np.asarray(poses, float)
    if arr.ndim == 1:
        qs = np.array([[0.0, math.radians(e), -math.radians(e), 0.0] for e in arr])
    elif arr.ndim == 2 and arr.shape[1] in (3, 4):
        qs = np.array([named_pose(p) for p in arr])
    else:
        raise ValueError("poses: elbow angles [deg], an int, or an (N, 4) array of q")
    fields = {k: {a: np.zeros(len(qs)) for a in JOINT_NAMES} for k in
              ("gain_margin_db", "phase_margin_deg", "delay_margin_ms", "peak_sensitivity", "bandwidth_hz",
               "crossover_hz")}  # fmt: skip
    stable = np.zeros(len(qs), bool)
    held = np.zeros(len(qs), bool)
    for k, q in enumerate(qs):
        la = loop_analysis(config, robot, q, **kwargs)
        stable[k] = la.stable
        held[k] = la.friction_held
        for a, ax in la.axes.items():
            for key, v in ax.row().items():
                if key != "axis":
                    fields[key][a][k] = v
    return PoseSweep(elbow_deg=np.degrees(qs[:, 1]), q=qs, stable=stable, friction_held=held, **fields)
