"""Batch drivers: loop the scalar kernels of :mod:`scaralab.model.kernels` over rows of states.

Three kinds, all calling the same scalar kernels (so a state gives the same bits whichever way it is evaluated):

- ``*_one``: one state, 1-D inputs of 3 or 4 components; serial; returns False (and leaves ``out`` unspecified)
  when an input is not finite, so the caller can report it with the general checks.
- ``*_checked`` (parallel) and ``*_checked_serial``: C-contiguous rows (N, 3 or 4), outputs with the component
  count of the input; they return the number of rows holding a non-finite input (those rows' outputs unspecified).
  The wrappers take the serial driver below :data:`SERIAL_ROWS` rows (a parallel region costs a thread start).
- ``*_rows`` (parallel) and ``*_rows_serial``: zero-padded rows (N, 4), unchecked, for the remaining functions.
"""

from __future__ import annotations

import functools
import math

import numba as nb
import numpy as np

from . import kernels as k
from .params import P_G, P_MZ

#: Batches with fewer rows run serially.
SERIAL_ROWS = 64

_pjit = nb.njit(cache=True, parallel=True, nogil=True)
_sjit = nb.njit(cache=True, nogil=True)
_inline = nb.njit(cache=True, nogil=True, inline="always")


def rows_driver(serial, parallel, n_rows: int):
    """The driver for a batch of ``n_rows``: serial below :data:`SERIAL_ROWS`, else parallel; called with writable
    row inputs (:func:`_writable_rows_call`)."""
    return functools.partial(_writable_rows_call, serial if n_rows < SERIAL_ROWS else parallel)


def _writable_rows_call(driver, p, *args):
    """``driver(p, *args)`` with the row inputs (every argument between the packed parameters ``p``, always
    read-only, and the output, the last) writable: a read-only one (a broadcast view, a record's cached array) is
    copied. numba compiles one machine-code version per signature and an array's writeability is part of its type,
    so inputs arriving writable from one caller and read-only from another compiled each driver once per mix (up
    to three times in the test suite); this way each compiles once. (Writable, not read-only views: numba's
    dispatcher types writable C-contiguous arrays on its fast path; with read-only views a 1000-row
    inverse_dynamics call measured about 200 µs against 42 µs.)"""
    *inputs, out = args
    return driver(p, *(a if a.flags.writeable else np.array(a) for a in inputs), out)


# ---- finiteness ---------------------------------------------------------------------------------------------
@_inline
def _finite(x):
    for j in range(x.shape[0]):
        if not math.isfinite(x[j]):
            return False
    return True


@_inline
def _finite_row(x, i):
    for j in range(x.shape[1]):
        if not math.isfinite(x[i, j]):
            return False
    return True


# ---- row bodies (shared by the serial and the parallel drivers) -------------------------------------------------
@_inline
def _inverse_dynamics_row(p, q, qd, qdd, out, i):
    if not (_finite_row(q, i) and _finite_row(qd, i) and _finite_row(qdd, i)):
        return False
    four = q.shape[1] == 4
    t0, t1, t2, t3 = k.inverse_dynamics_scalars(
        p, q[i, 1], q[i, 2], qd[i, 0], qd[i, 1], qd[i, 2], qdd[i, 0], qdd[i, 1], qdd[i, 2], qdd[i, 3] if four else 0.0
    )
    out[i, 0] = t0
    out[i, 1] = t1
    out[i, 2] = t2
    if four:
        out[i, 3] = t3
    return True


@_inline
def _forward_dynamics_row(p, q, qd, tau, out, i):
    if not (_finite_row(q, i) and _finite_row(qd, i) and _finite_row(tau, i)):
        return False
    four = q.shape[1] == 4
    a0, a1, a2, a3 = k.forward_dynamics_scalars(
        p,
        q[i, 1],
        q[i, 2],
        qd[i, 0],
        qd[i, 1],
        qd[i, 2],
        tau[i, 0],
        tau[i, 1],
        tau[i, 2],
        tau[i, 3] if four else p[P_MZ] * p[P_G],  # without z: hold it (its row is not returned)
    )
    out[i, 0] = a0
    out[i, 1] = a1
    out[i, 2] = a2
    if four:
        out[i, 3] = a3
    return True


@_inline
def _mass_matrix_row(p, q, out, i):
    # the kernel reads q[1], q[2] only and writes a 4×4 block: ``out`` is (N, 4, 4) whatever the input's width
    if not _finite_row(q, i):
        return False
    k.mass_matrix_into(p, q[i], out[i])
    return True


@_inline
def _jacobian_row(p, q, out, i):
    # the kernel reads q[0..2] and writes the 3×3 block; with z the Jacobian gets a unit z row and column
    if not _finite_row(q, i):
        return False
    o = out[i]
    k.jacobian_into(p, q[i], o)
    if q.shape[1] == 4:
        for j in range(3):
            o[j, 3] = 0.0
            o[3, j] = 0.0
        o[3, 3] = 1.0
    return True


@_inline
def _forward_kinematics_row(p, q, out, i):
    if not _finite_row(q, i):
        return False
    o = out[i]
    k.forward_kinematics_into(p, q[i], o)
    if q.shape[1] == 4:
        o[3] = q[i, 3]
    return True


# ---- one state ------------------------------------------------------------------------------------------------
@_sjit
def inverse_dynamics_one(p, q, qd, qdd, out):
    if not (_finite(q) and _finite(qd) and _finite(qdd)):
        return False
    four = q.shape[0] == 4
    t0, t1, t2, t3 = k.inverse_dynamics_scalars(
        p, q[1], q[2], qd[0], qd[1], qd[2], qdd[0], qdd[1], qdd[2], qdd[3] if four else 0.0
    )
    out[0] = t0
    out[1] = t1
    out[2] = t2
    if four:
        out[3] = t3
    return True


