"""The servo metrics of one run as one compiled pass over its samples.

:func:`scaralab.analysis.run_metrics` (one result) and the batched sweep engine (thousands of runs inside one
compiled call) both compute their figures here, with the same operations in the same order, so a sample of a sweep
and a single ``simulate`` + ``run_metrics`` of the same scenario agree to the last bit
(``tests/test_sweeps.py::test_sample_equals_single_simulate``).

Sums run sample by sample in time order (not numpy's pairwise summation); the figures are defined in
:class:`scaralab.analysis.metrics.AxisMetrics`.
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["N_AXIS_METRICS", "N_TOOL_METRICS", "N_TRIG", "metrics_kernel", "reference_trig", "MOVING"]

#: columns of ``out`` (the order of AxisMetrics' fields)
M_PEAK, M_RMS, M_PEAK_COUNTS, M_RMS_COUNTS, M_PEAK_UM, M_RMS_UM, M_END, M_OVERSHOOT, M_SETTLING = range(9)
M_PEAK_TORQUE, M_RMS_TORQUE, M_PEAK_CURRENT, M_RMS_CURRENT = range(9, 13)
N_AXIS_METRICS = 13
N_TOOL_METRICS = 2  # peak, RMS of the XY tool error [µm]
#: |Δq_ref| below this counts as "the axis does not move"
MOVING = 1e-12


#: columns of reference_trig's output: cos and sin of the cumulative reference angles θS, θS+θE, θS+θE+θW
N_TRIG = 6
_SMALL = 1e-3  # below this |δ| [rad], sin δ and 1 − cos δ come from their series (exact to the last bit)


@nb.njit(cache=True, nogil=True)
def reference_trig(q_ref, out):
    """out[k] = (cos a1, sin a1, cos a2, sin a2, cos a3, sin a3) with a1 = θS, a2 = a1 + θE, a3 = a2 + θW of
    reference sample k: what the lever arms and the tool error need of the reference (computed once per reference;
    a sweep shares it between the runs on one reference)."""
    for k in range(q_ref.shape[0]):
        a1 = q_ref[k, 0]
        a2 = a1 + q_ref[k, 1]
        a3 = a2 + q_ref[k, 2]
        out[k, 0] = math.cos(a1)
        out[k, 1] = math.sin(a1)
        out[k, 2] = math.cos(a2)
        out[k, 3] = math.sin(a2)
        out[k, 4] = math.cos(a3)
        out[k, 5] = math.sin(a3)


@nb.njit(cache=True, nogil=True)
def _sin_versin(d):
    """(sin δ, 1 − cos δ) without cancellation: Taylor series for |δ| < 1e-3 (the first omitted terms, δ⁹/9! and
    δ¹⁰/10!, are below 1e-33), else sin δ and 2 sin²(δ/2)."""
    if abs(d) < _SMALL:
        d2 = d * d
        s = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
        v = 0.5 * d2 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
        return s, v
    h = math.sin(0.5 * d)
    return math.sin(d), 2.0 * h * h


# fmt: off
@nb.njit(cache=True, nogil=True)
def metrics_kernel(t, q_ref, q, torque, current, trig, quanta, lengths, move_end, settle_counts, settle_hold,
                   end_window, out, tool):
    # fmt: on
    """Fill ``out`` (4, N_AXIS_METRICS) and ``tool`` (N_TOOL_METRICS,) from the samples of one run.

    t (n,), q_ref, q, torque, current (n, 4) any layout; trig (n, N_TRIG) from :func:`reference_trig` of q_ref;
    quanta (4,) encoder counts [rad or m]; lengths (3,) link lengths [m]; move_end, settle_hold, end_window [s];
    settle_counts [counts]. n ≥ 1.

    The XY tool error is FK(q_ref) − FK(q) = Σᵢ lᵢ·(cos Aᵢ·(1 − cos δᵢ) − sin Aᵢ·sin δᵢ, sin Aᵢ·(1 − cos δᵢ) +
    cos Aᵢ·sin δᵢ), Aᵢ the cumulative reference angle and δᵢ the cumulative joint error: the difference taken
    exactly, without subtracting two tool positions (which would leave ~1e-16 m of rounding in a µm figure).
    """
    n = t.shape[0]
    for j in range(4):
        for m in range(N_AXIS_METRICS):
            out[j, m] = 0.0
    t_tail = t[n - 1] - end_window
    n_tail = 0
    tol = 1e-9 * settle_hold
    tool_peak = 0.0
    tool_sq = 0.0
    # per-axis running state of overshoot and settling
    past = [-math.inf, -math.inf, -math.inf, -math.inf]
    run_start = [-1, -1, -1, -1]
    first_after = -1
    settled = [math.nan, math.nan, math.nan, math.nan]
    direction = [0.0, 0.0, 0.0, 0.0]
    still = [False, False, False, False]
    for j in range(4):
        dq = q_ref[n - 1, j] - q_ref[0, j]
        direction[j] = 1.0 if dq > 0 else (-1.0 if dq < 0 else 0.0)
        still[j] = abs(dq) < MOVING
    for k in range(n):
        tk = t[k]
        # lever arms at the reference pose: XY distance from each rotary axis to the tool point
        c1, s1, c2, s2, c3, s3 = trig[k, 0], trig[k, 1], trig[k, 2], trig[k, 3], trig[k, 4], trig[k, 5]
        x1 = lengths[0] * c1
        y1 = lengths[0] * s1
        x2 = x1 + lengths[1] * c2
        y2 = y1 + lengths[1] * s2
        xt = x2 + lengths[2] * c3
        yt = y2 + lengths[2] * s3
        arm0 = math.sqrt(xt * xt + yt * yt)
        arm1 = math.sqrt((xt - x1) * (xt - x1) + (yt - y1) * (yt - y1))
        arm2 = math.sqrt((xt - x2) * (xt - x2) + (yt - y2) * (yt - y2))
        # tool error: the exact difference of the two tool points (see above)
        d1 = q_ref[k, 0] - q[k, 0]
        d2 = d1 + (q_ref[k, 1] - q[k, 1])
        d3 = d2 + (q_ref[k, 2] - q[k, 2])
        sn1, vs1 = _sin_versin(d1)
        sn2, vs2 = _sin_versin(d2)
        sn3, vs3 = _sin_versin(d3)
        dx = lengths[0] * (c1 * vs1 - s1 * sn1) + lengths[1] * (c2 * vs2 - s2 * sn2)
        dx += lengths[2] * (c3 * vs3 - s3 * sn3)
        dy = lengths[0] * (s1 * vs1 + c1 * sn1) + lengths[1] * (s2 * vs2 + c2 * sn2)
        dy += lengths[2] * (s3 * vs3 + c3 * sn3)
        d = math.sqrt(dx * dx + dy * dy) * 1e6
        if d > tool_peak:
            tool_peak = d
        tool_sq += d * d
        tail = tk >= t_tail
        after = tk >= move_end
        if tail:
            n_tail += 1
        if after and first_after < 0:
            first_after = k
        for j in range(4):
            e = q_ref[k, j] - q[k, j]
            ae = abs(e)
            if j == 0:
                et = ae * arm0 * 1e6
            elif j == 1:
                et = ae * arm1 * 1e6
            elif j == 2:
                et = ae * arm2 * 1e6
            else:
                et = ae * 1e6
            if ae > out[j, M_PEAK]:
                out[j, M_PEAK] = ae
            out[j, M_RMS] += e * e
            if et > out[j, M_PEAK_UM]:
                out[j, M_PEAK_UM] = et
            out[j, M_RMS_UM] += et * et
            if tail:
                out[j, M_END] += e
            tq = torque[k, j]
            if abs(tq) > out[j, M_PEAK_TORQUE]:
                out[j, M_PEAK_TORQUE] = abs(tq)
            out[j, M_RMS_TORQUE] += tq * tq
            cu = current[k, j]
            if abs(cu) > out[j, M_PEAK_CURRENT]:
                out[j, M_PEAK_CURRENT] = abs(cu)
            out[j, M_RMS_CURRENT] += cu * cu
            if after:
                v = ae if still[j] else direction[j] * (q[k, j] - q_ref[n - 1, j])
                if v > past[j]:
                    past[j] = v
                if ae <= settle_counts * quanta[j]:
                    if run_start[j] < 0:
                        run_start[j] = k
                    if math.isnan(settled[j]) and tk - t[run_start[j]] >= settle_hold - tol:
                        start = run_start[j]
                        settled[j] = 0.0 if start == first_after else t[start] - move_end
                else:
                    run_start[j] = -1
    for j in range(4):
        out[j, M_RMS] = math.sqrt(out[j, M_RMS] / n)
        out[j, M_PEAK_COUNTS] = out[j, M_PEAK] / quanta[j]
        out[j, M_RMS_COUNTS] = out[j, M_RMS] / quanta[j]
        out[j, M_RMS_UM] = math.sqrt(out[j, M_RMS_UM] / n)
        out[j, M_END] = out[j, M_END] / n_tail
        if first_after < 0:
            out[j, M_OVERSHOOT] = math.nan
        elif still[j]:
            out[j, M_OVERSHOOT] = past[j]
        else:
            out[j, M_OVERSHOOT] = max(past[j], 0.0)
        out[j, M_SETTLING] = settled[j]
        out[j, M_RMS_TORQUE] = math.sqrt(out[j, M_RMS_TORQUE] / n)
        out[j, M_RMS_CURRENT] = math.sqrt(out[j, M_RMS_CURRENT] / n)
    tool[0] = tool_peak
    tool[1] = math.sqrt(tool_sq / n)
