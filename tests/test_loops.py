"""Loop analysis (scaralab.analysis.loops): checked against the simulator by sine sweeps, and against closed forms."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import scaralab
from scaralab.analysis.loops import loop_analysis, pose_sweep, stability_margins
from scaralab.control.servo import AxisPD, ComputedTorqueGains, ServoConfig
from scaralab.sim import Scenario
from scaralab.sim.conditions import Conditions

ROBOT = scaralab.paper_robot()
IDEAL = Conditions(ideal_sensors=True, ideal_velocity=True, friction=False)
POSE = np.array([0.3, 1.2, -0.7, 0.1])
SWEEP_HZ = (2.0, 5.0, 10.0, 20.0, 40.0, 60.0)


@dataclass(frozen=True)
class Sine:
    """Hold ``q0``; axis ``axis`` follows q0 + amplitude·sin(ωt) (q, q̇, q̈ consistent)."""

    q0: np.ndarray
    axis: int
    amplitude: float
    frequency_hz: float
    duration: float

    def sample(self, t):
        t = np.asarray(t, float)
        w = 2 * math.pi * self.frequency_hz
        q = np.tile(self.q0, (t.size, 1))
        qd = np.zeros((t.size, 4))
        qdd = np.zeros((t.size, 4))
        q[:, self.axis] += self.amplitude * np.sin(w * t)
        qd[:, self.axis] = self.amplitude * w * np.cos(w * t)
        qdd[:, self.axis] = -self.amplitude * w * w * np.sin(w * t)

        @dataclass
        class S:
            q: np.ndarray
            qd: np.ndarray
            qdd: np.ndarray

        return S(q, qd, qdd)


def _fit(t, y, w):
    """Complex amplitude of the sine at ω in y(t) (least squares with an offset)."""
    a = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(a, y, rcond=None)
    return c[0] + 1j * c[1]  # y ≈ Im(X e^{jωt}) with X = c0 + j c1 (sin ↔ 1)


def _measured(servo: ServoConfig, axis: int, f_hz: float, amplitude: float = 30e-6) -> complex:
    w = 2 * math.pi * f_hz
    period = 1.0 / f_hz
    transient = 0.6
    n_per = max(2, math.ceil(0.25 / period))
    duration = transient + n_per * period
    sc = Scenario(ROBOT, Sine(POSE, axis, amplitude, f_hz, duration), servo=servo, conditions=IDEAL)
    res = scaralab.simulate(sc)
    t0 = res.t[-1] - n_per * period
    keep = res.t > t0 + 0.5 * servo.servo_period
    keep[np.flatnonzero(keep)[: max(0, keep.sum() - round(n_per * period * servo.servo_rate_hz))]] = False
    y = _fit(res.t[keep], res.q[keep, axis] - POSE[axis], w)
    return y / amplitude


@pytest.mark.parametrize(
    "servo",
    [ServoConfig(law="independent"), ServoConfig(law="computed_torque")],
    ids=["independent", "computed_torque"],
)
def test_sine_sweep_of_the_simulator_matches_the_reference_response(servo):
    la = loop_analysis(
        Scenario(ROBOT, Sine(POSE, 0, 1e-5, 1.0, 1.0), servo=servo, conditions=IDEAL),
        pose=POSE,
        frequencies=2 * math.pi * np.array(SWEEP_HZ),
    )
    worst_gain, worst_phase = 0.0, 0.0
    for axis in range(4):
        predicted = la.axes[scaralab.JOINT_NAMES[axis]].reference_response
        for k, f in enumerate(SWEEP_HZ):
            m = _measured(servo, axis, f)
            gain_err = abs(abs(m) / abs(predicted[k]) - 1.0)
            phase_err = abs(math.degrees(np.angle(m / predicted[k])))
            worst_gain, worst_phase = max(worst_gain, gain_err), max(worst_phase, phase_err)
            assert gain_err < 0.05, (axis, f, m, predicted[k])
            assert phase_err < 5.0, (axis, f, m, predicted[k])
    print(f"sine sweep {servo.law}: worst gain error {100 * worst_gain:.3g} %, phase {worst_phase:.3g} deg")


def _exact_ct(**changes) -> ServoConfig:
    return ServoConfig(law="computed_torque", ideal_current_loop=True, **changes)


@pytest.mark.parametrize("delay", [0, 2])
def test_exact_computed_torque_closes_the_pd_error_dynamics_per_axis(delay):
    # with M̂ = M each axis is the double integrator closed by Kp + Kd s: T = L/(1 + L), L = (Kd s + Kp)/s² · e^{−sτ}
    # with τ the delay line plus the hold's half sample; the discrete model agrees to the hold's higher-order terms
    cfg = _exact_ct(computed_torque=ComputedTorqueGains(elbow=AxisPD(natural_frequency=90.0, damping=0.8)))
    w = 2 * math.pi * np.logspace(-1, 1.7, 60)  # 0.1 … 50 Hz
    la = loop_analysis(
        cfg, ROBOT, "folded", conditions=IDEAL.model_copy(update={"delay_samples": delay}), frequencies=w
    )
    s = 1j * w
    tau = (delay + 0.5) * cfg.servo_period
    for name, pd in zip(scaralab.JOINT_NAMES, cfg.computed_torque.as_tuple()):
        lo = (pd.kd * s + pd.kp) / s**2 * np.exp(-s * tau)
        t_expected = lo / (1 + lo)
        ax = la.axes[name]
        assert np.max(np.abs(ax.complementary / t_expected - 1)) < 0.01, name
        assert np.max(np.abs(ax.feedback_response / t_expected - 1)) < 0.01, name
        assert np.max(np.abs(ax.open_loop / lo - 1)) < 0.01, name
        if delay == 0:  # ...and tends to the analytic (Kd s + Kp)/(s² + Kd s + Kp) at low frequency
            analytic = (pd.kd * s + pd.kp) / (s**2 + pd.kd * s + pd.kp)
            assert abs(ax.complementary[0] / analytic[0] - 1) < 1e-4


def test_cascade_position_loop_tends_to_the_continuous_synthesis_model():
    from scaralab.synthesis import cascade_open_loop

    # ideal current loop, no delay, ideal velocity sensor, 200 kHz servo: the discrete loop → the continuous one
    cfg = ServoConfig(servo_rate_hz=200_000.0, ideal_current_loop=True, velocity_filter_hz=None)
    w = 2 * math.pi * np.logspace(-1, 2.5, 50)
    la = loop_analysis(cfg, ROBOT, "extended", conditions=IDEAL, frequencies=w, break_at="position")
    gains = cfg.cascade.z
    lc = cascade_open_loop(gains, scaralab.mass_matrix(ROBOT, POSE)[3, 3], ROBOT.drives.z.motor.torque_constant)
    expected = lc(1j * w)
    assert np.max(np.abs(la.axes["z"].open_loop / expected - 1)) < 0.01
    from scaralab.synthesis import cascade_bandwidth

    bw = cascade_bandwidth(gains, scaralab.mass_matrix(ROBOT, POSE)[3, 3], ROBOT.drives.z.motor.torque_constant)
    assert la.axes["z"].bandwidth == pytest.approx(bw, rel=0.01)


def test_margins_of_an_integrator_with_delay_are_exact():
    wc, delay = 100.0, 2e-3

    def loop(w):
        return wc / (1j * w) * np.exp(-1j * w * delay)

    m = stability_margins(loop, np.logspace(0, 4, 300))
    assert m.crossover_frequency == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(90.0 - wc * delay * 180 / math.pi, abs=1e-7)
    assert m.delay_margin_s == pytest.approx((math.pi / 2) / wc - delay, rel=1e-7)
    assert m.phase_crossover_frequency == pytest.approx(math.pi / (2 * delay), rel=1e-9)
    assert m.gain_margin == pytest.approx(math.pi / (2 * delay * wc), rel=1e-8)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(math.pi / (2 * delay * wc)), rel=1e-8)
    # no crossover at all: undefined margins, said so
    m2 = stability_margins(lambda w: 0.1 / (1j * w + 10.0), np.logspace(0, 3, 50))
    assert math.isnan(m2.phase_margin_deg) and math.isinf(m2.gain_margin) and m2.notes


def test_coupling_vanishes_with_exact_computed_torque_and_not_with_the_independent_cascade():
    w = 2 * math.pi * np.logspace(-1, 2, 80)
    off = ~np.eye(4, dtype=bool)
    ct = loop_analysis(_exact_ct(), ROBOT, "folded", conditions=IDEAL, frequencies=w)
    ind = loop_analysis(ServoConfig(), ROBOT, "folded", conditions=IDEAL, frequencies=w)
    assert ct.stable and ind.stable
    assert ct.mimo.peak_coupling[off].max() < 0.01
    assert ind.mimo.peak_coupling[off].max() > 0.1
    # the singular values spread where the loops couple
    assert np.all(ind.mimo.sigma_max >= ind.mimo.sigma_min)
    # the decoupling feedforward leaves the loops as they are (only the reference response changes)
    dff = loop_analysis(ServoConfig(law="decoupled_feedforward"), ROBOT, "folded", conditions=IDEAL, frequencies=w)
    for name in scaralab.JOINT_NAMES:
        np.testing.assert_allclose(dff.axes[name].open_loop, ind.axes[name].open_loop, rtol=1e-9)
    # ...and cuts the coupling where the low-passed acceleration (100 Hz) is still in phase: up to 20 Hz
    low = w <= 2 * math.pi * 20.0
    assert dff.mimo.coupling[low][:, off].max() < 0.5 * ind.mimo.coupling[low][:, off].max()


def test_model_mismatch_couples_computed_torque_and_state_space_outer_loop_equals_the_pid():
    from scaralab.control.servo import OuterLoops
    from scaralab.sim.conditions import Mismatch
    from scaralab.synthesis.discrete import pd_outer_loop

    w = 2 * math.pi * np.logspace(-1, 2, 60)
    pid = AxisPD(natural_frequency=60.0, integral=2e4)
    cfg = _exact_ct(computed_torque=ComputedTorqueGains(shoulder=pid))
    blk = _exact_ct(outer=OuterLoops(shoulder=pd_outer_loop(pid, 2.5e-4), elbow=pd_outer_loop(AxisPD(), 2.5e-4)))
    a = loop_analysis(cfg, ROBOT, "folded", conditions=IDEAL, frequencies=w)
    b = loop_analysis(blk, ROBOT, "folded", conditions=IDEAL, frequencies=w)
    for name in scaralab.JOINT_NAMES:
        np.testing.assert_allclose(a.axes[name].open_loop, b.axes[name].open_loop, rtol=1e-9)
    sc = Scenario(ROBOT, Sine(POSE, 0, 1e-5, 1.0, 1.0), servo=_exact_ct(), conditions=IDEAL,
                  mismatch=Mismatch(random_spread=0.3), seed=3)  # fmt: skip
    mis = loop_analysis(sc, pose="folded", frequencies=w)
    off = ~np.eye(4, dtype=bool)
    assert mis.mimo.peak_coupling[off].max() > 0.01


def test_pose_sweep_and_the_paper_defaults_are_stable_with_margins():
    sweep = pose_sweep(ServoConfig(), ROBOT, 4)
    # folded to extended, closer together towards extended, where the margins fall fastest
    np.testing.assert_allclose(sweep.elbow_deg, [170.0, 170.0 * 4 / 9, 170.0 / 9, 0.0])
    assert sweep.stable.all()
    assert len(sweep.rows()) == 16
    for name in scaralab.JOINT_NAMES:
        assert np.all(sweep.phase_margin_deg[name] > 30.0)
        assert np.all(sweep.gain_margin_db[name] > 6.0)
        assert np.all(sweep.bandwidth_hz[name] > 5.0)
    # the shoulder inertia grows about 4× from folded to extended: its crossover moves
    assert sweep.crossover_hz["shoulder"][0] != pytest.approx(sweep.crossover_hz["shoulder"][-1], rel=0.05)
    # its figure runs as its title says: folded (170°) on the left, extended (0°) on the right
    from scaralab.viz.loop_plots import plot_margins_vs_pose

    axes = plot_margins_vs_pose(sweep).get_axes()
    assert all(ax.get_xlim()[0] > ax.get_xlim()[1] for ax in axes)
    assert axes[-1].get_xlabel() == "elbow angle [deg] (wrist = −elbow): folded → extended"


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="pose"):
        loop_analysis(ServoConfig(), ROBOT, "sideways")
    with pytest.raises(ValueError, match="Nyquist"):
        loop_analysis(ServoConfig(), ROBOT, "folded", frequencies=[1.0, 1e5])
    with pytest.raises(ValueError, match="robot"):
        loop_analysis(ServoConfig(), None, "folded")


def test_cli_analyze_writes_plots_and_prints_margins(tmp_path):
    from typer.testing import CliRunner

    from scaralab.cli.app import app

    scen = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "shoulder_180_independent.toml"
    out = tmp_path / "an"
    res = CliRunner().invoke(app, ["analyze", str(scen), "--pose", "folded", "--out", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("shoulder", "elbow", "wrist", "z", "phase", "delay", "[dB]", "[ms]", "saved"):
        assert name in res.output
    for png in ("bode.png", "sensitivity.png", "nichols.png"):
        assert (out / png).stat().st_size > 1000
    bad = CliRunner().invoke(app, ["analyze", str(scen), "--pose", "1,2"])
    assert bad.exit_code == 2 and "error:" in bad.output
    missing = CliRunner().invoke(app, ["analyze", str(tmp_path / "none.toml")])
    assert missing.exit_code == 2 and "error:" in missing.output


# ------------------------------------------------------------------ the vectorised refinement against Brent's method


def _brent_margins(loop, w):
    """The crossings refined by scipy's Brent method one frequency at a time (the refinement this module used
    before the vectorised one): (gain crossings, phase crossings with Re L < 0)."""
    from scipy.optimize import brentq

    def one(x):
        return complex(np.asarray(loop(np.array([x])))[0])

    lw = loop(w)
    out = []
    for fun, vals in ((lambda x: abs(one(x)) - 1.0, np.abs(lw) - 1.0), (lambda x: one(x).imag, lw.imag)):
        ks = np.flatnonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)
        out.append([brentq(fun, w[k], w[k + 1], xtol=1e-14 * w[k + 1], rtol=1e-15) for k in ks])
    return out[0], [x for x in out[1] if one(x).real < 0]


@pytest.mark.parametrize("seed", range(6))
def test_vectorised_crossings_equal_brents_method(seed):
    """Random loops (an integrator, a lag, a lightly damped mode and a delay): every crossing the vectorised
    refinement finds equals Brent's to 1e-11 relative, and the margins follow from them."""
    rng = np.random.default_rng(seed)
    k, a, wn = rng.uniform(20, 200), rng.uniform(5, 80), rng.uniform(100, 900)
    zeta, delay = rng.uniform(0.02, 0.4), rng.uniform(2e-4, 2e-3)

    def loop(w):
        s = 1j * np.asarray(w, float)
        return k * (s + a) / (s * s) * wn**2 / (s * s + 2 * zeta * wn * s + wn**2) * np.exp(-s * delay)

    w = np.logspace(0, 4, 700)
    m = stability_margins(loop, w)
    gc, pc = _brent_margins(loop, w)
    assert len(m.crossovers) == len(gc) and len(m.phase_crossovers) == len(pc)
    np.testing.assert_allclose(m.crossovers, gc, rtol=1e-11)
    np.testing.assert_allclose(m.phase_crossovers, pc, rtol=1e-11)
    pm = min(float(np.angle(-loop(np.array([x]))[0], deg=True)) for x in gc)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("zeta", [0.05, 0.2, 0.5])
