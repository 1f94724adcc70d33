"""Closed-loop behaviour of the servo controllers and the multi-rate simulator."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np
import pytest

import scaralab
from scaralab.control import (
    AxisCascadeGains,
    CascadeGains,
    Measurement,
    Reference,
    ServoConfig,
    ServoController,
    Table2Reading,
)
from scaralab.io import load_scenario
from scaralab.sim import (
    AxisDisturbance,
    Conditions,
    Disturbances,
    Engine,
    Mismatch,
    Scenario,
    SimulationDiverged,
    simulate,
)
from scaralab.trajectory import Hold, TimeLaw, joint_move

ROOT = Path(__file__).resolve().parents[1]
ROBOT = scaralab.paper_robot()
POSE = np.array([0.3, 1.2, -0.7, 0.1])
IDEAL = Conditions(ideal_sensors=True, friction=False, substeps=4)


def ideal_servo(kind, **kw):
    return ServoConfig(
        law=kind,
        ideal_current_loop=True,
        current_loop_ratio=1,
        velocity_filter_hz=None,
        acceleration_filter_hz=None,
        **kw,
    )


@dataclass(frozen=True)
class Ramp:
    """A test reference: hold ``q0``, then from ``t0`` move every axis at ``rate`` (its own units per second)."""

    q0: np.ndarray
    rate: np.ndarray
    t0: float
    duration: float

    def sample(self, t):
        t = np.asarray(t, float)[:, None]
        s = np.clip(t - self.t0, 0.0, None)
        on = (t >= self.t0).astype(float)

        @dataclass
        class S:
            q: np.ndarray
            qd: np.ndarray
            qdd: np.ndarray

        return S(self.q0 + self.rate * s, self.rate * on * np.ones_like(t), np.zeros((t.shape[0], 4)))


def test_computed_torque_error_obeys_pd_dynamics_with_exact_model():
    # ë + Kd ė + Kp e = 0 with Kp = ωn², Kd = 2ζωn; critically damped (ζ = 1) from rest: e = e0 (1 + ωn t) e^{−ωn t}
    offset = np.array([0.01, -0.008, 0.005, 0.001])
    cond = IDEAL.model_copy(update={"initial_offset": tuple(offset)})
    res = simulate(
        Scenario(
            robot=ROBOT,
            trajectory=Hold(POSE, 0.2),
            servo=ideal_servo("computed_torque"),
            conditions=cond,
            duration=0.2,
        )
    )
    wn = 60.0
    t = res.t
    expected = -offset[None, :] * ((1 + wn * t) * np.exp(-wn * t))[:, None]
    # sampling error: the difference velocity estimate lags T/2 and the torque is held for T (ωn·T = 0.015);
    # measured 0.00475 of the largest offset (every axis alike), and 1.08e-4 left at 0.2 s (the ideal curve's own
    # e0·13·e^−12 = 8e-5 of it)
    assert np.max(np.abs(res.error - expected)) < 0.0095 * np.max(np.abs(offset))
    assert np.max(np.abs(res.error[-1])) < 2.2e-4 * np.max(np.abs(offset))


def test_computed_torque_degrades_smoothly_with_model_mismatch():
    traj = joint_move(ROBOT, [0, 0.5, -0.5, 0.1], [np.pi / 2, 1.5, 0.5, 0.1], law=TimeLaw.QUINTIC, duration=1.0)
    peaks = []
    for scale in (1.0, 1.1, 1.2, 1.4):
        sc = Scenario(
            robot=ROBOT,
            trajectory=traj,
            servo=ideal_servo("computed_torque"),
            conditions=IDEAL,
            mismatch=Mismatch(mass=scale, inertia=scale),
            duration=1.1,
        )
        peaks.append(np.max(np.abs(simulate(sc).error[:, :3])))
    peaks = np.array(peaks)
    assert peaks[0] < 1e-4  # exact model: only the sampling error remains (ZOH torque, lagging velocity)
    assert np.all(np.diff(peaks) > 0)
    growth = (peaks[1:] - peaks[0]) / np.array([0.1, 0.2, 0.4])
    assert growth.max() / growth.min() < 1.5  # roughly proportional to the mismatch: no cliff


def _z_cascade_model(g: AxisCascadeGains, kf: float, mass: float):
    """Continuous-time prediction of the Z axis' cascade: reference position → true position."""
    s = ct.tf("s")
    pid = g.position_p + g.position_i / s + g.position_d * s / (g.derivative_filter * s + 1)
    pi = g.speed_p + g.speed_i / s
    plant_v = kf / (mass * s)  # current → velocity
    inner = ct.feedback(pi * plant_v, 1)  # speed command → velocity
    return ct.feedback(pid * inner / s, 1)


