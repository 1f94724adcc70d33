import numpy as np

import scaralab


def test_import_and_paper_robot_dynamics_agree():
    robot = scaralab.paper_robot()
    q = np.array([0.3, 1.2, -0.7, 0.1])
    qd = np.array([0.5, -1.0, 2.0, 0.3])
    qdd = np.array([1.0, 2.0, -3.0, 0.5])
    tau = scaralab.inverse_dynamics(robot, q, qd, qdd)
    np.testing.assert_allclose(tau, scaralab.rnea(robot, q, qd, qdd), rtol=1e-12, atol=1e-12)
