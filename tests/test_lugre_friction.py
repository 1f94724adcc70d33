"""LuGre friction: the record, the engine's exponential RK4 of the bristle states, and the model's behaviour.

The plant is driven here tick by tick through ``engine.plant_substeps`` (the compiled plant every loop variant
calls), with the inputs a test chooses; the Z axis (a constant mass, gravity held by the input) is the clean
single-axis case, the rotary axes are checked by linearisation and in free motion of the whole arm.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import scaralab
from scaralab.errors import ParameterError
from scaralab.model import Friction, FrictionModel, with_lugre_friction
from scaralab.model.dynamics import gravity, kinetic_energy, mass_matrix
from scaralab.model.records import JOINT_NAMES, Robot
from scaralab.sim import engine

H = 1.0 / 16000.0  # the default base tick: 4 kHz servo, current loop ratio 4
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "robots"


def _lugre_robot(**z_changes) -> Robot:
    """The paper robot with LuGre friction (with_lugre_friction), the Z friction's fields changed by ``z_changes``."""
    data = with_lugre_friction(scaralab.paper_robot()).to_dict()
    data["drives"]["z"]["friction"].update(z_changes)
    return Robot.from_dict(data)


def _arrays(robot):
    pt, pl, plant, model = engine.plant_arrays(robot, friction=True, ideal_sensors=True, ideal_current=True)
    return pt, pl, plant, model


def _run(robot, currents, substeps=1, x0=None, h=H):
    """The plant from x0 (default: at rest at q = 0, unloaded bristles) under the current commands ``currents``
    (n, 4) held one tick each (ideal current loop): the states (n, 16) at the ends of the ticks."""
    pt, pl, _, model = _arrays(robot)
    x = tuple(float(v) for v in (np.zeros(16) if x0 is None else x0))
    out = np.empty((currents.shape[0], 16))
    zero8 = (0.0,) * 8
    for k, c in enumerate(currents):
        x = engine.plant_substeps(model, pt, pl, x, (float(c[0]), float(c[1]), float(c[2]), float(c[3])) + zero8,
                                  h / substeps, substeps)  # fmt: skip
        out[k] = x
    return out


def _z_holding_current(robot) -> float:
    return float(gravity(robot, np.zeros(4))[3] / robot.drives.z.motor.torque_constant)


# ------------------------------------------------------------------------------------------------ the record


def test_lugre_record_needs_its_parameters_and_stays_dissipative():
    with pytest.raises(ParameterError, match="bristle_stiffness"):
        Friction(coulomb=0.3, model="lugre", bristle_damping=1.0)
    with pytest.raises(ParameterError, match="bristle_damping"):
        Friction(coulomb=0.3, model="lugre", bristle_stiffness=1e4)
    with pytest.raises(ParameterError, match="Coulomb level > 0"):
        Friction(stribeck=0.3, model="lugre", bristle_stiffness=1e4, bristle_damping=1.0)
    limit = 4.0 * 0.3 * math.sqrt(2.0 * math.e) / 0.01
    Friction(coulomb=0.3, model="lugre", bristle_stiffness=1e4, bristle_damping=limit * 0.999)
    with pytest.raises(ParameterError, match=r"bristle_damping = .* exceeds 4·coulomb·√\(2e\)/stribeck_velocity"):
        Friction(coulomb=0.3, model="lugre", bristle_stiffness=1e4, bristle_damping=limit * 1.001)
    with pytest.raises(ParameterError, match="model = 'dahl': must be 'smoothed' or 'lugre'"):
        Friction(model="dahl")
    assert Friction().model is FrictionModel.SMOOTHED  # the default is unchanged


def test_rest_linearisation_of_each_model():
    f = Friction(coulomb=0.3, stribeck=0.1, smoothing_velocity=1e-3)
    assert f.rest_linearisation() == (0.0, pytest.approx(400.0))
    g = Friction(coulomb=0.3, stribeck=0.1, model="lugre", bristle_stiffness=2e4, bristle_damping=16.0)
    assert g.rest_linearisation() == (2e4, 16.0)


