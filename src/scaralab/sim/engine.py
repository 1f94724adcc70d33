"""The multi-rate simulation loop: discrete controllers on an integer tick grid, continuous plant between ticks.

Time is never accumulated: tick k happens at t_k = k·h exactly (h = one current-loop period); the servo loop runs on
ticks k ≡ 0 (mod r), r = ``current_loop_ratio``; the plant is integrated from t_k to t_{k+1} by ``substeps`` fixed
RK4 steps with the controller outputs and the disturbance held (zero-order hold).

Order of events inside tick k:

1. servo tick only (k mod r = 0), sample n = k / r:
   a. the encoders sample the true position q(t_k) (quantised: floor(q/quantum)·quantum); an ideal velocity
      sensor (``Conditions.ideal_velocity``) reads the true velocity q̇(t_k);
   b. the servo loop (position + speed PID/PI, or computed torque) reads the reference at t_k and computes a new
      current command, which enters the computation-delay line; the command that leaves the line (computed
      ``delay`` samples earlier; with ``delay`` = 0, the new one) becomes the active command;
   c. signals of sample n are recorded (reference, true and measured state, commands);
2. the current loop samples the winding current i(t_k) and computes the voltage command (skipped with an ideal
   current loop, where the motor torque is K_t times the active current command);
3. the plant (mechanics + motor electrics + friction + disturbance) is integrated to t_{k+1};
4. at the end of each servo period (after its last tick): divergence check — a non-finite state, or a joint
   speed beyond ``runaway`` times its velocity limit, stops the run and reports the time, the axis and the value.

With drive safety functions (the MODEL_SAFETY variants, :mod:`scaralab.sim.safety_kernels`) a tick also has:

0. before everything: the STO request, the holding brakes (engaging, holding, slipping) and the power stages
   (a powered-off axis gets no current, its winding open);
1. b′. each axis follows the trajectory while enabled, else its quick-stop ramp (the active reference, recorded);
   after the servo step the servo-rate safety functions (ramp progress, quick-stop request, following error, soft
   limits, velocity limit) run, and their reactions act from the next servo sample — except power off (a coast
   fault reaction, a quick stop ending in power off), which acts in this tick: the axis's current command is zero
   and its bridge off, so the tick applies no voltage and its winding current is zero (docs/safety.md);
3. after the plant step: a slipping brake whose axis stopped locks it; the i²t load advances with the tick's
   current (derating the current limit, tripping the axis).

:func:`run_loop` is compiled by numba (cached on disk) once per control law, with or without the safety functions
(:func:`compiled_loop`; the plant model is a run-time argument);
``run_loop.py_func`` is the same source run by the Python interpreter — the reference path.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import math
import os
from pathlib import Path

import numba as nb
import numpy as np
from numba.core import types
from numba.core.errors import TypingError
from numba.extending import overload

try:  # the cross-process compile lock (first_compile); without it, processes may compile a variant twice
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None

from ..control.blocks import current_step
from ..control.laws import law_step
from ..control.laws.base import source_digest
from ..control.layout import G_KT, N_WORK, S_ICMD, S_TAUFF, S_WEST
from ..model.kernels import forward_dynamics_scalars, locked_forward_dynamics_scalars
from ..model.params import pack
from ..model.records import FrictionModel, Robot
from . import safety_kernels as sk

__all__ = [
    "run_loop",
    "plant_model_of",
    "compiled_loop",
    "loop_cache_present",
    "plant_arrays",
    "plant_model",
    "plant_rhs",
    "rk4_step",
    "STATUS_OK",
    "STATUS_NONFINITE",
    "STATUS_RUNAWAY",
    "N_X",
    "MODEL_SAFETY",
    "MODEL_LUGRE",
    "is_safety_model",
    "is_lugre_model",
    "rk4_step_lugre",
    "no_safety_arrays",
]

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_RUNAWAY = 2

#: plant state: q (4), q̇ (4), winding currents (4), LuGre bristle deflections z (4; zero in the other models)
N_X = 16

# per-axis plant parameters: plant[axis, PL_*]
PL_KT = 0
PL_KE = 1
PL_R = 2
PL_L = 3
PL_FV = 4
PL_FC = 5
PL_FS = 6
PL_VS = 7
PL_VSM = 8
PL_QUANT = 9  # encoder quantum (0: ideal sensor)
PL_S0 = 10  # LuGre bristle stiffness σ0 (0: this axis' friction is the smoothed map)
PL_S1 = 11  # LuGre micro-damping σ1 at rest
N_PLANT = 12

# recorded channels at servo rate: rec[n, CH_*, axis]
CH_Q = 0
CH_QD = 1
CH_QM = 2
CH_WEST = 3
CH_ICMD = 4
CH_TAU = 5
CH_I = 6
CH_V = 7
CH_TAUFF = 8
CH_DIST = 9
N_CH = 10
# the compact record (run_loop(..., compact=True)): the channels the servo metrics read
CC_Q = 0
CC_TAU = 1
CC_I = 2
N_CC = 3

_jit = nb.njit(cache=True, nogil=True)
# Speed rules of the loop (measured): an array crossing a compiled-function boundary costs reference counting,
# which once was most of the loop's time. So the plant is evaluated on tuples of scalars (state, inputs, parameters),
# the plant's own layers (rk4_step, plant_rhs, _axis) are inlined at the numba IR level into the one compiled plant
# (plant_substeps), and the pure scalar helpers are ordinary compiled functions that LLVM inlines by itself (IR-level
# inlining of everything triples compile time).
_jit_inline = nb.njit(cache=True, nogil=True, inline="always")

#: plant models (current loop × friction), a run-time argument of the loop: one compiled loop serves them all (the
#: plant's branches on the model are well predicted: benchmarks/bench_sim.py measures the loop against its
#: hand-written counterpart), so a law is compiled once, not once per plant model
MODEL_IDEAL = 0  # ideal current loop, viscous friction only
MODEL_IDEAL_FRICTION = 1  # ideal current loop, viscous + Coulomb/Stribeck friction
MODEL_SIMULATED = 2  # simulated windings, viscous friction only
MODEL_SIMULATED_FRICTION = 3  # simulated windings, viscous + Coulomb/Stribeck friction
#: added to a plant model: the variant with the drive safety functions (MODEL_* + MODEL_SAFETY, 4…7), the one part of
#: the model that is a compile-time constant: the plain variants hold none of the safety code, so a run without safety
#: functions is the same loop as before they existed
MODEL_SAFETY = 4
#: added to a friction model (MODEL_IDEAL_FRICTION or MODEL_SIMULATED_FRICTION: 9, 11): some axis has LuGre friction
#: (its bristle states integrated by :func:`rk4_step_lugre`); with MODEL_SAFETY as well (13, 15), the same step takes
#: the power stages and brake locks of the safety functions' plant
MODEL_LUGRE = 8


# The model predicates are one comparison each: the plant is inlined 16 times per RK4 step, and a chain of ``or``
# comparisons there (a branch each at the numba IR level) doubled the loop's compile time (measured: 25 s → 46 s).
@_jit_inline
def _is_ideal(model):
    """Ideal current loop: MODEL_IDEAL or MODEL_IDEAL_FRICTION (with or without MODEL_SAFETY)."""
    return model % 4 < 2


@_jit_inline
def _has_friction(model):
    """Coulomb/Stribeck friction: MODEL_IDEAL_FRICTION or MODEL_SIMULATED_FRICTION (with or without MODEL_SAFETY)."""
    return model % 2 == 1


def plant_model(ideal_current: bool, friction: bool, safety: bool = False, lugre: bool = False) -> int:
    """The MODEL_* constant for a current-loop model, a friction model (Coulomb/Stribeck terms or none; ``lugre``:
    some axis with the LuGre model) and the drive safety functions (on or off)."""
    if lugre and not friction:
        raise ValueError("plant_model: lugre=True needs friction=True (LuGre is a Coulomb/Stribeck friction model)")
    return (
        (0 if ideal_current else 2)
        + (1 if friction else 0)
        + (MODEL_SAFETY if safety else 0)
        + (MODEL_LUGRE if lugre else 0)
    )


def plant_model_of(robot: Robot, *, friction: bool, ideal_current: bool, safety: bool = False) -> int:
    """The MODEL_* constant a run of ``robot`` compiles for: the friction model counts only where it has Coulomb or
    Stribeck terms (viscous friction is in every model); MODEL_LUGRE where an axis has ``model = "lugre"``."""
    drives = robot.drives.as_tuple()
    coulomb = friction and any(d.friction.coulomb != 0.0 or d.friction.stribeck != 0.0 for d in drives)
    lugre = friction and any(d.friction.model is FrictionModel.LUGRE for d in drives)
    return plant_model(ideal_current, coulomb, safety, lugre)


def is_lugre_model(model: int) -> bool:
    """Whether a MODEL_* value has LuGre friction on some axis (its bristle states in x[12:16])."""
    return int(model) >= MODEL_LUGRE


def no_safety_arrays():
    """The (unused) safety arrays a plain variant of :func:`run_loop` takes: (scfg, sst, sev, sstate)."""
    return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1))


def plant_arrays(robot: Robot, *, friction: bool, ideal_sensors: bool, ideal_current: bool):
    """What the loop needs of the true robot: (pt, pl, plant, model).

    ``plant`` is the (4, N_PLANT) per-axis array (motor, friction, encoder quantum; friction zeroed without
    ``friction``, quantum zero with ``ideal_sensors``), ``pt`` and ``pl`` the packed dynamics parameters and
    ``plant`` as tuples, ``model`` the MODEL_* constant that selects the compiled loop.
    """
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: the simulation needs motor, encoder and friction data")
    plant = np.zeros((4, N_PLANT))
    for j, d in enumerate(robot.drives.as_tuple()):
        m, f = d.motor, d.friction
        plant[j, PL_KT], plant[j, PL_KE], plant[j, PL_R], plant[j, PL_L] = (
            m.torque_constant,
            m.back_emf,
            m.resistance,
            m.inductance,
        )
        if friction:
            plant[j, PL_FV], plant[j, PL_FC], plant[j, PL_FS] = f.viscous, f.coulomb, f.stribeck
            if f.model is FrictionModel.LUGRE:
                plant[j, PL_S0], plant[j, PL_S1] = f.bristle_stiffness, f.bristle_damping
        plant[j, PL_VS], plant[j, PL_VSM] = f.stribeck_velocity, f.smoothing_velocity
        plant[j, PL_QUANT] = 0.0 if ideal_sensors else d.encoder.quantum(rotary=j < 3)
    model = plant_model_of(robot, friction=friction, ideal_current=ideal_current)
    pt = tuple(float(v) for v in pack(robot))
    pl = tuple(float(v) for v in plant.ravel())
    return pt, pl, plant, model


@_jit
def _coulomb_stribeck(pl, base, w):
    """(F_c + F_s·exp(−(q̇/v_s)²))·tanh(q̇/v_smooth) of the axis whose plant row starts at ``base``.

    tanh is exactly ±1 in double precision beyond |u| = 19.1 and exp(−z) exactly 0 beyond z = 745.2: those
    branches skip the transcendental calls without changing a bit of the result.
    """
    u = w / pl[base + PL_VSM]
    if u > 19.5:
        t = 1.0
    elif u < -19.5:
        t = -1.0
    else:
        t = math.tanh(u)
    z = (w / pl[base + PL_VS]) ** 2
    e = 0.0 if z > 745.2 else math.exp(-z)
    return (pl[base + PL_FC] + pl[base + PL_FS] * e) * t


@_jit_inline
def _axis(model, pl, j, x, u):
    """Joint torque and winding current derivative of axis j.

    x: plant state (q0..q3, q̇0..q̇3, i0..i3); u: held inputs (current commands 0..3, voltages 4..7, disturbance
    torques 8..11; the safety variants' :func:`plant_rhs_safe` adds power on 12..15 and brake locks 16..19). The
    motor torque is K_t·i_cmd with an ideal current loop, else K_t·i with L di/dt = v − R i − K_e q̇; viscous
    friction always, Coulomb/Stribeck with the friction models.
    """
    base = j * N_PLANT
    w = x[4 + j]
    if _is_ideal(model):
        cur = u[j]
        didt = 0.0
    else:
        cur = x[8 + j]
        didt = (u[4 + j] - pl[base + PL_R] * cur - pl[base + PL_KE] * w) / pl[base + PL_L]
    tau = pl[base + PL_KT] * cur + u[8 + j] - pl[base + PL_FV] * w
    if _has_friction(model):
        tau -= _coulomb_stribeck(pl, base, w)
    return tau, didt


@_jit_inline
def plant_rhs(model, pt, pl, x, u):
    """dx/dt of the plant (a 12-tuple) for state ``x`` and held inputs ``u`` (see :func:`_axis`).

    ``pt``: the true robot's packed parameters as a tuple; ``pl``: the (4, N_PLANT) plant array flattened to a
    tuple; ``u``: the held inputs, a 12-tuple (see :func:`_axis`).
    """
    t0, e0 = _axis(model, pl, 0, x, u)
    t1, e1 = _axis(model, pl, 1, x, u)
    t2, e2 = _axis(model, pl, 2, x, u)
    t3, e3 = _axis(model, pl, 3, x, u)
    a0, a1, a2, a3 = forward_dynamics_scalars(pt, x[1], x[2], x[4], x[5], x[6], t0, t1, t2, t3)
    return (x[4], x[5], x[6], x[7], a0, a1, a2, a3, e0, e1, e2, e3)


@_jit_inline
def _axis_safe(model, pl, j, x, u):
    """:func:`_axis` with the power stage switchable (u[12 + j] = 0: off, the winding open, i = 0)."""
    if _is_ideal(model) or u[12 + j] != 0.0:
        return _axis(model, pl, j, x, u)
    base = j * N_PLANT
    w = x[4 + j]
    tau = u[8 + j] - pl[base + PL_FV] * w
    if _has_friction(model):
        tau -= _coulomb_stribeck(pl, base, w)
    return tau, 0.0


@_jit
def plant_rhs_safe(model, pt, pl, x, u):
    """:func:`plant_rhs` of the safety variants: ``u`` is a 20-tuple, with the power stages on/off at 12..15 and the
    brake locks at 16..19 (a locked joint does not accelerate: :func:`locked_forward_dynamics_scalars`). An ordinary
    compiled function, called four times per RK4 step of :func:`rk4_step_safe` (its IR copied four times cost most
    of a safety variant's compile time); the loop takes this path only while an axis is off or braked."""
    t0, e0 = _axis_safe(model, pl, 0, x, u)
    t1, e1 = _axis_safe(model, pl, 1, x, u)
    t2, e2 = _axis_safe(model, pl, 2, x, u)
    t3, e3 = _axis_safe(model, pl, 3, x, u)
    # fmt: off
    a0, a1, a2, a3 = locked_forward_dynamics_scalars(pt, x[1], x[2], x[4], x[5], x[6], t0, t1, t2, t3,
                                                     u[16], u[17], u[18], u[19])
    # fmt: on
    return (x[4], x[5], x[6], x[7], a0, a1, a2, a3, e0, e1, e2, e3)


@_jit
def _axpy(x, a, k):
    """x + a·k for 12-tuples."""
    return (
        x[0] + a * k[0],
        x[1] + a * k[1],
        x[2] + a * k[2],
        x[3] + a * k[3],
        x[4] + a * k[4],
        x[5] + a * k[5],
        x[6] + a * k[6],
        x[7] + a * k[7],
        x[8] + a * k[8],
        x[9] + a * k[9],
        x[10] + a * k[10],
        x[11] + a * k[11],
    )


@_jit
def _rk4_combine(x, h, k1, k2, k3, k4):
    """x + h/6·(k1 + 2k2 + 2k3 + k4) for 12-tuples."""
    c = h / 6.0
    return (
        x[0] + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        x[1] + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        x[2] + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        x[3] + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        x[4] + c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        x[5] + c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        x[6] + c * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
        x[7] + c * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
        x[8] + c * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
        x[9] + c * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
        x[10] + c * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
        x[11] + c * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]),
    )


