"""The cascade: position PID → speed PI → current PI per axis (the paper's Table 2 structure), and the same cascade
plus the inverse-dynamics decoupling feedforward (Figs. 6–7) — one law with a feedforward part, two registered
names: ``independent`` (the paper's non-decoupled baseline) and ``decoupled_feedforward``.

Per axis at the servo rate (parallel form; units in :mod:`scaralab.control.servo`):

    e = q_d − q_m,  D ← (T_f D + K_d (e − e⁻)) / (T_f + T)       (filtered derivative, backward Euler)
    ω* = sat(K_pp e + K_pi ∫e + D + k_vff q̇_d, ω_max)               (∫e held while ω* saturates against e)
    i* = sat(s (K_vp (ω* − ω̂) + K_vi ∫(ω* − ω̂)) + i_ff, i_max)      (∫ held likewise)
    i_ff = τ_ff / K̂_t + k_aff ā_d,  τ_ff = M̂(q_d) ā_d + ĉ(q_d, q̇_d) + ĝ   (τ_ff = 0 without decoupling)

with ā_d the low-passed reference acceleration and ω̂ the velocity estimate (:func:`scaralab.control.blocks.sense`);
s = 1 with fixed gains, s = M̂_jj(q_m)/J_s with the speed loop's gain schedule over the pose
(``speed_schedule_inertia`` = J_s: the nominal diagonal inertia at the measured pose, every servo sample).
"""

from __future__ import annotations

from pathlib import Path

import numba as nb
import numpy as np

from ...model.dynamics import gravity, mass_matrix
from ...model.kernels import inverse_dynamics_scalars, mass_diagonal_scalars
from ..blocks import filtered_derivative, pi_antiwindup, sense
from ..layout import C_ANTI_WINDUP, C_DT_SERVO, COMMON, G_IMAX, G_KT, G_WMAX, S_ACCF, S_ICMD, S_TAUFF, S_WEST
from .base import ControlLaw, axes_statespace, safe_div

__all__ = [
    "CascadeLaw",
    "LAYOUT",
    "cascade_currents",
    "cascade_step",
    "cascade_linear",
    "velocity_feedforward",
    "INDEPENDENT",
    "DECOUPLED_FEEDFORWARD",
]

LAYOUT = COMMON.extend(
    gains=(
        ("position_p", "position P [1/s]"),
        ("position_i", "position I [1/s²]"),
        ("position_d", "position D [s]"),
        ("derivative_filter", "D filter time constant [s]"),
        ("speed_p", "speed P [A·s/rad]"),
        ("speed_i", "speed I [A/rad]"),
        ("velocity_feedforward", "fraction of q̇_d into the speed command [-]"),
        ("acceleration_feedforward", "current per rad/s² of ā_d [A·s²/rad]"),
        ("decouple", "inverse-dynamics feedforward on (1) or off (0)"),
        ("speed_schedule", "J_s of the speed loop's gain schedule (0: fixed gains)"),
    ),
    state=(
        ("ip", "position-loop integral"),
        ("eprev", "previous position error"),
        ("df", "filtered derivative"),
        ("iv", "speed-loop integral"),
    ),
)
G_KPP = LAYOUT.g("position_p")
G_KPI = LAYOUT.g("position_i")
G_KPD = LAYOUT.g("position_d")
G_TF = LAYOUT.g("derivative_filter")
G_KVP = LAYOUT.g("speed_p")
G_KVI = LAYOUT.g("speed_i")
G_VFF = LAYOUT.g("velocity_feedforward")
G_AFF = LAYOUT.g("acceleration_feedforward")
G_DEC = LAYOUT.g("decouple")
G_SCHED = LAYOUT.g("speed_schedule")
S_IP = LAYOUT.s("ip")
S_EPREV = LAYOUT.s("eprev")
S_DF = LAYOUT.s("df")
S_IV = LAYOUT.s("iv")

_jit = nb.njit(cache=True, nogil=True)
# the step is inlined into each simulator loop variant at the numba IR level (see control/laws/__init__.py)
_jit_step = nb.njit(cache=True, nogil=True, inline="always")
# the step's parts are inlined into the step at the numba IR level (compiled once per law and cached; the
# simulator's loop variants call the step)
_jit_inline = nb.njit(cache=True, nogil=True, inline="always")