@pytest.mark.parametrize("reading", [Table2Reading.SERIES, Table2Reading.PARALLEL])
@pytest.mark.parametrize("shape", ["step", "ramp"])
def test_cascade_step_and_ramp_match_the_loop_structure(shape, reading):
    g = AxisCascadeGains.table2(reading)
    cfg = ideal_servo("independent").model_copy(update={"cascade": CascadeGains(z=g)})
    mass = scaralab.model.params.pack(ROBOT)[scaralab.model.params.P_MZ]
    kf = ROBOT.drives.z.motor.torque_constant
    model = _z_cascade_model(g, kf, mass)
    duration = 0.3
    if shape == "step":
        step = 2e-4
        cond = IDEAL.model_copy(update={"initial_offset": (0, 0, 0, -step)})
        traj = Hold(POSE, duration)
        res = simulate(Scenario(robot=ROBOT, trajectory=traj, servo=cfg, conditions=cond, duration=duration))
        _, y = ct.step_response(model, res.t)
        predicted = POSE[3] - step + step * y
    else:
        rate = 0.02
        traj = Ramp(POSE, np.array([0, 0, 0, rate]), 0.01, duration)
        res = simulate(Scenario(robot=ROBOT, trajectory=traj, servo=cfg, conditions=IDEAL, duration=duration))
        r = res.q_ref[:, 3] - POSE[3]
        _, y = ct.forced_response(model, res.t, r)
        predicted = POSE[3] + y
        if reading is Table2Reading.PARALLEL:
            # type-1 behaviour at first: following error ≈ rate / P until the slow integrators (0.1 rad/s) act;
            # measured 0.992 of rate / P at 0.1 s
            mid = np.searchsorted(res.t, 0.1)
            assert res.error[mid, 3] == pytest.approx(rate / g.position_p, rel=0.015)
    scale = np.max(np.abs(predicted - predicted[0])) + 1e-12
    # the sampled loop against its continuous-time model, relative to the response's range; measured: step 0.0085
    # (series) and 0.0086 (parallel), ramp 2.0e-4 (series) and 2.1e-4 (parallel)
    tolerance = 0.017 if shape == "step" else 4.3e-4
    assert np.max(np.abs(res.q[:, 3] - predicted)) < tolerance * scale


