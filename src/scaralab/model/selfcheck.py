"""Dynamics self-check: closed form vs recursive Newton–Euler vs symbolic Lagrange on seeded random states."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import coriolis_matrix, inverse_dynamics, mass_matrix
from .lagrange import LagrangeModel, derive, evaluate
from .newton_euler import rnea
from .records import Robot

__all__ = ["SelfCheck", "dynamics_self_check", "random_states"]


@dataclass(frozen=True)
class SelfCheck:
    """Largest relative disagreements found (each relative to the largest magnitude of the compared quantity)."""

    n_states: int
    seed: int
    tau_closed_vs_rnea: float
    tau_closed_vs_lagrange: float
    mass_closed_vs_lagrange: float
    coriolis_closed_vs_lagrange: float
    tolerance: float

    @property
    def passed(self) -> bool:
        return (
            max(
                self.tau_closed_vs_rnea,
                self.tau_closed_vs_lagrange,
                self.mass_closed_vs_lagrange,
                self.coriolis_closed_vs_lagrange,
            )
            <= self.tolerance
        )


def random_states(rng: np.random.Generator, n: int, robot: Robot):
    """``n`` random (q, q̇, q̈) within ±the joint limits (positions) and ±2× velocity/acceleration limits."""
    lims = robot.limits.as_tuple()
    lo = np.array([lim.position[0] for lim in lims])
    hi = np.array([lim.position[1] for lim in lims])
    v = np.array([lim.velocity for lim in lims])
    a = np.array([lim.acceleration for lim in lims])
    q = rng.uniform(lo, hi, size=(n, 4))
    qd = rng.uniform(-2 * v, 2 * v, size=(n, 4))
    qdd = rng.uniform(-2 * a, 2 * a, size=(n, 4))
    return q, qd, qdd


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(a - b)) / scale)


def dynamics_self_check(
    robot: Robot, *, n_states: int = 200, seed: int = 0, tolerance: float = 1e-12, model: LagrangeModel | None = None
) -> SelfCheck:
    """Compare the three derivations on ``n_states`` seeded random states of ``robot``."""
    rng = np.random.default_rng(seed)
    q, qd, qdd = random_states(rng, n_states, robot)
    model = model or derive()
    m_l, c_l, _, tau_l = evaluate(model, robot, q, qd, qdd)
    tau_c = inverse_dynamics(robot, q, qd, qdd)
    return SelfCheck(
        n_states=n_states,
        seed=seed,
        tau_closed_vs_rnea=_rel(tau_c, rnea(robot, q, qd, qdd)),
        tau_closed_vs_lagrange=_rel(tau_c, tau_l),
        mass_closed_vs_lagrange=_rel(mass_matrix(robot, q), m_l),
        coriolis_closed_vs_lagrange=_rel(coriolis_matrix(robot, q, qd), c_l),
        tolerance=tolerance,
    )