def test_with_lugre_friction_follows_its_documented_rule():
    base = scaralab.paper_robot(friction="smoothed")
    r = with_lugre_friction(base)
    m = np.diag(mass_matrix(base, np.zeros(4)))
    for j, name in enumerate(JOINT_NAMES):
        f0, f = getattr(base.drives, name).friction, getattr(r.drives, name).friction
        delta = 5e-6 if name == "z" else 20e-6
        assert f.model is FrictionModel.LUGRE
        assert f.bristle_stiffness == pytest.approx((f0.coulomb + f0.stribeck) / delta, rel=1e-12)
        assert f.bristle_damping == pytest.approx(2 * 0.05 * math.sqrt(f.bristle_stiffness * m[j]), rel=1e-12)
        assert (f.viscous, f.coulomb, f.stribeck, f.stribeck_velocity) == (
            f0.viscous, f0.coulomb, f0.stribeck, f0.stribeck_velocity)  # fmt: skip
    # the damping at rest it documents (docs/simulation.md): a few to tens of N·m·s/rad, against 70–400 smoothed
    lugre = [d.friction.rest_linearisation()[1] for d in r.drives.as_tuple()]
    smooth = [d.friction.rest_linearisation()[1] for d in base.drives.as_tuple()]
    assert np.all(np.array(lugre) < np.array(smooth) / 15)


def test_lugre_robot_file_round_trip(tmp_path):
    r = with_lugre_friction(scaralab.paper_robot())
    for suffix in (".toml", ".yaml"):
        path = scaralab.save_robot(r, tmp_path / f"lugre{suffix}")
        text = path.read_text()
        assert "lugre" in text and "bristle_stiffness" in text
        assert scaralab.load_robot(path) == r
    assert scaralab.load_robot(EXAMPLES / "paper_lugre.toml") == Robot.from_dict(
        {**r.to_dict(), "name": "paper-table3-lugre"}
    )


# ------------------------------------------------------------------------------------------------ the scheme


def test_phi_functions_match_extended_precision():
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 40
    worst = 0.0
    for x in -np.concatenate([[0.0], np.logspace(-12, 3, 300)]):
        got = engine._phi123(float(x))
        xx = mpmath.mpf(float(x))
        if xx == 0:
            ref = (mpmath.mpf(1), mpmath.mpf(1) / 2, mpmath.mpf(1) / 6)
        else:
            e = mpmath.expm1(xx)
            ref = (e / xx, (e - xx) / xx**2, (e - xx - xx**2 / 2) / xx**3)
        worst = max(worst, max(float(abs((g - r) / r)) for g, r in zip(got, ref)))
    assert worst < 1e-14


def _stick_slip_currents(robot, n, scale=1.0):
    """Torques that slide, reverse and stick: shoulder 2 N·m at 7 Hz, elbow 0.15 N·m at 3 Hz, wrist 0.1 N·m at 11 Hz
    (× ``scale``), Z its holding force ± 12 N at 5 Hz; as currents."""
    t = np.arange(n) * H
    kt = np.array([d.motor.torque_constant for d in robot.drives.as_tuple()])
    tau = np.stack([2.0 * np.sin(2 * np.pi * 7 * t), 0.15 * np.sin(2 * np.pi * 3 * t), 0.1 * np.sin(2 * np.pi * 11 * t),
                    12.0 * np.sin(2 * np.pi * 5 * t)], axis=1)  # fmt: skip
    tau[:, :3] *= scale
    tau[:, 3] += gravity(robot, np.zeros(4))[3]
    return tau / kt


