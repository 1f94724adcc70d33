"""Measured frequency responses (scaralab.analysis.frf) and tuning from them (scaralab.tuning.frd): the measured
plant against the analytic linearisation, the margins measured on the compiled simulator against loop_analysis,
gains tuned from the FRD checked on the model, bad input refused, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import scaralab
from scaralab.analysis.frf import FrfError, analytic_plant, measure_frf, model_difference
from scaralab.analysis.loops import loop_analysis
from scaralab.io import load_scenario
from scaralab.io.frd_file import load_frd, write_frd
from scaralab.tuning import PlantSet, TuningSpec, plant_set
from scaralab.tuning.frd import frd_margins, simulated_margins, tune_from_frd
from scaralab.tuning.tuner import cascade_family

EXAMPLE = "examples/scenarios/shoulder_180_independent.toml"
POSE = [0.0, math.radians(60.0), math.radians(-30.0), 0.1]
ROTARY = ("shoulder", "elbow", "wrist")
#: a short measurement: 8 random-phase realisations of a 40-line multisine, 1024 samples a period (4 s simulated)
FAST = dict(samples_per_period=1024, n_lines=40, f_max=600.0, amplitude=4.0, seed=3)


@pytest.fixture(scope="module")
def scenario():
    """The example's robot with well-damped cascade gains (the tuner's family at a 60 Hz speed crossover, not
    Table 2's, whose loop has 0.05 dB of gain margin), realistic sensing, simulated windings, one sample of delay;
    Coulomb/Stribeck friction off (the linearisation leaves it out; test_friction_bias_is_not_flagged)."""
    sc = load_scenario(EXAMPLE)
    spec = TuningSpec(plants=PlantSet(elbow_deg=(0.0, 120.0), wrist_deg=(0.0, 90.0), payloads_kg=(0.0,)))
    fam = cascade_family(sc.servo, sc.robot, plant_set(sc.robot, spec.plants), spec)
    cfg = fam.config(np.full(4, 2 * math.pi * 60.0), (4.0, 4.0))
    cond = sc.conditions.model_copy(update={"delay_samples": 1, "friction": False, "ideal_sensors": False})
    out = dataclasses.replace(sc, servo=cfg, conditions=cond)
    assert loop_analysis(out, pose=POSE).stable
    return out


@pytest.fixture(scope="module")
def measured(scenario):
    return {a: measure_frf(scenario, pose=POSE, axis=a, **FAST) for a in ROTARY}


def test_measured_plant_equals_the_linearisation(scenario, measured):
    """1 dB / 5° up to f_servo/8 wherever the coherence exceeds 0.9, on most of the lines."""
    for a, m in measured.items():
        model = analytic_plant(scenario, POSE, a, m.frequencies)
        db, deg, n = model_difference(m, model, f_max_hz=m.servo_rate_hz / 8)
        below = int(np.sum(m.frequencies_hz <= m.servo_rate_hz / 8))
        assert n >= 0.8 * below, (a, n, below)
        assert db < 1.0 and deg < 5.0, (a, db, deg)


def test_the_check_can_fail(scenario, measured):
    """The same measurement against the plant of another pose, or with the axis' own loop closed, is far off."""
    m = measured["shoulder"]
    other = analytic_plant(scenario, [0.0, 0.0, 0.0, 0.1], "shoulder", m.frequencies)
    assert model_difference(m, other, f_max_hz=500.0)[0] > 1.0
    own = loop_analysis(scenario, pose=POSE, frequencies=m.frequencies).axes["shoulder"].open_loop
    wrong = analytic_plant(scenario, POSE, "shoulder", m.frequencies) / (1.0 + own)
    assert model_difference(m, wrong, f_max_hz=500.0)[0] > 1.0


def test_chirp_and_schroeder_measure_the_same_plant(scenario):
    """One-realisation signals (coherent quantisation error stays): exact with ideal sensors."""
    ideal = dataclasses.replace(scenario, conditions=scenario.conditions.model_copy(update={"ideal_sensors": True}))
    for kw in (dict(signal="chirp"), dict(signal="multisine", phases="schroeder")):
        m = measure_frf(ideal, pose=POSE, axis="elbow", periods=2, samples_per_period=1024, f_max=600.0, **kw)
        model = analytic_plant(ideal, POSE, "elbow", m.frequencies)
        db, deg, n = model_difference(m, model, f_max_hz=500.0)
        assert n > 30 and db < 1.0 and deg < 5.0, (kw, n, db, deg)


def _with_friction(scenario):
    return dataclasses.replace(scenario, conditions=scenario.conditions.model_copy(update={"friction": True}))