@_jit_inline
def rk4_step(model, pt, pl, x, u, h):
    """One classical RK4 step of length ``h`` of the plant state tuple ``x`` with inputs ``u`` held."""
    k1 = plant_rhs(model, pt, pl, x, u)
    k2 = plant_rhs(model, pt, pl, _axpy(x, 0.5 * h, k1), u)
    k3 = plant_rhs(model, pt, pl, _axpy(x, 0.5 * h, k2), u)
    k4 = plant_rhs(model, pt, pl, _axpy(x, h, k3), u)
    return _rk4_combine(x, h, k1, k2, k3, k4)


@_jit
def rk4_step_safe(model, pt, pl, x, u, h):
    """:func:`rk4_step` of the safety variants (:func:`plant_rhs_safe`). An ordinary compiled function, not inlined
    into the loop at the numba level: the plain variants, which never call it, then do not carry its code through
    their compilation."""
    k1 = plant_rhs_safe(model, pt, pl, x, u)
    k2 = plant_rhs_safe(model, pt, pl, _axpy(x, 0.5 * h, k1), u)
    k3 = plant_rhs_safe(model, pt, pl, _axpy(x, 0.5 * h, k2), u)
    k4 = plant_rhs_safe(model, pt, pl, _axpy(x, h, k3), u)
    return _rk4_combine(x, h, k1, k2, k3, k4)


