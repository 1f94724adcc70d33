"""``simulate_with_plant``: a scenario's controller against a plant of the caller's, done exactly as the engine.

The strongest check: scaralab's own plant (the engine's RK4 step), handed in as an outside plant, must give the
engine's result bit for bit — under every plant model (ideal or simulated windings, friction), with computation
delay, model mismatch, disturbances, a settled or a cold start. Any difference in sampling, quantisation, delay,
recording order or initial state shows. Then MuJoCo through ``examples/mujoco_plant.py`` (skipped without the
crosscheck extra) must equal scaralab's own simulation to 1e-9 rad.
"""

from __future__ import annotations

import dataclasses
import runpy
from pathlib import Path

import numpy as np
import pytest

import scaralab
from scaralab.control import ServoConfig
from scaralab.errors import ParameterError
from scaralab.sim import (
    AxisDisturbance,
    Conditions,
    Disturbances,
    Mismatch,
    Safety,
    Scenario,
    SimulationDiverged,
)
from scaralab.sim.outside import EnginePlant, PlantState, simulate_with_plant
from scaralab.trajectory import TimeLaw, joint_move

ROOT = Path(__file__).resolve().parents[1]
ROBOT = scaralab.paper_robot()
SERIES = ("q", "qd", "q_meas", "qd_est", "current_cmd", "torque_cmd", "current", "voltage", "torque_ff", "disturbance")


def _scenario(**kw) -> Scenario:
    traj = joint_move(ROBOT, [0.0, 0.5, -0.5, 0.1], [0.6, 1.2, -0.2, 0.12], law=TimeLaw.QUINTIC, duration=0.08)
    base = {"robot": ROBOT, "trajectory": traj, "duration": 0.1, "seed": 3}
    return Scenario(**{**base, **kw})


