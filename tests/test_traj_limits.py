"""Limit checking (joint, torque, wafer slip) and stretching in time."""

import numpy as np
import pytest

from scaralab import inverse_dynamics, paper_robot
from scaralab.trajectory import (
    SpeedSet,
    TimeLaw,
    WaferGrip,
    blade_acceleration,
    check_limits,
    folded_radius,
    joint_move,
    radial_move,
    stretch_to_limits,
    time_scaled,
)

ROBOT = paper_robot()
WAFER = WaferGrip(diameter=0.300, friction=0.25)


def test_slip_limit_formula_and_vacuum():
    g = ROBOT.gravity
    assert WAFER.payload_mass == pytest.approx(0.128)
    assert WAFER.max_acceleration(g) == pytest.approx(0.25 * g)
    vac = WaferGrip(diameter=0.300, friction=0.25, vacuum_pressure=50e3, pad_area=3e-4)
    assert vac.max_acceleration(g) == pytest.approx(0.25 * (g + 50e3 * 3e-4 / 0.128))


def test_fast_loaded_radial_move_violates_slip_and_stretch_honours_it():
    fast = SpeedSet.from_robot(ROBOT, linear_velocity=1.0, linear_acceleration=6.0)
    m = radial_move(ROBOT, 0.0, folded_radius(ROBOT), 0.68, z=0.1, speed=fast, carrying=True, label="retract")
    rep = check_limits(ROBOT, m, wafer=WAFER)
    slips = [v for v in rep.violations if v.quantity == "slip"]
    assert slips and slips[0].segment == "retract" and slips[0].axis == "blade"
    assert slips[0].limit == pytest.approx(WAFER.max_acceleration(ROBOT.gravity))
    assert slips[0].value > slips[0].limit and 0 <= slips[0].time <= m.duration
    fitted, rep2 = stretch_to_limits(ROBOT, m, wafer=WAFER)
    assert rep2.ok and fitted.duration > m.duration
    # independent check on the 250 µs controller grid: the 300 mm wafer's blade acceleration stays within μg
    s = fitted.sample_grid(250e-6)
    a = np.hypot(*blade_acceleration(ROBOT, s.q, s.qd, s.qdd).T)
    assert a.max() <= WAFER.max_acceleration(ROBOT.gravity) * (1 + 1e-6)
    assert a.max() >= 0.95 * WAFER.max_acceleration(ROBOT.gravity)  # not stretched needlessly


def test_slip_not_checked_on_empty_segments():
    fast = SpeedSet.from_robot(ROBOT, linear_acceleration=6.0)
    m = radial_move(ROBOT, 0.0, folded_radius(ROBOT), 0.68, z=0.1, speed=fast, carrying=False)
    assert not [v for v in check_limits(ROBOT, m, wafer=WAFER).violations if v.quantity == "slip"]


def test_joint_limit_violation_reports_segment_time_axis_value_limit():
    q0, q1 = np.array([0.0, 0.0, 0.0, 0.1]), np.array([2.0, 1.0, 0.0, 0.1])
    tr = joint_move(ROBOT, q0, q1, law=TimeLaw.QUINTIC, duration=0.3, label="too fast")
    rep = check_limits(ROBOT, tr)
    v = [x for x in rep.violations if x.quantity == "velocity" and x.axis == "shoulder"][0]
    assert v.segment == "too fast" and v.limit == 6.0
    assert v.value == pytest.approx(1.875 * 2.0 / 0.3, rel=1e-3) and v.time == pytest.approx(0.15, abs=2e-3)
    assert "shoulder velocity" in str(v)
    fitted, rep2 = stretch_to_limits(ROBOT, tr)
    assert rep2.ok
    e = fitted.extrema()
    assert np.all(e.qd_max <= [lim.velocity for lim in ROBOT.limits.as_tuple()])


def test_time_scaling_scales_derivatives():
    tr = joint_move(ROBOT, [0, 0, 0, 0.1], [1, -1, 0.5, 0.2])
    k = 1.7
    sl = time_scaled(tr, k)
    t = np.linspace(0, tr.duration, 50)
    a, b = tr.sample(t), sl.sample(k * t)
    assert sl.duration == pytest.approx(k * tr.duration)
    assert np.allclose(b.q, a.q) and np.allclose(b.qd, a.qd / k) and np.allclose(b.qdd, a.qdd / k**2)