# ------------------------------------------------------------------------------------------------ LuGre friction
# The bristle deflection z of a LuGre axis obeys ż = q̇ − a(q̇)·z, a(q̇) = σ0·|q̇|/g(q̇): up to ~1e5–1e6 1/s while
# sliding, far beyond what an explicit RK4 substep (|a·h| < 2.78) can take. So the plant step is the exponential
# time-differencing RK4 of Cox and Matthews (J. Comput. Phys. 176, 2002) with the linear part −a0·z, a0 = a(q̇(t_n))
# frozen over the substep, treated exactly: each bristle state is advanced with the φ-functions of x = −a0·h, the
# rest (the mechanics, the windings, and N = ż + a0·z = q̇ − (a(q̇) − a0)·z, small because q̇ hardly moves within a
# substep) goes through the same four stages. At a0 = 0 (at rest) this is the classical RK4; for a0·h ≫ 1 it gives
# the quasi-steady z = N/a0 (an integrating-factor RK4 would not: its weights give z ≈ h·N/6 there). Fourth order
# where the motion is smooth, less across velocity reversals (|q̇| has a kink): docs/simulation.md has the measured
# convergence with the substep (a fifth of an encoder count at the default one substep per tick).


@_jit
def _lugre_axis(model, pl, j, x, u, a0):
    """Joint torque, winding current derivative and the bristle's N = ż + a0·z of axis j (see :func:`_axis`): a
    LuGre axis (σ0 > 0 in its plant row) has τ_f = σ0·z + σ1·exp(−(q̇/v_s)²)·ż + F_v·q̇; another axis the
    smoothed map of :func:`_coulomb_stribeck` and N = 0 (its z stays zero). ``u``: the plain 12 inputs or the
    safety variants' 20 (power stages, brake locks: :func:`_power_on`)."""
    base = j * N_PLANT
    w = x[4 + j]
    if _is_ideal(model):
        cur = u[j]
        didt = 0.0
    elif _power_on(u, j):
        cur = x[8 + j]
        didt = (u[4 + j] - pl[base + PL_R] * cur - pl[base + PL_KE] * w) / pl[base + PL_L]
    else:  # a safety variant's axis with its power stage off: the winding open, i = 0 (as :func:`_axis_safe`)
        cur = 0.0
        didt = 0.0
    tau = pl[base + PL_KT] * cur + u[8 + j] - pl[base + PL_FV] * w
    s0 = pl[base + PL_S0]
    if s0 > 0.0:
        zj = x[12 + j]
        r = (w / pl[base + PL_VS]) ** 2
        e = 0.0 if r > 745.2 else math.exp(-r)
        a = s0 * abs(w) / (pl[base + PL_FC] + pl[base + PL_FS] * e)
        zd = w - a * zj
        tau -= s0 * zj + pl[base + PL_S1] * e * zd
        return tau, didt, zd + a0 * zj
    tau -= _coulomb_stribeck(pl, base, w)
    return tau, didt, 0.0