@_jit_inline
def cascade_currents(cfg, gains, nominal, state, ref_q, ref_qd, q_meas, n, work, extra):
    """The cascade's position and speed loops for all axes after the sensing: writes the current command
    ``state[:, S_ICMD]`` and the feedforward torque ``state[:, S_TAUFF]``. With ``extra`` the current
    ``work[4, j]`` is added to each axis' command before its saturation (a law composed on the cascade, such as
    the disturbance observer, puts its correction there; the speed integrator then stops against the total).

    ``work`` rows 0 and 2 carry the model's acceleration input and torque (indexed as work[row, j], not through row
    views: a view is a new array with reference counting, and three of them per sample once cost a fifth of the
    loop's time, benchmarks/bench_sim.py).
    """
    aw = cfg[C_ANTI_WINDUP] != 0.0
    dt = cfg[C_DT_SERVO]
    if gains[0, G_DEC] != 0.0:
        for j in range(4):
            work[0, j] = state[j, S_ACCF]
        work[2, 0], work[2, 1], work[2, 2], work[2, 3] = inverse_dynamics_scalars(
            nominal,
            ref_q[n, 1],
            ref_q[n, 2],
            ref_qd[n, 0],
            ref_qd[n, 1],
            ref_qd[n, 2],
            work[0, 0],
            work[0, 1],
            work[0, 2],
            work[0, 3],
        )
    else:
        for j in range(4):
            work[2, j] = 0.0
    scheduled = False
    for j in range(4):
        if gains[j, G_SCHED] > 0.0:
            scheduled = True
    m0, m1, m2, m3 = 1.0, 1.0, 1.0, 1.0
    if scheduled:
        m0, m1, m2, m3 = mass_diagonal_scalars(nominal, q_meas[1], q_meas[2])
    for j in range(4):
        e = ref_q[n, j] - q_meas[j]
        state[j, S_DF] = filtered_derivative(state[j, S_DF], e, state[j, S_EPREV], gains[j, G_KPD], gains[j, G_TF], dt)
        state[j, S_EPREV] = e
        w_unsat = (
            gains[j, G_KPP] * e + gains[j, G_KPI] * state[j, S_IP] + state[j, S_DF] + gains[j, G_VFF] * ref_qd[n, j]
        )
        w_cmd, state[j, S_IP] = pi_antiwindup(w_unsat, gains[j, G_WMAX], state[j, S_IP], e, dt, aw)
        ev = w_cmd - state[j, S_WEST]
        i_ff = work[2, j] / gains[j, G_KT] + gains[j, G_AFF] * state[j, S_ACCF]
        s = 1.0
        if gains[j, G_SCHED] > 0.0:
            s = (m0 if j == 0 else (m1 if j == 1 else (m2 if j == 2 else m3))) / gains[j, G_SCHED]
        i_unsat = s * (gains[j, G_KVP] * ev + gains[j, G_KVI] * state[j, S_IV]) + i_ff
        if extra:
            i_unsat += work[4, j]
        i_cmd, state[j, S_IV] = pi_antiwindup(i_unsat, gains[j, G_IMAX], state[j, S_IV], ev, dt, aw)
        state[j, S_TAUFF] = work[2, j]
        state[j, S_ICMD] = i_cmd


@_jit_step
def cascade_step(cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work):
    """One servo sample of the cascade (the signature of every law's step: base.STEP_SIGNATURE)."""
    sense(cfg, state, q_meas, qd_meas, ref_q, ref_qdd, n, S_EPREV)
    cascade_currents(cfg, gains, nominal, state, ref_q, ref_qd, q_meas, n, work, False)


def velocity_feedforward(config, decouple: bool) -> np.ndarray:
    """The velocity-feedforward fraction per axis: as set, or (None) 1 with the decoupling feedforward (whose
    torque a speed loop commanded to rest would fight) and 0 for the plain cascade."""
    return np.array(
        [
            (1.0 if decouple else 0.0) if g.velocity_feedforward is None else g.velocity_feedforward
            for g in config.cascade.as_tuple()
        ]
    )


def speed_scales(config, nominal, q) -> np.ndarray:
    """The speed PI's scale s per axis at pose ``q``: M̂_jj(q)/J_s where the axis has a gain schedule, else 1."""
    diag = None
    out = np.ones(4)
    for j, cg in enumerate(config.cascade.as_tuple()):
        if cg.speed_schedule_inertia is not None:
            diag = np.diagonal(mass_matrix(nominal, q)) if diag is None else diag
            out[j] = diag[j] / cg.speed_schedule_inertia
    return out


def is_scheduled(config) -> bool:
    """Some axis' speed loop has a gain schedule over the pose."""
    return any(cg.speed_schedule_inertia is not None for cg in config.cascade.as_tuple())


