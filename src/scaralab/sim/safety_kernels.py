"""Compiled drive safety functions: what the simulator's loop calls, in its safety variant, tick by tick.

The functions act on three caller-owned arrays (packed by :func:`scaralab.sim.safety.safety_arrays`):

* ``scfg`` (4, N_SC): per-axis configuration (SC_*);
* ``sst`` (5, N_SS): per-axis state (SS_*), and in row ``GLOBAL`` the event count and the request flags;
* ``sev`` (N_EVENTS, 4): the events, one row each: (EV_* kind, base tick, axis, value).

Each axis is in one drive state (DS_*): enabled, stopping (the quick-stop ramp), holding (at rest after a quick stop
that ends holding), braking (at rest, holding until the brake has engaged) or off (power stage off). ``SS_FAULT``
marks a stop caused by a fault (the CiA 402 "Fault reaction active" and "Fault" states). The order inside a tick
is documented in :mod:`scaralab.sim.engine`; ``docs/safety.md`` describes each function.
"""

from __future__ import annotations

import numba as nb

from ..control.layout import G_IMAX, S_WEST
from ..model.kernels import holding_torques_scalars

_jit = nb.njit(cache=True, nogil=True)

# per-axis configuration: scfg[axis, SC_*]
SC_FE_WINDOW = 0  # following-error window [rad | m] (0: off)
SC_FE_SAMPLES = 1  # time-out in servo samples: the fault comes on the (n + 1)-th sample outside
SC_SOFT = 2  # 1: soft position limits on
SC_QLO = 3
SC_QHI = 4
SC_VMAX = 5  # velocity limit [rad/s | m/s] (0: off)
SC_I2T = 6  # 1: i²t model on
SC_I_CONT = 7  # continuous current [A]
SC_DECAY = 8  # exp(−h/τ_thermal): the thermal load's decay per base tick
SC_DERATE = 9  # thermal load at which the current limit folds back
SC_TRIP = 10  # thermal load at which the axis trips
SC_I_DERATE = 11  # folded-back current limit [A]
SC_DECEL = 12  # quick-stop deceleration [rad/s² | m/s²]
SC_HOLD_END = 13  # 1: a quick stop ends holding the axis (CiA 402 quick-stop option 6); 0: power off (option 2)
SC_COAST = 14  # 1: fault reaction = power off at once (fault-reaction option 0); 0: quick-stop ramp (option 2)
SC_BRAKE = 15  # 1: the axis has a holding brake
SC_BRAKE_TORQUE = 16  # its holding (and slipping) torque [N·m | N]
SC_BRAKE_TICKS = 17  # base ticks from the brake command to the brake engaged
SC_STO = 18  # 1: the STO request acts on this axis
SC_KT = 19  # the true torque constant (the holding check uses the torque actually applied)
SC_STOP_ALL = 20  # 1: a stop of any axis stops all (same in every row)
SC_STO_TICK = 21  # base tick of the STO request (−1: none; same in every row)
SC_QS_SAMPLE = 22  # servo sample of the quick-stop request (−1: none; same in every row)
N_SC = 23

# per-axis state: sst[axis, SS_*]
SS_STATE = 0  # DS_*
SS_FAULT = 1  # 1: stopping or off because of a fault
SS_FE_COUNT = 2  # consecutive servo samples outside the following-error window
SS_LAMBDA = 3  # thermal load (1 = the steady state at the continuous current)
SS_DERATED = 4  # 1: current limit folded back
SS_Q0 = 5  # ramp start position
SS_V0 = 6  # ramp start velocity
SS_N0 = 7  # ramp start servo sample
SS_TSTOP = 8  # ramp duration |v0| / a [s]
SS_BRAKE = 9  # B_*
SS_BRAKE_LEFT = 10  # base ticks until the brake engages
SS_LOCKED = 11  # 1: the engaged brake holds the axis at rest
SS_IMAX = 12  # the axis's current limit without derating [A]
N_SS = 13
GLOBAL = 4  # row of sst with the global entries:
G_NEV = 0  # events emitted (more than sev holds: the rest are counted, not kept)
G_STO_DONE = 1
G_QS_DONE = 2
# what the loop must call, so that a run in which nothing has happened yet costs little more than a plain one:
G_TICK = 3  # 1: tick_start has work (an STO request pending, a power stage off, a brake commanded)
G_PLANT = 4  # 1: the plant needs its safety form (an axis powered off, a brake engaging or engaged)
G_END = 5  # 1: tick_end has work (an i²t model on, a brake commanded)
G_REF = 6  # 1: an axis has left the trajectory (active_reference has work)

