"""Linear outer loops for computed torque: any python-control system → the compiled servo's state-space block.

:func:`outer_loop` takes a continuous or discrete ``StateSpace`` / ``TransferFunction`` K from the position error
e (and optionally the velocity error ė) to the acceleration command v, discretises it at the servo period (Tustin,
optionally pre-warped, or zero-order hold), removes states that do not reach the output, balances the realisation
(a diagonal similarity, :func:`scipy.linalg.matrix_balance`) and checks its conditioning, and returns the
:class:`~scaralab.control.AxisOuterLoop` the compiled loop runs. :func:`pd_outer_loop` writes the built-in PD/PID
as such a block (``tests/test_outer_loop.py`` checks that both run alike to 1e-12).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
from scipy.linalg import matrix_balance

from ..control.laws.computed_torque import OUTER_MAX_ORDER
from ..control.servo import AxisOuterLoop, AxisPD
from ..errors import ScaralabError

__all__ = ["outer_loop", "pd_outer_loop", "DISCRETISATIONS", "OuterLoopError", "MAX_CONDITION"]

#: Methods of :func:`outer_loop` for a continuous system.
DISCRETISATIONS = ("tustin", "zoh")
#: Largest condition number of the balancing similarity (and of the balanced A) accepted.
MAX_CONDITION = 1e10


class OuterLoopError(ScaralabError, ValueError):
    """A system cannot serve as a computed-torque outer loop (wrong shape, order, rate or conditioning)."""


def outer_loop(
    system,
    dt: float,
    *,
    method: str = "tustin",
    prewarp_hz: float | None = None,
    inputs: str = "position",
    label: str = "statespace",
) -> AxisOuterLoop:
    """The compiled servo's outer-loop block for ``system`` at the servo period ``dt`` [s].

    ``inputs = "position"``: ``system`` is SISO, e → v; ``"position_velocity"``: two inputs (e, ė), one output.
    A discrete ``system`` must already have ``system.dt == dt``; a continuous one is discretised by ``method``
    ("tustin", with the pre-warp frequency ``prewarp_hz`` if given, or "zoh").
    """
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise OuterLoopError(f"dt = {dt!r} s: must be a finite number > 0")
    if inputs not in ("position", "position_velocity"):
        raise OuterLoopError(f'inputs = {inputs!r}: must be "position" or "position_velocity"')
    if not isinstance(system, (ct.StateSpace, ct.TransferFunction)):
        raise OuterLoopError(
            f"system is a {type(system).__name__}: must be a python-control StateSpace or TransferFunction"
        )
    sys = ct.ss(system)
    n_in = 1 if inputs == "position" else 2
    if sys.ninputs != n_in or sys.noutputs != 1:
        raise OuterLoopError(
            f"system has {sys.ninputs} inputs and {sys.noutputs} outputs: inputs = {inputs!r} needs {n_in} and 1"
        )
    if sys.isctime():
        if method not in DISCRETISATIONS:
            raise OuterLoopError(f"method = {method!r}: must be one of {', '.join(DISCRETISATIONS)}")
        if prewarp_hz is not None:
            if method != "tustin":
                raise OuterLoopError("prewarp_hz applies to the tustin method only")
            if not (0 < prewarp_hz < 0.5 / dt):
                raise OuterLoopError(f"prewarp_hz = {prewarp_hz!r} Hz: must be > 0 and below Nyquist {0.5 / dt:g} Hz")
        kw = {"prewarp_frequency": 2 * math.pi * prewarp_hz} if prewarp_hz is not None else {}
        sys = ct.sample_system(sys, dt, method=method, **kw)
    elif sys.dt is True or sys.dt is None or abs(float(sys.dt) - dt) > 1e-12 * dt:
        raise OuterLoopError(f"system is discrete with dt = {sys.dt!r} s: must be {dt!r} s (the servo period)")
    if sys.nstates:
        sys = ct.minreal(sys, verbose=False) if sys.nstates > 1 else sys
    a, b, c, d = (np.atleast_2d(np.asarray(m, float)) for m in (sys.A, sys.B, sys.C, sys.D))
    n = a.shape[0] if sys.nstates else 0
    if n > OUTER_MAX_ORDER:
        raise OuterLoopError(
            f"order = {n} after removing unreachable states: the compiled loop takes at most {OUTER_MAX_ORDER}"
        )
    if n:
        a, b, c = _balanced(a, b.reshape(n, n_in), c.reshape(1, n))
    b2 = np.zeros((n, 2))
    d2 = np.zeros(2)
    b2[:, :n_in] = b.reshape(n, n_in) if n else b2[:, :n_in]
    d2[:n_in] = np.asarray(d, float).reshape(n_in)
    return AxisOuterLoop(
        a=tuple(tuple(float(x) for x in row) for row in a[:n, :n]) if n else (),
        b=tuple((float(r[0]), float(r[1])) for r in b2),
        c=tuple(float(x) for x in np.asarray(c, float).reshape(-1)[:n]) if n else (),
        d=(float(d2[0]), float(d2[1])),
        dt=float(dt),
        label=label,
    )


def _balanced(a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """A diagonally balanced similarity of (A, B, C), checked for conditioning."""
    n = a.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n], big[n, :n] = a, b[:, 0], c[0]
    _, (scale, _perm) = matrix_balance(big, permute=False, separate=True)
    t = scale[:n]
    cond = float(t.max() / t.min())
    if not math.isfinite(cond) or cond > MAX_CONDITION:
        raise OuterLoopError(f"the realisation needs a similarity of condition {cond:.3g} > {MAX_CONDITION:g}")
    ab = a * (1.0 / t)[:, None] * t[None, :]
    bb = b / t[:, None]
    cb = c * t[None, :]
    return ab, bb, cb


def pd_outer_loop(pd: AxisPD, dt: float) -> AxisOuterLoop:
    """The built-in PD/PID of computed torque as a state-space block: v = K_p e + K_d ė + K_i x, x⁺ = x + dt·e.

    The integral is the same rectangle rule as the built-in one (x holds the sum of past errors times dt), so the
    block and the built-in law give the same run; the block always has its one state (unobserved when K_i = 0), so
    it runs through the compiled state-space path.
    """
    label = "pid" if pd.integral else "pd"
    return AxisOuterLoop(a=((1.0,),), b=((dt, 0.0),), c=(pd.integral,), d=(pd.kp, pd.kd), dt=dt, label=label)