def test_refined_peak_equals_the_closed_form_resonance(zeta):
    """max |1/(1 − (ω/ωn)² + 2jζω/ωn)| = 1/(2ζ√(1 − ζ²)), at ω = ωn√(1 − 2ζ²), from a coarse grid."""
    from scaralab.analysis.loops import _peak

    wn = 300.0

    def fun(w):
        r = np.asarray(w, float) / wn
        return 1.0 / (1.0 - r * r + 2j * zeta * r)

    w = np.logspace(1, 4, 120)
    peak = _peak(fun, w, np.abs(fun(w)))
    assert peak == pytest.approx(1.0 / (2 * zeta * math.sqrt(1 - zeta**2)), rel=1e-12)


def test_margins_and_peaks_of_many_loops_equal_each_loop_alone():
    """stability_margins_many and _peaks (the studio's four axes in one refinement) give each loop's margins and
    peak exactly as the one-loop functions do."""
    from scaralab.analysis.loops import _peak, _peaks, stability_margins_many

    rng = np.random.default_rng(7)
    params = [(rng.uniform(20, 200), rng.uniform(5, 80), rng.uniform(100, 900), rng.uniform(0.02, 0.4),
               rng.uniform(2e-4, 2e-3)) for _ in range(4)]  # fmt: skip

    def one(j, w):
        k, a, wn, zeta, delay = params[j]
        s = 1j * np.asarray(w, float)
        return k * (s + a) / (s * s) * wn**2 / (s * s + 2 * zeta * wn * s + wn**2) * np.exp(-s * delay)

    def many(x, i):
        return np.array([one(int(j), np.array([xx]))[0] for xx, j in zip(x, i)], complex)

    w = np.logspace(0, 4, 700)
    grid = np.stack([one(j, w) for j in range(4)])
    together = stability_margins_many(many, w, grid)
    sens = np.abs(1.0 / (1.0 + grid))
    peaks = _peaks(lambda x, i: 1.0 / (1.0 + many(x, i)), w, sens)
    for j in range(4):
        alone = stability_margins(lambda x, j=j: one(j, x), w)
        for f in dataclasses.fields(alone):
            mine, theirs = getattr(together[j], f.name), getattr(alone, f.name)
            assert mine == theirs or (math.isnan(mine) and math.isnan(theirs)), (j, f.name)
        assert peaks[j] == _peak(lambda x, j=j: 1.0 / (1.0 + one(j, x)), w, sens[j])


