"""A per-axis disturbance observer (DOB) on the independent cascade: the classic alternative to computed torque for
decoupling independent joints.

Each axis is taken as a nominal inertia J_n driven by its torque plus a lumped disturbance d — the coupling torques
of the other axes, friction, gravity, model error: J_n ω̇ = τ + d. Once per servo sample the observer inverts that
nominal plant on the measured motion and low-passes the result with a Q-filter,

    d̂ = Q(z) [ J_n (ω̂_k − ω̂_{k−1}) / T − τ_{k−1} ],    Q = (binomial low-pass of order 1–3 at f_Q)
    i* = sat(i_cascade − d̂ / K̂_t, i_max)

(ω̂ the velocity estimate, τ_{k−1} = K̂_t i*_{k−1} the torque it commanded one sample earlier), so within the
Q-filter's band the axis behaves as the nominal inertia whatever couples into it. J_n per axis is a constant or
M̂_jj(q) of the nominal robot at the measured pose (``nominal_inertia`` left out). The cascade (its gains, its
velocity and acceleration feedforwards) is the independent cascade's, unchanged: comparisons give the observer the
same feedforwards as the cascades.

A plug-in: this module, one line in the registry (``control/laws/__init__.py``) and one entry in the contract
suite (``tests/contract/laws.py``); the engine, the other laws, the loop analysis and the report are not touched.
"""

from __future__ import annotations

import math
from pathlib import Path

import numba as nb
import numpy as np
from pydantic import Field

from ...model.dynamics import mass_matrix
from ...model.kernels import mass_diagonal_scalars
from ...model.records import Record
from ..blocks import sense
from ..layout import C_DT_SERVO, G_KT, S_ICMD, S_WEST
from . import cascade
from .base import ControlLaw, frequency_response
from .cascade import cascade_currents, cascade_linear, is_scheduled, speed_scales, velocity_feedforward

__all__ = ["AxisDob", "DobGains", "DobLaw", "LAYOUT", "dob_step", "DISTURBANCE_OBSERVER", "MAX_Q_ORDER"]

#: The highest order of the Q-filter.
MAX_Q_ORDER = 3


class AxisDob(Record):
    """The disturbance observer of one axis.

    nominal_inertia : J_n [kg·m² on the rotary axes, kg on Z]; left out (None): M̂_jj(q) of the nominal robot at
        the measured pose, evaluated every servo sample
    cutoff_hz : the Q-filter's cut-off f_Q [Hz] (each of its first-order sections). The default, 40 Hz, is the
        highest on a 20 Hz grid (20–200 Hz) at which the observer on Table 2's cascade keeps the drive tuners' GM ≥
        8 dB and PM ≥ 45° on every rotary axis at the folded pose under the reproduction's realistic conditions
        (shoulder 8.9 dB / 46°; at 80 Hz 7.5 dB / 36°); at the extended pose that cascade is itself within 0.05 dB
        of instability and no cut-off keeps the observer's loop stable there (docs/reproduction.md)
    order : the Q-filter's order (1–3 equal first-order sections)
    enabled : the observer acts on this axis (off: the plain cascade there)
    """

    nominal_inertia: float | None = Field(default=None, gt=0.0)
    cutoff_hz: float = Field(default=40.0, gt=0.0)
    order: int = Field(default=2, ge=1, le=MAX_Q_ORDER)
    enabled: bool = True


class DobGains(Record):
    """Per-axis observers (``[servo.dob.<axis>]`` in a scenario file)."""

    shoulder: AxisDob = AxisDob()
    elbow: AxisDob = AxisDob()
    wrist: AxisDob = AxisDob()
    z: AxisDob = AxisDob()

    def as_tuple(self):
        return (self.shoulder, self.elbow, self.wrist, self.z)


LAYOUT = cascade.LAYOUT.extend(
    gains=(
        ("dob_on", "observer on (1) or off (0)"),
        ("dob_inertia", "J_n [kg·m² or kg]; 0: M̂_jj(q) at the measured pose"),
        ("dob_alpha", "Q-filter coefficient per section, 1 − exp(−2π f_Q T)"),
        ("dob_order", "Q-filter order"),
    ),
    state=(
        ("dob_started", "0 until the observer's first sample"),
        ("dob_wprev", "velocity estimate of the previous sample"),
        ("dob_tprev", "torque commanded at the previous sample [N·m or N]"),
        *((f"dob_z{i}", "Q-filter section output") for i in range(MAX_Q_ORDER)),
    ),
)
G_ON = LAYOUT.g("dob_on")
G_JN = LAYOUT.g("dob_inertia")
G_ALPHA = LAYOUT.g("dob_alpha")
G_ORDER = LAYOUT.g("dob_order")
S_STARTED = LAYOUT.s("dob_started")
S_WPREV = LAYOUT.s("dob_wprev")
S_TPREV = LAYOUT.s("dob_tprev")
S_Z = LAYOUT.s("dob_z0")

_jit = nb.njit(cache=True, nogil=True)
# the step is inlined into each simulator loop variant at the numba IR level (see control/laws/__init__.py)
_jit_step = nb.njit(cache=True, nogil=True, inline="always")


