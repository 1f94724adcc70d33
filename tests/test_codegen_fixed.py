"""The fixed-point export (scaralab.codegen: advisor, fixed, fixed_emit): the format advisor, the NumPy emulation of
the integer arithmetic, and the generated fixed-point C checked against both.

- the integer operations against exact integer arithmetic (Python's unbounded ints), seeded;
- the double emulator is the law's compiled step (bit for bit), so the ranges it records are the law's signals;
- the advisor's formats hold margin × peak in the finest 32-bit format; inputs are quantised to half an LSB;
- the generated C is the emulation bit for bit: `make test` beside the export (vectors from the emulation) and the
  closed loop with the C controller in the simulator equal to the closed loop with the emulation; the back-to-back
  run against the compiled double step within the advisor's bound in every command, no overflow, the tracking
  cost under one encoder count;
- every one of them for the three fixed-point laws (the cascade with and without the decoupling feedforward,
  computed torque with the PID outer loop);
- computed torque with the paper robot's H∞ outer loops (order 10, state-space blocks in fixed point): the double
  emulator is the compiled step, the C the emulation bit for bit, the SIL within the advisor's bound, no overflow;
- refusals: the disturbance observer and a state-space outer loop whose quantised pole leaves the unit circle
  (naming the law, the axis and the block),
  a margin below 1 or too large for the resolution, formats that overflow on a longer run or belong to another law
  (nothing written), a speed-loop gain schedule; the CLI.

The tests that compile C skip, with the reason, where the machine has no C compiler (``make test`` also needs make).
Runs are fractions of the paper's shoulder move (0.2 s: the acceleration towards the peak speed) to stay short.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import subprocess

import numpy as np
import pytest
from typer.testing import CliRunner

import scaralab
from scaralab.cli.app import app
from scaralab.codegen import ExportError, FormatError, advise_formats, check_formats, export_c, run_sil
from scaralab.codegen.fixed import (
    I32_MAX,
    I32_MIN,
    MAX_FRAC,
    Pair,
    _from1,
    _shift1,
    fixed_law,
    gain_format,
    shift,
    to_fixed,
)
from scaralab.control import LawCapabilityMissing, ServoConfig
from scaralab.control.laws.computed_torque import OUTER_MAX_ORDER
from scaralab.control.servo import AxisCascadeGains, AxisOuterLoop, CascadeGains, OuterLoops
from scaralab.model.records import JOINT_NAMES
from scaralab.sim import Conditions
from scaralab.sim.engine import PL_QUANT
from scaralab.sim.outside import EnginePlant, LawController, simulate_with_plant
from scaralab.sim.simulate import prepare_run
from scaralab.trajectory.joint import TimeLaw, joint_move

needs_cc = pytest.mark.skipif(
    shutil.which("cc") is None or shutil.which("make") is None,
    reason="no C compiler (cc) or make on this machine: the fixed-point C export's checks need them",
)

EXAMPLE = "examples/scenarios/shoulder_180_{}.toml"
SHORT = 0.2


def _scenario(law: str, duration: float = SHORT, **changes):
    sc = scaralab.load_scenario(EXAMPLE.format(law))
    return dataclasses.replace(sc, duration=duration, **changes)


LAWS = ("independent", "decoupled_feedforward", "computed_torque")


@pytest.fixture(scope="module")
def advised():
    """The advisor on 0.2 s of the shoulder move, for every fixed-point law (computed once for the module)."""
    out = {}
    for law in LAWS:
        sc = _scenario(law)
        out[law] = (sc, advise_formats(sc))
    return out


def test_the_integer_operations_are_exact_integer_arithmetic():
    rng = np.random.default_rng(22)
    big = 2**60
    for _ in range(300):
        v = rng.integers(-(2**62), 2**62, size=4, dtype=np.int64) >> rng.integers(0, 62, size=4)
        s = rng.integers(-70, 70, size=4)
        got = shift(v, s)
        for j in range(4):
            x, k = int(v[j]), int(s[j])
            if k > 62:
                want = 0
            elif k >= 0:
                want = (x + (1 << (k - 1))) // (1 << k) if k > 0 else x  # rounding half up, exactly
            else:
                m = min(-k, 62)
                want = x * (1 << m)
            want = max(-big, min(big, want))
            assert int(got[j]) == want, (x, k)
            assert _shift1(x, k) == want, (x, k)  # the emulators' scalar twin
    x = rng.normal(0.0, 3.0, 1000) * 10.0 ** rng.integers(-12, 3, 1000)
    for n in (0, 17, 31, 45, 60):
        q = to_fixed(x, np.full(x.shape, n))
        exact = np.clip(np.floor(np.ldexp(x, n) + 0.5), I32_MIN, I32_MAX)
        assert np.array_equal(q, exact.astype(np.int64))
        assert [_from1(v, 2.0**n) for v in x.tolist()] == q.tolist()
        inside = np.abs(np.ldexp(x, n)) < I32_MAX
        assert np.all(np.abs(np.ldexp(q[inside].astype(float), -n) - x[inside]) <= 2.0 ** -(n + 1))
    assert to_fixed(np.array([np.nan, 1e300, -1e300]), np.array([10, 10, 10])).tolist() == [0, I32_MAX, I32_MIN]
    assert [_from1(v, 2.0**10) for v in (math.nan, 1e300, -1e300, math.inf)] == [0, I32_MAX, I32_MIN, I32_MAX]


def test_a_constant_gets_the_finest_format_that_holds_it():
    rng = np.random.default_rng(7)
    for v in np.concatenate([rng.normal(0, 1, 200) * 10.0 ** rng.integers(-8, 6, 200), [5000.0, 2.5e-4, 1.0, -1.0]]):
        k, n = gain_format(v)
        assert abs(k) <= I32_MAX and abs(k * 2.0**-n - v) <= 2.0 ** -(n + 1)
        assert n == 62 or abs(math.floor(v * 2.0 ** (n + 1) + 0.5)) > I32_MAX  # one bit finer would not hold it
    assert gain_format(0.0) == (0, 31)


@pytest.mark.parametrize("law", LAWS)
def test_the_double_emulator_is_the_compiled_step(law):
    sc = _scenario(law, 0.2)
    law_ctrl, twin = LawController(), fixed_law(law).double()
    res = simulate_with_plant(sc, EnginePlant(sc), controller=Pair(law_ctrl, twin))
    rec = twin.records()
    assert np.array_equal(rec["current"], res.current_cmd)  # delay 0: the active command is this sample's
    assert np.array_equal(rec["model_torque"], res.torque_ff)
    assert np.array_equal(rec["west"], res.qd_est)
    assert np.any(rec["current"] != 0.0)
    # the emulator as the controller (the advisor's double run) is the law's closed loop, voltages included
    alone = simulate_with_plant(sc, EnginePlant(sc), controller=fixed_law(law).double())
    for name in ("q", "current_cmd", "voltage", "current"):
        assert np.array_equal(getattr(alone, name), getattr(res, name)), name


@pytest.mark.parametrize("law", LAWS)
def test_the_advisor_formats_hold_the_margin_in_the_finest_word(advised, law):
    sc, advice = advised[law]
    assert advice.overflows == 0 and advice.margin == 2.0
    names = {s.name for s in advice.signals}
    loop = {"ed", "v", "acc"} if law == "computed_torque" else {"w", "ev", "iv", "iff"}
    assert {"q", "e", "ip", "i", "ierr", "ic", "u"} | loop <= names and "qd_meas" not in names
    states = {f"x{i}" for i in range(OUTER_MAX_ORDER)} if law == "computed_torque" else set()  # no block: no states
    assert names == set(fixed_law(law).signal_names) - {"qd_meas"} - states
    travel = [max(abs(lo), abs(hi)) for lo, hi in (getattr(sc.robot.limits, n).position for n in JOINT_NAMES)]
    for s in advice.signals:
        assert s.range >= s.sized >= s.margin * s.peak, s
        if s.sized == 0.0:
            assert s.frac == 31
        elif s.frac < MAX_FRAC:
            assert (2**31 - 1) * 2.0 ** -(s.frac + 1) < s.sized, s  # one bit finer would not hold it
        if s.name == "q":
            assert s.range >= travel[JOINT_NAMES.index(s.axis)], s  # the position word holds the joint's travel
        if s.name in ("q", "qd_ref", "qdd_ref", "imeas"):  # an input: rounded to the nearest LSB
            assert s.quantisation_error <= 0.5 * s.lsb * (1 + 1e-9), s
    ref = prepare_run(sc).ref_q[:, 0]
    q = advice.signal("q", "shoulder")
    assert abs(ref).max() <= q.peak <= abs(ref).max() + 1e-4  # the reference's own peak (and the reading's)
    rows = advice.table(axes=("shoulder",))
    assert len(rows) == len([s for s in advice.signals if s.axis == "shoulder"])
    assert rows[0]["signal"] == "q" and rows[0]["format"] == q.format
    assert "| signal | axis |" in advice.text()
    assert advice.command_bound["current"] < 1e-3 and advice.command_bound["voltage"] < 1e-4
    cost = advice.tracking_cost_counts
    assert np.all(np.abs(cost) < 1.0), cost  # the fixed-point arithmetic costs less than one encoder count
    assert advice.rest_window == 0.0 and all(s.limit_cycle is None for s in advice.signals)  # still accelerating


@needs_cc
@pytest.mark.parametrize("law", LAWS)
def test_the_fixed_c_is_the_emulation_bit_for_bit_and_within_the_bound_of_the_double_step(advised, law, tmp_path):
    sc, advice = advised[law]
    done = export_c(sc, tmp_path / "c", "fixed", formats=advice, vector_duration=0.1)
    run = subprocess.run(["make", "-C", str(done.folder), "test"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "PASS: 400 servo samples" in run.stdout  # 0.1 s at 4 kHz
    for line in run.stdout.splitlines():
        if "max |diff|/peak per axis:" in line:
            assert line.split(":")[-1].split() == ["0", "0", "0", "0"], line  # bit for bit
    header = (done.folder / "scaralab_servo.h").read_text()
    assert "fixed point" in header and "int32_t ip;" in header
    assert ("split           : mixed design" in header) == (law != "independent")
    if law == "computed_torque":  # the float part named where a reader of the code looks
        assert "the nominal inverse dynamics M(q) (accf + v) + c(q, west) + g and tau / K_t in double" in header
    manifest = json.loads((done.folder / "export.json").read_text())
    assert manifest["precision"] == "fixed" and manifest["formats_fraction_bits"]["e"] == advice.frac["e"].tolist()
    source = (done.folder / "scaralab_servo.c").read_text()
    assert "/* e: position error [rad; m for z]: shoulder Q" in source and "margin 2 over the observed peak" in source

    sil = run_sil(sc, "fixed", formats=advice)
    diff = sil.difference_to_peak()
    for name, bound in advice.command_bound.items():
        assert diff[name] <= bound * (1 + 1e-9), (name, diff[name], bound)
    fx, _ = check_formats(sc, advice.design)  # the emulation as the controller: no overflow on this run
    emu = fx.records()
    for name in ("current", "model_torque", "voltage"):
        assert np.array_equal(sil.c[name], emu[name]), name  # the C controller's closed loop is the emulation's


def test_the_standstill_report_is_the_emulations_rest_and_names_the_cause():
    # computed torque after a 1° move in 50 ms, 0.25 s at rest: the shoulder hunts by encoder counts in fixed point
    sc = _scenario("computed_torque", 0.3)
    sc = dataclasses.replace(sc, trajectory=joint_move(sc.robot, [0.0, 0.0, 0.0, 0.1], [math.radians(1.0), 0.0, 0.0,
                                                       0.1], law=TimeLaw.QUINTIC, duration=0.05))  # fmt: skip
    advice = advise_formats(sc)
    assert advice.rest_window == pytest.approx(0.25) and all(s.limit_cycle is not None for s in advice.signals)
    for s in advice.signals:  # the cause: the fixed run's cycle against the double law's on the same measurements
        arith = s.rest_ptp_fixed > 1.5 * s.rest_ptp_same_inputs + 4 * s.lsb
        assert s.limit_cycle_cause == (None if not s.limit_cycle else ("arithmetic" if arith else "loop")), s
    # the report against the records of an independent run of the emulation on the same formats
    fx, obs = check_formats(sc, advice.design)
    rf, ro = fx.records(), obs.records()
    half = slice(200 + 500, 1200)  # the rest window: servo samples 200 to 1200; its second half
    count = prepare_run(sc).plant[:, PL_QUANT]
    for j, row in enumerate(advice.standstill):
        assert row["axis"] == JOINT_NAMES[j]
        if count[j] > 0:
            assert row["position_ptp_counts"] == pytest.approx(np.ptp(rf["e"][half, j]) / count[j])
        assert row["current_ptp_fixed"] == np.ptp(rf["current"][half, j])
        assert row["current_ptp_same_inputs"] == np.ptp(ro["current"][half, j])
        causes = {s.limit_cycle_cause for s in advice.signals if s.axis == row["axis"]} - {None}
        assert row["cause"] == ("arithmetic" if "arithmetic" in causes else ("loop" if causes else "none"))
    assert any(r["cause"] != "none" for r in advice.standstill)  # the shoulder hunts
    assert "| shoulder |" in advice.standstill_text()


@needs_cc
def test_the_integrator_deadband_stops_the_integrals_within_a_count_in_the_emulation_and_the_c(tmp_path):
    sc = _scenario("decoupled_feedforward", 0.3)
    sc = dataclasses.replace(sc, trajectory=joint_move(sc.robot, [0.0, 0.0, 0.0, 0.1], [math.radians(1.0), 0.0, 0.0,
                                                       0.1], law=TimeLaw.QUINTIC, duration=0.05))  # fmt: skip
    advice = advise_formats(sc, integrator_deadband=True)
    d = advice.design
    run = prepare_run(sc)
    count = run.plant[:, PL_QUANT]
    assert d.has_deadband and d.deadband["e"].tolist() == to_fixed(count, d.frac["e"]).tolist()
    assert d.deadband["ev"].tolist() == to_fixed(count * d.value["wb"], d.frac["ev"]).tolist()
    fx, _ = check_formats(sc, d)
    rec = fx.records()
    for name, integral in (("e", "ip"), ("ev", "iv")):
        held = np.abs(rec[name][1:]) <= d.deadband[name] * 2.0 ** -d.frac[name]  # within the band: no integration
        step = np.diff(rec[integral], axis=0)
        assert np.all(step[held] == 0.0) and held.any() and np.any(step[~held] != 0.0), name
    done = export_c(sc, tmp_path / "c", "fixed", formats=advice, vector_duration=0.3)
    res = subprocess.run(["make", "-C", str(done.folder), "test"], capture_output=True, text=True)
    assert res.returncode == 0 and "PASS: 1200 servo samples" in res.stdout, res.stdout + res.stderr
    assert "dead band       : the integrators stop" in (done.folder / "scaralab_servo.h").read_text()
    assert json.loads((done.folder / "export.json").read_text())["integrator_deadband"]["e"] == d.deadband["e"].tolist()


@needs_cc
def test_every_configuration_flag_the_fixed_c_reads(tmp_path):
    base = _scenario("decoupled_feedforward", 0.1)
    cases = {
        "ideal current loop, velocity sensor": dataclasses.replace(
            base,
            servo=ServoConfig(law="decoupled_feedforward", ideal_current_loop=True),
            conditions=Conditions(ideal_velocity=True),
        ),
        "no anti-windup, no filters": dataclasses.replace(
            base,
            servo=ServoConfig(
                law="independent",
                anti_windup=False,
                velocity_filter_hz=None,
                acceleration_filter_hz=None,
                back_emf_feedforward=False,
            ),  # fmt: skip
        ),
    }
    for what, sc in cases.items():
        advice = advise_formats(sc)
        assert advice.overflows == 0, what
        names = {s.name for s in advice.signals}
        if "velocity sensor" in what:
            assert "qd_meas" in names and "dq" not in names and "u" not in names
        done = export_c(sc, tmp_path / what.replace(" ", "_").replace(",", ""), "fixed", formats=advice,
                        vector_duration=0.05)  # fmt: skip
        run = subprocess.run(["make", "-C", str(done.folder), "test"], capture_output=True, text=True)
        assert run.returncode == 0 and "PASS" in run.stdout, (what, run.stdout + run.stderr)


def test_refusals_name_the_law_or_the_signal_and_write_nothing(tmp_path):
    dob = _scenario("independent", 0.05, servo=ServoConfig(law="dob"))
    with pytest.raises(LawCapabilityMissing, match="'dob' provides no fixed-point C export: its disturbance observer"):
        advise_formats(dob)
    with pytest.raises(LawCapabilityMissing, match="'dob'"):
        export_c(dob, tmp_path / "dob", "fixed")
    # a state-space outer loop whose pole 1e-10 inside the unit circle the rounding of A puts onto it
    lag = AxisOuterLoop(a=((1.0 - 1e-10,),), b=((1.0, 0.0),), c=(1e-3,), d=(3600.0, 120.0), dt=2.5e-4, label="lag")
    ss = _scenario("computed_torque", 0.05, servo=ServoConfig(law="computed_torque", outer=OuterLoops(elbow=lag)))
    match = "computed_torque outer loop of the elbow \\(lag\\): the quantised A moves the block's poles by up to .*"
    match += "spectral radius 1, .* inside the unit circle"
    with pytest.raises(ExportError, match=match):
        advise_formats(ss)
    with pytest.raises(ExportError, match=match):
        run_sil(ss, "fixed")
    with pytest.raises(ExportError, match=match):
        export_c(ss, tmp_path / "ss", "fixed")
    sc = _scenario("independent", 0.05)
    with pytest.raises(ExportError, match="margin = 0.5: must be a number >= 1"):
        advise_formats(sc, margin=0.5)
    with pytest.raises(FormatError, match="signal q of the z: .* no 32-bit format holds it") as err:
        advise_formats(sc, margin=1000.0)  # Z at 0.1 m: 100 m of range leaves no eighth of its 0.1 µm count
    assert err.value.signal == "q of the z"
    sched = dataclasses.replace(sc, servo=ServoConfig(law="independent", cascade=CascadeGains(
        elbow=AxisCascadeGains(speed_schedule_inertia=0.05))))  # fmt: skip
    with pytest.raises(ExportError, match="speed_schedule_inertia = 0.05: the fixed-point export has no"):
        export_c(sched, tmp_path / "s", "fixed")
    # formats advised on the first 50 ms (the move barely started) overflow on a longer run: refused, by signal
    early = advise_formats(sc)
    longer = _scenario("independent", 0.2)
    out = tmp_path / "c"
    with pytest.raises(FormatError, match=r"signal \w+ of the \w+ overflows its format Q") as err:
        export_c(longer, out, "fixed", formats=early)
    assert " of the " in err.value.signal
    ct = _scenario("computed_torque", 0.05)
    with pytest.raises(ExportError, match="a design of the cascade law's signals, but the scenario's law is exported"):
        export_c(ct, tmp_path / "ct", "fixed", formats=early.design)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == []


def test_the_cli_exports_fixed_point_with_the_advisors_table(tmp_path):
    text = open(EXAMPLE.format("independent")).read().replace("duration = 3.0", "duration = 0.1")
    scenario = tmp_path / "short.toml"
    scenario.write_text(text)
    out = tmp_path / "servo"
    args = ["export", "c", str(scenario), "--out", str(out), "--precision", "fixed", "--vector-duration", "0.02"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "law independent, fixed" in res.output and "| q | shoulder | rad |" in res.output
    assert "overflows: 0" in res.output
    manifest = json.loads((out / "export.json").read_text())
    assert manifest["precision"] == "fixed" and manifest["integrator_deadband"] is None
    res = CliRunner().invoke(app, [*args, "--integrator-deadband"])
    assert res.exit_code == 0, res.output
    assert json.loads((out / "export.json").read_text())["integrator_deadband"]["e"][0] > 0
    bad = CliRunner().invoke(app, [*args[:4], str(tmp_path / "m"), "--precision", "fixed", "--margin", "0.5"])
    assert bad.exit_code != 0 and "margin = 0.5" in bad.output and not (tmp_path / "m").exists()