def test_block_diagonal_frequency_response_equals_the_dense_solve():
    """A block-diagonal A (shuffled) is solved block by block on a large grid: equal to the dense solve."""
    from scaralab.control.laws.base import BLOCK_SOLVE_POINTS, _state_blocks, frequency_response

    rng = np.random.default_rng(3)
    blocks = [rng.normal(size=(m, m)) * 0.3 for m in (3, 4, 1, 4)]
    n = sum(b.shape[0] for b in blocks)
    a = np.zeros((n, n))
    k = 0
    for blk in blocks:
        a[k : k + blk.shape[0], k : k + blk.shape[0]] = blk
        k += blk.shape[0]
    perm = rng.permutation(n)
    a = a[np.ix_(perm, perm)]
    b, c, d = rng.normal(size=(n, 5)), rng.normal(size=(3, n)), rng.normal(size=(3, 5))
    assert sorted(g.size for g in _state_blocks(a)) == [1, 3, 4, 4]
    z = np.exp(1j * np.linspace(0.01, 3.1, 2 * BLOCK_SOLVE_POINTS))
    dense = (
        c[None] @ np.linalg.solve(z[:, None, None] * np.eye(n) - a, np.broadcast_to(b.astype(complex), (z.size, n, 5)))
        + d
    )
    np.testing.assert_allclose(frequency_response(a, b, c, d, z), dense, rtol=1e-11, atol=1e-12)
