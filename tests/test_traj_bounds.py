"""Every time law's optimal profile against its bounds and a brute-force shortest time (seeded property tests).

For random distances and bounds, each optimal profile — the quintic, the trapezoid, the S-curve
(:func:`~scaralab.trajectory.optimal_profile`), ruckig's plan, a synchronised joint move of every law, a radial move
— is sampled densely (its phase corners included) and must

* stay within each of its bounds to rounding (a peak at most 1e-9 above it: a profile 1 % too fast fails);
* reach the bound that limits it (the largest peak-to-bound ratio is 1 to 1e-6: a slower profile fails);
* take no longer than the brute-force shortest time of its shape family: bisection on the duration, the bounds
  checked on the dense sampling, over a grid of the family's shape parameters (the trapezoid's acceleration
  fraction, the S-curve's jerk and acceleration fractions), and for the S-curve also ruckig's exact time.

The brute force shares no code with the planners: the shapes' closed-form evaluation only (``evaluate``), sampled.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import assume, given, seed, settings
from hypothesis import strategies as st

from scaralab import paper_robot
from scaralab.trajectory import (
    DoubleSShape,
    QuinticShape,
    SpeedSet,
    TimeLaw,
    TrapezoidShape,
    joint_move,
    optimal_profile,
    radial_move,
)
from scaralab.trajectory.cartesian import folded_radius

ROBOT = paper_robot()
OVER = 1e-9  # a sampled peak may exceed its bound by this relative rounding, no more
REACHED = 1e-6  # the limiting bound is reached to this (the sampling includes the phase corners)
N_TAU = 1001  # samples of a normalised shape (with its corners: the peaks of these piecewise polynomials)
EXAMPLES = settings(max_examples=30, deadline=None)


def _corners(shape) -> np.ndarray:
    """The normalised times where a shape's derivatives have corners or peaks (added to the dense sampling)."""
    if isinstance(shape, TrapezoidShape):
        c = [shape.alpha]
    elif isinstance(shape, DoubleSShape):
        c = [shape.tj, shape.ta - shape.tj, shape.ta]
    else:  # the quintic's acceleration peaks at ½ ∓ √3/6
        c = [0.5 - math.sqrt(3.0) / 6.0]
    c = np.asarray(c)
    return np.concatenate([c, 1.0 - c, [0.5]])


def _tau(shape) -> np.ndarray:
    return np.unique(np.clip(np.concatenate([np.linspace(0.0, 1.0, N_TAU), _corners(shape)]), 0.0, 1.0))


def _shape_peaks(shape) -> np.ndarray:
    """max |s′|, |s″|, |s‴| of a normalised shape, sampled."""
    _, f1, f2, f3 = shape.evaluate(_tau(shape))
    return np.array([np.abs(f1).max(), np.abs(f2).max(), np.abs(f3).max()])


@functools.lru_cache(maxsize=None)
def _family(law: TimeLaw) -> np.ndarray:
    """Sampled peaks (n_shapes, 3) of a grid over the law's shape family (the trapezoid's jerk: 0, unbounded)."""
    if law is TimeLaw.QUINTIC:
        shapes = [QuinticShape()]
    elif law is TimeLaw.TRAPEZOID:
        shapes = [TrapezoidShape(a) for a in np.linspace(0.0005, 0.5, 1000)]
    else:
        shapes = [
            DoubleSShape(f * ta / 2.0, ta) for ta in np.linspace(0.005, 0.5, 64) for f in np.linspace(0.03, 1.0, 32)
        ]
    return np.array([_shape_peaks(s) for s in shapes])


def _brute_time(law: TimeLaw, d: float, v: float, a: float, j: float | None) -> float:
    """The shortest duration T of any shape of the family's grid whose sampled d·s′/T, d·s″/T², d·s‴/T³ stay within
    (v, a, j): bisection on T (feasibility is monotone in T for each shape)."""
    peaks = _family(law)
    bounds = np.array([v, a, math.inf if j is None else j])

    def feasible(T):
        scaled = d * peaks / np.array([T, T * T, T**3])
        return bool(np.any(np.all(scaled <= bounds, axis=1)))

    lo, hi = 0.0, 1.0
    while not feasible(hi):
        hi *= 2.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return hi


def _ratios(d, T, shape, v, a, j):
    """Sampled peak / bound of velocity, acceleration and (with j) jerk of a shape played over T for distance d."""
    p = d * _shape_peaks(shape) / np.array([T, T * T, T**3])
    r = [p[0] / v, p[1] / a]
    if j is not None:
        r.append(p[2] / j)
    return np.array(r)


def _check_within_and_reached(ratios, what):
    assert np.all(ratios <= 1.0 + OVER), f"{what}: peak/bound = {ratios.tolist()} (a bound exceeded)"
    assert ratios.max() >= 1.0 - REACHED, f"{what}: peak/bound = {ratios.tolist()} (no bound reached: not optimal)"