@_jit
def _lugre_rate(pl, j, w):
    """a(q̇) = σ0·|q̇|/g(q̇) of axis j (0 on an axis without LuGre friction)."""
    base = j * N_PLANT
    s0 = pl[base + PL_S0]
    if s0 == 0.0:
        return 0.0
    r = (w / pl[base + PL_VS]) ** 2
    e = 0.0 if r > 745.2 else math.exp(-r)
    return s0 * abs(w) / (pl[base + PL_FC] + pl[base + PL_FS] * e)


@_jit
def _phi123(x):
    """φ1, φ2, φ3 of x ≤ 0 (φ1 = (eˣ − 1)/x, φ2 = (eˣ − 1 − x)/x², φ3 = (eˣ − 1 − x − x²/2)/x³; 1, 1/2, 1/6 at 0):
    their Taylor series below |x| = 0.5 (15 terms: exact to rounding), the closed forms above (no cancellation to
    speak of there)."""
    if x > -0.5:
        p1, p2, p3 = 0.0, 0.0, 0.0
        i1, i2, i3 = 1.0 / 20922789888000.0, 1.0 / 355687428096000.0, 1.0 / 6402373705728000.0  # 1/16!, 1/17!, 1/18!
        for m in range(15, -1, -1):  # Horner in x; i_k = 1/(m + k)!
            p1 = p1 * x + i1
            p2 = p2 * x + i2
            p3 = p3 * x + i3
            i1 *= m + 1
            i2 *= m + 2
            i3 *= m + 3
        return p1, p2, p3
    em1 = math.expm1(x)
    return em1 / x, (em1 - x) / (x * x), (em1 - x - 0.5 * x * x) / (x * x * x)


@_jit
def _etd_coefficients(a0, h):
    """The bristle coefficients of one ETDRK4 substep of length h for the frozen rate a0: (e^{−a0·h},
    e^{−a0·h/2}, (h/2)·φ1(−a0·h/2), h·(φ1 − 3φ2 + 4φ3), h·2(φ2 − 2φ3), h·(4φ3 − φ2)) with φ at −a0·h."""
    x = -a0 * h
    q1, _, _ = _phi123(0.5 * x)
    p1, p2, p3 = _phi123(x)
    return (math.exp(x), math.exp(0.5 * x), 0.5 * h * q1, h * (p1 - 3.0 * p2 + 4.0 * p3), 2.0 * h * (p2 - 2.0 * p3),
            h * (4.0 * p3 - p2))  # fmt: skip


def _power_on(u, j):
    """Whether axis j's power stage is on: always with the plain 12 inputs, u[12 + j] != 0 with the safety variants'
    20 (:func:`plant_rhs_safe`). Compiled per input length (the overload below), so the plain LuGre plant holds no
    test."""
    return len(u) <= 12 or u[12 + j] != 0.0


def _joint_accelerations(pt, x, u, t0, t1, t2, t3):
    """q̈ for the joint torques: the forward dynamics with the plain 12 inputs, with the brake locks u[16..19] (a
    locked joint does not accelerate) with the safety variants' 20."""
    if len(u) <= 12:
        return forward_dynamics_scalars(pt, x[1], x[2], x[4], x[5], x[6], t0, t1, t2, t3)
    return locked_forward_dynamics_scalars(pt, x[1], x[2], x[4], x[5], x[6], t0, t1, t2, t3, u[16], u[17], u[18],
                                           u[19])  # fmt: skip


@overload(_power_on, inline="always")
def _power_on_compiled(u, j):
    if u.count <= 12:
        return lambda u, j: True
    return lambda u, j: u[12 + j] != 0.0


@overload(_joint_accelerations, inline="always")
def _joint_accelerations_compiled(pt, x, u, t0, t1, t2, t3):
    if u.count <= 12:
        return lambda pt, x, u, t0, t1, t2, t3: forward_dynamics_scalars(pt, x[1], x[2], x[4], x[5], x[6], t0, t1,
                                                                         t2, t3)  # fmt: skip
    return lambda pt, x, u, t0, t1, t2, t3: locked_forward_dynamics_scalars(
        pt, x[1], x[2], x[4], x[5], x[6], t0, t1, t2, t3, u[16], u[17], u[18], u[19]
    )