@pytest.mark.parametrize("scale", [1.0, 20.0], ids=["stick-slip", "fast-sliding"])
def test_bristle_integration_converges_with_the_substep(scale):
    """Against 64 substeps a tick: at the default one substep every position is within a fifth of an encoder count
    (1.57 µrad) through stick, slip and reversals at up to 10 rad/s (bristle rates a·h up to ~40), and more substeps
    do not do worse. (An explicit RK4 of the bristles is unstable above a·h = 2.8; an integrating-factor RK4 was
    stable but 0.25 rad off in fast sliding: docs/simulation.md.)"""
    robot = with_lugre_friction(scaralab.paper_robot())
    cur = _stick_slip_currents(robot, 1600, scale)  # 0.1 s
    ref = _run(robot, cur, 64)
    errs = [np.max(np.abs(_run(robot, cur, s)[:, :4] - ref[:, :4])) for s in (1, 2, 4)]
    assert errs[0] < 0.2 * 2 * math.pi / 4e6
    assert errs[2] <= errs[0]
    zmax = [(d.friction.coulomb + d.friction.stribeck) / d.friction.bristle_stiffness for d in robot.drives.as_tuple()]
    assert np.all(np.max(np.abs(ref[:, 12:]), axis=0) < np.array(zmax) * 1.0001)  # |z| ≤ g/σ0: the bristles slip


# ------------------------------------------------------------------------------------------------ behaviour


@pytest.mark.parametrize("v_star", [0.004, 0.01, 0.03])
@pytest.mark.parametrize("model", ["lugre", "smoothed"])
def test_steady_sliding_friction_is_the_stribeck_curve(model, v_star):
    """The Z axis pushed by a constant force slides at the speed where the force meets the friction curve
    F_v·v + (F_c + F_s·exp(−(v/v_s)²)) (× tanh(v/v_smooth) for the smoothed model): the terminal speed of the
    simulation equals that root. (A large viscous term makes the terminal speed unique and quickly reached.)"""
    smoothed = scaralab.paper_robot(friction="smoothed")
    base = with_lugre_friction(smoothed) if model == "lugre" else smoothed
    data = base.to_dict()
    data["drives"]["z"]["friction"]["viscous"] = 2000.0  # > the Stribeck slope (≤ 430 N·s/m): a unique root
    robot = Robot.from_dict(data)
    f = robot.drives.z.friction
    curve = f.coulomb + f.stribeck * math.exp(-((v_star / f.stribeck_velocity) ** 2))
    if model == "smoothed":
        curve *= math.tanh(v_star / f.smoothing_velocity)
    force = f.viscous * v_star + curve
    n = 8000  # 0.5 s: over 30 time constants m/(F_v + dg/dv)
    cur = np.zeros((n, 4))
    cur[:, 3] = _z_holding_current(robot) + force / robot.drives.z.motor.torque_constant
    x = _run(robot, cur)
    assert x[-1, 7] == pytest.approx(v_star, rel=1e-5)
    if model == "lugre":  # the bristle force carries the curve: σ0·z = g(v) in steady sliding
        assert f.bristle_stiffness * x[-1, 15] == pytest.approx(
            f.coulomb + f.stribeck * math.exp(-((x[-1, 7] / f.stribeck_velocity) ** 2)), rel=1e-6
        )


