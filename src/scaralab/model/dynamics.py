"""Closed-form rigid-body dynamics, vectorised over leading batch axes.

Every function takes ``robot`` first, then states; q, q̇, q̈ and τ are arrays whose last axis holds 3 (planar block
θS, θE, θW) or 4 (with z) components, leading axes being batch and/or time.  Outputs keep the batch shape and the
component count of the input: M and C are (..., n, n), vectors (..., n).  The numbers come from the compiled kernels
in :mod:`scaralab.model.kernels` (the same code the simulator runs).
"""

from __future__ import annotations

import numpy as np

from . import _batch
from ._arrays import as_vectors, broadcast_vectors, to_rows
from .params import P_G, P_MZ, pack
from .records import Robot

__all__ = [
    "mass_matrix",
    "coriolis_matrix",
    "gravity",
    "bias_forces",
    "inverse_dynamics",
    "forward_dynamics",
    "kinetic_energy",
    "potential_energy",
    "total_energy",
]


def _finish_mat(out: np.ndarray, batch: tuple[int, ...], n: int) -> np.ndarray:
    return out[:, :n, :n].reshape(batch + (n, n))


def _finish_vec(out: np.ndarray, batch: tuple[int, ...], n: int) -> np.ndarray:
    return out[:, :n].reshape(batch + (n,))


def mass_matrix(robot: Robot, q) -> np.ndarray:
    """Joint-space mass matrix M(q), (..., n, n), symmetric positive definite."""
    q = as_vectors(q, "q")
    n = q.shape[-1]
    rows = to_rows(q)
    out = np.empty((rows.shape[0], 4, 4))
    _batch.mass_matrix_rows(pack(robot), rows, out)
    return _finish_mat(out, q.shape[:-1], n)


def coriolis_matrix(robot: Robot, q, qd) -> np.ndarray:
    """Coriolis/centrifugal matrix C(q, q̇) from the Christoffel symbols of M, (..., n, n); Ṁ − 2C is skew."""
    (q, qd), n = broadcast_vectors([("q", q), ("qd", qd)])
    out = np.empty((int(np.prod(q.shape[:-1], dtype=np.int64)), 4, 4))
    _batch.coriolis_rows(pack(robot), to_rows(q), to_rows(qd), out)
    return _finish_mat(out, q.shape[:-1], n)


def gravity(robot: Robot, q) -> np.ndarray:
    """Gravity vector G(q), (..., n): zero for the rotary joints (horizontal plane), m_z·g for the Z axis."""
    q = as_vectors(q, "q")
    out = np.zeros(q.shape)
    if q.shape[-1] == 4:
        out[..., 3] = _z_weight(robot)
    return out


def _z_weight(robot: Robot) -> float:
    p = pack(robot)
    return float(p[P_MZ] * p[P_G])


def bias_forces(robot: Robot, q, qd) -> np.ndarray:
    """C(q, q̇)q̇ + G(q), (..., n)."""
    (q, qd), n = broadcast_vectors([("q", q), ("qd", qd)])
    rows = to_rows(q)
    out = np.empty((rows.shape[0], 4))
    _batch.bias_rows(pack(robot), rows, to_rows(qd), out)
    return _finish_vec(out, q.shape[:-1], n)


def inverse_dynamics(robot: Robot, q, qd, qdd) -> np.ndarray:
    """Joint torques/forces τ = M(q)q̈ + C(q, q̇)q̇ + G(q), (..., n) [N·m, N]."""
    (q, qd, qdd), n = broadcast_vectors([("q", q), ("qd", qd), ("qdd", qdd)])
    rows = to_rows(q)
    out = np.empty((rows.shape[0], 4))
    _batch.inverse_dynamics_rows(pack(robot), rows, to_rows(qd), to_rows(qdd), out)
    return _finish_vec(out, q.shape[:-1], n)


def forward_dynamics(robot: Robot, q, qd, tau) -> np.ndarray:
    """Joint accelerations q̈ = M⁻¹(q)(τ − C(q, q̇)q̇ − G(q)), (..., n).

    With 3 components the Z axis is left out (it is dynamically decoupled from the planar block).
    """
    (q, qd, tau), n = broadcast_vectors([("q", q), ("qd", qd), ("tau", tau)])
    rows = to_rows(q)
    tau_rows = to_rows(tau)
    if n == 3:
        tau_rows[:, 3] = _z_weight(robot)  # hold z: its row is not returned anyway
    out = np.empty((rows.shape[0], 4))
    _batch.forward_dynamics_rows(pack(robot), rows, to_rows(qd), tau_rows, out)
    return _finish_vec(out, q.shape[:-1], n)


def kinetic_energy(robot: Robot, q, qd) -> np.ndarray:
    """Kinetic energy ½ q̇ᵀM(q)q̇, (...) [J]."""
    (q, qd), _ = broadcast_vectors([("q", q), ("qd", qd)])
    rows = to_rows(q)
    out = np.empty(rows.shape[0])
    _batch.kinetic_energy_rows(pack(robot), rows, to_rows(qd), out)
    return out.reshape(q.shape[:-1])


def potential_energy(robot: Robot, q) -> np.ndarray:
    """Gravitational potential energy m_z·g·z relative to z = 0, (...) [J] (zero for planar-only states)."""
    q = as_vectors(q, "q")
    if q.shape[-1] == 3:
        return np.zeros(q.shape[:-1])
    return _z_weight(robot) * q[..., 3]


def total_energy(robot: Robot, q, qd) -> np.ndarray:
    """Kinetic plus potential energy, (...) [J]."""
    return kinetic_energy(robot, q, qd) + potential_energy(robot, q)