def cascade_linear(config, ts: float, vff: np.ndarray, ff: np.ndarray, *, name: str = "cascade", output: str = "uc",
                   scales: np.ndarray | None = None):  # fmt: skip
    """The cascade's four axes at the servo rate as one discrete ``StateSpace`` (inputs base.LINEAR_INPUTS per
    axis, outputs ``{output}{j}``: the current command). ``ff`` (4, 4) maps the low-passed reference accelerations f
    to the current feedforward i_ff = ff @ f. States per axis: the filtered derivative, the previous error, the
    position integral and the speed integral (the kernel's order of updates); an integral whose gain is zero is
    left out (the kernel's integrator then reaches no output: kept, it would be a pole at z = 1 that no signal
    excites, which a stability test would count and a frequency response at ω = 0 could not be evaluated with).
    ``scales``: the speed PI's scale s per axis (:func:`speed_scales`; None: 1)."""
    blocks = []
    for j, cg in enumerate(config.cascade.as_tuple()):
        al = cg.derivative_filter / (cg.derivative_filter + ts)
        be = cg.position_d / (cg.derivative_filter + ts)
        kpp, kpi, kvp, kvi = cg.position_p, cg.position_i, cg.speed_p, cg.speed_i
        # per-axis inputs (e, w, qde, qdf, f): ω* = (kpp + be) e + al D⁻ − be e⁻ + kpi ∫e + vff qdf, ev = ω* − w
        ev_x = np.array([al, -be, kpi, 0.0])
        ev_u = np.array([kpp + be, -1.0, 0.0, vff[j], 0.0])
        a = np.array([[al, -be, 0, 0], [0, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) + np.outer([0, 0, 0, ts], ev_x)
        b = np.array([[be, 0, 0, 0, 0], [1, 0, 0, 0, 0], [ts, 0, 0, 0, 0], [0, 0, 0, 0, 0]]) + np.outer(
            [0, 0, 0, ts], ev_u
        )
        s = 1.0 if scales is None else float(scales[j])
        c = s * (kvp * ev_x + np.array([0, 0, 0, kvi]))
        keep = [0, 1] + ([2] if kpi != 0.0 else []) + ([3] if kvi != 0.0 else [])
        blocks.append((a[np.ix_(keep, keep)], b[keep], c[keep], s * kvp * ev_u))
    return axes_statespace(blocks, ts, name=name, ff=ff, output=output)


class CascadeLaw(ControlLaw):
    """The cascade, with (``decouple``) or without the inverse-dynamics decoupling feedforward."""

    layout = LAYOUT
    tables = ("cascade",)
    kernel = "cascade"
    pose_independent_feedback = True
    kernel_files = (Path(__file__),)
    c_files = (Path(__file__).with_suffix(".c"),)

    def __init__(self, name: str, title: str, *, decouple: bool):
        self.name, self.title, self.decouple = name, title, decouple

    def step_function(self):
        return cascade_step

    def pack_law(self, config, nominal, gains):
        vff = velocity_feedforward(config, self.decouple)
        for j, cg in enumerate(config.cascade.as_tuple()):
            g = gains[j]
            g[G_KPP], g[G_KPI], g[G_KPD], g[G_TF] = cg.position_p, cg.position_i, cg.position_d, cg.derivative_filter
            g[G_KVP], g[G_KVI] = cg.speed_p, cg.speed_i
            g[G_VFF] = vff[j]
            g[G_AFF] = cg.acceleration_feedforward
            g[G_DEC] = 1.0 if self.decouple else 0.0
            g[G_SCHED] = cg.speed_schedule_inertia or 0.0

    def settle(self, config, nominal, gains, state, q, hold):
        # the speed integrator carries the holding current the law does not supply: all of it in the plain cascade,
        # the difference from the nominal Ĝ/K̂_t with the decoupling feedforward
        supplied = gravity(nominal, q) / gains[:, G_KT] if self.decouple else 0.0
        state[:, S_IV] = safe_div(hold - supplied, gains[:, G_KVI] * speed_scales(config, nominal, q))

    def feedforward_matrix(self, config, nominal, q) -> np.ndarray:
        """i_ff = F f at rest at q: the acceleration feedforward plus, decoupled, K̂_t⁻¹ M̂(q)."""
        ff = np.diag([g.acceleration_feedforward for g in config.cascade.as_tuple()])
        if self.decouple:
            kt = np.array([d.motor.torque_constant for d in nominal.drives.as_tuple()])
            ff = ff + mass_matrix(nominal, q) / kt[:, None]
        return ff

    def linear_controller(self, config, nominal, q):
        vff = velocity_feedforward(config, self.decouple)
        return cascade_linear(config, config.servo_period, vff, self.feedforward_matrix(config, nominal, q),
                              scales=speed_scales(config, nominal, q))  # fmt: skip

    def feedback_independent_of_pose(self, config) -> bool:
        return not is_scheduled(config)


INDEPENDENT = CascadeLaw(
    "independent",
    "independent-joint cascade (position PID → speed PI → current PI), the paper's non-decoupled baseline",
    decouple=False,
)
DECOUPLED_FEEDFORWARD = CascadeLaw(
    "decoupled_feedforward",
    "the cascade plus the inverse-dynamics decoupling feedforward (low-passed acceleration), Figs. 6–7",
    decouple=True,
)