def test_presliding_is_a_spring_of_stiffness_sigma0_with_hysteresis():
    """Z axis, its holding force ± A (A = 10 % of the breakaway force) at 2 Hz: it never slides (|z| ≪ g/σ0), the
    force–displacement loop's secant stiffness is σ0 within the LuGre hysteresis (± A/g), the first loading follows
    LuGre's virgin curve F = g·(1 − exp(−σ0·x/g)) (slope σ0 at x = 0), and the loop encloses positive area (energy
    dissipated every cycle)."""
    robot = _lugre_robot()
    f = robot.drives.z.friction
    breakaway = f.coulomb + f.stribeck
    amp = 0.1 * breakaway
    n = 16000  # 1 s: two cycles
    t = np.arange(1, n + 1) * H
    cur = np.zeros((n, 4))
    cur[:, 3] = _z_holding_current(robot) + amp * np.sin(2 * np.pi * 2.0 * t) / robot.drives.z.motor.torque_constant
    x = _run(robot, cur)
    pos, z, v = x[:, 3], x[:, 15], x[:, 7]
    e = np.exp(-((v / f.stribeck_velocity) ** 2))
    zd = v - f.bristle_stiffness * np.abs(v) * z / (f.coulomb + f.stribeck * e)
    fric = f.bristle_stiffness * z + f.bristle_damping * e * zd + f.viscous * v
    assert np.max(np.abs(z)) < 0.2 * breakaway / f.bristle_stiffness
    last = t > 0.5  # the second cycle
    secant = np.ptp(fric[last]) / np.ptp(pos[last])
    assert secant == pytest.approx(f.bristle_stiffness, rel=amp / breakaway)
    k = int(np.argmax(fric[t < 0.25]))  # the first force peak (t = 125 ms): the end of the virgin loading
    x_virgin = -breakaway / f.bristle_stiffness * math.log(1.0 - fric[k] / breakaway)
    assert pos[k] == pytest.approx(x_virgin, rel=0.02)
    area = np.sum(0.5 * (fric[last][1:] + fric[last][:-1]) * np.diff(pos[last]))  # ∮ F dx over one cycle
    assert area > 0.0


def test_damping_at_rest_is_sigma1_plus_viscous_from_a_free_decay():
    """A free decay of the Z axis inside the pre-sliding regime (initial speed 1e-7 m/s, no force but its
    holding force): a damped oscillation of the mass on the bristle spring, whose measured stiffness m·ω_n² is σ0
    and whose measured damping 2ζω_n·m is σ1 + F_v (the documented damping at rest) within 0.5 %."""
    robot = _lugre_robot()
    f = robot.drives.z.friction
    m = float(mass_matrix(robot, np.zeros(4))[3, 3])
    n = 3200  # 0.2 s: ~11 periods of the 55 Hz bristle mode
    cur = np.zeros((n, 4))
    cur[:, 3] = _z_holding_current(robot)
    x0 = np.zeros(16)
    x0[7] = 1e-7
    x = _run(robot, cur, x0=x0)
    pos = x[:, 3]
    peaks = [k for k in range(1, n - 1) if pos[k] > pos[k - 1] and pos[k] >= pos[k + 1] and pos[k] > 0]
    assert len(peaks) >= 6
    # sub-sample peak times and values (parabola through three samples)
    tp, xp = [], []
    for k in peaks:
        a, b, c = pos[k - 1], pos[k], pos[k + 1]
        d = 0.5 * (a - c) / (a - 2 * b + c)
        tp.append((k + d + 1) * H)
        xp.append(b - 0.25 * (a - c) * d)
    period = np.mean(np.diff(tp))
    delta = np.mean(np.diff(np.log(xp))) * -1.0  # logarithmic decrement
    zeta = delta / math.sqrt(4 * math.pi**2 + delta**2)
    wn = 2 * math.pi / period / math.sqrt(1 - zeta**2)
    assert m * wn**2 == pytest.approx(f.bristle_stiffness, rel=5e-3)
    assert 2 * zeta * wn * m == pytest.approx(f.bristle_damping + f.viscous, rel=5e-3)


