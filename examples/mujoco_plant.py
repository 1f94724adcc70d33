"""A scaralab scenario's controller driving the robot simulated in MuJoCo.

The robot is exported to MJCF (``scaralab.to_mjcf``: the same rigid bodies as scaralab's model, an RK4 integrator
whose step is the scenario's base tick), and :func:`scaralab.sim.outside.simulate_with_plant` runs the servo
against it exactly as scaralab's own engine runs it against scaralab's plant: sampling, encoder quantisation,
computation delay, settled start, recording, divergence check. The result is an ordinary ``SimulationResult``.

The plant here is the rigid bodies only, with an ideal current loop (the torque is the true K_t times the current
command); the scenario turns scaralab's friction off, as MuJoCo's model has none. With one RK4 step per tick and
ideal sensors the two simulations agree to about 1e-15 rad (``tests/test_outside_plant.py`` requires 1e-9). With
the encoders quantising, a sample whose position lies within rounding of a count boundary can read one count
(2π/4·10⁶ rad) apart in the two, and the runs then differ by up to about a count.

    pip install -e ".[crosscheck]"
    python examples/mujoco_plant.py [SCENARIO.toml]
"""

from __future__ import annotations

import dataclasses
import sys

import mujoco
import numpy as np

import scaralab
from scaralab.sim.outside import PlantInput, PlantState, simulate_with_plant

#: MuJoCo's joint order (z, shoulder, elbow, wrist) → index in the tree of scaralab's axis j (θS, θE, θW, z)
TREE = [1, 2, 3, 0]


class MujocoPlant:
    """An outside plant (:class:`scaralab.sim.outside.OutsidePlant`): the robot as MuJoCo simulates it."""

    def __init__(self, robot: scaralab.Robot, timestep: float):
        self.model = mujoco.MjModel.from_xml_string(scaralab.to_mjcf(robot, timestep=timestep))
        self.data = mujoco.MjData(self.model)
        self.timestep = timestep

    def _state(self) -> PlantState:
        d = self.data
        return PlantState(q=d.qpos[TREE].copy(), qd=d.qvel[TREE].copy(), current=np.zeros(4))

    def reset(self, state: PlantState) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[TREE] = state.q
        self.data.qvel[TREE] = state.qd

    def step(self, u: PlantInput, dt: float) -> PlantState:
        if not u.ideal_current_loop:
            raise ValueError("this plant has no windings: run the scenario with an ideal current loop")
        if dt != self.timestep:
            raise ValueError(f"tick dt = {dt!r} s differs from the MuJoCo timestep {self.timestep!r} s")
        self.data.ctrl[TREE] = u.torque  # the motors (clamped to the effort limits, as a drive limits its torque)
        self.data.qfrc_applied[TREE] = u.disturbance
        mujoco.mj_step(self.model, self.data)
        return self._state()


def mujoco_scenario(scenario: scaralab.Scenario) -> scaralab.Scenario:
    """``scenario`` as MuJoCo can run it: an ideal current loop, no friction, one RK4 step per tick."""
    servo = scaralab.replace(scenario.servo, ideal_current_loop=True)
    conditions = scaralab.replace(scenario.conditions, friction=False, substeps=1)
    return dataclasses.replace(scenario, servo=servo, conditions=conditions)


def run(scenario: scaralab.Scenario) -> tuple[scaralab.SimulationResult, scaralab.SimulationResult]:
    """(the run in MuJoCo, scaralab's own run) of ``scenario`` made MuJoCo-ready."""
    scenario = mujoco_scenario(scenario)
    plant = MujocoPlant(scenario.robot, scenario.servo.base_period)
    return simulate_with_plant(scenario, plant), scaralab.simulate(scenario)


if __name__ == "__main__":
    path = sys.argv[1] if len(sys.argv) > 1 else "examples/scenarios/shoulder_180_computed_torque.toml"
    scenario = scaralab.load_scenario(path)
    in_mujoco, own = run(scenario)
    print(f"{path}: {in_mujoco.t.size} servo samples")
    peak = np.abs(in_mujoco.error).max(0) * [1e3, 1e3, 1e3, 1e6]
    print("peak tracking error in MuJoCo [mrad, mrad, mrad, µm]:", np.round(peak, 4))
    print("largest difference from scaralab's own run [rad, m]:", np.abs(in_mujoco.q - own.q).max(0))
    ideal = dataclasses.replace(scenario, conditions=scaralab.replace(scenario.conditions, ideal_sensors=True))
    in_mujoco, own = run(ideal)
    print("the same with ideal sensors (no encoder quantisation):", np.abs(in_mujoco.q - own.q).max(0))