@pytest.mark.parametrize("axis", [1, 2])
def test_speed_loop_integrator_rejects_a_constant_disturbance(axis):
    # a rotary axis held by the plain cascade with the position integrator off, so that the speed PI's integral is
    # the only one: under a constant disturbance torque d its integral supplies the current d/K_t and the position
    # error goes to zero; with the speed integral gain zeroed the speed loop needs the error K_t·K_vp·K_pp·e = −d
    d = 2.0  # N·m, from 20 ms on
    kt = ROBOT.drives.as_tuple()[axis].motor.torque_constant
    name = ("shoulder", "elbow", "wrist")[axis]
    dist = Disturbances(**{name: AxisDisturbance(step=d, step_time=0.02)})
    cond = IDEAL.model_copy(update={"disturbance": dist})
    final = {}
    for speed_i in (None, 0.0):
        g = AxisCascadeGains(position_i=0.0) if speed_i is None else AxisCascadeGains(position_i=0.0, speed_i=0.0)
        cfg = ideal_servo("independent", cascade=CascadeGains(**{name: g}))
        res = simulate(Scenario(robot=ROBOT, trajectory=Hold(POSE, 0.6), servo=cfg, conditions=cond, duration=0.6))
        final[speed_i] = res.error[-1, axis]
    proportional = -d / (kt * g.speed_p * g.position_p)  # −0.31 mrad on the elbow, −1.67 mrad on the wrist
    # without the integral: the proportional error, measured 1 − 4.5e-8 (elbow) and 1 − 2.2e-8 (wrist) of it at 0.6 s
    assert final[0.0] == pytest.approx(proportional, rel=1e-7)
    # with it: decays at about the PI zero K_vi/K_vp = 10/s; measured 0.0034 of the proportional error left at 0.6 s
    assert abs(final[None]) < 0.007 * abs(proportional)


def test_anti_windup_holds_under_saturation():
    # a 50 mm step on Z saturates the speed command (1.5·0.5 m/s) and the current (6 A) for a long approach
    step = 0.05
    cond = IDEAL.model_copy(update={"initial_offset": (0, 0, 0, -step)})
    cfg = ServoConfig(law="independent", ideal_current_loop=True, current_loop_ratio=1)
    res = simulate(Scenario(robot=ROBOT, trajectory=Hold(POSE, 1.0), servo=cfg, conditions=cond, duration=1.0))
    assert any(e.kind == "current_limit" and e.axis == "z" for e in res.events)
    speed_limit = cfg.speed_command_limit * ROBOT.limits.z.velocity
    assert np.max(res.qd[:, 3]) < speed_limit * 1.05
    # conditional integration against integrators that run on through the saturated 70 ms approach
    wound = simulate(
        Scenario(
            robot=ROBOT,
            trajectory=Hold(POSE, 1.0),
            conditions=cond,
            duration=1.0,
            servo=cfg.model_copy(update={"anti_windup": False}),
        )
    )
    overshoot = np.max(res.q[:, 3] - POSE[3])
    overshoot_wound = np.max(wound.q[:, 3] - POSE[3])
    assert overshoot < 0.05 * step
    assert overshoot_wound > 1.15 * overshoot
    assert abs(res.error[-1, 3]) < 1e-5  # settled to within 10 µm of a 50 mm step after 1 s


def test_quantisation_is_visible_in_the_measured_position():
    traj = joint_move(ROBOT, [0, 0, 0, 0.1], [0.2, 0.1, -0.1, 0.11], law=TimeLaw.QUINTIC, duration=0.2)
    cfg = ServoConfig()
    res = simulate(Scenario(robot=ROBOT, trajectory=traj, servo=cfg, conditions=Conditions(), duration=0.25))
    quanta = np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(ROBOT.drives.as_tuple())])
    counts = res.q_meas / quanta
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    dq = res.q - res.q_meas
    assert np.all(dq >= -1e-12) and np.all(dq < quanta * (1 + 1e-9))
    assert np.any(dq[:, 0] > 0.1 * quanta[0])
    exact = simulate(
        Scenario(robot=ROBOT, trajectory=traj, servo=cfg, conditions=Conditions(ideal_sensors=True), duration=0.25)
    )
    np.testing.assert_array_equal(exact.q_meas, exact.q)