# ---- the 1-D laws (optimal_profile) --------------------------------------------------------------------------------
def _dvaj(rnd):
    """Random (distance, v, a, j), log-uniform: v, a, the distance as a multiple k of v²/a (the trapezoid's switch
    from triangle to cruise at k = 1) and the jerk as a multiple m of a²/v (the S-curve's switch from a reached to
    not reached at m = 1), so that every regime and its borders are drawn (hypothesis's own floats crowd at round
    values; its seeded ``randoms`` do not)."""
    v, a = 10.0 ** rnd.uniform(-1.0, 1.0), 10.0 ** rnd.uniform(-0.5, 2.0)
    k, m = 10.0 ** rnd.uniform(-3.0, 2.0), 10.0 ** rnd.uniform(-2.0, 2.0)
    return k * v * v / a, v, a, m * a * a / v


RANDOMS = st.randoms(use_true_random=False)
# the brute force's grid error (its best grid shape against the optimum; measured over 200 random cases: 0 for the
# quintic's single shape, 4.7e-4 for the trapezoid's 1000 shapes, 8.9e-3 for the S-curve's 64 × 32; ruckig gives
# the S-curve's exact time below)
TOL_GRID = {TimeLaw.QUINTIC: 1e-9, TimeLaw.TRAPEZOID: 1e-3, TimeLaw.SCURVE: 1.5e-2}


@pytest.mark.parametrize("law", [TimeLaw.QUINTIC, TimeLaw.TRAPEZOID, TimeLaw.SCURVE])
@seed(2312)
@EXAMPLES
@given(RANDOMS)
def test_optimal_profiles_stay_within_reach_their_bound_and_are_the_shortest(law, rnd):
    d, v, a, j = _dvaj(rnd)
    jerk = None if law is TimeLaw.TRAPEZOID else j
    prof = optimal_profile(law, d, v, a, jerk)
    T = prof.duration
    _check_within_and_reached(_ratios(d, T, prof.shape, v, a, jerk), f"{law.value} d={d!r} v={v!r} a={a!r} j={j!r}")
    brute = _brute_time(law, d, v, a, jerk)
    # no shape of the family is faster (to the sampling's rounding) and the grid's best comes within its grid error
    assert T <= brute * (1.0 + 1e-9)
    assert brute <= T * (1.0 + TOL_GRID[law])


@pytest.mark.parametrize("law", [TimeLaw.QUINTIC, TimeLaw.TRAPEZOID, TimeLaw.SCURVE])
@pytest.mark.parametrize("k", [0.999, 1.0, 1.001, 1.2, 1.5, 2.0, 2.001])
@pytest.mark.parametrize("m", [0.5, 1.0, 2.0])
def test_optimal_profiles_at_the_borders_of_their_regimes(law, k, m):
    # the distance a multiple k of v²/a and the jerk a multiple m of a²/v: where the trapezoid's triangle becomes a
    # cruise (k = 1) and the S-curve reaches v (k = 1 + 1/m for m ≥ 1) or a (m = 1)
    v, a = 0.7, 3.0
    d, j = k * v * v / a, m * a * a / v
    jerk = None if law is TimeLaw.TRAPEZOID else j
    prof = optimal_profile(law, d, v, a, jerk)
    _check_within_and_reached(_ratios(d, prof.duration, prof.shape, v, a, jerk), f"{law.value} k={k} m={m}")
    brute = _brute_time(law, d, v, a, jerk)
    assert prof.duration <= brute * (1.0 + 1e-9) and brute <= prof.duration * (1.0 + TOL_GRID[law])


@seed(2313)
@EXAMPLES
@given(RANDOMS)
def test_the_scurve_and_ruckig_plans_are_equally_short_and_ruckig_keeps_its_bounds(rnd):
    d, v, a, j = _dvaj(rnd)
    d = min(d, 6.0)  # within the shoulder's travel from −3.2 rad
    speed = SpeedSet((v, 1.0, 1.0, 1.0), (a, 1.0, 1.0, 1.0), (j, 1.0, 1.0, 1.0))
    tr = joint_move(ROBOT, [-3.2, 0.0, 0.0, 0.1], [-3.2 + d, 0.0, 0.0, 0.1], law=TimeLaw.RUCKIG, speed=speed)
    assert tr.duration == pytest.approx(optimal_profile(TimeLaw.SCURVE, d, v, a, j).duration, rel=1e-6)
    s = tr.sample(np.linspace(0.0, tr.duration, 20001))
    ratios = np.array([np.abs(s.qd[:, 0]).max() / v, np.abs(s.qdd[:, 0]).max() / a, np.abs(s.qddd[:, 0]).max() / j])
    assert np.all(ratios <= 1.0 + OVER), ratios
    assert ratios.max() >= 1.0 - 1e-3  # ruckig's corners fall between the samples: reached to the grid's 1e-3


# ---- synchronised joint moves ----------------------------------------------------------------------------------------
def _random_pose(u):
    lims = ROBOT.limits.as_tuple()
    return np.array([lo + (hi - lo) * (0.001 + 0.998 * x) for (lo, hi), x in zip((lim.position for lim in lims), u)])