@_jit_step
def dob_step(cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work):
    """One servo sample (base.STEP_SIGNATURE): sensing, the observers' estimates into ``work[4]`` as currents, the
    cascade with them added before its saturation, then the observers' memories."""
    sense(cfg, state, q_meas, qd_meas, ref_q, ref_qdd, n, cascade.S_EPREV)
    dt = cfg[C_DT_SERVO]
    pose = False
    for j in range(4):
        if gains[j, G_ON] != 0.0 and gains[j, G_JN] <= 0.0:
            pose = True
    m0, m1, m2, m3 = 0.0, 0.0, 0.0, 0.0
    if pose:
        m0, m1, m2, m3 = mass_diagonal_scalars(nominal, q_meas[1], q_meas[2])
    for j in range(4):
        work[4, j] = 0.0
        if gains[j, G_ON] == 0.0:
            continue
        w = state[j, S_WEST]
        if state[j, S_STARTED] == 0.0:  # a cold start: no previous sample to difference against
            state[j, S_WPREV] = w
            state[j, S_STARTED] = 1.0
        jn = gains[j, G_JN]
        if jn <= 0.0:
            jn = m0 if j == 0 else (m1 if j == 1 else (m2 if j == 2 else m3))
        x = jn * (w - state[j, S_WPREV]) / dt - state[j, S_TPREV]
        alpha = gains[j, G_ALPHA]
        for k in range(int(gains[j, G_ORDER])):
            state[j, S_Z + k] += alpha * (x - state[j, S_Z + k])
            x = state[j, S_Z + k]
        work[4, j] = -x / gains[j, G_KT]
    cascade_currents(cfg, gains, nominal, state, ref_q, ref_qd, q_meas, n, work, True)
    for j in range(4):
        if gains[j, G_ON] != 0.0:
            state[j, S_WPREV] = state[j, S_WEST]
            state[j, S_TPREV] = gains[j, G_KT] * state[j, S_ICMD]


