"""The C99 export (scaralab.codegen): the generated controller run back to back with the law's compiled step in the
simulator (SIL), tick for tick on the same inputs, over the paper's moves.

- double: every command (current command, model torque, voltage) equal to the compiled step's to 1e-12 of the
  signal's peak, every law (the headline law, the cascade with the decoupling feedforward, over a whole paper move);
- float32 (arithmetic in float32; positions and integrators in double): every command within 1e-4 of the signal's
  peak, and the closed loop's peak tracking error within 1 % of the double run's (per axis, give or take one
  encoder count);
- the generated constants read back as the packed gains; the state mirror round-trips; two states in one library do
  not interfere (no globals); the standalone ``make test`` passes, and fails on a tampered vector;
- a sweep with the C controller in the loop gives, in double, the engine's metrics per sample;
- refusals: a law without C code, a folder that cannot be written or holds other files, an unknown precision —
  nothing written.

Skipped, with the reason, where the machine has no C compiler (``make test`` also needs make).
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from typer.testing import CliRunner

import scaralab
from scaralab.analysis.metrics import run_metrics
from scaralab.cli.app import app
from scaralab.codegen import C_FLAGS, CLibrary, ExportError, Precision, compile_library, export_c, run_sil
from scaralab.codegen.constants import scenario_digest
from scaralab.codegen.emit import emit
from scaralab.codegen.names import fields
from scaralab.codegen.sil import COMMANDS
from scaralab.control import LawCapabilityMissing, ServoConfig
from scaralab.control.laws.cascade import CascadeLaw
from scaralab.control.servo import AxisCascadeGains, CascadeGains, OuterLoops
from scaralab.errors import ParameterError
from scaralab.experiments.paper import paper_moves
from scaralab.io import load_scenario
from scaralab.sim import AxisDisturbance, Conditions, Disturbances, Mismatch, Safety, Scenario
from scaralab.sim.engine import PL_QUANT
from scaralab.sim.simulate import prepare_run
from scaralab.sweeps import design, load_sweep
from scaralab.sweeps.apply import ScenarioFactory
from scaralab.sweeps.sil import sil_sweep
from scaralab.trajectory import TimeLaw, joint_move

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None, reason="no C compiler (cc) on this machine: the C export's back-to-back tests need one"
)

ROBOT = scaralab.paper_robot()
FOLDED, SHOULDER = paper_moves(ROBOT)
#: a fraction of the shoulder move (its first 0.6 s of 1.5: the acceleration to the peak speed) where a whole move
#: is not needed for the claim
PART = 0.6
EXAMPLE = "examples/scenarios/shoulder_180_decoupled_feedforward.toml"


def _scenario(servo: ServoConfig, move=SHOULDER, duration: float | None = PART) -> Scenario:
    return Scenario(robot=ROBOT, trajectory=move.trajectory, servo=servo, duration=duration or move.duration,
                    name=move.name)  # fmt: skip


def _hinf() -> ServoConfig:
    """Computed torque with H∞ outer loops on the rotary axes (the reproduction's state-space outer loop, order 10
    after Tustin)."""
    from scaralab.synthesis import design_hinf, outer_loop

    dt = ServoConfig().servo_period
    loops = {
        axis: outer_loop(design_hinf(ROBOT, axis, bandwidth_hz=20.0, analyse=False).controller, dt, label="hinf")
        for axis in ("shoulder", "elbow", "wrist")
    }
    return ServoConfig(law="computed_torque", outer=OuterLoops(**loops))


LAW_CASES = {
    "independent": lambda: ServoConfig(law="independent"),
    "computed_torque PID": lambda: ServoConfig(law="computed_torque"),
    "computed_torque H-infinity": _hinf,
    "dob": lambda: ServoConfig(law="dob"),
}


def _relative(sil) -> dict[str, np.ndarray]:
    """Per command: max |C − compiled| / peak per axis (0 where both are zero throughout)."""
    out = {}
    for name in COMMANDS:
        c, ref = sil.c[name], sil.law[name]
        peak, diff = np.max(np.abs(ref), axis=0), np.max(np.abs(c - ref), axis=0)
        out[name] = np.where(peak > 0, diff / np.where(peak > 0, peak, 1.0), np.where(diff > 0, np.inf, 0.0))
    return out


def _assert_double(sil, what: str) -> None:
    rel = _relative(sil)
    for name in COMMANDS:
        assert np.all(rel[name] <= 1e-12), f"{what}: {name} differs by {rel[name]} of its peak (double: ≤ 1e-12)"
    assert np.any(sil.c["current"] != 0.0) and np.any(sil.c["voltage"] != 0.0)  # the run commanded something


def _assert_float32(sil32, sil64, scenario, what: str) -> None:
    rel = _relative(sil32)
    for name in COMMANDS:
        assert np.all(rel[name] <= 1e-4), f"{what}: {name} differs by {rel[name]} of its peak (float32: ≤ 1e-4)"
    e32 = np.max(np.abs(sil32.result.q_ref - sil32.result.q), axis=0)
    e64 = np.max(np.abs(sil64.result.q_ref - sil64.result.q), axis=0)
    count = prepare_run(scenario).plant[:, PL_QUANT]
    assert np.all(np.abs(e32 - e64) <= 0.01 * e64 + count), f"{what}: peak errors {e32} against double's {e64}"
    assert abs(e32[:3].max() - e64[:3].max()) <= 0.01 * e64[:3].max()


def test_the_headline_law_over_a_whole_paper_move_in_double_and_float32():
    """The cascade with the inverse-dynamics decoupling feedforward (acceleration low-pass, limits, anti-windup),
    the whole folded → extended move (3 s: the move and its settling), in both precisions."""
    scenario = _scenario(ServoConfig(law="decoupled_feedforward"), FOLDED, None)
    sil64 = run_sil(scenario, "double")
    assert sil64.result.t.size == round(FOLDED.duration * 4000)
    _assert_double(sil64, "decoupled_feedforward")
    assert np.any(sil64.c["model_torque"] != 0.0)  # the decoupling feedforward was on
    sil32 = run_sil(scenario, "float32")
    _assert_float32(sil32, sil64, scenario, "decoupled_feedforward float32")


@pytest.mark.parametrize("case", list(LAW_CASES))
def test_every_law_equals_its_compiled_step_in_double(case):
    _assert_double(run_sil(_scenario(LAW_CASES[case]()), "double"), case)


@pytest.mark.parametrize("case", ["independent", "computed_torque PID", "computed_torque H-infinity"])
def test_float32_stays_within_its_bounds(case):
    scenario = _scenario(LAW_CASES[case]())
    _assert_float32(run_sil(scenario, "float32"), run_sil(scenario, "double"), scenario, case)


CONDITIONS = {
    "computed torque, ideal current loop, delay 2": {
        "servo": ServoConfig(law="computed_torque", ideal_current_loop=True),
        "conditions": Conditions(delay_samples=2),
    },
    "decoupled cascade, mismatch, disturbance, cold start": {
        "servo": ServoConfig(law="decoupled_feedforward"),
        "mismatch": Mismatch(inertia=1.1, torque_constant=1.05, random_spread=0.05),
        "conditions": Conditions(
            settled_start=False,
            disturbance=Disturbances(elbow=AxisDisturbance(step=0.3, step_time=0.05, noise_std=0.05)),
        ),
    },
    "observer, ideal sensors and velocity sensor, delay 1": {
        "servo": ServoConfig(law="dob"),
        "conditions": Conditions(ideal_sensors=True, ideal_velocity=True, friction=False, delay_samples=1),
    },
    "cascade without anti-windup, filters or back-EMF feedforward": {
        "servo": ServoConfig(
            anti_windup=False, velocity_filter_hz=None, acceleration_filter_hz=None, back_emf_feedforward=False
        ),  # fmt: skip
    },
}


@pytest.mark.parametrize("case", list(CONDITIONS))
def test_in_double_the_closed_loop_with_the_c_controller_is_the_engines_run_bit_for_bit(case):
    """Every configuration flag the C code reads (ideal current loop, velocity sensor, anti-windup, filters off),
    delay, mismatch, disturbance, a cold start: the C controller in the loop gives ``simulate``'s run."""
    traj = joint_move(ROBOT, [0.0, 0.5, -0.5, 0.1], [0.6, 1.2, -0.2, 0.12], law=TimeLaw.QUINTIC, duration=0.08)
    scenario = Scenario(robot=ROBOT, trajectory=traj, duration=0.1, seed=3, **CONDITIONS[case])
    sil = run_sil(scenario, "double")
    own = scaralab.simulate(scenario)
    for name in ("q", "qd", "qd_est", "current_cmd", "current", "voltage", "torque_ff"):
        np.testing.assert_array_equal(getattr(sil.result, name), getattr(own, name), err_msg=f"{case}: {name}")


