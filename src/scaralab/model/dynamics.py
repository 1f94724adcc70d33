"""Closed-form rigid-body dynamics, vectorised over leading batch axes.

Every function takes ``robot`` first, then states; q, q̇, q̈ and τ are arrays whose last axis holds 3 (planar block
θS, θE, θW) or 4 (with z) components, leading axes being batch and/or time.  Outputs keep the batch shape and the
component count of the input: M and C are (..., n, n), vectors (..., n).  The numbers come from the compiled kernels
in :mod:`scaralab.model.kernels` (the same code the simulator runs).
"""

from __future__ import annotations

import numpy as np

from . import _batch
from ._arrays import as_vectors, broadcast_vectors, fast_call, rows_of, to_rows
from .params import P_G, P_MZ, packed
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


# Every wrapper has the same three paths, all through the same scalar kernels (bit-identical results):
#   - fast, one state: float64 ndarrays of one shape (n,): a serial compiled call that checks finiteness as it goes;
#   - fast, a batch: float64 ndarrays of one shape (..., n): the checked row drivers (serial below
#     _batch.SERIAL_ROWS rows, else parallel);
#   - general: anything else, or a fast path that met a non-finite input: as_vectors/broadcast_vectors (their
#     errors), then the checked row drivers.


def _mass_matrix_rows(p: np.ndarray, q: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    rows = rows_of(q, n)
    out = np.empty((rows.shape[0], 4, 4))
    bad = _batch.rows_driver(_batch.mass_matrix_checked_serial, _batch.mass_matrix_checked, rows.shape[0])(p, rows, out)
    return _finish_mat(out, q.shape[:-1], n), bad


def mass_matrix(robot: Robot, q) -> np.ndarray:
    """Joint-space mass matrix M(q), (..., n, n), symmetric positive definite."""
    return fast_call(packed(robot), (q,), ("q",), _batch.mass_matrix_one, _mass_matrix_rows, square=True)


def coriolis_matrix(robot: Robot, q, qd) -> np.ndarray:
    """Coriolis/centrifugal matrix C(q, q̇) from the Christoffel symbols of M, (..., n, n); Ṁ − 2C is skew."""
    (q, qd), n = broadcast_vectors([("q", q), ("qd", qd)])
    rows = to_rows(q)
    out = np.empty((rows.shape[0], 4, 4))
    _batch.rows_driver(_batch.coriolis_rows_serial, _batch.coriolis_rows, rows.shape[0])(
        packed(robot), rows, to_rows(qd), out
    )
    return _finish_mat(out, q.shape[:-1], n)


def gravity(robot: Robot, q) -> np.ndarray:
    """Gravity vector G(q), (..., n): zero for the rotary joints (horizontal plane), m_z·g for the Z axis."""
    q = as_vectors(q, "q")
    out = np.zeros(q.shape)
    if q.shape[-1] == 4:
        out[..., 3] = _z_weight(robot)
    return out


def _z_weight(robot: Robot) -> float:
    p = packed(robot)
    return float(p[P_MZ] * p[P_G])


def bias_forces(robot: Robot, q, qd) -> np.ndarray:
    """C(q, q̇)q̇ + G(q), (..., n)."""
    (q, qd), n = broadcast_vectors([("q", q), ("qd", qd)])
    rows = to_rows(q)
    out = np.empty((rows.shape[0], 4))
    _batch.rows_driver(_batch.bias_rows_serial, _batch.bias_rows, rows.shape[0])(packed(robot), rows, to_rows(qd), out)
    return _finish_vec(out, q.shape[:-1], n)


def _inverse_dynamics_rows(p, q, qd, qdd, n: int) -> tuple[np.ndarray, int]:
    rq, rqd, rqdd = rows_of(q, n), rows_of(qd, n), rows_of(qdd, n)
    out = np.empty((rq.shape[0], n))
    driver = _batch.rows_driver(_batch.inverse_dynamics_checked_serial, _batch.inverse_dynamics_checked, rq.shape[0])
    bad = driver(p, rq, rqd, rqdd, out)
    return out.reshape(q.shape), bad


def inverse_dynamics(robot: Robot, q, qd, qdd) -> np.ndarray:
    """Joint torques/forces τ = M(q)q̈ + C(q, q̇)q̇ + G(q), (..., n) [N·m, N]."""
    return fast_call(
        packed(robot), (q, qd, qdd), ("q", "qd", "qdd"), _batch.inverse_dynamics_one, _inverse_dynamics_rows
    )


def _forward_dynamics_rows(p, q, qd, tau, n: int) -> tuple[np.ndarray, int]:
    rq, rqd, rtau = rows_of(q, n), rows_of(qd, n), rows_of(tau, n)
    out = np.empty((rq.shape[0], n))
    driver = _batch.rows_driver(_batch.forward_dynamics_checked_serial, _batch.forward_dynamics_checked, rq.shape[0])
    bad = driver(p, rq, rqd, rtau, out)
    return out.reshape(q.shape), bad


def forward_dynamics(robot: Robot, q, qd, tau) -> np.ndarray:
    """Joint accelerations q̈ = M⁻¹(q)(τ − C(q, q̇)q̇ − G(q)), (..., n).

    With 3 components the Z axis is left out (it is dynamically decoupled from the planar block).
    """
    return fast_call(
        packed(robot), (q, qd, tau), ("q", "qd", "tau"), _batch.forward_dynamics_one, _forward_dynamics_rows
    )


def kinetic_energy(robot: Robot, q, qd) -> np.ndarray:
    """Kinetic energy ½ q̇ᵀM(q)q̇, (...) [J]."""
    (q, qd), _ = broadcast_vectors([("q", q), ("qd", qd)])
    rows = to_rows(q)
    out = np.empty(rows.shape[0])
    _batch.rows_driver(_batch.kinetic_energy_rows_serial, _batch.kinetic_energy_rows, rows.shape[0])(
        packed(robot), rows, to_rows(qd), out
    )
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