@_jit
def plant_rhs_lugre(model, pt, pl, x, u, a0):
    """dx/dt of the LuGre plant for the 16-tuple ``x``, except that the bristle entries hold N_j = ż_j + a0_j·z_j
    (``a0``: the frozen rates of the substep, a 4-tuple; see :func:`rk4_step_lugre`). With the safety variants'
    20 inputs (``u``), an axis' power stage and brake act as in :func:`plant_rhs_safe`."""
    t0, e0, n0 = _lugre_axis(model, pl, 0, x, u, a0[0])
    t1, e1, n1 = _lugre_axis(model, pl, 1, x, u, a0[1])
    t2, e2, n2 = _lugre_axis(model, pl, 2, x, u, a0[2])
    t3, e3, n3 = _lugre_axis(model, pl, 3, x, u, a0[3])
    a_0, a_1, a_2, a_3 = _joint_accelerations(pt, x, u, t0, t1, t2, t3)
    return (x[4], x[5], x[6], x[7], a_0, a_1, a_2, a_3, e0, e1, e2, e3, n0, n1, n2, n3)


@_jit
def _lugre_stage(x, c, k, z0, z1, z2, z3):
    """x + c·k on the 12 mechanical and electrical entries of 16-tuples, with the bristle entries z0..z3."""
    return (x[0] + c * k[0], x[1] + c * k[1], x[2] + c * k[2], x[3] + c * k[3], x[4] + c * k[4], x[5] + c * k[5],
            x[6] + c * k[6], x[7] + c * k[7], x[8] + c * k[8], x[9] + c * k[9], x[10] + c * k[10], x[11] + c * k[11],
            z0, z1, z2, z3)  # fmt: skip


@_jit
def rk4_step_lugre(model, pt, pl, x, u, h):
    """One step of length ``h`` of the LuGre plant (16-tuple ``x``): the ETDRK4 of the section comment, the
    classical RK4 on q, q̇, i and the exponential stages on the bristle states z (the rate a0 = σ0·|q̇|/g(q̇) frozen
    at the step's start and solved exactly). An ordinary compiled function called by :func:`plant_substeps` (and,
    with the 20 safety inputs, by a safety variant's :func:`hook_plant`): the other plant models never enter it."""
    a0 = (_lugre_rate(pl, 0, x[4]), _lugre_rate(pl, 1, x[5]), _lugre_rate(pl, 2, x[6]), _lugre_rate(pl, 3, x[7]))
    c0 = _etd_coefficients(a0[0], h)
    c1 = _etd_coefficients(a0[1], h)
    c2 = _etd_coefficients(a0[2], h)
    c3 = _etd_coefficients(a0[3], h)
    hh = 0.5 * h
    k1 = plant_rhs_lugre(model, pt, pl, x, u, a0)
    za = (c0[1] * x[12] + c0[2] * k1[12], c1[1] * x[13] + c1[2] * k1[13], c2[1] * x[14] + c2[2] * k1[14],
          c3[1] * x[15] + c3[2] * k1[15])  # fmt: skip
    k2 = plant_rhs_lugre(model, pt, pl, _lugre_stage(x, hh, k1, za[0], za[1], za[2], za[3]), u, a0)
    y = _lugre_stage(x, hh, k2, c0[1] * x[12] + c0[2] * k2[12], c1[1] * x[13] + c1[2] * k2[13],
                     c2[1] * x[14] + c2[2] * k2[14], c3[1] * x[15] + c3[2] * k2[15])  # fmt: skip
    k3 = plant_rhs_lugre(model, pt, pl, y, u, a0)
    y = _lugre_stage(x, h, k3, c0[1] * za[0] + c0[2] * (2.0 * k3[12] - k1[12]),
                     c1[1] * za[1] + c1[2] * (2.0 * k3[13] - k1[13]), c2[1] * za[2] + c2[2] * (2.0 * k3[14] - k1[14]),
                     c3[1] * za[3] + c3[2] * (2.0 * k3[15] - k1[15]))  # fmt: skip
    k4 = plant_rhs_lugre(model, pt, pl, y, u, a0)
    m = _rk4_combine((x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11]), h,
                     k1[:12], k2[:12], k3[:12], k4[:12])  # fmt: skip
    # fmt: off
    return (m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10], m[11],
            c0[0] * x[12] + c0[3] * k1[12] + c0[4] * (k2[12] + k3[12]) + c0[5] * k4[12],
            c1[0] * x[13] + c1[3] * k1[13] + c1[4] * (k2[13] + k3[13]) + c1[5] * k4[13],
            c2[0] * x[14] + c2[3] * k1[14] + c2[4] * (k2[14] + k3[14]) + c2[5] * k4[14],
            c3[0] * x[15] + c3[3] * k1[15] + c3[4] * (k2[15] + k3[15]) + c3[5] * k4[15])
    # fmt: on


def _own_cache_name(func, *variant) -> None:
    """Give a compiled variant made by a factory its own name, hence its own numba cache index file. Variants that
    share one index (numba names it by the function's qualified name) race when two processes compile two of them
    at once: each picks the next free data-file number from the index it read, and one can overwrite the other's
    compiled code under the other's key (seen with two test workers: a loop variant ran another variant's code)."""
    tag = "_".join("".join(ch if ch.isalnum() else "_" for ch in str(v)) for v in variant)
    func.__qualname__ = f"{func.__qualname__}_{tag}"
    func.__name__ = f"{func.__name__}_{tag}"


@_jit
def plant_substeps(model, pt, pl, xs, u, hs, substeps):
    """``substeps`` RK4 steps of length ``hs`` of the plain plant ``model`` (a MODEL_* constant, a run-time value)
    from the state tuple ``xs`` (N_X = 16 entries) with the inputs ``u`` held. One compiled function for every plant
    model and every control law's loop variant: only the first run on a machine pays for compiling it (numba caches
    it on disk). The LuGre models take :func:`rk4_step_lugre`; the others integrate the first 12 entries exactly as
    before the bristle states existed (the bristle entries stay as they are: zero)."""
    if model >= MODEL_LUGRE:
        for s in range(substeps):
            xs = rk4_step_lugre(model, pt, pl, xs, u, hs)
        return xs
    x = (xs[0], xs[1], xs[2], xs[3], xs[4], xs[5], xs[6], xs[7], xs[8], xs[9], xs[10], xs[11])
    for s in range(substeps):
        x = rk4_step(model, pt, pl, x, u, hs)
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], xs[12], xs[13], xs[14], xs[15])