CASES = {
    "cascade, simulated windings, friction": {},
    "computed torque, ideal current loop, friction, delay 2": {
        "servo": ServoConfig(law="computed_torque", ideal_current_loop=True),
        "conditions": Conditions(delay_samples=2),
    },
    "decoupled cascade, mismatch, disturbance, cold start, 2 substeps": {
        "servo": ServoConfig(law="decoupled_feedforward"),
        "mismatch": Mismatch(inertia=1.1, torque_constant=1.05, random_spread=0.05),
        "conditions": Conditions(
            settled_start=False,
            substeps=2,
            disturbance=Disturbances(elbow=AxisDisturbance(step=0.3, step_time=0.05, noise_std=0.05)),
        ),
    },
    "ideal sensors and velocity, no friction, delay 1": {
        "conditions": Conditions(ideal_sensors=True, ideal_velocity=True, friction=False, delay_samples=1),
    },
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_engine_plant_as_an_outside_plant_gives_the_engine_result_bit_for_bit(case):
    scenario = _scenario(**CASES[case])
    own = scaralab.simulate(scenario)
    outside = simulate_with_plant(scenario, EnginePlant(scenario))
    for name in SERIES:
        np.testing.assert_array_equal(getattr(outside, name), getattr(own, name), err_msg=f"{case}: {name}")
    assert [(e.kind, e.time, e.axis) for e in outside.events] == [(e.kind, e.time, e.axis) for e in own.events]
    assert outside.metadata["engine"] == "outside"
    assert {k: v for k, v in outside.metadata.items() if k not in ("engine", "wall_time_s")} == {
        k: v for k, v in own.metadata.items() if k not in ("engine", "wall_time_s")
    }


def test_the_plant_gets_the_true_torque_constant_not_the_nominal_one():
    # under a torque-constant mismatch the controller's Command.torque uses its nominal K_t; the plant input's
    # torque is the true K_t times the current
    scenario = _scenario(servo=ServoConfig(ideal_current_loop=True), mismatch=Mismatch(torque_constant=1.2), seed=11)
    seen = []

    class Recorder(EnginePlant):
        def step(self, u, dt):
            seen.append((u.current.copy(), u.torque.copy()))
            return super().step(u, dt)

    res = simulate_with_plant(scenario, Recorder(scenario))
    kt_true = np.array([d.motor.torque_constant for d in ROBOT.drives.as_tuple()])
    current, torque = map(np.array, zip(*seen))
    np.testing.assert_array_equal(torque, kt_true * current)
    ratio = scenario.servo.current_loop_ratio
    nominal_torque = res.torque_cmd  # K̂_t × the current command, per servo sample
    assert np.abs(nominal_torque - torque[::ratio]).max() > 1e-3  # the mismatch is visible


def test_a_plant_that_blows_up_stops_the_run_with_the_partial_result():
    scenario = _scenario()

    class Broken(EnginePlant):
        ticks = 0

        def step(self, u, dt):
            s = super().step(u, dt)
            self.ticks += 1
            if self.ticks == 42:  # in servo period 10 (ticks 40–43 at ratio 4): found at its end, t = 11 periods
                self.x = (np.nan,) * 12
                return PlantState(q=s.q * np.nan, qd=s.qd, current=s.current)
            return s

    with pytest.raises(SimulationDiverged, match="became non-finite") as info:
        simulate_with_plant(scenario, Broken(scenario))
    res = info.value.result
    assert res.t.size == 11 and res.metadata["partial"] is True
    assert res.events[-1].kind == "diverged" and res.events[-1].time == pytest.approx(11 * 2.5e-4)


def test_bad_plants_and_safety_scenarios_are_refused_clearly():
    scenario = _scenario(duration=0.01)

    class NoState(EnginePlant):
        def step(self, u, dt):
            return None

    with pytest.raises(TypeError, match="must return a PlantState"):
        simulate_with_plant(scenario, NoState(scenario))

    class Short(EnginePlant):
        def step(self, u, dt):
            s = super().step(u, dt)
            return PlantState(q=s.q[:3], qd=s.qd, current=s.current)

    with pytest.raises(ValueError, match=r"plant state q at tick 0 has shape \(3,\)"):
        simulate_with_plant(scenario, Short(scenario))
    with pytest.raises(ParameterError, match="scenario.safety"):
        simulate_with_plant(dataclasses.replace(scenario, safety=Safety()), EnginePlant(scenario))


# ---- MuJoCo -----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mujoco_example():
    pytest.importorskip("mujoco", reason='the crosscheck extra is not installed (pip install ".[crosscheck]")')
    return runpy.run_path(str(ROOT / "examples" / "mujoco_plant.py"))


@pytest.mark.parametrize("kind", ["computed_torque", "decoupled_feedforward"])
def test_mujoco_example_equals_scaralab_own_simulation(mujoco_example, kind):
    traj = joint_move(ROBOT, [0.0, 0.0, 0.0, 0.1], [np.pi / 2, 0.8, -0.4, 0.15], law=TimeLaw.QUINTIC, duration=0.3)
    scenario = Scenario(
        robot=ROBOT,
        trajectory=traj,
        servo=ServoConfig(law=kind),
        conditions=Conditions(ideal_sensors=True, delay_samples=1),
        mismatch=Mismatch(inertia=1.05),
        duration=0.4,
    )
    in_mujoco, own = mujoco_example["run"](scenario)
    assert in_mujoco.metadata["conditions"]["friction"] is False and in_mujoco.t.size == own.t.size == 1600
    assert np.abs(in_mujoco.q - own.q).max() < 1e-9
    assert np.abs(in_mujoco.error).max(0)[0] > 1e-6  # it tracked a real move, not a standstill


def test_mujoco_example_with_encoders_differs_by_at_most_a_few_counts(mujoco_example):
    # quantisation turns rounding-level plant differences into whole counts at boundaries: bounded, not zero
    scenario = scaralab.load_scenario(ROOT / "examples" / "scenarios" / "shoulder_180_computed_torque.toml")
    scenario = dataclasses.replace(scenario, duration=0.5)
    in_mujoco, own = mujoco_example["run"](scenario)
    quantum = 2 * np.pi / 4e6
    assert np.abs(in_mujoco.q - own.q)[:, :3].max() < 5 * quantum