def test_friction_bias_is_not_flagged(scenario):
    """Held still with the Coulomb/Stribeck friction on (the paper robot's LuGre model), the measured plant is
    friction's describing-function plant: coherent (periodic in every realisation) and more than 1 dB off the
    linearisation with the friction left out, and further off the bristles' linearisation at rest (the excitation
    slides them). Measuring while drifting fixes it (the next test)."""
    sc = _with_friction(scenario)
    assert scaralab.paper_robot().drives.wrist.friction.model.value == "lugre"
    m = measure_frf(sc, pose=POSE, axis="wrist", **FAST)
    db, _, n = model_difference(m, analytic_plant(sc, POSE, "wrist", m.frequencies), f_max_hz=500.0)
    assert n > 20 and db > 1.0
    db_rest, _, _ = model_difference(m, analytic_plant(sc, POSE, "wrist", m.frequencies, friction="rest"),
                                     f_max_hz=500.0)  # fmt: skip
    assert db_rest > 5.0


@pytest.fixture(scope="module")
def drifting(scenario):
    """The three rotary axes measured with friction on while all three drift at 0.1 rad/s (FAST's 6.1 s: a
    0.61 rad ramp centred on the pose)."""
    sc = _with_friction(scenario)
    return sc, {a: measure_frf(sc, pose=POSE, axis=a, drift=[0.1, 0.1, 0.1, 0.0], **FAST) for a in ROTARY}


def test_measured_plant_with_friction_while_drifting_equals_the_linearisation(drifting):
    """With every rotary axis sliding, the friction is a constant level plus the viscous term: the measured plant
    equals the linearisation (friction's rest linearisation on the axes that do not slide: Z) within 1 dB / 5°
    up to f_servo/8 where the coherence exceeds 0.9 — the FRF check of docs/tuning.md with friction on. Measured
    0.24–0.40 dB, 1.1–2.3° (benchmarks/bench_frf.py, friction_on)."""
    from scaralab.analysis.frf import analytic_plant_of

    sc, measured = drifting
    for a, m in measured.items():
        assert m.metadata["drift"] == [0.1, 0.1, 0.1, 0.0]
        assert all(v > 0.0 for v in m.metadata["slowest_drift_speed"].values())  # never stuck
        assert m.metadata["drift_span"][0] == pytest.approx(0.1 * m.metadata["simulated_s"])
        model = analytic_plant_of(sc, m)
        db, deg, n = model_difference(m, model, f_max_hz=m.servo_rate_hz / 8)
        assert n >= 0.8 * int(np.sum(m.frequencies_hz <= m.servo_rate_hz / 8)), (a, n)
        assert db < 1.0 and deg < 5.0, (a, db, deg)
        # the check can fail: the same measurement against the reading with the other axes stuck is far off
        stuck = analytic_plant(sc, POSE, a, m.frequencies, friction="rest", sliding=(a,))
        assert model_difference(m, stuck, f_max_hz=m.servo_rate_hz / 8)[0] > 2.0, a


def test_a_drift_that_stops_or_leaves_the_limits_is_refused(scenario):
    sc = _with_friction(scenario)
    few = dict(samples_per_period=256, n_lines=10, f_max=400.0, realisations=2, seed=1)
    with pytest.raises(FrfError, match=r"drift of the shoulder = 0.001 rad/s: it stopped or reversed on \d+ of"):
        measure_frf(sc, pose=POSE, axis="shoulder", drift=0.001, amplitude=4.0, **few)
    with pytest.raises(FrfError, match=r"drift of the elbow = 5 rad/s: must be finite and at most half its velocity"):
        measure_frf(sc, pose=POSE, axis="shoulder", drift=[0.1, 5.0, 0.0, 0.0], **few)
    with pytest.raises(FrfError, match="the ramp leaves the joint limits"):
        measure_frf(sc, pose=[0.0, 3.0, 0.0, 0.1], axis="elbow", drift=0.5, **few)
    for bad, words in ((0.0, "must not be 0"), ([0.0] * 4, "at least one axis"), ([0.1, 0.1], "one speed"),
                       ("fast", "one speed"), (math.nan, "must be finite")):  # fmt: skip
        with pytest.raises(FrfError, match=words):
            measure_frf(sc, pose=POSE, axis="shoulder", drift=bad, **few)


def test_simulated_margins_match_the_loop_analysis(scenario):
    """Open loop measured on the compiled loop (broken at the torque) vs loop_analysis (broken at the command):
    GM within 1 dB (the phase crossover is interpolated between log-spaced lines), PM within 1°, M_s within 3 %."""
    sm = simulated_margins(scenario, pose=POSE, **{**FAST, "f_max": 1200.0})
    la = loop_analysis(scenario, pose=POSE)
    for a in ROTARY:
        s, x = sm[a], la.axes[a]
        assert abs(s.gain_margin_db - x.gain_margin_db) < 1.0, (a, s.gain_margin_db, x.gain_margin_db)
        assert abs(s.phase_margin_deg - x.phase_margin_deg) < 1.0, (a, s.phase_margin_deg, x.phase_margin_deg)
        assert abs(s.peak_sensitivity / x.peak_sensitivity - 1.0) < 0.03, (a, s.peak_sensitivity)