@pytest.mark.parametrize("law", list(TimeLaw))
@seed(2314)
@settings(max_examples=15, deadline=None)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=8, max_size=8),
    st.floats(0.1, 1.0),
    st.floats(0.1, 1.0),
    st.floats(0.005, 0.05),
)
def test_synchronised_joint_moves_stay_within_reach_a_bound_and_are_the_shortest(law, u, vs, as_, jt):
    speed = SpeedSet.from_robot(ROBOT, velocity_scale=vs, acceleration_scale=as_, jerk_time=jt)
    q0, q1 = _random_pose(u[:4]), _random_pose(u[4:])
    assume(np.abs(q1 - q0).max() > 1e-3)
    tr = joint_move(ROBOT, q0, q1, law=law, speed=speed)
    bounds = [np.array(speed.velocity), np.array(speed.acceleration)]
    if law is not TimeLaw.TRAPEZOID:
        bounds.append(np.array(speed.jerk))
    dq = np.abs(q1 - q0)
    if law is TimeLaw.RUCKIG:
        # every axis within its bounds on the dense sampling; the time is the slowest axis's own optimum
        s = tr.sample(np.linspace(0.0, tr.duration, 20001))
        peaks = [np.abs(s.qd).max(0), np.abs(s.qdd).max(0), np.abs(s.qddd).max(0)]
        ratios = np.array([p / b for p, b in zip(peaks, bounds)])
        assert np.all(ratios <= 1.0 + OVER), ratios
        assert ratios.max() >= 1.0 - 1e-3  # ruckig's corners fall between the samples: reached to the grid's 1e-3
        alone = [optimal_profile(TimeLaw.SCURVE, dq[i], *(b[i] for b in bounds)).duration for i in range(4)]
        assert tr.duration == pytest.approx(max(alone), rel=1e-6)
        return
    shape = tr.profile.shape
    # the shared shape over the move's time: each axis's peaks are dq_i·(shape's peaks)/T^k
    p = _shape_peaks(shape)
    T = tr.duration
    ratios = np.array([dq * p[k] / T ** (k + 1) / bounds[k] for k in range(len(bounds))])
    _check_within_and_reached(ratios, f"{law.value} {q0.tolist()} → {q1.tolist()}")

    # brute force: bisection on the duration of that shape with every axis's bounds checked on the sampling
    def feasible(t):
        return all(np.all(dq * p[k] / t ** (k + 1) <= bounds[k]) for k in range(len(bounds)))

    lo, hi = 0.0, 2.0 * T + 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    assert T == pytest.approx(hi, rel=1e-9)
    # and no faster than the slowest axis alone with its own optimal shape
    jerk = (lambda i: None) if law is TimeLaw.TRAPEZOID else (lambda i: speed.jerk[i])
    alone = [optimal_profile(law, dq[i], speed.velocity[i], speed.acceleration[i], jerk(i)).duration for i in range(4)]
    assert T >= max(alone) * (1.0 - 1e-12)
    if law is TimeLaw.QUINTIC:  # one shape for every axis: exactly the slowest axis's time
        assert T == pytest.approx(max(alone), rel=1e-12)


# ---- radial moves ----------------------------------------------------------------------------------------------------
R_FOLD = folded_radius(ROBOT)


@pytest.mark.parametrize("law", list(TimeLaw))
@seed(2315)
@settings(max_examples=10, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.2, 1.5), st.floats(1.0, 10.0), st.floats(0.005, 0.05))
def test_radial_moves_stay_within_their_path_bounds_reach_one_and_are_the_shortest(law, x0, x1, lv, la, jt):
    r0 = R_FOLD + 0.01 + (0.68 - R_FOLD) * x0
    r1 = R_FOLD + 0.01 + (0.68 - R_FOLD) * x1
    if abs(r1 - r0) < 1e-3:
        r1 = r0 + 0.05 if r0 < 0.6 else r0 - 0.05
    speed = SpeedSet.from_robot(ROBOT, linear_velocity=lv, linear_acceleration=la, linear_jerk=la / jt)
    m = radial_move(ROBOT, 0.3, r0, r1, z=0.1, law=law, speed=speed)
    jerk = None if law is TimeLaw.TRAPEZOID else speed.linear_jerk
    family = TimeLaw.SCURVE if law is TimeLaw.RUCKIG else law
    corners = _corners(optimal_profile(family, r1 - r0, lv, la, jerk).shape)  # where the path's peaks would be
    t = np.unique(np.concatenate([np.linspace(0.0, m.duration, 20001), m.duration * corners]))
    _, rd, rdd, rddd = m.path(t)
    ratios = [np.abs(rd).max() / lv, np.abs(rdd).max() / la]
    if jerk is not None:
        ratios.append(np.abs(rddd).max() / jerk)
    _check_within_and_reached(np.array(ratios), f"radial {law.value} {r0!r} → {r1!r}")
    brute = _brute_time(family, abs(r1 - r0), lv, la, jerk)
    assert m.duration <= brute * (1.0 + 1e-9) and brute <= m.duration * (1.0 + TOL_GRID[family])
