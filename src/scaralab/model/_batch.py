"""Parallel batch drivers: loop the scalar kernels of :mod:`scaralab.model.kernels` over rows of states."""

from __future__ import annotations

import numba as nb

from . import kernels as k

_pjit = nb.njit(cache=True, parallel=True, nogil=True)


@_pjit
def mass_matrix_rows(p, q, out):
    for i in nb.prange(q.shape[0]):
        k.mass_matrix_into(p, q[i], out[i])


@_pjit
def coriolis_rows(p, q, qd, out):
    for i in nb.prange(q.shape[0]):
        k.coriolis_into(p, q[i], qd[i], out[i])


@_pjit
def bias_rows(p, q, qd, out):
    for i in nb.prange(q.shape[0]):
        k.bias_into(p, q[i], qd[i], out[i])


@_pjit
def inverse_dynamics_rows(p, q, qd, qdd, out):
    for i in nb.prange(q.shape[0]):
        k.inverse_dynamics_into(p, q[i], qd[i], qdd[i], out[i])


@_pjit
def forward_dynamics_rows(p, q, qd, tau, out):
    for i in nb.prange(q.shape[0]):
        k.forward_dynamics_into(p, q[i], qd[i], tau[i], out[i])


@_pjit
def kinetic_energy_rows(p, q, qd, out):
    for i in nb.prange(q.shape[0]):
        out[i] = k.kinetic_energy(p, q[i], qd[i])


@_pjit
def forward_kinematics_rows(p, q, out):
    for i in nb.prange(q.shape[0]):
        k.forward_kinematics_into(p, q[i], out[i])


@_pjit
def jacobian_rows(p, q, out):
    for i in nb.prange(q.shape[0]):
        k.jacobian_into(p, q[i], out[i])


@_pjit
def jacobian_dot_rows(p, q, qd, out):
    for i in nb.prange(q.shape[0]):
        k.jacobian_dot_into(p, q[i], qd[i], out[i])