# drive states
DS_ENABLED = 0
DS_STOPPING = 1
DS_HOLDING = 2
DS_BRAKING = 3
DS_OFF = 4

# brake states
B_RELEASED = 0
B_ENGAGING = 1
B_ENGAGED = 2

# event kinds: sev[i, 0]
EV_FOLLOWING_ERROR = 1  # value: the error
EV_POSITION_LIMIT = 2  # value: the measured position
EV_VELOCITY_LIMIT = 3  # value: the velocity estimate
EV_I2T_DERATE = 4  # value: the thermal load
EV_I2T_RESTORED = 5  # value: the thermal load
EV_I2T_TRIP = 6  # value: the thermal load
EV_QUICK_STOP = 7  # ramp started (no fault); value: the start velocity
EV_FAULT_REACTION = 8  # ramp started by a fault; value: the start velocity
EV_STOP_ALL = 9  # the axis stopped because another one did; value: that axis
EV_STOPPED = 10  # ramp ended at rest; value: the stop position
EV_BRAKE_ENGAGED = 11  # value: the velocity
EV_BRAKE_HOLDING = 12  # the brake holds the axis at rest; value: the position
EV_BRAKE_SLIP = 13  # the holding torque needed exceeds the brake's; value: that torque
EV_POWER_OFF = 14  # value: the velocity
EV_STO = 15  # safe torque off; value: the velocity
EV_QUICK_STOP_REQUEST = 16  # an external quick-stop request; value: the start velocity
N_CH_SAFETY = 4  # recorded per servo sample: active reference q, q̇, q̈ and the drive-state code
SR_Q = 0
SR_QD = 1
SR_QDD = 2
SR_STATE = 3  # DS_* + 8·fault
N_EVENTS = 256


@_jit
def emit(sst, sev, kind, tick, axis, value):
    """Append an event (kept while ``sev`` has room; counted always)."""
    n = int(sst[GLOBAL, G_NEV])
    if n < sev.shape[0]:
        sev[n, 0] = kind
        sev[n, 1] = tick
        sev[n, 2] = axis
        sev[n, 3] = value
    sst[GLOBAL, G_NEV] = n + 1


@_jit
def _start_ramp(scfg, sst, sev, j, n, tick, q, w, kind):
    """Axis j starts the quick-stop ramp at servo sample n from position q and velocity w."""
    sst[j, SS_STATE] = DS_STOPPING
    sst[GLOBAL, G_REF] = 1.0
    sst[j, SS_Q0] = q
    sst[j, SS_V0] = w
    sst[j, SS_N0] = n
    sst[j, SS_TSTOP] = abs(w) / scfg[j, SC_DECEL]
    emit(sst, sev, kind, tick, j, w)


@_jit
def _command_brake(scfg, sst, j):
    """Command axis j's brake (if it has one): it engages SC_BRAKE_TICKS base ticks later (at least one)."""
    if scfg[j, SC_BRAKE] != 0.0 and sst[j, SS_BRAKE] == B_RELEASED:
        sst[j, SS_BRAKE] = B_ENGAGING
        sst[j, SS_BRAKE_LEFT] = scfg[j, SC_BRAKE_TICKS]
        sst[GLOBAL, G_TICK] = 1.0
        sst[GLOBAL, G_PLANT] = 1.0
        sst[GLOBAL, G_END] = 1.0


@_jit
def power_off(scfg, sst, sev, j, tick, x):
    """Axis j's power stage turns off: no torque from now on, the winding open (its current stops) and, if the axis
    has one, the brake commanded."""
    sst[j, SS_STATE] = DS_OFF
    sst[GLOBAL, G_TICK] = 1.0
    sst[GLOBAL, G_PLANT] = 1.0
    sst[GLOBAL, G_REF] = 1.0
    x[8 + j] = 0.0
    emit(sst, sev, EV_POWER_OFF, tick, j, x[4 + j])
    _command_brake(scfg, sst, j)