def test_linearisation_at_rest_of_every_axis_is_documented():
    """The compiled plant's friction torque linearised at rest (central differences in q̇ and z at q̇ = z = 0):
    LuGre −(σ1 + F_v)·δq̇ − σ0·δz on each axis, the smoothed map −(F_v + (F_c + F_s)/v_smooth)·δq̇ —
    Friction.rest_linearisation plus viscous, what the loop analysis adds as the friction's rest evaluation."""
    for robot in (with_lugre_friction(scaralab.paper_robot()), scaralab.paper_robot(friction="smoothed")):
        pt, pl, plant, model = _arrays(robot)
        u = (0.0,) * 12
        for j, d in enumerate(robot.drives.as_tuple()):
            stiff, damp = d.friction.rest_linearisation()
            eps_v, eps_z = 1e-9, 1e-12

            def tau(dv=0.0, dz=0.0, j=j):
                x = np.zeros(16)
                x[4 + j], x[12 + j] = dv, dz
                xs = tuple(float(v) for v in x)
                if engine.is_lugre_model(model):
                    return engine._lugre_axis(model, pl, j, xs, u, 0.0)[0]
                return -(plant[j, engine.PL_FV] * dv + engine._coulomb_stribeck(pl, j * engine.N_PLANT, dv))

            dtau_dv = (tau(dv=eps_v) - tau(dv=-eps_v)) / (2 * eps_v)
            assert -dtau_dv == pytest.approx(damp + d.friction.viscous, rel=1e-6)
            if engine.is_lugre_model(model):
                dtau_dz = (tau(dz=eps_z) - tau(dz=-eps_z)) / (2 * eps_z)
                assert -dtau_dz == pytest.approx(stiff, rel=1e-9)


def test_energy_is_dissipated_never_created():
    """The whole arm coasting from fast joint speeds (no torque; Z held by exactly its weight) through sliding,
    reversals of the coupled joints and sticking: the energy ½q̇ᵀMq̇ + Σ½σ0·z² never rises from one tick to the
    next (beyond rounding), and ends far below where it started. And the dissipation rate F·v − σ0·z·ż of one LuGre
    element is ≥ 0 on seeded random states (speeds up to 100·v_s, deflections up to 1.5·g/σ0)."""
    robot = with_lugre_friction(scaralab.paper_robot())
    n = 8000  # 0.5 s
    cur = np.zeros((n, 4))
    cur[:, 3] = _z_holding_current(robot)
    s0 = np.array([d.friction.bristle_stiffness for d in robot.drives.as_tuple()])
    for speeds, left in (((1.5, -2.0, 3.0, 0.05), 0.9), ((0.05, -0.08, 0.1, 0.002), 0.01)):  # sliding; to a stop
        x0 = np.zeros(16)
        x0[4:8] = speeds
        x = _run(robot, cur, x0=x0)
        energy = kinetic_energy(robot, x[:, :4], x[:, 4:8]) + 0.5 * np.sum(s0 * x[:, 12:] ** 2, axis=1)
        e0 = float(kinetic_energy(robot, x0[:4], x0[4:8]))
        assert np.max(np.diff(np.concatenate([[e0], energy]))) <= 1e-12 * e0
        assert energy[-1] < left * e0

    rng = np.random.default_rng(20)
    for d in robot.drives.as_tuple():
        f = d.friction
        v = rng.uniform(-100, 100, 20000) * f.stribeck_velocity
        g = f.coulomb + f.stribeck * np.exp(-((v / f.stribeck_velocity) ** 2))
        z = rng.uniform(-1.5, 1.5, v.size) * (f.coulomb + f.stribeck) / f.bristle_stiffness
        zd = v - f.bristle_stiffness * np.abs(v) * z / g
        force = f.bristle_stiffness * z + f.bristle_damping * np.exp(-((v / f.stribeck_velocity) ** 2)) * zd
        force += f.viscous * v
        assert np.min(force * v - f.bristle_stiffness * z * zd) >= -1e-12 * np.max(np.abs(force * v))