# The drive safety functions enter the loop through these hooks. Each resolves at compile time on the loop
# variant's constant ``variant`` (MODEL_SAFETY or 0): in a safety variant to the safety kernels, in a plain one to
# nothing, so a plain variant neither carries nor compiles any safety code (not even the safety form of the plant).
def hook_tick_start(variant, pt, scfg, sst, sev, n, k, x, i_act, ideal, dist_row, qm, ctrl_state, aux):
    """Tick start (safety variants): the STO request, the brakes, the power stages."""
    if variant >= MODEL_SAFETY and sst[sk.GLOBAL, sk.G_TICK] != 0.0:
        sk.tick_start(scfg, sst, sev, pt, n, k, x, i_act, ideal, dist_row, qm, ctrl_state, aux)


def hook_reference(variant, scfg, sst, ref_q, ref_qd, ref_qdd, n, dt_servo):
    """Before the servo step (safety variants): the reference each axis follows (its quick-stop ramp)."""
    if variant >= MODEL_SAFETY and sst[sk.GLOBAL, sk.G_REF] != 0.0:
        sk.active_reference(scfg, sst, ref_q, ref_qd, ref_qdd, n, dt_servo)


def hook_after_servo(variant, scfg, sst, sev, n, k, qm, ctrl_state, ref_q, dt_servo, x, i_act, sstate):
    """After the servo step (safety variants): the servo-rate monitors, then no current on a powered-off axis (one
    they power off now included), the drive-state codes."""
    if variant >= MODEL_SAFETY:
        sk.monitor(scfg, sst, sev, n, k, qm, ctrl_state, ref_q, dt_servo, x)
        for j in range(4):  # after the monitors: an axis they power off gets no current from this tick on
            if sst[j, sk.SS_STATE] == sk.DS_OFF:
                i_act[j] = 0.0
            sstate[n, j] = sk.drive_state_code(sst, j)


def hook_plant(variant, model, pt, pl, xs, i_act, v, dist_row, aux, sst, hs, substeps):
    """The plant ``model`` (run time) over one tick: its safety form (an axis off or braked) in a safety variant where
    needed, else the plain plant."""
    if variant >= MODEL_SAFETY and sst[sk.GLOBAL, sk.G_PLANT] != 0.0:
        for j in range(4):  # an axis powered off within this tick (by a servo-rate function) has its bridge off now
            if sst[j, sk.SS_STATE] == sk.DS_OFF:
                aux[0, j] = 0.0
        # fmt: off
        us = (i_act[0], i_act[1], i_act[2], i_act[3], v[0], v[1], v[2], v[3],
              dist_row[0] + aux[2, 0], dist_row[1] + aux[2, 1], dist_row[2] + aux[2, 2], dist_row[3] + aux[2, 3],
              aux[0, 0], aux[0, 1], aux[0, 2], aux[0, 3], aux[1, 0], aux[1, 1], aux[1, 2], aux[1, 3])
        # fmt: on
        if model >= MODEL_LUGRE:  # the LuGre plant with the power stages and brakes (its bristles go on)
            for s in range(substeps):
                xs = rk4_step_lugre(model, pt, pl, xs, us, hs)
            return xs
        x = (xs[0], xs[1], xs[2], xs[3], xs[4], xs[5], xs[6], xs[7], xs[8], xs[9], xs[10], xs[11])
        for s in range(substeps):
            x = rk4_step_safe(model, pt, pl, x, us, hs)
        # fmt: off
        return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], xs[12], xs[13], xs[14],
                xs[15])
        # fmt: on
    u = (i_act[0], i_act[1], i_act[2], i_act[3], v[0], v[1], v[2], v[3], dist_row[0], dist_row[1], dist_row[2],
         dist_row[3])  # fmt: skip
    return plant_substeps(model, pt, pl, xs, u, hs, substeps)


def hook_tick_end(variant, scfg, sst, sev, n, k, x, w_before, i_meas, qm, ctrl_state, gains):
    """Tick end (safety variants): a slipping brake locks, the i²t load advances."""
    if variant >= MODEL_SAFETY and sst[sk.GLOBAL, sk.G_END] != 0.0:
        sk.tick_end(scfg, sst, sev, n, k, x, w_before, i_meas, qm, ctrl_state, gains)


def _safety_model(variant, name):
    """Whether the constant ``variant`` (a numba literal: MODEL_SAFETY or 0) is a safety variant."""
    if not isinstance(variant, types.IntegerLiteral):
        raise TypingError(f"{name}: the loop variant must be a compile-time constant")
    return variant.literal_value >= MODEL_SAFETY


# each hook's compiled form: the hook itself in a safety variant, nothing in a plain one (inlined at the numba IR
# level either way, so a plain variant keeps no call with its arrays)
@overload(hook_tick_start, prefer_literal=True, inline="always")
def _hook_tick_start(variant, pt, scfg, sst, sev, n, k, x, i_act, ideal, dist_row, qm, ctrl_state, aux):
    if _safety_model(variant, "hook_tick_start"):
        return hook_tick_start
    return lambda variant, pt, scfg, sst, sev, n, k, x, i_act, ideal, dist_row, qm, ctrl_state, aux: None


@overload(hook_reference, prefer_literal=True, inline="always")
def _hook_reference(variant, scfg, sst, ref_q, ref_qd, ref_qdd, n, dt_servo):
    if _safety_model(variant, "hook_reference"):
        return hook_reference
    return lambda variant, scfg, sst, ref_q, ref_qd, ref_qdd, n, dt_servo: None


@overload(hook_after_servo, prefer_literal=True, inline="always")
def _hook_after_servo(variant, scfg, sst, sev, n, k, qm, ctrl_state, ref_q, dt_servo, x, i_act, sstate):
    if _safety_model(variant, "hook_after_servo"):
        return hook_after_servo
    return lambda variant, scfg, sst, sev, n, k, qm, ctrl_state, ref_q, dt_servo, x, i_act, sstate: None


@overload(hook_tick_end, prefer_literal=True, inline="always")
def _hook_tick_end(variant, scfg, sst, sev, n, k, x, w_before, i_meas, qm, ctrl_state, gains):
    if _safety_model(variant, "hook_tick_end"):
        return hook_tick_end
    return lambda variant, scfg, sst, sev, n, k, x, w_before, i_meas, qm, ctrl_state, gains: None


@overload(hook_plant, prefer_literal=True, inline="always")
def _hook_plant_compiled(variant, model, pt, pl, xs, i_act, v, dist_row, aux, sst, hs, substeps):
    if _safety_model(variant, "hook_plant"):
        return hook_plant

    def plain(variant, model, pt, pl, xs, i_act, v, dist_row, aux, sst, hs, substeps):
        u = (i_act[0], i_act[1], i_act[2], i_act[3], v[0], v[1], v[2], v[3], dist_row[0], dist_row[1], dist_row[2],
             dist_row[3])  # fmt: skip
        return plant_substeps(model, pt, pl, xs, u, hs, substeps)

    return plain


