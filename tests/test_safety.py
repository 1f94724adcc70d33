"""Drive safety functions in simulation: each one trips when and as it should, and a run that should not trip does
not (and is then the plain run, bit for bit).

Expected trip times come from the recorded signals and the functions' definitions (docs/safety.md): the first
sample outside a window plus the time-out, the first sample beyond a limit, the thermal load's recursion, the
ramp's duration |v0|/a; the axis's behaviour after a trip from mechanics (free fall, brake deceleration).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scaralab.control.servo import ServoConfig
from scaralab.errors import ParameterError
from scaralab.io import scenario_from_dict
from scaralab.model.dynamics import inverse_dynamics, kinetic_energy
from scaralab.model.kernels import holding_torques_scalars, locked_forward_dynamics_scalars
from scaralab.model.params import pack
from scaralab.model.presets import paper_robot
from scaralab.model.records import JOINT_NAMES
from scaralab.sim import AxisSafety, Conditions, Safety, Scenario, drive_state_name, load_result, simulate
from scaralab.sim.conditions import AxisDisturbance, Disturbances
from scaralab.trajectory import joint_move

R = paper_robot()
G = R.gravity
MZ = R.total_moving_mass  # the Z forcer has no extra mass in the paper robot's drives
IDEAL_SERVO = ServoConfig(ideal_current_loop=True)
CLEAN = Conditions(friction=False, ideal_sensors=True)  # no friction at all (viscous included), exact encoders
START = [0.0, 0.5, 0.0, 0.1]


def _run(traj, safety, *, duration=None, servo=IDEAL_SERVO, conditions=CLEAN):
    sc = Scenario(robot=R, trajectory=traj, servo=servo, conditions=conditions, duration=duration, safety=safety)
    return simulate(sc)


def _events(res, kind=None, axis=None):
    """The run's events of ``kind`` (default: every safety event, not the servo's current-limit notes)."""
    return [
        e
        for e in res.events
        if (e.kind == kind if kind is not None else e.kind != "current_limit") and (axis is None or e.axis == axis)
    ]


def _shoulder_move(end=1.0):
    return joint_move(R, START, [end, 0.5, 0.0, 0.1])


def _dt():
    return IDEAL_SERVO.servo_period


# ---- nothing trips: the plain run, bit for bit -----------------------------------------------------------------
def _generous(robot):
    axes = {}
    for name, lim in zip(("shoulder", "elbow", "wrist", "z"), robot.limits.as_tuple()):
        axes[name] = AxisSafety(
            following_error=0.05 if name != "z" else 0.01,
            following_error_time=0.01,
            position_limits=lim.position,
            velocity_limit=1.5 * lim.velocity,
            i2t=True,
            brake=name == "z",
        )
    return Safety(**axes)


@pytest.mark.parametrize("ideal", [True, False], ids=["ideal-current", "simulated-windings+friction"])
def test_a_run_that_trips_nothing_equals_the_plain_run_bit_for_bit(ideal):
    traj = joint_move(R, START, [1.2, -0.4, 0.6, 0.2])
    servo = ServoConfig(ideal_current_loop=ideal)
    cond = CLEAN if ideal else Conditions()
    plain = _run(traj, None, servo=servo, conditions=cond)
    safe = _run(traj, _generous(R), servo=servo, conditions=cond)
    assert [e.kind for e in safe.events] == [e.kind for e in plain.events]  # no safety event
    for name in ("q", "qd", "q_meas", "qd_est", "current_cmd", "current", "voltage", "torque_ff"):
        assert np.array_equal(getattr(plain, name), getattr(safe, name)), name
    assert np.array_equal(safe.q_cmd, plain.q_ref)
    assert np.all(safe.drive_state == 0)
    assert plain.q_cmd is None and plain.drive_state is None


# ---- following error ---------------------------------------------------------------------------------------------
def _fe_case(window, timeout, **extra):
    # the elbow starts 20 mrad off its reference: the error decays at the position loop's rate
    cond = CLEAN.model_copy(update={"initial_offset": (0.0, 0.02, 0.0, 0.0)})
    safety = Safety(elbow=AxisSafety(following_error=window, following_error_time=timeout, **extra))
    return _run(_shoulder_move(), safety, duration=0.3, conditions=cond)


def test_following_error_trips_after_its_time_out():
    window, timeout = 0.005, 0.002
    res = _fe_case(window, timeout)
    n_out = round(timeout / _dt())
    err = np.abs(res.q_cmd[:, 1] - res.q_meas[:, 1])
    first = int(np.flatnonzero(err > window)[0])
    assert np.all(err[first : first + n_out + 1] > window)  # outside for the whole time-out
    fe = _events(res, "following_error", "elbow")
    assert len(fe) == 1
    assert fe[0].time == pytest.approx(res.t[first + n_out], abs=1e-12)
    assert fe[0].value == pytest.approx(res.q_cmd[first + n_out, 1] - res.q_meas[first + n_out, 1])
    # fault reaction: the ramp from that sample, then power off: the CiA 402 "Fault" state
    assert _events(res, "fault_reaction", "elbow")[0].time == fe[0].time
    assert drive_state_name(res.drive_state[-1, 1]) == "Fault"
    # stop_all (default): the other axes quick-stop at the same time
    assert {e.axis for e in _events(res, "stop_all")} == {"shoulder", "wrist", "z"}


def test_following_error_inside_the_window_or_shorter_than_the_time_out_does_not_trip():
    assert not _events(_fe_case(0.025, 0.0))  # the offset never leaves the window
    res = _fe_case(0.005, 0.2)  # outside for a while, but not for 0.2 s
    assert not _events(res, "following_error")
    assert np.all(res.drive_state == 0)


def test_coast_fault_reaction_powers_off_at_once():
    res = _fe_case(0.005, 0.0, fault_reaction="coast")
    fe = _events(res, "following_error", "elbow")[0]
    off = _events(res, "power_off", "elbow")[0]
    assert off.time == fe.time and not _events(res, "fault_reaction", "elbow")
    n = int(round(fe.time / _dt()))
    assert np.all(res.current_cmd[n + 1 :, 1] == 0.0)  # no current from the next servo sample on


# ---- soft position limits, velocity limit, quick-stop ramp ---------------------------------------------------------
def test_soft_position_limit_quick_stops_with_the_configured_ramp_and_holds():
    a = 10.0
    safety = Safety(
        shoulder=AxisSafety(position_limits=(-1.0, 0.5), quick_stop_deceleration=a, quick_stop_end="hold"),
        stop_all=False,
    )
    res = _run(_shoulder_move(1.0), safety, duration=1.5)
    dt = _dt()
    first = int(np.flatnonzero(res.q_meas[:, 0] > 0.5)[0])
    ev = _events(res, "position_limit", "shoulder")
    assert len(ev) == 1 and ev[0].time == pytest.approx(res.t[first], abs=1e-12)
    qs = _events(res, "quick_stop", "shoulder")[0]
    v0 = qs.value
    assert v0 == pytest.approx(res.qd_est[first, 0])
    # the active reference: a ramp of exactly −a from the trip sample, at rest after |v0|/a
    n_stop = first + math.ceil(v0 / a / dt - 1e-9)
    ramp = res.qd_cmd[first + 1 : n_stop, 0]
    assert np.allclose(np.diff(ramp), -a * dt, rtol=0, atol=1e-9)
    stopped = _events(res, "stopped", "shoulder")[0]
    assert stopped.time == pytest.approx(res.t[n_stop], abs=1e-12)
    q_stop = res.q_meas[first, 0] + 0.5 * v0 * (v0 / a)
    assert stopped.value == pytest.approx(q_stop, abs=1e-12)
    # the true axis follows the ramp: its deceleration in the middle of the ramp is a (within 2 %)
    mid = slice(first + (n_stop - first) // 4, first + 3 * (n_stop - first) // 4)
    slope = np.polyfit(res.t[mid], res.qd[mid, 0], 1)[0]
    assert slope == pytest.approx(-a, rel=0.05)
    # quick_stop_end = hold: still powered, holding the stop position
    assert drive_state_name(res.drive_state[-1, 0]) == "Quick stop active"
    assert abs(res.q[-1, 0] - q_stop) < 1e-4
    # stop_all = false: the other axes stay enabled on their trajectory
    assert np.all(res.drive_state[:, 1:] == 0) and not _events(res, "stop_all")


@pytest.mark.parametrize("phase", [1e-9, 0.5, 0.999])
def test_the_overshoot_past_a_soft_limit_is_the_stopping_distance_plus_one_sample_of_reaction(phase):
    # the limit crossed at ``phase`` of a servo period after sample m, at about 6 rad/s: the monitor sees it at
    # sample m + 1, up to v·T_s past the limit, and the ramp from there stops v²/(2a) further (docs/safety.md)
    a = 40.0
    servo = ServoConfig(ideal_current_loop=True, law="computed_torque")  # tracks the ramp to a fraction of a tick
    traj = joint_move(R, START, [3.0, 0.5, 0.0, 0.1])
    plain = _run(traj, None, servo=servo)
    m = int(0.45 * traj.duration / _dt())
    v = plain.qd[m, 0]
    hi = plain.q[m, 0] + phase * v * _dt()
    axis = AxisSafety(position_limits=(-1.0, hi), quick_stop_deceleration=a, quick_stop_end="hold")
    res = _run(traj, Safety(shoulder=axis, stop_all=False), servo=servo)
    assert len(_events(res, "position_limit", "shoulder")) == 1
    overshoot = res.q[:, 0].max() - hi
    tick = v * servo.base_period
    bound = v**2 / (2 * a) + v * _dt()  # the advice of docs/safety.md
    assert overshoot <= bound + tick
    assert overshoot == pytest.approx(v**2 / (2 * a) + (1.0 - phase) * v * _dt(), abs=tick)
    if phase < 0.01:  # the worst case exceeds v²/(2a) alone by the whole sample
        assert overshoot > v**2 / (2 * a) + 0.9 * v * _dt()


def test_the_soft_limit_advice_includes_the_one_sample_reaction():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "safety.md").read_text(encoding="utf-8")
    advice = " ".join(doc[doc.index("Place soft") :].split("\n\n")[0].split())
    assert "v²/(2a) + v·T_s" in advice, advice


def test_soft_position_limits_that_contain_the_move_do_not_trip():
    safety = Safety(shoulder=AxisSafety(position_limits=(-0.1, 1.1)))
    res = _run(_shoulder_move(1.0), safety)
    assert not _events(res) and np.all(res.drive_state == 0)


def test_velocity_limit_quick_stops_at_the_first_sample_beyond_it():
    traj = _shoulder_move(1.0)
    peak = float(np.max(np.abs(traj.sample(np.linspace(0, traj.duration, 2001)).qd[:, 0])))
    res = _run(traj, Safety(shoulder=AxisSafety(velocity_limit=0.8 * peak)))
    first = int(np.flatnonzero(np.abs(res.qd_est[:, 0]) > 0.8 * peak)[0])
    ev = _events(res, "velocity_limit", "shoulder")
    assert len(ev) == 1 and ev[0].time == pytest.approx(res.t[first], abs=1e-12)
    assert ev[0].value == res.qd_est[first, 0]
    # default end of a quick stop: power off; default deceleration: the axis's acceleration limit
    qs = _events(res, "quick_stop", "shoulder")[0]
    stopped = _events(res, "stopped", "shoulder")[0]
    t_ramp = abs(qs.value) / R.limits.shoulder.acceleration
    assert stopped.time - qs.time == pytest.approx(t_ramp, abs=_dt() + 1e-12)
    assert _events(res, "power_off", "shoulder")[0].time == stopped.time
    assert drive_state_name(res.drive_state[-1, 0]) == "Switch on disabled"
    assert not _events(_run(traj, Safety(shoulder=AxisSafety(velocity_limit=1.05 * peak))))


# ---- quick-stop request, power off, brake, free fall -----------------------------------------------------------------
def test_quick_stop_request_then_power_off_lets_an_unbraked_z_fall_freely():
    traj = joint_move(R, START, [1.0, 0.5, 0.0, 0.2])
    t_qs = 0.3 * traj.duration
    res = _run(traj, Safety(quick_stop_time=t_qs, z=AxisSafety()), duration=traj.duration)
    req = _events(res, "quick_stop_request")
    assert {e.axis for e in req} == {"shoulder", "elbow", "wrist", "z"}
    assert all(e.time == pytest.approx(math.ceil(t_qs / _dt() - 1e-9) * _dt(), abs=1e-12) for e in req)
    off = _events(res, "power_off", "z")[0]
    n = int(round(off.time / _dt()))
    # no current after power off, and the axis in free fall: z(t) = z0 + v0 τ − ½ g τ² (RK4 is exact for it)
    assert np.all(res.current_cmd[n + 1 :, 3] == 0.0)
    tau = res.t[n + 1 :] - res.t[n + 1]
    z0, v0 = res.q[n + 1, 3], res.qd[n + 1, 3]
    assert np.allclose(res.q[n + 1 :, 3], z0 + v0 * tau - 0.5 * G * tau**2, rtol=0, atol=1e-9)
    assert res.q[-1, 3] < res.q[n, 3] - 0.05  # it fell


def test_a_braked_z_holds_after_the_quick_stop():
    traj = joint_move(R, START, [1.0, 0.5, 0.0, 0.2])
    t_qs = 0.3 * traj.duration
    safety = Safety(quick_stop_time=t_qs, z=AxisSafety(brake=True, brake_torque=400.0, brake_delay=0.01))
    res = _run(traj, safety, duration=traj.duration)
    stopped = _events(res, "stopped", "z")[0]
    engaged = _events(res, "brake_engaged", "z")[0]
    assert engaged.time == pytest.approx(stopped.time + 0.01, abs=1e-12)  # held in closed loop meanwhile
    assert _events(res, "power_off", "z")[0].time == engaged.time
    assert _events(res, "brake_holding", "z")
    n = int(round(engaged.time / _dt()))
    assert np.all(res.qd[n + 2 :, 3] == 0.0)
    assert np.ptp(res.q[n:, 3]) < 1e-6  # parked within a micrometre
    assert drive_state_name(res.drive_state[-1, 3]) == "Switch on disabled"


def test_sto_removes_the_torque_at_once_and_a_brake_catches_z_after_its_delay():
    traj = joint_move(R, START, [1.0, 0.5, 0.0, 0.1])
    t_sto, delay, tb = 0.1, 0.02, 400.0
    safety = Safety(
        sto_time=t_sto, sto_axes=("z",), stop_all=False, z=AxisSafety(brake=True, brake_torque=tb, brake_delay=delay)
    )
    res = _run(traj, safety, duration=0.4)
    sto = _events(res, "sto", "z")[0]
    assert sto.time == pytest.approx(t_sto, abs=1e-12)
    n = int(round(t_sto / _dt()))
    assert np.all(res.current_cmd[n:, 3] == 0.0) and np.all(res.torque_cmd[n:, 3] == 0.0)
    assert _events(res, "brake_engaged", "z")[0].time == pytest.approx(t_sto + delay, abs=1e-12)
    # free fall for the delay, then the brake decelerates at tb/m − g until the axis sticks
    v1 = -G * delay
    drop = 0.5 * G * delay**2 + v1**2 / (2 * (tb / MZ - G))
    assert res.q[n, 3] - res.q[-1, 3] == pytest.approx(drop, rel=1e-3)
    hold = _events(res, "brake_holding", "z")[0]
    assert hold.time - t_sto == pytest.approx(delay + abs(v1) / (tb / MZ - G), abs=1e-3)
    assert np.all(res.qd[-10:, 3] == 0.0)
    # stop_all = false and STO on z only: the arm goes on
    assert np.all(res.drive_state[:, :3] == 0)


def test_sto_with_simulated_windings_leaves_no_current_and_the_arm_coasts():
    traj = joint_move(R, START, [1.0, 0.5, 0.0, 0.1])
    t_sto = 0.5 * traj.duration
    res = _run(traj, Safety(sto_time=t_sto), servo=ServoConfig(), conditions=Conditions(), duration=traj.duration)
    n = math.ceil(t_sto / _dt() - 1e-9)
    assert {e.axis for e in _events(res, "sto")} == {"shoulder", "elbow", "wrist", "z"}
    assert np.all(res.current[n + 1 :] == 0.0) and np.all(res.torque_cmd[n + 1 :] == 0.0)
    assert res.qd[n, 0] > 0.5  # the arm was moving …
    # … and coasts: without torque and with friction its kinetic energy only falls (the planar arm has no gravity)
    arm = res.qd[n + 1 :].copy()
    arm[:, 3] = 0.0
    energy = kinetic_energy(R, res.q[n + 1 :], arm)
    assert np.all(np.diff(energy) <= 1e-12) and energy[-1] > 0.1 * energy[0]
    assert res.qd[-1, 3] < -0.1  # Z falls without a brake
    assert all(drive_state_name(c) == "Switch on disabled" for c in res.drive_state[-1])


def test_a_brake_weaker_than_gravity_slips():
    traj = joint_move(R, START, [1.0, 0.5, 0.0, 0.1])
    tb = 150.0  # < m g ≈ 245 N
    safety = Safety(sto_time=0.05, sto_axes=("z",), stop_all=False, z=AxisSafety(brake=True, brake_torque=tb))
    res = _run(traj, safety, duration=0.3)
    eng = _events(res, "brake_engaged", "z")[0]
    n = int(round(eng.time / _dt())) + 2
    acc = np.polyfit(res.t[n:], res.qd[n:, 3], 1)[0]
    assert acc == pytest.approx(tb / MZ - G, rel=1e-6)  # slipping: gravity less the brake's force
    assert not _events(res, "brake_holding", "z")


def test_a_braked_rotary_joint_stays_locked_while_the_others_move():
    # the elbow is powered off (coast fault) and braked while the shoulder is driven: the lock must hold it exactly
    cond = CLEAN.model_copy(update={"initial_offset": (0.0, 0.02, 0.0, 0.0)})
    safety = Safety(
        stop_all=False,
        elbow=AxisSafety(following_error=0.005, fault_reaction="coast", brake=True, brake_torque=50.0, brake_delay=0),
    )
    res = _run(_shoulder_move(1.0), safety, conditions=cond)
    # powered off in the tick of the fault (no torque), the elbow is at rest when its brake engages a tick later:
    # the brake holds it from there (an axis moving on engagement would slip first, then hold: brake_holding)
    engaged = _events(res, "brake_engaged", "elbow")[0]
    assert engaged.time == pytest.approx(IDEAL_SERVO.base_period, abs=1e-12) and engaged.value == 0.0
    assert not _events(res, "brake_slip", "elbow")
    n = int(round(engaged.time / _dt())) + 1
    assert np.all(res.qd[n:, 1] == 0.0) and np.ptp(res.q[n:, 1]) == 0.0
    assert np.ptp(res.q[n:, 0]) > 0.5  # the shoulder went on with its move


# ---- i²t -----------------------------------------------------------------------------------------------------------
def _i2t_case(**axis):
    # Z pushed down by 1000 N (more than the motor's 600 N) from a start 5 cm low: the current saturates at once
    dist = Disturbances(z=AxisDisturbance(step=-1000.0))
    cond = CLEAN.model_copy(update={"initial_offset": (0.0, 0.0, 0.0, -0.05), "disturbance": dist})
    traj = joint_move(R, START, START)
    safety = Safety(stop_all=False, z=AxisSafety(i2t=True, thermal_time_constant=0.1, **axis))
    return _run(traj, safety, duration=0.06, conditions=cond)


def _thermal_tick(lam_levels, level):
    """First base tick at whose end the load, advanced from 0 with the per-tick currents, reaches ``level``."""
    hit = np.flatnonzero(lam_levels >= level)
    return int(hit[0]) + 1 if hit.size else None


def _loads(res, tau_th):
    h = IDEAL_SERVO.base_period
    d = math.exp(-h / tau_th)
    cur = np.repeat(res.current[:, 3], IDEAL_SERVO.current_loop_ratio)  # ideal loop: the current held per tick
    lam = np.empty(cur.size)
    x = 0.0
    for k, i in enumerate(cur):
        x = x * d + (i / R.drives.z.motor.continuous_current) ** 2 * (1.0 - d)
        lam[k] = x
    return lam


def test_i2t_derates_to_the_continuous_current_at_the_analytic_time_and_then_does_not_trip():
    res = _i2t_case()
    ic, ip = R.drives.z.motor.continuous_current, R.drives.z.motor.peak_current
    assert np.all(res.current_cmd[:10, 3] == ip)  # saturated from the first sample
    # at the peak current from cold the load is (Ip/Ic)²(1 − e^(−t/τ)): derating at 0.9 comes at this time
    t_derate = -0.1 * math.log(1.0 - 0.9 / (ip / ic) ** 2)
    ev = _events(res, "i2t_derate", "z")
    assert len(ev) == 1
    assert t_derate <= ev[0].time < t_derate + IDEAL_SERVO.base_period
    # and exactly where the thermal recursion, run on the recorded current, says
    k = _thermal_tick(_loads(res, 0.1), 0.9)
    assert ev[0].time == pytest.approx(k * IDEAL_SERVO.base_period, abs=1e-12)
    n = math.ceil(ev[0].time / _dt())
    assert np.all(np.abs(res.current_cmd[n:, 3]) <= ic)  # folded back to the continuous current
    assert not _events(res, "i2t_trip")  # and at Ic the load only approaches 1


def test_i2t_trips_when_the_folded_back_current_still_overheats():
    res = _i2t_case(derate_current=4.5)
    lam = _loads(res, 0.1)
    trip = _events(res, "i2t_trip", "z")
    assert len(trip) == 1
    k = _thermal_tick(lam, 1.0)
    assert trip[0].time == pytest.approx(k * IDEAL_SERVO.base_period, abs=1e-12)
    # closed form after derating at t_d: λ = 2.25 − (2.25 − 0.9)·e^(−(t − t_d)/τ) reaches 1 at
    t_d = _events(res, "i2t_derate", "z")[0].time
    t_trip = t_d - 0.1 * math.log((2.25 - 1.0) / (2.25 - 0.9))
    assert trip[0].time == pytest.approx(t_trip, abs=3 * _dt())
    assert _events(res, "fault_reaction", "z")[0].time == trip[0].time


# ---- the kernels -----------------------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4),
    st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4),
    st.lists(st.floats(-50.0, 50.0), min_size=4, max_size=4),
    st.lists(st.booleans(), min_size=4, max_size=4),
)
def test_locked_dynamics_hold_the_locked_joints_and_the_brake_torque_closes_the_balance(q, qd, tau, locks):
    p = pack(R)
    qd = [0.0 if lk else v for v, lk in zip(qd, locks)]
    fl = [1.0 if lk else 0.0 for lk in locks]
    acc = locked_forward_dynamics_scalars(p, q[1], q[2], qd[0], qd[1], qd[2], *tau, *fl)
    hold = holding_torques_scalars(p, q[1], q[2], qd[0], qd[1], qd[2], *tau, *fl)
    for j in range(4):
        if locks[j]:
            assert acc[j] == 0.0
        else:
            assert hold[j] == 0.0
    # M q̈ + C q̇ + G = τ + τ_brake on every joint
    lhs = inverse_dynamics(R, np.array(q), np.array(qd), np.array(acc))
    assert np.allclose(lhs, np.array(tau) + np.array(hold), rtol=1e-10, atol=1e-9)


# ---- configuration ---------------------------------------------------------------------------------------------------
BASE = {
    "robot": {"preset": "paper"},
    "trajectory": {"kind": "joint", "start": START, "end": [1.0, 0.5, 0.0, 0.1]},
}


def _scenario(safety):
    return scenario_from_dict({**BASE, "safety": safety})


def test_the_scenario_file_reads_safety_with_robot_limits():
    sc = scenario_from_dict(
        {
            **BASE,
            "duration": 1.0,
            "safety": {
                "stop_all": False,
                "sto_time": 0.5,
                "sto_axes": ["z"],
                "shoulder": {"position_limits": "robot", "velocity_limit": "robot", "following_error": 0.01},
                "z": {"brake": True, "brake_torque": 400.0, "fault_reaction": "coast"},
            },
        }  # fmt: skip
    )
    s = sc.safety
    assert s.shoulder.position_limits == R.limits.shoulder.position
    assert s.shoulder.velocity_limit == R.limits.shoulder.velocity
    assert s.z.fault_reaction.value == "coast" and s.sto_axes == ("z",) and s.elbow is None


@pytest.mark.parametrize(
    "safety, path, words",
    [
        ({"shoulder": {"folowing_error": 0.01}}, "safety.shoulder.folowing_error", "not a known key"),
        ({"stop_everything": True}, "safety.stop_everything", "not a known key"),
        ({"z": {"following_error": -1.0}}, "safety.z.following_error", "> 0"),
        ({"z": {"following_error": "0.01"}}, "safety.z.following_error", "not a string"),
        ({"z": {"position_limits": [0.3, 0.1]}}, "safety.z.position_limits = [0.3, 0.1]", "lower < upper"),
        ({"z": {"position_limits": "joint"}}, "safety.z.position_limits", '"robot"'),
        ({"z": {"brake_torque": 100.0}}, "safety.z.brake_torque = 100.0", "brake = true"),
        # a one- or three-element list: the count it needs, not "position_limits.1: is required but missing"
        ({"elbow": {"position_limits": [0.1]}}, "safety.elbow.position_limits = [0.1]", "needs two values"),
        ({"elbow": {"position_limits": [0.1, 0.2, 0.3]}}, "safety.elbow.position_limits", "needs two values"),
        # what can never act or contradicts the drive (checked against the robot): the value and the limit
        (
            {"elbow": {"position_limits": [-3.2, 1.0]}},
            "safety.elbow.position_limits = [-3.2, 1.0] rad",
            "[-3.05, 3.05]",
        ),
        ({"z": {"position_limits": [0.01, 0.4]}}, "safety.z.position_limits = [0.01, 0.4] m", "[0.0, 0.35] m"),
        ({"z": {"i2t": True, "derate_current": 6.5}}, "safety.z.derate_current = 6.5 A", "peak current 6.0 A"),
        ({"z": {"i2t": True, "i2t_trip": 4.01}}, "safety.z.i2t_trip = 4.01", "above 4, the largest thermal load"),
        ({"z": {"fault_reaction": "explode"}}, "safety.z.fault_reaction", "quick_stop"),
        ({"sto_axes": ["knee"]}, "safety.sto_axes", "distinct axes"),
        ({"sto_time": -1.0}, "safety.sto_time", ">= 0"),
        ({"z": 3}, "safety.z", "must be a table"),
        ({"z": {"i2t": 1}}, "safety.z.i2t", "true or false"),
    ],
)
def test_bad_safety_settings_are_refused_naming_the_key(safety, path, words):
    with pytest.raises(ParameterError) as err:
        _scenario(safety)
    text = str(err.value)
    assert path in text and words in text, text
    assert "safety.z:" not in text and "safety.elbow:" not in text and ".1:" not in text, text


def test_the_limits_of_the_drive_itself_are_accepted_and_checked_wherever_the_robot_is_known():
    from scaralab.io import safety_of

    ip, ic = R.drives.z.motor.peak_current, R.drives.z.motor.continuous_current
    at_limits = {"position_limits": list(R.limits.z.position), "i2t": True, "derate_current": ip}
    at_limits["i2t_trip"] = (ip / ic) ** 2
    assert _scenario({"z": at_limits}).safety.z.derate_current == ip  # at the limit: accepted
    bad = Safety(elbow=AxisSafety(position_limits=(-1.0, 3.5)))
    with pytest.raises(ParameterError, match=r"safety\.elbow\.position_limits = \[-1\.0, 3\.5\] rad"):
        Scenario(robot=R, trajectory=_shoulder_move(), safety=bad)  # the Python API, as the file
    with pytest.raises(ParameterError, match=r"safety\.elbow\.position_limits"):
        safety_of({"elbow": {"position_limits": [-1.0, 3.5]}}, R)  # reproduce --safety FILE


def test_safety_series_and_events_survive_save_and_load(tmp_path):
    res = _fe_case(0.005, 0.002)
    back = load_result(res.save(tmp_path / "run.npz"))
    assert np.array_equal(back.drive_state, res.drive_state) and np.array_equal(back.q_cmd, res.q_cmd)
    assert [e.kind for e in back.events] == [e.kind for e in res.events]
    assert back.metadata["safety"]["elbow"]["following_error"] == 0.005
    assert back.slice(10).drive_state.shape == (10, 4)


def test_the_cli_prints_the_events_and_the_final_drive_states():
    from pathlib import Path

    from typer.testing import CliRunner

    from scaralab.cli.app import app

    example = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "shoulder_180_drive_safety.toml"
    result = CliRunner().invoke(app, ["simulate", str(example)])
    assert result.exit_code == 0, result.output
    out = " ".join(result.output.split())  # the terminal may wrap long lines
    assert "event: quick_stop_request on shoulder at 0.9000 s" in out
    assert "event: brake_holding on z" in out
    assert "drive states at the end (CiA 402): shoulder Quick stop active" in out and "z Switch on disabled" in out


def test_the_reference_engine_runs_the_same_safety_loop_to_the_bit():
    from scaralab.sim import Engine

    cond = CLEAN.model_copy(update={"initial_offset": (0.0, 0.02, 0.0, 0.0)})
    safety = Safety(
        sto_time=0.02,
        sto_axes=("z",),
        stop_all=False,
        elbow=AxisSafety(following_error=0.005, quick_stop_deceleration=20.0),
        z=AxisSafety(brake=True, brake_torque=400.0, brake_delay=0.005),
    )
    sc = Scenario(
        robot=R, trajectory=_shoulder_move(), servo=IDEAL_SERVO, conditions=cond, duration=0.04, safety=safety
    )
    fast = simulate(sc)
    slow = simulate(sc, engine_kind=Engine.REFERENCE)
    assert [e.kind for e in fast.events] == [e.kind for e in slow.events]
    assert {"following_error", "sto", "brake_engaged"} <= {e.kind for e in fast.events}
    for name in ("q", "qd", "current_cmd", "q_cmd", "drive_state"):
        assert np.array_equal(getattr(fast, name), getattr(slow, name)), name


# ---- power off: no current, no torque, the winding model's physics, i²t cooling ------------------------------------
WINDINGS = ServoConfig()  # simulated 16 kHz current loops and windings (L di/dt = v − R i − K_e q̇)


def _z_hold_then_power_off(t_qs=0.2, tau_th=0.05, derate=None, engine_kind=None, duration=0.3):
    """Z holds against gravity (the arm still) with simulated windings and its i²t model on; an external quick stop
    at ``t_qs`` finds Z at rest, so its ramp ends at once and the quick stop powers Z off from the servo-rate monitor
    (no brake). ``derate``: a derating level used as a marker of the thermal load (the fold-back current is the
    peak current, so derating changes nothing)."""
    from scaralab.sim import Engine

    ip = R.drives.z.motor.peak_current
    axis = AxisSafety(i2t=True, thermal_time_constant=tau_th, i2t_derate=derate or 0.9, derate_current=ip)
    safety = Safety(quick_stop_time=t_qs, z=axis)
    sc = Scenario(
        robot=R,
        trajectory=joint_move(R, START, START),
        servo=WINDINGS,
        conditions=CLEAN,
        duration=duration,
        safety=safety,
    )
    return simulate(sc, engine_kind=engine_kind or Engine.COMPILED)


def test_an_axis_powered_off_by_the_servo_rate_functions_carries_no_current_and_falls_freely():
    res = _z_hold_then_power_off()
    off = _events(res, "power_off", "z")
    assert len(off) == 1
    n = int(round(off[0].time / _dt()))
    assert abs(res.current[n - 1, 3]) > 2.0  # it held Z's weight (m g / K_t ≈ 2.45 A) until then
    # the bridge off: no current (the freewheeling time L·I/V_bus is below one base tick: docs/safety.md) …
    assert np.all(res.current[n:, 3] == 0.0) and np.all(res.current_cmd[n:, 3] == 0.0)
    assert np.all(res.torque_cmd[n:, 3] == 0.0)
    # … hence no force: from the power-off sample on Z falls freely (no friction here), z = z0 + v0 τ − ½ g τ²
    tau = res.t[n:] - res.t[n]
    z0, v0 = res.q[n, 3], res.qd[n, 3]
    assert np.allclose(res.qd[n:, 3], v0 - G * tau, rtol=0, atol=1e-9)
    assert np.allclose(res.q[n:, 3], z0 + v0 * tau - 0.5 * G * tau**2, rtol=0, atol=1e-9)
    assert abs(v0) < 1e-3  # at rest when the power went off: the tick of power off applied no force either
    assert drive_state_name(res.drive_state[-1, 3]) == "Switch on disabled"


def test_the_thermal_load_of_a_powered_off_axis_cools_at_its_time_constant():
    tau_th = 0.05
    i_hold = R.total_moving_mass * G / R.drives.z.motor.torque_constant
    lam_hold = (i_hold / R.drives.z.motor.continuous_current) ** 2  # ≈ 0.67: the load of holding Z
    level = 0.5 * lam_hold
    res = _z_hold_then_power_off(tau_th=tau_th, derate=level)
    derate = _events(res, "i2t_derate", "z")
    restored = _events(res, "i2t_restored", "z")
    off = _events(res, "power_off", "z")[0]
    assert len(derate) == 1 and derate[0].time < off.time  # heating while it held Z
    # after power off the load only falls: λ(t) = λ_off·e^(−(t − t_off)/τ), so it crosses 0.95·level at
    assert len(restored) == 1 and restored[0].time > off.time
    n = int(round(off.time / _dt()))
    cur = np.repeat(res.current[:n, 3], WINDINGS.current_loop_ratio)  # the current held per tick (nearly constant)
    d = math.exp(-WINDINGS.base_period / tau_th)
    lam = 0.0
    for i in cur:
        lam = lam * d + (i / R.drives.z.motor.continuous_current) ** 2 * (1.0 - d)
    t_cool = off.time + tau_th * math.log(lam / (0.95 * level))
    assert restored[0].time == pytest.approx(t_cool, abs=2 * _dt())
    assert not [e for e in _events(res, axis="z") if e.kind.startswith("i2t") and e.time > restored[0].time]


def test_a_coast_reaction_on_the_arm_leaves_no_current_and_the_compiled_loop_equals_the_reference():
    from scaralab.sim import Engine

    cond = Conditions(initial_offset=(0.0, 0.02, 0.0, 0.0))  # friction, realistic sensors; the elbow 20 mrad off
    safety = Safety(elbow=AxisSafety(following_error=0.005, fault_reaction="coast", i2t=True))
    sc = Scenario(robot=R, trajectory=_shoulder_move(), servo=WINDINGS, conditions=cond, duration=0.03, safety=safety)
    fast = simulate(sc)
    slow = simulate(sc, engine_kind=Engine.REFERENCE)
    off = _events(fast, "power_off", "elbow")
    assert len(off) == 1 and _events(fast, "following_error", "elbow")[0].time == off[0].time
    n = int(round(off[0].time / _dt()))
    assert np.all(fast.current[n:, 1] == 0.0) and np.all(fast.current_cmd[n:, 1] == 0.0)
    assert [e.kind for e in fast.events] == [e.kind for e in slow.events]
    for name in ("q", "qd", "current", "current_cmd", "voltage", "q_cmd", "drive_state"):
        assert np.array_equal(getattr(fast, name), getattr(slow, name)), name


def test_the_example_without_hold_powers_the_arm_off_and_no_winding_keeps_a_current(tmp_path):
    from pathlib import Path

    from scaralab.io import load_scenario

    example = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "shoulder_180_drive_safety.toml"
    text = example.read_text(encoding="utf-8")
    assert text.count('quick_stop_end = "hold"\n') == 3
    (tmp_path / "no_hold.toml").write_text(text.replace('quick_stop_end = "hold"\n', ""), encoding="utf-8")
    res = simulate(load_scenario(tmp_path / "no_hold.toml"))
    for j, name in enumerate(JOINT_NAMES):
        off = _events(res, "power_off", name)
        assert len(off) == 1, name
        n = int(round(off[0].time / (res.t[1] - res.t[0])))
        assert np.all(res.current[n:, j] == 0.0), name
        assert np.all(res.torque_cmd[n:, j] == 0.0), name


def test_the_documented_freewheeling_times_of_the_paper_robot():
    # docs/safety.md, "Power off": the current of a bridge switched off falls to zero in L·|i|/V_bus (against the
    # bus voltage), at most 0.15 ms at the peak current; a shorted winding's L/R would be 2 ms
    for drive in R.drives.as_tuple():
        m = drive.motor
        assert m.inductance * m.peak_current / m.bus_voltage <= 0.15e-3 + 1e-12
        assert m.inductance / m.resistance == pytest.approx(2e-3)
    z = R.drives.z.motor
    assert z.inductance * z.peak_current / z.bus_voltage == pytest.approx(0.1125e-3)


# ---- what can never act within the run, or beyond the drive (issue 23) ---------------------------------------------
@pytest.mark.parametrize(
    "safety, extra, text",
    [
        # the run lasts the move (BASE's quintic: its planned duration) or the scenario's duration
        ({"sto_time": 60.0}, {}, "safety.sto_time = 60.0 s: at or after the run's end at "),
        (
            {"quick_stop_time": 2.5},
            {"duration": 2.0},
            "safety.quick_stop_time = 2.5 s: at or after the run's end at 2 s",
        ),
        (
            {"quick_stop_time": 2.0},
            {"duration": 2.0},
            "safety.quick_stop_time = 2.0 s: at or after the run's end at 2 s",
        ),
        (
            {"elbow": {"following_error": 0.01, "following_error_time": 3.0}},
            {"duration": 2.0},
            "safety.elbow.following_error_time = 3.0 s: at least the whole run (2 s)",
        ),
        ({"z": {"brake": True, "brake_delay": 5.0}}, {"duration": 2.0}, "safety.z.brake_delay = 5.0 s: at least"),
        # beyond the drive: the paper robot's no-load speeds V_bus/K_e are 106.667 rad/s (shoulder), 3.2 m/s (z)
        (
            {"shoulder": {"velocity_limit": 107.0}},
            {"conditions": {"runaway_factor": 30.0}},
            "safety.shoulder.velocity_limit = 107.0 rad/s: above the drive's no-load speed V_bus/K_e = 106.667 rad/s",
        ),
        ({"z": {"velocity_limit": 3.3}}, {}, "safety.z.velocity_limit = 3.3 m/s: above the drive's no-load speed"),
        # beyond the runaway speed (20 × the joint's velocity limit by default): the run diverges first
        (
            {"elbow": {"velocity_limit": 160.0}},
            {},
            "safety.elbow.velocity_limit = 160.0 rad/s: at or above the runaway speed 160 rad/s",
        ),
        (
            {"elbow": {"velocity_limit": 20.0}},
            {"conditions": {"runaway_factor": 2.0}},
            "(conditions.runaway_factor 2 × limits.elbow.velocity 8 rad/s)",
        ),
    ],
)
def test_safety_values_that_could_never_act_in_the_run_are_refused(safety, extra, text):
    from helpers import assert_clean_message

    with pytest.raises(ParameterError) as err:
        scenario_from_dict({**BASE, **extra, "safety": safety})
    assert text in str(err.value), str(err.value)
    assert_clean_message(str(err.value), units=True)


def test_safety_values_just_inside_the_run_and_the_drive_are_accepted():
    sc = scenario_from_dict(
        {
            **BASE,
            "duration": 2.0,
            "safety": {
                "quick_stop_time": 1.999,
                "sto_time": 1.5,
                "z": {
                    "velocity_limit": 3.2,
                    "brake": True,
                    "brake_delay": 1.9,
                    "following_error": 0.01,
                    "following_error_time": 1.9,
                },
            },
        }  # fmt: skip
    )
    assert sc.safety.z.velocity_limit == 3.2  # exactly the no-load speed: reachable only in the limit, accepted
    with pytest.raises(ParameterError, match=r"safety\.sto_time = 3\.0 s"):  # the Python API is held alike
        Scenario(robot=R, trajectory=_shoulder_move(), duration=2.0, safety=Safety(sto_time=3.0))