def test_lugre_with_safety_functions_sto_coasts_to_rest_on_the_bristles_and_matches_the_reference_engine():
    # STO during a slow shoulder move, simulated windings: the power stages open and the LuGre friction alone stops
    # the arm; once stopped it sticks (it stays within the pre-sliding deflection δ = 20 µrad of where it stopped,
    # no creep), a braked Z catches after its delay; the compiled safety variant equals the interpreted loop to the bit
    from scaralab.control.servo import ServoConfig
    from scaralab.model.friction import PRESLIDING_DISPLACEMENT
    from scaralab.sim import AxisSafety, Conditions, Engine, Safety, Scenario
    from scaralab.trajectory import joint_move

    robot = scaralab.paper_robot()
    assert all(d.friction.model is FrictionModel.LUGRE for d in robot.drives.as_tuple())  # the default robot's
    move = joint_move(robot, [0.0, 0.5, 0.0, 0.1], [0.01, 0.5, 0.0, 0.1])
    t_sto = 0.5 * move.duration
    safety = Safety(sto_time=t_sto, z=AxisSafety(brake=True, brake_torque=400.0, brake_delay=0.005))
    cond = Conditions(ideal_sensors=True, ideal_velocity=True, delay_samples=0)
    sc = Scenario(robot, move, servo=ServoConfig(), conditions=cond, duration=1.5, safety=safety)
    fast = scaralab.simulate(sc)
    n = int(np.ceil(t_sto / ServoConfig().servo_period - 1e-9))
    assert fast.qd[n, 0] > 0.2 and np.all(fast.current[n + 1 :] == 0.0)  # moving at the STO, no current after it
    slow_enough = np.flatnonzero(np.abs(fast.qd[n:, 0]) < 1e-3)
    assert slow_enough.size and fast.t[n + slow_enough[0]] < 1.2  # Coulomb friction stops it in finite time …
    stop = n + slow_enough[0]
    assert np.max(np.abs(fast.q[stop:, :3] - fast.q[stop, :3])) < 2.0 * PRESLIDING_DISPLACEMENT[0]  # … and it sticks
    assert {"sto", "brake_engaged", "brake_holding"} <= {e.kind for e in fast.events}
    short = dataclasses.replace(sc, duration=0.08)
    slow = scaralab.simulate(short, engine_kind=Engine.REFERENCE)
    fast = scaralab.simulate(short)
    for name in ("q", "qd", "current_cmd", "current", "drive_state"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)


def test_outside_engine_plant_with_lugre_equals_the_engine_bit_for_bit():
    from scaralab.sim import EnginePlant, Scenario, simulate_with_plant
    from scaralab.sim.conditions import Conditions
    from scaralab.trajectory import TimeLaw, joint_move

    robot = with_lugre_friction(scaralab.paper_robot())
    move = joint_move(robot, [0, 0, 0, 0.1], [0.05, -0.03, 0.02, 0.1001], law=TimeLaw.QUINTIC, duration=0.05)
    cond = Conditions(ideal_sensors=False, ideal_velocity=False, friction=True, delay_samples=1)
    sc = Scenario(robot, move, conditions=cond, duration=0.06)
    ours = scaralab.simulate(sc)
    outside = simulate_with_plant(sc, EnginePlant(sc))
    assert np.max(np.abs(ours.qd)) > 0.1  # it slid
    for name in ("q", "qd", "current_cmd", "current", "voltage"):
        np.testing.assert_array_equal(getattr(outside, name), getattr(ours, name), err_msg=name)


def test_rescaled_bristles_follow_the_rule_for_a_new_breakaway_level():
    """rescaled_bristles (the identified robot's LuGre axes) equals with_lugre_friction's rule applied afresh to the
    new sliding level: the same pre-sliding displacement and bristle damping ratio."""
    from scaralab.model.friction import rescaled_bristles

    lugre = scaralab.paper_robot()
    data = scaralab.paper_robot(friction="smoothed").to_dict()
    data["drives"]["elbow"]["friction"].update(coulomb=0.13, stribeck=0.0)
    fresh = with_lugre_friction(Robot.from_dict(data)).drives.elbow.friction
    got = rescaled_bristles(lugre.drives.elbow.friction, 0.13)
    assert got["bristle_stiffness"] == pytest.approx(fresh.bristle_stiffness, rel=1e-12)
    assert got["bristle_damping"] == pytest.approx(fresh.bristle_damping, rel=1e-12)
    assert rescaled_bristles(lugre.drives.elbow.friction, 0.0)["model"] == "smoothed"