def test_low_coherence_crossover_is_refused(measured):
    m = measured["shoulder"]
    g = frd_margins(m.open_loop, m.frequencies, m.coherence)
    k = int(np.argmin(np.abs(m.frequencies - g["wc"])))
    coh = m.coherence.copy()
    coh[max(k - 1, 0) : k + 2] = 0.5
    with pytest.raises(FrfError, match=r"coherence <= 0.9, \d"):
        frd_margins(m.open_loop, m.frequencies, coh)


def test_frd_tuned_gains_meet_the_spec_on_the_model(scenario):
    """Tuned on the FRDs of two poses (every rotary axis: the MIMO plant), checked by the exact loop analysis at
    the measured poses (the default spec: GM 8 dB, PM 45°, M_s 1.6)."""
    ext = [0.0, 0.0, 0.0, 0.1]
    wide = {**FAST, "f_max": 1200.0, "samples_per_period": 2048, "n_lines": 60}  # the band holds the crossings
    frds = [measure_frf(scenario, pose=q, axis=a, **wide) for q in (POSE, ext) for a in ROTARY]
    spec = TuningSpec(delay_samples=1)
    res = tune_from_frd(scenario, frds, spec)
    assert res.certificate is None and len(res.plants) == 2
    assert res.config.cascade.z == scenario.servo.cascade.z  # unmeasured: kept
    for q in (POSE, ext):
        la = loop_analysis(res.config, scenario.robot, q, conditions=scenario.conditions, delay_samples=1)
        assert la.stable
        for a in ROTARY:
            x = la.axes[a]
            assert x.gain_margin_db >= 8.0 and x.phase_margin_deg >= 45.0 and x.peak_sensitivity <= 1.6, (q, a)


def test_gains_tuned_from_frds_measured_with_friction_while_drifting_meet_the_spec_on_the_model(scenario):
    """As a drive tunes an axis with Coulomb friction: the three rotary FRDs measured with the paper robot's LuGre
    friction on, every rotary axis drifting at 0.1 rad/s (12.3 s: a 1.23 rad ramp centred on the pose), then tuned
    and checked by the exact loop analysis at the pose (the default spec)."""
    sc = _with_friction(scenario)
    wide = {**FAST, "f_max": 1200.0, "samples_per_period": 2048, "n_lines": 60}
    frds = [measure_frf(sc, pose=POSE, axis=a, drift=[0.1, 0.1, 0.1, 0.0], **wide) for a in ROTARY]
    res = tune_from_frd(sc, frds, TuningSpec(delay_samples=1))
    la = loop_analysis(res.config, sc.robot, POSE, conditions=sc.conditions, delay_samples=1)
    assert la.stable
    for a in ROTARY:
        x = la.axes[a]
        assert x.gain_margin_db >= 8.0 and x.phase_margin_deg >= 45.0 and x.peak_sensitivity <= 1.6, a


@pytest.mark.parametrize(
    "kw, needle",
    [
        (dict(pose=[0.0, 3.5, 0.0, 0.1]), "elbow = 3.5 rad lies outside its joint limits"),
        (dict(amplitude=25.0), "current limit 20 A"),
        (dict(f_max=2500.0), "Nyquist frequency 2000 Hz"),
        (dict(periods=1, realisations=1, phases="schroeder"), "periods = 1"),
        (dict(axis="knee"), "axis = 'knee'"),
    ],
)
def test_bad_input_is_refused_naming_the_quantity(scenario, kw, needle):
    args = {"pose": POSE, **kw}
    with pytest.raises(FrfError, match=needle.replace("(", r"\(")):
        measure_frf(scenario, **args)


def test_frd_file_round_trip(tmp_path, measured):
    m = measured["elbow"]
    write_frd(m, tmp_path, model=m.plant * 1.01)
    back, model = load_frd(tmp_path)
    assert back.axis == "elbow" and np.allclose(back.plant, m.plant) and np.allclose(back.column_u, m.column_u)
    assert np.allclose(model, m.plant * 1.01)
    assert (tmp_path / "frd.csv").read_text().startswith("frequency_hz,magnitude_db,phase_deg,coherence")


def test_lazy_top_level_export():
    assert scaralab.measure_frf is measure_frf