def _compile_for(safety: bool, law: str):
    """The simulation loop with the drive safety functions on or off (``safety``) and the control law's kernel key
    ``law`` as constants: compiled (numba, cached on disk, keyed by the two) on its first call, and its ``py_func``
    the same source run by the interpreter (the reference path). The plant model (current loop, friction) and the
    record layout (``compact``) are run-time arguments, so the four plant models, the single runs and the sweeps'
    batches share one compiled loop per law (a branch per servo sample on the layout, one per plant evaluation on
    the model: within the noise of benchmarks/bench_sim.py against the constants they were before). The loop's
    body is written here, not inlined from another function: numba's IR-level inlining copies the IR, which cost a
    third of a variant's compile time."""
    variant = MODEL_SAFETY if safety else 0

    # fmt: off
    def loop(pt, pl, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps, delay,
             h, runaway, rec, fail, model, compact, scfg, sst, sev, sstate):
        # fmt: on
        """Simulate ``ref_q.shape[0]`` servo samples. Returns the number of servo samples recorded.

        ``x`` (plant state) and ``ctrl_state`` are advanced in place; ``rec`` (n_servo, N_CH, 4) receives the
        signals (with ``compact``, only the channels the metrics read, in an (n_servo, N_CC, 4)
        array: what the batched sweep engine records); on divergence ``fail`` = [status, tick, axis, value] and the run
        stops. ``pt`` and ``pl`` are the true robot's packed parameters and the plant array ``plant`` as tuples;
        ``model`` is the MODEL_* value of the run (:func:`plant_model`; a run-time value), ``law`` the control law's
        kernel key (:attr:`scaralab.control.laws.ControlLaw.compiled_key`), a compile-time constant of a compiled
        variant; ``cfg``, ``gains`` and ``ctrl_state`` are laid out as that law declares.

        In the safety variants (``safety``; the run's ``model`` ≥ MODEL_SAFETY) ``scfg``, ``sst`` and ``sev`` are the
        safety configuration, state and event arrays (:mod:`scaralab.sim.safety_kernels`), ``ref_q``, ``ref_qd``,
        ``ref_qdd`` are the run's own copies, overwritten row by row with the reference each axis actually follows,
        and ``sstate`` (n_servo, 4) receives the drive-state codes; the plain variants never read them
        (:func:`no_safety_arrays`).
        """
        n_servo = ref_q.shape[0]
        ideal = _is_ideal(model)
        qm = np.zeros(4)
        wm = np.zeros(4)
        i_meas = np.zeros(4)
        i_act = np.zeros(4)
        v = np.zeros(4)
        work = np.zeros((N_WORK, 4))
        aux = np.zeros((3, 4))  # safety: power on, brake lock, brake slip torque of the tick
        for j in range(4):
            aux[0, j] = 1.0
        w_before = np.zeros(4)
        line = np.zeros((max(delay, 1), 4))  # computation-delay line: slot n % delay holds the command of n − delay
        for j in range(4):
            for d in range(line.shape[0]):
                line[d, j] = ctrl_state[j, S_ICMD]
            i_act[j] = ctrl_state[j, S_ICMD]
        hs = h / substeps
        dt_servo = h * ratio
        for n in range(n_servo):
            for sub in range(ratio):
                k = n * ratio + sub
                hook_tick_start(variant, pt, scfg, sst, sev, n, k, x, i_act, ideal, dist[k], qm, ctrl_state, aux)
                if sub == 0:
                    for j in range(4):
                        qj = plant[j, PL_QUANT]
                        qm[j] = math.floor(x[j] / qj) * qj if qj > 0.0 else x[j]
                        wm[j] = x[4 + j]  # read only by an ideal velocity sensor (cfg[C_VEL_MEASURED])
                    hook_reference(variant, scfg, sst, ref_q, ref_qd, ref_qdd, n, dt_servo)
                    law_step(law, cfg, gains, nominal, ctrl_state, qm, wm, ref_q, ref_qd, ref_qdd, n, work)
                    slot = n % line.shape[0]
                    for j in range(4):
                        if delay > 0:
                            i_act[j] = line[slot, j]
                            line[slot, j] = ctrl_state[j, S_ICMD]
                        else:
                            i_act[j] = ctrl_state[j, S_ICMD]
                    hook_after_servo(variant, scfg, sst, sev, n, k, qm, ctrl_state, ref_q, dt_servo, x, i_act, sstate)
                    if compact:
                        for j in range(4):
                            rec[n, CC_Q, j] = x[j]
                            rec[n, CC_TAU, j] = i_act[j] * gains[j, G_KT]
                    else:
                        for j in range(4):
                            rec[n, CH_Q, j] = x[j]
                            rec[n, CH_QD, j] = x[4 + j]
                            rec[n, CH_QM, j] = qm[j]
                            rec[n, CH_WEST, j] = ctrl_state[j, S_WEST]
                            rec[n, CH_ICMD, j] = i_act[j]
                            rec[n, CH_TAU, j] = i_act[j] * gains[j, G_KT]
                            rec[n, CH_TAUFF, j] = ctrl_state[j, S_TAUFF]
                            rec[n, CH_DIST, j] = dist[k, j]
                for j in range(4):
                    i_meas[j] = i_act[j] if ideal else x[8 + j]
                if not ideal:  # with an ideal current loop the voltage stays zero
                    current_step(cfg, gains, ctrl_state, i_act, i_meas, v)
                if sub == 0:
                    if compact:
                        for j in range(4):
                            rec[n, CC_I, j] = i_meas[j]
                    else:
                        for j in range(4):
                            rec[n, CH_I, j] = i_meas[j]
                            rec[n, CH_V, j] = v[j]
                xs = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12], x[13], x[14],
                      x[15])  # fmt: skip
                xs = hook_plant(variant, model, pt, pl, xs, i_act, v, dist[k], aux, sst, hs, substeps)
                for j in range(4):
                    w_before[j] = x[4 + j]
                x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11] = xs[:12]
                x[12], x[13], x[14], x[15] = xs[12], xs[13], xs[14], xs[15]
                hook_tick_end(variant, scfg, sst, sev, n, k, x, w_before, i_meas, qm, ctrl_state, gains)
            for i in range(N_X):
                if not math.isfinite(x[i]):
                    fail[0] = STATUS_NONFINITE
                    fail[1] = (n + 1) * ratio
                    fail[2] = i % 4
                    fail[3] = x[i]
                    return n + 1
            for j in range(4):
                if abs(x[4 + j]) > runaway[j]:
                    fail[0] = STATUS_RUNAWAY
                    fail[1] = (n + 1) * ratio
                    fail[2] = j
                    fail[3] = x[4 + j]
                    return n + 1
        return n_servo

    _own_cache_name(loop, "safety" if safety else "plain", law, loop_sources_digest())
    return _jit(loop)