class DobLaw(ControlLaw):
    name = "dob"
    title = "the independent cascade plus a per-axis disturbance observer (inverse nominal plant, Q-filter)"
    layout = LAYOUT
    tables = ("cascade", "dob")
    params_key = "dob"
    params_type = DobGains
    kernel = "dob"
    kernel_files = (Path(__file__), Path(cascade.__file__))
    c_files = (Path(cascade.__file__).with_suffix(".c"), Path(__file__).with_suffix(".c"))

    def step_function(self):
        return dob_step

    def pack_law(self, config, nominal, gains):
        cascade.INDEPENDENT.pack_law(config, nominal, gains)
        ts = config.servo_period
        for j, ax in enumerate(self.read_params(config).as_tuple()):
            gains[j, G_ON] = 1.0 if ax.enabled else 0.0
            gains[j, G_JN] = ax.nominal_inertia or 0.0
            gains[j, G_ALPHA] = 1.0 - math.exp(-2.0 * math.pi * ax.cutoff_hz * ts)
            gains[j, G_ORDER] = ax.order

    def settle(self, config, nominal, gains, state, q, hold):
        # an observer in steady state estimates the whole holding torque as disturbance (x = −τ at rest), so it
        # supplies the holding current and the speed integrator carries none; an axis without one settles as the
        # plain cascade
        cascade.INDEPENDENT.settle(config, nominal, gains, state, q, hold)
        on = gains[:, G_ON] != 0.0
        tau = gains[:, G_KT] * hold
        state[on, cascade.S_IV] = 0.0
        state[on, S_STARTED] = 1.0
        state[on, S_WPREV] = 0.0
        state[on, S_TPREV] = tau[on]
        for k in range(MAX_Q_ORDER):
            state[on, S_Z + k] = np.where(k < gains[on, G_ORDER], -tau[on], 0.0)

    def inertias(self, config, nominal, q) -> np.ndarray:
        """J_n per axis at rest at ``q``."""
        diag = np.diagonal(mass_matrix(nominal, q))
        return np.array(
            [ax.nominal_inertia or diag[j] for j, ax in enumerate(self.read_params(config).as_tuple())], float
        )

    def linear_controller(self, config, nominal, q):
        ts = config.servo_period
        vff = velocity_feedforward(config, False)
        ff = cascade.INDEPENDENT.feedforward_matrix(config, nominal, q)
        import control as ct  # imported here: python-control takes seconds to import

        casc = cascade_linear(config, ts, vff, ff, name="cascade", output="ic", scales=speed_scales(config, nominal, q))
        kt = np.array([d.motor.torque_constant for d in nominal.drives.as_tuple()])
        jn = self.inertias(config, nominal, q)
        observers = []
        for j, ax in enumerate(self.read_params(config).as_tuple()):
            if ax.enabled:
                a, b, c, d = _observer(jn[j], kt[j], 1.0 - math.exp(-2.0 * math.pi * ax.cutoff_hz * ts), ax.order, ts)
            else:
                a, b, c, d = np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[0.0, 1.0]])
            observers.append(ct.ss(a, b, c, d, ts, inputs=[f"w{j}", f"ic{j}"], outputs=[f"uc{j}"], name=f"dob{j}"))
        signals_in, signals_out = list(casc.input_labels), [f"uc{j}" for j in range(4)]
        return ct.interconnect(
            [casc, *observers],
            inplist=signals_in,
            outlist=signals_out,
            inputs=signals_in,
            outputs=signals_out,
            name=self.name,
        )

    def linear_models(self, config, nominal, poses, w):
        """:meth:`linear_controller` at every pose of ``poses`` at once, with its frequency response on ``w``
        [rad/s]: a list of (A, B, C, D, F) with F (len(w), 4, inputs) = C (zI − A)⁻¹ B + D at z = e^{jωT}. The
        series of the cascade and the observers is assembled by hand (python-control's interconnect took 80 % of a
        tuning evaluation), and F from the cascade's response, computed once (it does not depend on the pose), times
        each observer's; equal to :meth:`linear_controller` (tests/test_dob.py)."""
        ts = config.servo_period
        vff = velocity_feedforward(config, False)
        ff = cascade.INDEPENDENT.feedforward_matrix(config, nominal, poses[0] if len(poses) else np.zeros(4))
        z = np.exp(1j * np.asarray(w, float) * ts)

        def cascade_part(q):
            casc = cascade_linear(config, ts, vff, ff, name="cascade", output="ic",
                                  scales=speed_scales(config, nominal, q))  # fmt: skip
            ac, bc, cc, dc = (np.asarray(m, float) for m in (casc.A, casc.B, casc.C, casc.D))
            return ac, bc, cc, dc, list(casc.input_labels), frequency_response(ac, bc, cc, dc, z)  # inputs -> i_c

        scheduled = is_scheduled(config)  # the cascade's part then depends on the pose too
        part = None if scheduled else cascade_part(poses[0] if len(poses) else np.zeros(4))
        kt = np.array([d.motor.torque_constant for d in nominal.drives.as_tuple()])
        params = self.read_params(config).as_tuple()
        out = []
        for q in poses:
            ac, bc, cc, dc, labels, fc = cascade_part(q) if scheduled else part
            m_in, n_c = bc.shape[1], ac.shape[0]
            jn = self.inertias(config, nominal, q)
            obs = []
            for j, ax in enumerate(params):
                if ax.enabled:
                    alpha = 1.0 - math.exp(-2.0 * math.pi * ax.cutoff_hz * ts)
                    obs.append(_observer(jn[j], kt[j], alpha, ax.order, ts))
                else:
                    obs.append((np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[0.0, 1.0]])))
            n_o = sum(o[0].shape[0] for o in obs)
            ao = np.zeros((n_o, n_o))
            bo_w = np.zeros((n_o, m_in))
            bo_i = np.zeros((n_o, 4))
            co = np.zeros((4, n_o))
            do_w = np.zeros((4, m_in))
            do_i = np.zeros((4, 4))
            f = np.empty((z.size, 4, m_in), complex)
            k = 0
            for j, (a, b, c, d) in enumerate(obs):
                n = a.shape[0]
                col = labels.index(f"w{j}")
                ao[k : k + n, k : k + n] = a
                bo_w[k : k + n, col] = b[:, 0]
                bo_i[k : k + n, j] = b[:, 1]
                co[j, k : k + n] = c[0]
                do_w[j, col], do_i[j, j] = d[0, 0], d[0, 1]
                r = frequency_response(a, b, c, d, z)[:, 0, :]  # (n_w, 2): w_j, i_c,j -> the axis' current command
                f[:, j, :] = r[:, 1:2] * fc[:, j, :]
                f[:, j, col] += r[:, 0]
                k += n
            big_a = np.block([[ac, np.zeros((n_c, n_o))], [bo_i @ cc, ao]])
            big_b = np.vstack([bc, bo_w + bo_i @ dc])
            big_c = np.hstack([do_i @ cc, co])
            big_d = do_w + do_i @ dc
            out.append((big_a, big_b, big_c, big_d, f))
        return out


def _observer(jn: float, kt: float, alpha: float, order: int, ts: float):
    """(A, B, C, D) of one axis' observer from (w, i_c) to the total current command, in the kernel's order of
    updates; states (w_prev, τ_prev, z_1..z_order)."""
    m = 2 + order
    # each section's new output as a row over the states (P) and the input w (q)
    p = np.zeros(m)
    p[0], p[1] = -jn / ts, -1.0
    qw = jn / ts
    rows = []
    for k in range(order):
        pk = (1.0 - alpha) * np.eye(m)[2 + k] + alpha * p
        qk = alpha * qw
        rows.append((pk, qk))
        p, qw = pk, qk
    a = np.zeros((m, m))
    b = np.zeros((m, 2))
    b[0, 0] = 1.0  # w_prev ← w
    a[1] = -p  # τ_prev ← K_t i = K_t i_c − d̂
    b[1] = (-qw, kt)
    for k, (pk, qk) in enumerate(rows):
        a[2 + k] = pk
        b[2 + k, 0] = qk
    c = (-p / kt).reshape(1, m)
    d = np.array([[-qw / kt, 1.0]])
    return a, b, c, d


DISTURBANCE_OBSERVER = DobLaw()
