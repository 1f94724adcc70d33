"""The robot model: parameter records, presets, kinematics and dynamics."""

from .dynamics import (bias_forces, coriolis_matrix, forward_dynamics, gravity, inverse_dynamics, kinetic_energy,
                       mass_matrix, potential_energy, total_energy)
from .kinematics import (Elbow, WorkspaceAnnulus, forward_kinematics, inverse_kinematics, jacobian, jacobian_dot,
                         joint_positions, singularity_measure, tool_reach, workspace_annulus, wrap_angle)
from .newton_euler import rnea
from .presets import PAPER_ROBOT_ASSUMPTIONS, PAPER_ROBOT_SOURCES, paper_robot
from .records import (JOINT_NAMES, Drive, Drives, Encoder, Friction, JointLimit, Limits, Link, Links, Motor, Payload,
                      Robot, ZAxis, replace)

__all__ = [
    "bias_forces", "coriolis_matrix", "forward_dynamics", "gravity", "inverse_dynamics", "kinetic_energy",
    "mass_matrix", "potential_energy", "total_energy",
    "Elbow", "WorkspaceAnnulus", "forward_kinematics", "inverse_kinematics", "jacobian", "jacobian_dot",
    "joint_positions", "singularity_measure", "tool_reach", "workspace_annulus", "wrap_angle",
    "rnea", "PAPER_ROBOT_ASSUMPTIONS", "PAPER_ROBOT_SOURCES", "paper_robot",
    "JOINT_NAMES", "Drive", "Drives", "Encoder", "Friction", "Motor", "JointLimit", "Limits", "Link", "Links", "Payload", "Robot", "ZAxis", "replace",
]