@_sjit
def forward_dynamics_one(p, q, qd, tau, out):
    if not (_finite(q) and _finite(qd) and _finite(tau)):
        return False
    four = q.shape[0] == 4
    a0, a1, a2, a3 = k.forward_dynamics_scalars(
        p, q[1], q[2], qd[0], qd[1], qd[2], tau[0], tau[1], tau[2], tau[3] if four else p[P_MZ] * p[P_G]
    )
    out[0] = a0
    out[1] = a1
    out[2] = a2
    if four:
        out[3] = a3
    return True


@_sjit
def mass_matrix_one(p, q, out):
    """``out`` is (n, n) for q of n components."""
    if not _finite(q):
        return False
    if q.shape[0] == 4:
        k.mass_matrix_into(p, q, out)
    else:
        m = np.empty((4, 4))
        k.mass_matrix_into(p, q, m)
        for r in range(3):
            for c in range(3):
                out[r, c] = m[r, c]
    return True


@_sjit
def jacobian_one(p, q, out):
    """``out`` is (n, n) for q of n components."""
    if not _finite(q):
        return False
    k.jacobian_into(p, q, out)
    if q.shape[0] == 4:
        for j in range(3):
            out[j, 3] = 0.0
            out[3, j] = 0.0
        out[3, 3] = 1.0
    return True


@_sjit
def forward_kinematics_one(p, q, out):
    if not _finite(q):
        return False
    k.forward_kinematics_into(p, q, out)
    if q.shape[0] == 4:
        out[3] = q[3]
    return True


# ---- checked rows: parallel and serial ----------------------------------------------------------------------------
@_pjit
def inverse_dynamics_checked(p, q, qd, qdd, out):
    bad = 0
    for i in nb.prange(q.shape[0]):
        if not _inverse_dynamics_row(p, q, qd, qdd, out, i):
            bad += 1
    return bad


@_sjit
def inverse_dynamics_checked_serial(p, q, qd, qdd, out):
    bad = 0
    for i in range(q.shape[0]):
        if not _inverse_dynamics_row(p, q, qd, qdd, out, i):
            bad += 1
    return bad


@_pjit
def forward_dynamics_checked(p, q, qd, tau, out):
    bad = 0
    for i in nb.prange(q.shape[0]):
        if not _forward_dynamics_row(p, q, qd, tau, out, i):
            bad += 1
    return bad


@_sjit
def forward_dynamics_checked_serial(p, q, qd, tau, out):
    bad = 0
    for i in range(q.shape[0]):
        if not _forward_dynamics_row(p, q, qd, tau, out, i):
            bad += 1
    return bad


@_pjit
def mass_matrix_checked(p, q, out):
    bad = 0
    for i in nb.prange(q.shape[0]):
        if not _mass_matrix_row(p, q, out, i):
            bad += 1
    return bad


@_sjit
def mass_matrix_checked_serial(p, q, out):
    bad = 0
    for i in range(q.shape[0]):
        if not _mass_matrix_row(p, q, out, i):
            bad += 1
    return bad


@_pjit
def jacobian_checked(p, q, out):
    bad = 0
    for i in nb.prange(q.shape[0]):
        if not _jacobian_row(p, q, out, i):
            bad += 1
    return bad


@_sjit
def jacobian_checked_serial(p, q, out):
    bad = 0
    for i in range(q.shape[0]):
        if not _jacobian_row(p, q, out, i):
            bad += 1
    return bad


@_pjit
def forward_kinematics_checked(p, q, out):
    bad = 0
    for i in nb.prange(q.shape[0]):
        if not _forward_kinematics_row(p, q, out, i):
            bad += 1
    return bad


@_sjit
def forward_kinematics_checked_serial(p, q, out):
    bad = 0
    for i in range(q.shape[0]):
        if not _forward_kinematics_row(p, q, out, i):
            bad += 1
    return bad


# ---- unchecked padded rows (the other functions) ------------------------------------------------------------------
@_pjit
def coriolis_rows(p, q, qd, out):
    for i in nb.prange(q.shape[0]):
        k.coriolis_into(p, q[i], qd[i], out[i])


@_sjit
def coriolis_rows_serial(p, q, qd, out):
    for i in range(q.shape[0]):
        k.coriolis_into(p, q[i], qd[i], out[i])


@_pjit
def bias_rows(p, q, qd, out):
    for i in nb.prange(q.shape[0]):
        k.bias_into(p, q[i], qd[i], out[i])


@_sjit
def bias_rows_serial(p, q, qd, out):
    for i in range(q.shape[0]):
        k.bias_into(p, q[i], qd[i], out[i])


@_pjit
def kinetic_energy_rows(p, q, qd, out):
    for i in nb.prange(q.shape[0]):
        out[i] = k.kinetic_energy(p, q[i], qd[i])


@_sjit
def kinetic_energy_rows_serial(p, q, qd, out):
    for i in range(q.shape[0]):
        out[i] = k.kinetic_energy(p, q[i], qd[i])


@_pjit
def jacobian_dot_rows(p, q, qd, out):
    for i in nb.prange(q.shape[0]):
        k.jacobian_dot_into(p, q[i], qd[i], out[i])


@_sjit
def jacobian_dot_rows_serial(p, q, qd, out):
    for i in range(q.shape[0]):
        k.jacobian_dot_into(p, q[i], qd[i], out[i])