def test_cli_measure_frf(tmp_path):
    from typer.testing import CliRunner

    from scaralab.cli.app import app

    out = tmp_path / "frd"
    r = CliRunner().invoke(app, ["measure-frf", EXAMPLE, "--pose", "60,-30", "--axis", "wrist", "--out", str(out),
                                 "--samples", "512", "--lines", "20", "--f-max", "600"])  # fmt: skip
    assert r.exit_code == 0, r.output
    data = json.loads((out / "wrist" / "frd.json").read_text())
    assert data["axis"] == "wrist" and len(data["frequencies_hz"]) == len(data["model"]["re"])
    assert (out / "wrist" / "bode.png").stat().st_size > 0
    assert "friction on and no --drift" in " ".join(r.output.split())  # the example has friction on
    args = ["--pose", "60,-30", "--samples", "512", "--lines", "20", "--f-max", "600", "--drift", "0.1,0.1,0.1,0"]
    r = CliRunner().invoke(app, ["measure-frf", EXAMPLE, "--axis", "wrist", "--out", str(out), *args])
    assert r.exit_code == 0, r.output
    assert "no --drift" not in r.output
    assert json.loads((out / "wrist" / "frd.json").read_text())["metadata"]["drift"] == [0.1, 0.1, 0.1, 0.0]
    r = CliRunner().invoke(app, ["measure-frf", EXAMPLE, "--drift", "0.1,0.2", "--out", str(out)])
    assert r.exit_code == 2 and "--drift = '0.1,0.2': 2 values; must be one speed or four" in r.output
    r = CliRunner().invoke(app, ["measure-frf", EXAMPLE, "--pose", "200,0", "--axis", "elbow", "--out", str(out)])
    assert r.exit_code == 2 and "outside its joint limits" in r.output


def test_cli_tune_frd_refuses_a_folder_without_frd(tmp_path):
    from typer.testing import CliRunner

    from scaralab.cli.app import app

    (tmp_path / "empty").mkdir()
    r = CliRunner().invoke(app, ["tune", EXAMPLE, "--frd", str(tmp_path / "empty"), "--out", str(tmp_path / "t.toml")])
    assert r.exit_code == 2 and "no frd.json in this folder" in r.output


def test_the_mean_torque_makes_the_indirect_estimate_exact(scenario):
    """On the linear model (no simulation): the indirect estimate with the total torque d + X·a (X the current
    loop's mean torque per ampere, locked rotor) equals the ZOH-torque plant, and −X·H(d→a)/(1 + X·H(d→a)) the loop
    broken at the command, below f_servo/8 — two independent constructions of each."""
    import control as ct

    from scaralab.analysis import loops as lp
    from scaralab.analysis.frf import current_loop_torque

    cfg, rob, cond = scenario.servo, scenario.robot, scenario.conditions
    q = np.asarray(POSE)
    w = 2 * math.pi * np.geomspace(1.0, 500.0, 80)
    law = cfg.control_law
    ts, eye, nm = cfg.servo_period, np.eye(4), lp._names
    parts = [lp._plant(rob, q, cfg, cond, rob, torque_input=True), lp._delay_line(1, ts), *lp._sensing(cfg, cond),
             law.linear_controller(cfg, rob, q), lp._ss([], [], [], -eye, ts, nm("q"), nm("e"), "error"),
             lp._ss([], [], [], np.asarray(law.command_matrix(cfg, rob, q)), ts, nm("uc"), nm("c"), "N")]  # fmt: skip
    sys = ct.interconnect(parts, inplist=nm("t"), outlist=nm("q", "a", "m"), check_unused=False)
    h = lp._freq(tuple(np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D)), w, ts)
    x = current_loop_torque(rob, cfg, w)
    la = loop_analysis(scenario, pose=POSE, frequencies=w)
    for j, a in enumerate(ROTARY):
        hq, ha = h[:, j, j], h[:, 4 + j, j]
        p = hq / (1.0 + x[:, j] * ha)
        r = p / analytic_plant(scenario, POSE, a, w)
        assert np.max(np.abs(20 * np.log10(np.abs(r)))) < 0.2 and np.max(np.abs(np.angle(r, deg=True))) < 0.5
        loop = -x[:, j] * ha / (1.0 + x[:, j] * ha)
        r = loop / la.axes[a].open_loop
        assert np.max(np.abs(20 * np.log10(np.abs(r)))) < 0.5 and np.max(np.abs(np.angle(r, deg=True))) < 0.5
        # the sampled winding current K_t·i(t_n) in place of X·a is the wrong signal: far off
        hm = h[:, 8 + j, j]
        wrong = -hm / (1.0 + hm) / la.axes[a].open_loop
        assert np.max(np.abs(wrong - 1.0)) > 0.1