@pytest.mark.parametrize("servo_case", ["simulated windings, 2 substeps", "ideal current loop, delay 1"])
def test_the_period_in_one_c_call_equals_the_tick_by_tick_loop_bit_for_bit(servo_case, tmp_path):
    """The SIL run's fast path (a whole servo period of C current steps and plant steps in one compiled call,
    ``BackToBack.current_period``) against the outside-plant protocol tick by tick (a plant that overrides ``step``
    takes it), in float32, where the C current loop is not the compiled one: every recorded signal and every
    command of both controllers equal."""
    from scaralab.codegen.sil import BackToBack
    from scaralab.codegen.sil_plant import PERIOD_SOURCE_NAME, period_source
    from scaralab.sim.outside import EnginePlant, simulate_with_plant

    class TickByTick(EnginePlant):
        def step(self, u, dt):
            return super().step(u, dt)

    ideal = servo_case.startswith("ideal")
    traj = joint_move(ROBOT, [0.0, 0.5, -0.5, 0.1], [0.6, 1.2, -0.2, 0.12], law=TimeLaw.QUINTIC, duration=0.08)
    scenario = Scenario(robot=ROBOT, trajectory=traj, duration=0.1, seed=3,
                        servo=ServoConfig(law="decoupled_feedforward", ideal_current_loop=ideal),
                        conditions=Conditions(substeps=1 if ideal else 2, delay_samples=1 if ideal else 0),
                        mismatch=Mismatch(inertia=1.1, torque_constant=1.05))  # fmt: skip
    sources = emit(scenario, prepare_run(scenario), Precision.FLOAT32, prefix="scaralab_servo", digest="0")
    path = compile_library(sources, tmp_path, {PERIOD_SOURCE_NAME: period_source("scaralab_servo")})
    runs = []
    for plant in (EnginePlant, TickByTick):
        ctrl = BackToBack(CLibrary(path, sources))
        runs.append((simulate_with_plant(scenario, plant(scenario), controller=ctrl), ctrl))
    (fast, c_fast), (slow, c_slow) = runs
    assert c_fast._plant is not None and c_slow._plant is None  # the period call ran in the one, not the other
    for name in ("q", "qd", "q_meas", "qd_est", "current_cmd", "current", "voltage", "torque_ff"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    for name in COMMANDS:
        np.testing.assert_array_equal(c_fast.c[name], c_slow.c[name], err_msg=f"C {name}")
        np.testing.assert_array_equal(c_fast.law[name], c_slow.law[name], err_msg=f"compiled {name}")
    assert np.any(c_fast.c["voltage"] != 0.0) != ideal  # the current loop ran (simulated windings only)


@pytest.mark.parametrize("precision", list(Precision))
def test_the_generated_constants_read_back_as_the_packed_gains(precision):
    scenario = _scenario(_hinf())
    run = prepare_run(scenario)
    src = emit(scenario, run, precision, digest="0").source
    law = scenario.servo.control_law
    names = [n for n, _ in law.layout.gains]
    read = 0
    for f in fields(law.layout.gains):
        m = re.search(rf"static const real_t K_{f.name.upper()}\[4\](?:\[\d+\])? = \{{(.*)\}};", src)
        if m is None:  # a gain the law's code does not read is kept as a comment
            assert re.search(rf"not read by this law: K_{f.name.upper()}\b", src), f.name
            continue
        values = [float(v.rstrip("f")) for v in re.findall(r"[-+0-9.e]+f?", m.group(1))]
        want = run.gains[:, list(f.slots)].ravel()
        got = np.array(values).reshape(want.shape)
        if precision is Precision.DOUBLE:
            np.testing.assert_array_equal(got, want, err_msg=names[f.slots[0]])
        else:
            np.testing.assert_array_equal(got.astype(np.float32), want.astype(np.float32), err_msg=names[f.slots[0]])
        read += 1
    assert read >= 10  # the PID gains, the limits, the current loop and the state-space matrices


#: warnings beyond the issue's flags that embedded toolchains often add: none fires on an export
STRICT = (
    "-Wshadow",
    "-Wconversion",
    "-Wdouble-promotion",
    "-Wcast-qual",
    "-Wstrict-prototypes",
    "-Wmissing-prototypes",
)


@pytest.mark.parametrize("precision", list(Precision))
@pytest.mark.parametrize("law", ["independent", "decoupled_feedforward", "computed_torque", "dob"])
def test_every_export_compiles_without_a_warning_under_stricter_flags(law, precision, tmp_path):
    scenario = _scenario(ServoConfig(law=law), duration=0.01)
    src = emit(scenario, prepare_run(scenario), precision, digest="0")
    (tmp_path / src.header_name).write_text(src.header)
    (tmp_path / src.source_name).write_text(src.source)
    cmd = ["cc", *C_FLAGS, *STRICT, "-fsyntax-only", str(tmp_path / src.source_name)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0 and not done.stderr, done.stderr


def test_provenance_names_the_scenario_its_hash_and_the_version():
    scenario = _scenario(ServoConfig(law="decoupled_feedforward"))
    run = prepare_run(scenario)
    digest = scenario_digest(scenario, run.nominal)
    src = emit(scenario, run, "float32", digest=digest)
    for text in (src.header, src.source):
        assert f"scenario        : {SHOULDER.name}" in text
        assert digest in text and scaralab.__version__ in text and "decoupled_feedforward" in text
    assert scenario_digest(dataclasses.replace(scenario, seed=scenario.seed + 1), run.nominal) != digest
    assert "#include <math.h>" in src.source and not re.search(r"#include <(?!math\.h|stdint\.h)", src.source)


def test_the_state_mirror_round_trips_and_two_states_do_not_interfere(tmp_path):
    scenario = _scenario(ServoConfig(law="dob"), duration=0.01)
    run = prepare_run(scenario)
    src = emit(scenario, run, "double", digest="0")
    path = compile_library(src, tmp_path)
    a, b, solo = (CLibrary(path, src) for _ in range(3))
    rng = np.random.default_rng(5)
    state = rng.normal(size=run.state.shape)
    a.load_state(state)
    np.testing.assert_array_equal(a.read_state(), state)
    a.init()
    assert not np.any(a.read_state())
    inputs = [rng.normal(size=(5, 4)) for _ in range(20)]
    for lib in (a, b, solo):
        lib.load_state(run.state)
    got_a, got_solo = [], []
    for x in inputs:  # a and b interleaved on different inputs; solo alone on a's
        got_a.append(a.step(*x).copy())
        b.step(*(x[::-1]))
        got_solo.append(solo.step(*x).copy())
    np.testing.assert_array_equal(got_a, got_solo)


@pytest.mark.skipif(shutil.which("make") is None, reason="no make on this machine: the exported Makefile needs it")
def test_make_test_passes_beside_the_export_and_fails_on_a_tampered_vector(tmp_path):
    scenario = load_scenario(EXAMPLE)
    out = tmp_path / "c"
    done = export_c(scenario, out, "float32", vector_duration=0.05, prefix="arm_servo")
    assert json.loads((out / "export.json").read_text())["scenario_sha256"] == done.digest
    assert "void arm_servo_step(arm_servo_state *s" in (out / "arm_servo.h").read_text()
    ok = subprocess.run(["make", "-C", str(out), "test"], capture_output=True, text=True)
    assert ok.returncode == 0 and "PASS: 200 servo samples" in ok.stdout, ok.stdout + ok.stderr
    lines = (out / "vectors.txt").read_text().split("\n")
    row = lines[7].split()  # the first servo sample: its shoulder current command is number 21
    row[20] = repr(float(row[20]) + 0.01)
    lines[7] = " ".join(row)
    (out / "vectors.txt").write_text("\n".join(lines))
    bad = subprocess.run(["make", "-C", str(out), "test"], capture_output=True, text=True)
    assert bad.returncode != 0 and "FAIL: 1 outputs" in bad.stdout and "shoulder current command" in bad.stderr


def test_the_safety_functions_are_not_exported_and_the_sil_run_refuses_them(tmp_path):
    scenario = dataclasses.replace(_scenario(ServoConfig(law="independent"), duration=0.01), safety=Safety())
    done = export_c(scenario, tmp_path / "c", vector_duration=0.005)
    assert json.loads(done.files["manifest"].read_text())["safety_functions"] == "not exported"
    with pytest.raises(ParameterError, match="drive safety functions run inside the compiled loop only"):
        run_sil(scenario)


def test_a_sweep_with_the_c_controller_in_the_loop_gives_the_engines_metrics_per_sample():
    """SIL in the sweep: two samples of the example robustness sweep (no model error; ±10 %), shortened to 0.3 s,
    each exported and run with its C controller; in double each sample's metrics are the engine's (bit for bit)."""
    spec = load_sweep("examples/sweeps/decoupling_robustness.toml")
    got = sil_sweep(spec, "double", samples=[0, 150], duration=0.3)
    factory, plan = ScenarioFactory(spec), design(spec, [0, 150])
    rows = got.table()
    assert [r["sample"] for r in rows] == [0, 150] and [r["mismatch.random_spread"] for r in rows] == [0.0, 0.1]
    for s in got.samples:
        assert s.diverged == "" and max(s.difference_to_peak.values()) <= 1e-12
        scenario = factory.scenario(plan.row(s.sample), seed=plan.seed(s.sample))
        own = run_metrics(scaralab.simulate(dataclasses.replace(scenario, duration=0.3)))
        assert s.metrics.as_dict() == own.as_dict()
    assert rows[0]["tool_peak_error_um"] != rows[1]["tool_peak_error_um"]  # the samples differ


def test_a_law_without_c_code_is_refused_by_name_and_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.setattr(CascadeLaw, "c_files", ())
    out = tmp_path / "c"
    with pytest.raises(LawCapabilityMissing, match="control law 'independent' provides no C source"):
        export_c(_scenario(ServoConfig(law="independent")), out)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_a_folder_that_cannot_be_written_or_holds_other_files_is_refused(tmp_path):
    scenario = _scenario(ServoConfig(law="independent"), duration=0.01)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ExportError, match=re.escape(str(blocker))):
        export_c(scenario, blocker / "c")
    with pytest.raises(ExportError, match="exists and is not a folder"):
        export_c(scenario, blocker)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ExportError, match="holds other files"):
        export_c(scenario, other)
    assert [p.name for p in other.iterdir()] == ["notes.txt"]
    with pytest.raises(ExportError, match="precision = 'fixed16'"):  # fixed point: tests/test_codegen_fixed.py
        export_c(scenario, tmp_path / "c", "fixed16")
    with pytest.raises(ExportError, match="prefix = '2servo': must be a C identifier"):
        export_c(scenario, tmp_path / "c", prefix="2servo")
    with pytest.raises(ExportError, match="vector_duration = 0"):
        export_c(scenario, tmp_path / "c", vector_duration=0)
    huge = dataclasses.replace(scenario, servo=ServoConfig(cascade=CascadeGains(elbow=AxisCascadeGains(speed_p=1e39))))
    with pytest.raises(ExportError, match="gain speed_p of the elbow = 1e\\+39: not a finite float32"):
        export_c(huge, tmp_path / "c", "float32")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "other"]  # no temporary folder left
    done = export_c(scenario, tmp_path / "c", vector_duration=0.005)  # an earlier export is replaced whole
    again = export_c(scenario, tmp_path / "c", "float32", vector_duration=0.005)
    assert done.folder == again.folder and "typedef float scaralab_servo_real;" in again.files["header"].read_text()


