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

__all__ = ["N_AXIS_METRICS", "N_TOOL_METRICS", "metrics_kernel", "MOVING"]

#: columns of ``out`` (the order of AxisMetrics' fields)
M_PEAK, M_RMS, M_PEAK_COUNTS, M_RMS_COUNTS, M_PEAK_UM, M_RMS_UM, M_END, M_OVERSHOOT, M_SETTLING = range(9)
M_PEAK_TORQUE, M_RMS_TORQUE, M_PEAK_CURRENT, M_RMS_CURRENT = range(9, 13)
N_AXIS_METRICS = 13
N_TOOL_METRICS = 2  # peak, RMS of the XY tool error [µm]
#: |Δq_ref| below this counts as "the axis does not move"
MOVING = 1e-12


@nb.njit(cache=True, nogil=True)
def _tool_xy(lengths, a, b, c):
    """XY of the tool point for rotary angles a, b, c (rad)."""
    s1 = a
    s2 = a + b
    s3 = a + b + c
    x = lengths[0] * math.cos(s1) + lengths[1] * math.cos(s2) + lengths[2] * math.cos(s3)
    y = lengths[0] * math.sin(s1) + lengths[1] * math.sin(s2) + lengths[2] * math.sin(s3)
    return x, y


# fmt: off
@nb.njit(cache=True, nogil=True)
def metrics_kernel(t, q_ref, q, torque, current, quanta, lengths, move_end, settle_counts, settle_hold, end_window,
                   out, tool):
    # fmt: on
    """Fill ``out`` (4, N_AXIS_METRICS) and ``tool`` (N_TOOL_METRICS,) from the samples of one run.

    t (n,), q_ref, q, torque, current (n, 4) any layout; quanta (4,) encoder counts [rad or m]; lengths (3,) link
    lengths [m]; move_end, settle_hold, end_window [s]; settle_counts [counts]. n ≥ 1.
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
        a1 = q_ref[k, 0]
        a2 = a1 + q_ref[k, 1]
        a3 = a2 + q_ref[k, 2]
        x1 = lengths[0] * math.cos(a1)
        y1 = lengths[0] * math.sin(a1)
        x2 = x1 + lengths[1] * math.cos(a2)
        y2 = y1 + lengths[1] * math.sin(a2)
        xt = x2 + lengths[2] * math.cos(a3)
        yt = y2 + lengths[2] * math.sin(a3)
        arm0 = math.sqrt(xt * xt + yt * yt)
        arm1 = math.sqrt((xt - x1) * (xt - x1) + (yt - y1) * (yt - y1))
        arm2 = math.sqrt((xt - x2) * (xt - x2) + (yt - y2) * (yt - y2))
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
                        s = run_start[j]
                        settled[j] = 0.0 if s == first_after else t[s] - move_end
                else:
                    run_start[j] = -1
        xr, yr = _tool_xy(lengths, q_ref[k, 0], q_ref[k, 1], q_ref[k, 2])
        xq, yq = _tool_xy(lengths, q[k, 0], q[k, 1], q[k, 2])
        d = math.sqrt((xr - xq) * (xr - xq) + (yr - yq) * (yr - yq)) * 1e6
        if d > tool_peak:
            tool_peak = d
        tool_sq += d * d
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