@_jit
def _stop_others(scfg, sst, sev, j, n, tick, qm, ctrl_state):
    """With stop_all, every other enabled axis starts its quick stop (axis j stopped)."""
    if scfg[0, SC_STOP_ALL] == 0.0:
        return
    for i in range(4):
        if i != j and sst[i, SS_STATE] == DS_ENABLED:
            emit(sst, sev, EV_STOP_ALL, tick, i, j)
            _start_ramp(scfg, sst, sev, i, n, tick, qm[i], ctrl_state[i, S_WEST], EV_QUICK_STOP)


@_jit
def react(scfg, sst, sev, j, n, tick, qm, ctrl_state, fault, kind, value, x):
    """A safety function of axis j tripped (event ``kind`` with ``value``) at base tick ``tick`` (servo sample n).

    A fault (following error, i²t) leads to the fault reaction: the quick-stop ramp, or with SC_COAST power off at
    once; a limit (position, velocity) to a quick stop. With stop_all the other axes quick-stop too.
    """
    st = sst[j, SS_STATE]
    if st == DS_OFF:
        return
    emit(sst, sev, kind, tick, j, value)
    if fault:
        if sst[j, SS_FAULT] != 0.0:
            return
        sst[j, SS_FAULT] = 1.0
        if scfg[j, SC_COAST] != 0.0:
            power_off(scfg, sst, sev, j, tick, x)
        elif st == DS_ENABLED or st == DS_HOLDING:
            _start_ramp(scfg, sst, sev, j, n, tick, qm[j], ctrl_state[j, S_WEST], EV_FAULT_REACTION)
        # stopping or braking already: the ramp goes on, and the stop now ends in power off (the fault state)
    elif st == DS_ENABLED:
        _start_ramp(scfg, sst, sev, j, n, tick, qm[j], ctrl_state[j, S_WEST], EV_QUICK_STOP)
    else:
        return
    _stop_others(scfg, sst, sev, j, n, tick, qm, ctrl_state)


@_jit
def active_reference(scfg, sst, ref_q, ref_qd, ref_qdd, n, dt):
    """Row n of the run's reference copies ← the reference each axis follows at servo sample n: the trajectory
    (already there) while enabled, else the quick-stop ramp q0 + v0·τ − ½·a·sgn(v0)·τ² (τ = time since the ramp
    began) up to standstill at τ_stop = |v0|/a, and its end point after it."""
    for j in range(4):
        if sst[j, SS_STATE] == DS_ENABLED:
            continue
        q0 = sst[j, SS_Q0]
        v0 = sst[j, SS_V0]
        ts = sst[j, SS_TSTOP]
        a = scfg[j, SC_DECEL] * (1.0 if v0 > 0.0 else -1.0)
        tau = (n - sst[j, SS_N0]) * dt
        if tau < ts:
            ref_q[n, j] = q0 + v0 * tau - 0.5 * a * tau * tau
            ref_qd[n, j] = v0 - a * tau
            ref_qdd[n, j] = -a
        else:
            ref_q[n, j] = q0 + 0.5 * v0 * ts
            ref_qd[n, j] = 0.0
            ref_qdd[n, j] = 0.0