def test_the_cli_writes_an_export_and_refuses_bad_input(tmp_path):
    runner = CliRunner()
    out = tmp_path / "c"
    args = ["export", "c", EXAMPLE, "--out", str(out), "--precision", "float32", "--vector-duration", "0.01"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "law decoupled_feedforward, float32" in result.output
    assert f"scenario file   : {EXAMPLE}" in (out / "scaralab_servo.h").read_text()
    assert json.loads((out / "export.json").read_text())["scenario_file"] == EXAMPLE
    assert {p.name for p in out.iterdir()} == {"scaralab_servo.h", "scaralab_servo.c", "vectors.txt", "harness.c",
                                              "Makefile", "export.json"}  # fmt: skip
    bad = runner.invoke(app, ["export", "c", EXAMPLE, "--out", str(tmp_path / "d"), "--precision", "half"])
    assert bad.exit_code == 2 and "precision = 'half'" in bad.output and not (tmp_path / "d").exists()


def test_the_sweep_sil_command_prints_and_writes_the_table(tmp_path):
    runner = CliRunner()
    table = tmp_path / "sil.csv"
    args = ["sweep", "sil", "examples/sweeps/decoupling_robustness.toml", "--samples", "150", "--duration", "0.05",
            "--precision", "float32", "--csv", str(table)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    header, row = table.read_text().splitlines()
    assert header.startswith("sample,mismatch.random_spread,") and row.startswith("150,0.1,")
    assert float(dict(zip(header.split(","), row.split(",")))["c_difference_to_peak"]) <= 1e-4
    bad = runner.invoke(app, ["sweep", "sil", "examples/sweeps/decoupling_robustness.toml", "--samples", "0,x"])
    assert bad.exit_code == 2 and "--samples '0,x'" in bad.output