@functools.lru_cache(maxsize=None)
def loop_sources_digest() -> str:
    """A digest of the sources a compiled loop is built of beyond its law's (which :attr:`ControlLaw.compiled_key`
    holds): this file and the safety kernels. Part of every loop variant's cache name (and of the sweeps' batch
    loops, which call :func:`run_loop`): numba's disk cache checks only the file of the cached function, so without
    it an edit of the safety kernels — or, for a batch loop, of this file — would leave a stale compiled loop in
    use (a sweep's safety runs then differed from ``simulate``'s after the power-off change of issue 23)."""
    return source_digest(__file__, sk.__file__)


@functools.lru_cache(maxsize=None)
def _variant(safety: bool, law: str):
    return _compile_for(bool(safety), str(law))


def is_safety_model(model: int) -> bool:
    """Whether a MODEL_* value (:func:`plant_model`) is a safety variant's: the part of the model a loop variant is
    compiled for (the rest is a run-time argument)."""
    return (int(model) // MODEL_SAFETY) % 2 == 1


# fmt: off
def run_loop(pt, pl, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps, delay,
             h, runaway, rec, fail, model, safety, law, compact, scfg, sst, sev, sstate):
    # fmt: on
    """The loop of the variant (``safety``, ``law``) (see :func:`_compile_for`) for the plant model ``model`` and the
    record layout ``compact``: called from Python, the interpreted reference path; called from compiled code (the
    batched sweep engine) with constant ``safety`` and ``law``, that variant's compiled loop (``model`` and
    ``compact`` may be run-time values there). With ``safety``, ``model`` must be a safety model, without it a plain
    one."""
    if bool(safety) != is_safety_model(model):
        raise ValueError(f"run_loop: plant model {model} with safety={safety}: the model's safety part must agree")
    return _variant(safety, law).py_func(pt, pl, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd,
                                          dist, ratio, substeps, delay, h, runaway, rec, fail, model, compact, scfg,
                                          sst, sev, sstate)  # fmt: skip


@overload(run_loop, prefer_literal=True)
# fmt: off
def _run_loop_compiled(pt, pl, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio,
                       substeps, delay, h, runaway, rec, fail, model, safety, law, compact, scfg, sst, sev, sstate):
    # fmt: on
    if not (isinstance(safety, types.BooleanLiteral) and isinstance(law, types.StringLiteral)):
        raise TypingError("run_loop: safety and law must be compile-time constants")
    variant = _variant(safety.literal_value, law.literal_value)

    # fmt: off
    def impl(pt, pl, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps, delay,
             h, runaway, rec, fail, model, safety, law, compact, scfg, sst, sev, sstate):
        return variant(pt, pl, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio,
                       substeps, delay, h, runaway, rec, fail, model, compact, scfg, sst, sev, sstate)
    # fmt: on

    return impl


def loop_cache_present() -> bool:
    """Whether numba's disk cache holds a compiled loop (a first run on a machine compiles the variants it uses,
    about 10–25 s each; later processes load them)."""
    cache = Path(numba_cache_dir() or Path(__file__).with_name("__pycache__"))
    return any(cache.rglob("engine._compile_for.locals.loop_*.nbi"))


def numba_cache_dir() -> str:
    """numba's cache directory when set (NUMBA_CACHE_DIR), else "" (the package's __pycache__ folders)."""
    return nb.config.CACHE_DIR or ""


def variant_cached(model: int, law: str) -> bool:
    """Whether numba's disk cache already holds the loop variant of the plant model ``model`` (its safety part),
    and ``law`` for this source (read from the cache's index, as numba's own look-up would; False when it
    cannot be read)."""
    from numba.core.serialize import dumps

    loop = _variant(is_safety_model(model), str(law))
    try:
        index = loop._cache._cache_file._load_index()
        cells = tuple(c.cell_contents for c in loop.py_func.__closure__)
        want = hashlib.sha256(dumps(cells)).hexdigest()
        return any(key[2][1] == want for key in index)
    except Exception:  # numba's private layout changed: say "not cached", which only costs a warm-up
        return False


@contextlib.contextmanager
def first_compile(dispatcher):
    """Hold a cross-process lock named by the compiled variant ``dispatcher`` (its module and qualified name, unique
    per variant: :func:`_own_cache_name`) around its first call in this process (when it may compile): two processes
    that need the same variant at once (test workers, a process pool) then compile it once — the second waits and
    loads it from numba's disk cache. No lock once the dispatcher is compiled or loaded here, or where no lock file
    can be made (a read-only cache, no ``fcntl``)."""
    if fcntl is None or getattr(dispatcher, "signatures", True):
        yield
        return
    folder = Path(numba_cache_dir() or Path(__file__).with_name("__pycache__"))
    key = (dispatcher.py_func.__module__, dispatcher.py_func.__qualname__)
    name = hashlib.sha256(repr(key).encode()).hexdigest()[:16]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / f"scaralab-compile-{name}.lock", os.O_CREAT | os.O_RDWR, 0o644)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)


def compiled_loop(model: int, law: str):
    """The compiled loop for a plant model (:func:`plant_model`; only its safety part selects the variant) and a
    control law's kernel key (:attr:`scaralab.control.laws.ControlLaw.compiled_key`), built on first use (only the
    variants a run uses are compiled); the arguments of :func:`run_loop` without ``safety`` and ``law`` (``model``
    and ``compact`` included; the plain variants take the placeholder safety arrays of :func:`no_safety_arrays`)."""
    return _variant(is_safety_model(model), str(law))