def test_torque_utilisation_matches_inverse_dynamics():
    tr = joint_move(ROBOT, [0, 0, 0, 0.1], [1.5, -1, 0.5, 0.2], law=TimeLaw.RUCKIG)
    rep = check_limits(ROBOT, tr, dt=1e-4)
    s = tr.sample(np.linspace(0, tr.duration, 20001))
    tau = inverse_dynamics(ROBOT, s.q, s.qd, s.qdd)
    eff = np.array([lim.effort for lim in ROBOT.limits.as_tuple()])
    assert np.allclose(rep.utilisation["torque"], np.abs(tau).max(0) / eff, rtol=1e-3)


def test_position_utilisation_is_the_distance_from_the_range_centre_over_its_half_width():
    # z's range [0, 0.35] m is off-centre (rotary ranges here are symmetric): a move to 0.05 m from 0.3 m uses
    # |0.05 − 0.175| / 0.175 = 0.714 of it; the rotary axes |q − centre| / half-width at their farthest point
    tr = joint_move(ROBOT, [0.5, -1.0, 0.3, 0.3], [-1.2, 0.4, 2.0, 0.05], law=TimeLaw.QUINTIC)
    rep = check_limits(ROBOT, tr, dt=1e-4)
    lo = np.array([lim.position[0] for lim in ROBOT.limits.as_tuple()])
    hi = np.array([lim.position[1] for lim in ROBOT.limits.as_tuple()])
    ends = np.array([[0.5, -1.0, 0.3, 0.3], [-1.2, 0.4, 2.0, 0.05]])  # a quintic stays between its ends
    expected = (np.abs(ends - 0.5 * (lo + hi)) / (0.5 * (hi - lo))).max(0)
    np.testing.assert_allclose(rep.utilisation["position"], expected, rtol=1e-12)
    assert rep.utilisation["position"][3] == pytest.approx(0.125 / 0.175, rel=1e-12)


def test_position_violation_is_reported_not_stretched():
    # a radial move planned on the paper robot, checked against a copy with a tighter elbow range
    from scaralab import replace

    lim = ROBOT.limits
    tight = replace(
        ROBOT, limits=replace(lim, elbow=replace(lim.elbow, position=(-2.0, 2.0)).model_dump()).model_dump()
    )
    m = radial_move(ROBOT, 0.0, folded_radius(ROBOT), 0.6, z=0.1)
    rep = check_limits(tight, m)
    assert any(v.quantity == "position" and v.axis == "elbow" for v in rep.violations)
    _, rep2 = stretch_to_limits(tight, m)
    assert any(v.quantity == "position" for v in rep2.violations)


def test_lowering_while_carrying_lowers_the_slip_limit():
    # the same horizontal move, once level and once while the blade drops: the drop's downward acceleration
    # unloads the pads, so only the dropping move slips (a_xy > μ (g + a_z))
    q0 = np.array([0.0, 1.2, -0.6, 0.20])
    level = joint_move(ROBOT, q0, q0 + [0.5, 0.0, 0.0, 0.0], law=TimeLaw.QUINTIC, duration=0.6, carrying=True)
    drop = joint_move(ROBOT, q0, q0 + [0.5, 0.0, 0.0, -0.1], law=TimeLaw.QUINTIC, duration=0.6, carrying=True)
    s = level.sample_grid(1e-3)
    peak = np.hypot(*blade_acceleration(ROBOT, s.q, s.qd, s.qdd).T).max()
    grip = WaferGrip(friction=1.05 * peak / ROBOT.gravity)  # level move just inside the limit
    assert check_limits(ROBOT, level, wafer=grip).ok
    rep = check_limits(ROBOT, drop, wafer=grip)
    slips = [v for v in rep.violations if v.quantity == "slip"]
    assert slips and slips[0].limit < grip.max_acceleration(ROBOT.gravity)
    assert grip.max_acceleration(ROBOT.gravity, -ROBOT.gravity) == pytest.approx(0.0)  # free fall: no grip