@_jit
def monitor(scfg, sst, sev, n, tick, qm, ctrl_state, rq, dt, x):
    """The servo-rate safety functions at sample n, after the servo step: ramp progress, quick-stop request,
    following error, soft position limits, velocity limit. Their reactions act from the next servo sample."""
    for j in range(4):  # ramps that reached standstill
        if sst[j, SS_STATE] == DS_STOPPING and (n - sst[j, SS_N0]) * dt >= sst[j, SS_TSTOP]:
            emit(sst, sev, EV_STOPPED, tick, j, sst[j, SS_Q0] + 0.5 * sst[j, SS_V0] * sst[j, SS_TSTOP])
            if sst[j, SS_FAULT] == 0.0 and scfg[j, SC_HOLD_END] != 0.0:
                sst[j, SS_STATE] = DS_HOLDING
            elif scfg[j, SC_BRAKE] != 0.0:
                sst[j, SS_STATE] = DS_BRAKING  # hold in closed loop until the brake has engaged, then power off
                _command_brake(scfg, sst, j)
            else:
                power_off(scfg, sst, sev, j, tick, x)
    qs = scfg[0, SC_QS_SAMPLE]
    if qs >= 0.0 and n >= qs and sst[GLOBAL, G_QS_DONE] == 0.0:
        sst[GLOBAL, G_QS_DONE] = 1.0
        for j in range(4):
            if sst[j, SS_STATE] == DS_ENABLED:
                _start_ramp(scfg, sst, sev, j, n, tick, qm[j], ctrl_state[j, S_WEST], EV_QUICK_STOP_REQUEST)
    for j in range(4):
        st = sst[j, SS_STATE]
        if st == DS_OFF:
            continue
        win = scfg[j, SC_FE_WINDOW]
        if win > 0.0 and sst[j, SS_FAULT] == 0.0:
            e = rq[n, j] - qm[j]
            if abs(e) > win:
                sst[j, SS_FE_COUNT] += 1.0
                if sst[j, SS_FE_COUNT] > scfg[j, SC_FE_SAMPLES]:
                    react(scfg, sst, sev, j, n, tick, qm, ctrl_state, True, EV_FOLLOWING_ERROR, e, x)
                    continue
            else:
                sst[j, SS_FE_COUNT] = 0.0
        if sst[j, SS_STATE] != DS_ENABLED:
            continue
        if scfg[j, SC_SOFT] != 0.0 and (qm[j] < scfg[j, SC_QLO] or qm[j] > scfg[j, SC_QHI]):
            react(scfg, sst, sev, j, n, tick, qm, ctrl_state, False, EV_POSITION_LIMIT, qm[j], x)
            continue
        w = ctrl_state[j, S_WEST]
        if scfg[j, SC_VMAX] > 0.0 and abs(w) > scfg[j, SC_VMAX]:
            react(scfg, sst, sev, j, n, tick, qm, ctrl_state, False, EV_VELOCITY_LIMIT, w, x)


@_jit
def tick_start(scfg, sst, sev, pt, n, tick, x, i_act, ideal, dist_row, qm, ctrl_state, aux):
    """Before the plant step of base tick ``tick``: the STO request, the brakes (engaging, holding, slipping) and
    the power stages. Fills ``aux`` (3, 4): power on (1) / off (0), brake lock (1) / free (0), brake slip torque;
    zeroes the current command of powered-off axes. Called while ``sst[GLOBAL, G_TICK]`` is set (until then
    ``aux`` keeps its initial power on, free, no torque)."""
    for j in range(4):  # brakes commanded in earlier ticks count down (one commanded now starts next tick)
        if sst[j, SS_BRAKE] == B_ENGAGING:
            sst[j, SS_BRAKE_LEFT] -= 1.0
            if sst[j, SS_BRAKE_LEFT] <= 0.0:
                sst[j, SS_BRAKE] = B_ENGAGED
                emit(sst, sev, EV_BRAKE_ENGAGED, tick, j, x[4 + j])
                if sst[j, SS_STATE] == DS_BRAKING:
                    power_off(scfg, sst, sev, j, tick, x)
    sto = scfg[0, SC_STO_TICK]
    if sto >= 0.0 and tick >= sto and sst[GLOBAL, G_STO_DONE] == 0.0:
        sst[GLOBAL, G_STO_DONE] = 1.0
        for j in range(4):
            if scfg[j, SC_STO] != 0.0 and sst[j, SS_STATE] != DS_OFF:
                emit(sst, sev, EV_STO, tick, j, x[4 + j])
                power_off(scfg, sst, sev, j, tick, x)
        for j in range(4):
            if scfg[j, SC_STO] != 0.0:
                _stop_others(scfg, sst, sev, j, n, tick, qm, ctrl_state)
                break
    for j in range(4):
        on = sst[j, SS_STATE] != DS_OFF
        if not on:
            i_act[j] = 0.0
        aux[0, j] = 1.0 if on else 0.0
        aux[1, j] = sst[j, SS_LOCKED]
        aux[2, j] = 0.0
    any_engaged = False
    for j in range(4):
        if sst[j, SS_BRAKE] == B_ENGAGED:
            any_engaged = True
            if sst[j, SS_LOCKED] == 0.0 and x[4 + j] == 0.0:  # engaged on an axis at rest: it holds
                sst[j, SS_LOCKED] = 1.0
                aux[1, j] = 1.0
    if not any_engaged:
        return
    # the torque each motor applies this tick (the held current), plus the disturbance; friction is zero at rest
    t0 = _applied(scfg, aux, x, i_act, ideal, dist_row, 0)
    t1 = _applied(scfg, aux, x, i_act, ideal, dist_row, 1)
    t2 = _applied(scfg, aux, x, i_act, ideal, dist_row, 2)
    t3 = _applied(scfg, aux, x, i_act, ideal, dist_row, 3)
    need = holding_torques_scalars(
        pt, x[1], x[2], x[4], x[5], x[6], t0, t1, t2, t3, aux[1, 0], aux[1, 1], aux[1, 2], aux[1, 3]
    )
    for j in range(4):
        if sst[j, SS_BRAKE] != B_ENGAGED:
            continue
        tb = scfg[j, SC_BRAKE_TORQUE]
        w = x[4 + j]
        if sst[j, SS_LOCKED] != 0.0:
            if abs(need[j]) > tb:  # the load exceeds what the brake holds: it slips, braking against the load
                sst[j, SS_LOCKED] = 0.0
                aux[1, j] = 0.0
                aux[2, j] = tb if need[j] > 0.0 else -tb
                emit(sst, sev, EV_BRAKE_SLIP, tick, j, need[j])
        else:
            aux[2, j] = -tb if w > 0.0 else tb  # kinetic: opposes the motion


