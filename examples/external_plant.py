"""Drive a scaralab servo controller against a plant of your own, one tick at a time.

Here the "other plant" is a plain NumPy RK4 integration of scaralab's forward dynamics with an ideal current loop;
in practice it could be MuJoCo or a hardware-in-the-loop rig. Only the ServoController interface is used:
``command, state = controller.step(state, tick, measurement, reference)``.

    python examples/external_plant.py [duration_s]
"""

from __future__ import annotations

import sys

import numpy as np

import scaralab
from scaralab.control import Measurement, Reference, ServoConfig, ServoController
from scaralab.trajectory import TimeLaw, joint_move


def run(duration: float = 0.5) -> np.ndarray:
    """Track a shoulder/elbow move for ``duration`` seconds; returns the peak tracking error per axis."""
    robot = scaralab.paper_robot()
    config = ServoConfig(law="computed_torque", ideal_current_loop=True, current_loop_ratio=1)
    controller = ServoController(config, nominal=robot)
    traj = joint_move(robot, [0.0, 0.5, -0.5, 0.1], [0.6, 1.2, -0.2, 0.1], law=TimeLaw.QUINTIC, duration=0.4)
    quantum = np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(robot.drives.as_tuple())])
    kt = np.array([d.motor.torque_constant for d in robot.drives.as_tuple()])
    dt = config.base_period
    q, qd = traj.start.copy(), np.zeros(4)
    state = controller.initial_state()
    peak = np.zeros(4)

    def f(q, qd, tau):
        return qd, scaralab.forward_dynamics(robot, q, qd, tau)

    for tick in range(int(round(duration / dt))):
        ref = traj.sample(tick * dt)
        peak = np.maximum(peak, np.abs(ref.q - q))  # tracking error at the sample instant
        meas = Measurement(q=np.floor(q / quantum) * quantum, current=np.zeros(4))  # 4·10⁶-count encoders
        cmd, state = controller.step(state, tick, meas, Reference(ref.q, ref.qd, ref.qdd))
        tau = kt * cmd.current  # ideal current loop
        k1 = f(q, qd, tau)
        k2 = f(q + 0.5 * dt * k1[0], qd + 0.5 * dt * k1[1], tau)
        k3 = f(q + 0.5 * dt * k2[0], qd + 0.5 * dt * k2[1], tau)
        k4 = f(q + dt * k3[0], qd + dt * k3[1], tau)
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return peak


if __name__ == "__main__":
    peak = run(float(sys.argv[1]) if len(sys.argv) > 1 else 0.5)
    print("peak tracking error [mrad, mrad, mrad, µm]:", np.round(peak * [1e3, 1e3, 1e3, 1e6], 4))