@pytest.mark.parametrize("k", [1, 3])
def test_delay_of_k_samples_shifts_the_response_by_k_samples(k):
    # open loop (all feedback gains zero): the command is the inverse-dynamics feedforward of the reference, so the
    # plant, time-invariant and at rest, answers a k-sample-late command with a k-sample-late response
    zero = AxisCascadeGains(position_p=0, position_i=0, position_d=0, speed_p=0, speed_i=0)
    cfg = ideal_servo("decoupled_feedforward", cascade=CascadeGains(shoulder=zero, elbow=zero, wrist=zero, z=zero))
    move = joint_move(ROBOT, POSE, POSE + [0.3, -0.2, 0.2, 0.0], law=TimeLaw.QUINTIC, duration=0.1)
    traj = scaralab.trajectory.concatenate(Hold(POSE, 0.01), move)
    runs = [
        simulate(
            Scenario(
                robot=ROBOT,
                trajectory=traj,
                servo=cfg,
                conditions=IDEAL.model_copy(update={"delay_samples": d}),
                duration=0.15,
            )
        )
        for d in (0, k)
    ]
    base, late = runs
    np.testing.assert_allclose(late.current_cmd[k:], base.current_cmd[:-k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(late.q[k:], base.q[:-k], rtol=0, atol=1e-12)
    assert not np.allclose(late.q, base.q)


@pytest.mark.parametrize("d", [0, 1, 2, 3])
def test_delay_of_d_samples_makes_the_active_command_the_one_computed_d_samples_earlier(d):
    # absolute, not relative to another run: the same controller, driven one tick at a time on the encoder readings
    # the run recorded, computes c[n]; the run's active command at sample n must be c[n − d] (and, before the first
    # command leaves the delay line, the initial one: zero, the loops not pre-settled). Two current-loop ticks per
    # servo sample: the delay counts servo samples.
    cfg = ServoConfig(law="independent", ideal_current_loop=True, current_loop_ratio=2)
    traj = joint_move(ROBOT, POSE, POSE + [0.3, -0.2, 0.2, 0.01], law=TimeLaw.QUINTIC, duration=0.04)
    cond = IDEAL.model_copy(update={"delay_samples": d, "settled_start": False})
    res = simulate(Scenario(robot=ROBOT, trajectory=traj, servo=cfg, conditions=cond, duration=0.05))
    ctrl = ServoController(cfg, ROBOT)
    state = ctrl.initial_state()
    computed = []
    for n in range(res.t.size):
        meas = Measurement(q=res.q_meas[n], current=np.zeros(4))
        ref = Reference(q=res.q_ref[n], qd=res.qd_ref[n], qdd=res.qdd_ref[n])
        cmd, state = ctrl.step(state, 2 * n, meas, ref)
        _, state = ctrl.step(state, 2 * n + 1, meas, ref)
        computed.append(cmd.current)
    computed = np.array(computed)
    assert np.all(np.abs(computed[1:]).max(axis=0) > 1e-3)  # every axis commands current
    np.testing.assert_array_equal(res.current_cmd[:d], 0.0)
    np.testing.assert_allclose(res.current_cmd[d:], computed[: computed.shape[0] - d], rtol=0, atol=1e-12)


SHIPPED = sorted((ROOT / "examples" / "scenarios").glob("*.toml")) + sorted(
    (ROOT / "benchmarks" / "scenarios").glob("*.toml")
)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_fast_path_equals_reference_path_on_every_shipped_scenario(path):
    sc = load_scenario(path)  # the whole run: the interpreted loop still calls the compiled plant and servo steps
    fast = simulate(sc, engine_kind=Engine.COMPILED)
    ref = simulate(sc, engine_kind=Engine.REFERENCE)
    assert fast.metadata["engine"] == "compiled" and ref.metadata["engine"] == "reference"
    for name in ("q", "qd", "q_meas", "qd_est", "current_cmd", "current", "voltage", "torque_ff"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=1e-12, atol=1e-13, err_msg=name)


def test_shipped_scenarios_cover_every_controller():
    laws = {load_scenario(p).servo.law for p in (ROOT / "examples" / "scenarios").glob("shoulder_180_*.toml")}
    assert laws == {"independent", "decoupled_feedforward", "computed_torque"}


def test_decoupling_reduces_the_coupled_axes_error():
    errs = {}
    for kind in ("independent", "decoupled_feedforward"):
        sc = load_scenario(ROOT / "examples" / "scenarios" / f"shoulder_180_{kind}.toml")
        errs[kind] = np.max(np.abs(simulate(sc).error), axis=0)
    ratio = errs["independent"][1:3] / errs["decoupled_feedforward"][1:3]
    # the paper reports 4–20× on the coupled axes; these shipped scenarios (exact model) measure 26.1 (elbow) and
    # 28.0 (wrist)
    assert np.all(ratio > 13)


def test_divergence_names_time_axis_and_value():
    # a reference twice as fast as the shoulder may go, with a runaway guard at 1.2× the velocity limit
    traj = joint_move(ROBOT, [0, 0, 0, 0.1], [2.0, 0, 0, 0.1], law=TimeLaw.QUINTIC, duration=0.3)
    with pytest.raises(SimulationDiverged) as info:
        simulate(
            Scenario(
                robot=ROBOT,
                trajectory=traj,
                servo=ServoConfig(law="computed_torque"),
                conditions=Conditions(runaway_factor=1.2),
                duration=0.3,
            )
        )
    msg = str(info.value)
    assert "diverged at t = " in msg and " s:" in msg
    assert "shoulder velocity = " in msg and "exceeds the runaway limit ±7.2" in msg
    partial = info.value.result
    assert 0 < partial.t.size < 1200 and not partial.completed
    # the run stops at the end of the servo period in which the speed passed the guard: its samples are those up to
    # and including that period's, so the failure time is one servo period after the last sample, and the last
    # recorded speed (the state at that period's start) is still within about one period's worth of the guard
    t_fail = partial.events[-1].time
    assert partial.events[-1].kind == "diverged"
    assert t_fail == pytest.approx(partial.t[-1] + 1 / 4000.0, abs=1e-12)
    assert abs(partial.qd[-1, 0]) < 7.2 < abs(partial.events[-1].value)


def test_result_save_and_load_round_trip(tmp_path):
    sc = load_scenario(ROOT / "examples" / "scenarios" / "shoulder_180_computed_torque.toml")
    res = simulate(Scenario(**{**sc.__dict__, "duration": 0.05}))
    path = res.save(tmp_path / "run.npz")
    back = scaralab.load_result(path)
    for name in ("t", "q_ref", "q", "qd", "q_meas", "current_cmd", "voltage"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert back.metadata["seed"] == res.metadata["seed"] == 1
    assert back.metadata["controller"] == "computed_torque"
    assert back.metadata["scaralab_version"] == scaralab.__version__


def test_controller_driven_one_tick_at_a_time_reproduces_the_simulator():
    cfg = ServoConfig(law="computed_torque", ideal_current_loop=True, current_loop_ratio=1)
    traj = joint_move(ROBOT, [0, 0, 0, 0.1], [0.4, -0.3, 0.2, 0.12], law=TimeLaw.QUINTIC, duration=0.05)
    res = simulate(
        Scenario(
            robot=ROBOT,
            trajectory=traj,
            servo=cfg,
            conditions=Conditions(friction=False, settled_start=False),
            duration=0.05,
        )
    )
    ctrl = ServoController(cfg, ROBOT)
    state = ctrl.initial_state()
    for n in range(res.t.size):
        meas = Measurement(q=res.q_meas[n], current=np.zeros(4))
        ref = Reference(q=res.q_ref[n], qd=res.qd_ref[n], qdd=res.qdd_ref[n])
        cmd, new_state = ctrl.step(state, n, meas, ref)
        np.testing.assert_allclose(cmd.current, res.current_cmd[n], rtol=1e-12, atol=1e-12)
        assert new_state is not state
        state = new_state


def test_scenario_file_errors_are_clear(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[robot]\npreset = "paper"\n[trajectory]\nstart=[0,0,0,0.1]\nend=[1,0,0,0.1]\n[servo]\nlaw="pid"\n')
    with pytest.raises(scaralab.ConfigFileError, match=r"servo.law = 'pid': no such control law \(the laws: indep"):
        load_scenario(bad)
    bad.write_text(
        '[robot]\npreset = "paper"\n[trajectory]\nstart=[0,0,0,0.1]\nend=[1,0,0,0.1]\n[conditions]\nsubstep=2\n'
    )
    with pytest.raises(scaralab.ConfigFileError, match=r"conditions.substep: is not a known key"):
        load_scenario(bad)


def test_acceleration_feedforward_reduces_the_cascade_following_error():
    # Z axis (decoupled, mass m, force constant K_f): the natural acceleration feedforward is m / K_f [A·s²/m]
    mass = scaralab.model.params.pack(ROBOT)[scaralab.model.params.P_MZ]
    kf = ROBOT.drives.z.motor.torque_constant
    traj = joint_move(ROBOT, POSE, POSE + [0, 0, 0, 0.05], law=TimeLaw.QUINTIC, duration=0.2)
    peaks = []
    for aff in (0.0, mass / kf):
        gz = AxisCascadeGains(velocity_feedforward=1.0, acceleration_feedforward=aff)
        cfg = ideal_servo("independent", cascade=CascadeGains(z=gz))
        res = simulate(Scenario(robot=ROBOT, trajectory=traj, servo=cfg, conditions=IDEAL, duration=0.25))
        peaks.append(np.max(np.abs(res.error[:, 3])))
    assert peaks[1] < 0.2 * peaks[0]


def test_a_pure_python_run_equals_the_compiled_run(tmp_path):
    # NUMBA_DISABLE_JIT=1 runs every kernel (dynamics, controller, loop) in the interpreter: nothing compiled
    import json
    import os
    import subprocess
    import sys

    script = tmp_path / "run.py"
    script.write_text(
        "import json, sys, numpy as np\n"
        "from scaralab.io import load_scenario\n"
        "from scaralab.sim import Scenario, simulate\n"
        f"sc = load_scenario({str(ROOT / 'examples' / 'scenarios' / 'shoulder_180_computed_torque.toml')!r})\n"
        "sc = Scenario(**{**sc.__dict__, 'duration': 0.01})\n"
        "r = simulate(sc)\n"
        "json.dump({'q': r.q.tolist(), 'i': r.current_cmd.tolist()}, sys.stdout)\n"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    py = json.loads(out.stdout)
    sc = load_scenario(ROOT / "examples" / "scenarios" / "shoulder_180_computed_torque.toml")
    fast = simulate(Scenario(**{**sc.__dict__, "duration": 0.01}))
    np.testing.assert_allclose(np.array(py["q"]), fast.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(py["i"]), fast.current_cmd, rtol=0, atol=1e-10)


def test_nominal_robot_under_mismatch_is_seeded_and_complete():
    from scaralab.sim import nominal_robot

    carrying = ROBOT.with_payload(scaralab.Payload.wafer(0.300, offset=0.25))
    mm = Mismatch(mass=1.1, random_spread=0.05, payload_known=False, torque_constant=0.9)
    a = nominal_robot(carrying, mm, np.random.default_rng(7))
    b = nominal_robot(carrying, mm, np.random.default_rng(7))
    c = nominal_robot(carrying, mm, np.random.default_rng(8))
    assert a == b and a != c
    assert a.payload.mass == 0.0 and carrying.payload.mass == pytest.approx(0.128)
    for true_link, nom_link in zip(carrying.links.as_tuple(), a.links.as_tuple()):
        assert 1.1 * 0.95 <= nom_link.mass / true_link.mass <= 1.1 * 1.05
    assert a.drives.elbow.motor.torque_constant == pytest.approx(0.9 * carrying.drives.elbow.motor.torque_constant)
    assert a.name == "paper-table3-nominal"
    assert nominal_robot(carrying, Mismatch(), np.random.default_rng(0)) is carrying


def test_bad_durations_are_refused_with_the_limit():
    with pytest.raises(ValueError, match=r"duration = 1e-05 s is shorter than one servo period \(0.00025 s"):
        simulate(Scenario(robot=ROBOT, trajectory=Hold(POSE, 0.1), duration=1e-5))
    with pytest.raises(ValueError, match=r"duration = nan s: must be a finite number > 0"):
        simulate(Scenario(robot=ROBOT, trajectory=Hold(POSE, 0.1), duration=float("nan")))
    with pytest.raises(ValueError, match=r"robot 'paper-table3' has no drives"):
        simulate(Scenario(robot=scaralab.paper_robot(drives=False), trajectory=Hold(POSE, 0.1)))


def test_radial_scenario_keeps_the_blade_on_its_line():
    sc = load_scenario(ROOT / "examples" / "scenarios" / "radial_extend_decoupled_feedforward.toml")
    assert sc.robot.payload.mass == pytest.approx(0.128)
    res = simulate(sc)
    pose = scaralab.forward_kinematics(ROBOT, res.q[:, :3])
    # the reference runs along x = 0 (90°); the tracked tool point stays within a few µm of it
    assert np.max(np.abs(pose[:, 0])) < 20e-6
    assert np.max(np.abs(pose[:, 2] - np.pi / 2)) < 2e-4  # heading held to 0.2 mrad (peak 45 µrad)


def test_external_plant_example_matches_the_built_in_simulator():
    # examples/external_plant.py drives ServoController against its own NumPy RK4 plant; the built-in engine, set
    # up alike (no friction, ideal current loop, one RK4 step per 250 µs, loops not pre-settled), must agree
    import runpy

    example = runpy.run_path(str(ROOT / "examples" / "external_plant.py"))
    peak_external = example["run"](0.2)
    cfg = ServoConfig(law="computed_torque", ideal_current_loop=True, current_loop_ratio=1)
    traj = joint_move(ROBOT, [0.0, 0.5, -0.5, 0.1], [0.6, 1.2, -0.2, 0.1], law=TimeLaw.QUINTIC, duration=0.4)
    cond = Conditions(friction=False, settled_start=False, substeps=1)
    res = simulate(Scenario(robot=ROBOT, trajectory=traj, servo=cfg, conditions=cond, duration=0.2))
    np.testing.assert_allclose(peak_external, np.max(np.abs(res.error), axis=0), rtol=1e-6, atol=1e-12)


def test_coulomb_and_stribeck_friction_match_their_formula_at_every_speed():
    # the plant's friction against its documented formula (F_c + F_s·exp(−(q̇/v_s)²))·tanh(q̇/v_smooth), both
    # signs and far beyond the smoothing velocity, where the kernel takes its shortcuts (tanh = ±1 exactly)
    from scaralab.sim.engine import PL_FC, PL_FS, PL_VS, PL_VSM, _coulomb_stribeck, plant_arrays

    _, pl, plant, _ = plant_arrays(ROBOT, friction=True, ideal_sensors=False, ideal_current=True)
    speeds = np.concatenate([-np.logspace(-5, 1, 40), [0.0], np.logspace(-5, 1, 40)])
    for j in range(4):
        fc, fs, vs, vsm = plant[j, [PL_FC, PL_FS, PL_VS, PL_VSM]]
        assert fc > 0 and fs > 0
        expected = (fc + fs * np.exp(-((speeds / vs) ** 2))) * np.tanh(speeds / vsm)
        got = np.array([_coulomb_stribeck(pl, j * plant.shape[1], float(w)) for w in speeds])
        np.testing.assert_allclose(got, expected, rtol=1e-14, atol=0)