@_jit
def _applied(scfg, aux, x, i_act, ideal, dist_row, j):
    cur = i_act[j] if ideal else x[8 + j]
    return scfg[j, SC_KT] * cur * aux[0, j] + dist_row[j]


@_jit
def tick_end(scfg, sst, sev, n, tick, x, w_before, i_meas, qm, ctrl_state, gains):
    """After the plant step of base tick ``tick``: a slipping brake that stopped the axis locks it; the i²t
    thermal load advances with the tick's current, derating or restoring the current limit and tripping the
    axis."""
    for j in range(4):
        if sst[j, SS_BRAKE] != B_ENGAGED:
            continue
        if sst[j, SS_LOCKED] != 0.0:
            x[4 + j] = 0.0
        elif w_before[j] != 0.0 and x[4 + j] * w_before[j] <= 0.0:
            x[4 + j] = 0.0  # the velocity crossed zero within the tick: the brake sticks
            sst[j, SS_LOCKED] = 1.0
            emit(sst, sev, EV_BRAKE_HOLDING, tick + 1, j, x[j])
    for j in range(4):
        if scfg[j, SC_I2T] == 0.0:
            continue
        r = i_meas[j] / scfg[j, SC_I_CONT]
        d = scfg[j, SC_DECAY]
        lam = sst[j, SS_LAMBDA] * d + r * r * (1.0 - d)
        sst[j, SS_LAMBDA] = lam
        if sst[j, SS_DERATED] == 0.0:
            if lam >= scfg[j, SC_DERATE] and scfg[j, SC_DERATE] < scfg[j, SC_TRIP]:
                sst[j, SS_DERATED] = 1.0
                gains[j, G_IMAX] = min(scfg[j, SC_I_DERATE], sst[j, SS_IMAX])
                emit(sst, sev, EV_I2T_DERATE, tick + 1, j, lam)
        elif lam < 0.95 * scfg[j, SC_DERATE]:
            sst[j, SS_DERATED] = 0.0
            gains[j, G_IMAX] = sst[j, SS_IMAX]
            emit(sst, sev, EV_I2T_RESTORED, tick + 1, j, lam)
        if lam >= scfg[j, SC_TRIP] and sst[j, SS_FAULT] == 0.0:
            react(scfg, sst, sev, j, n, tick + 1, qm, ctrl_state, True, EV_I2T_TRIP, lam, x)


@_jit
def drive_state_code(sst, j):
    """The recorded drive-state code of axis j: DS_* + 8·fault."""
    return sst[j, SS_STATE] + 8.0 * sst[j, SS_FAULT]
