"""The plant of a back-to-back run as a C-callable function, so that one servo period of a SIL run (the exported
current step on every current-loop tick, the plant over each tick) is one compiled call (:mod:`.sil`).

:func:`plant_tick` is a numba ``cfunc`` around the engine's own :func:`scaralab.sim.engine.plant_substeps` (the
function :class:`~scaralab.sim.outside.EnginePlant` calls, so the state is the same bit for bit: tests/
test_codegen.py holds the SIL runs to the compiled step's); :func:`period_source` is the C loop over one servo
period that calls it through a function pointer, compiled into the SIL library beside the export (never part of
an export: the drive has its own plant).
"""

from __future__ import annotations

import functools

import numba as nb
from numba.core import types
from numba.np.unsafe.ndarray import to_fixed_tuple

from ..model.params import N_PARAMS
from ..sim import engine

__all__ = ["plant_tick", "period_source", "PERIOD_SOURCE_NAME"]

_N_PL = 4 * engine.N_PLANT
_F64P = types.CPointer(types.float64)


def _plant_tick(xs, u, pt, pl, model, hs, substeps):
    """One tick of the plant: ``substeps`` RK4 steps of length ``hs`` of the state ``xs`` (16 doubles, in place)
    with the inputs ``u`` (12: current, voltage, disturbance) held; ``pt``, ``pl`` the packed dynamics and the
    per-axis plant parameters (:func:`scaralab.sim.engine.plant_arrays`), ``model`` the MODEL_* constant."""
    x = nb.carray(xs, (16,))
    y = engine.plant_substeps(
        model,
        to_fixed_tuple(nb.carray(pt, (N_PARAMS,)), N_PARAMS),
        to_fixed_tuple(nb.carray(pl, (_N_PL,)), _N_PL),
        to_fixed_tuple(x, 16),
        to_fixed_tuple(nb.carray(u, (12,)), 12),
        hs,
        substeps,
    )
    for i in range(16):
        x[i] = y[i]


@functools.cache
def plant_tick():
    """The compiled plant tick as a numba ``cfunc`` (its ``address`` is what the C period loop calls), compiled on
    first use (numba's disk cache holds it), not on import."""
    sig = types.void(_F64P, _F64P, _F64P, _F64P, types.int64, types.float64, types.int64)
    return nb.cfunc(sig, cache=True, nogil=True)(_plant_tick)


PERIOD_SOURCE_NAME = "sil_period.c"


def period_source(prefix: str) -> str:
    """The C loop over one servo period of a back-to-back run, for the export ``prefix``: per current-loop tick the
    measured current (the plant's winding current; the command itself with an ideal current loop), the export's
    ``current_step`` on it (skipped with an ideal current loop: the voltage stays zero), then the plant over the
    tick with the active current command, the voltage and the tick's disturbance held; the measured currents and
    the voltages of every tick are recorded for the compiled step beside it."""
    p = prefix
    return f"""/* Back-to-back (SIL) helper for {p}: one servo period of current-loop ticks and plant steps. Not part of
 * the export: the plant is scaralab's (a compiled function passed in), the drive has its own. */
#include <stdint.h>
#include "{p}.h"

typedef void (*{p}_plant_fn)(double *xs, const double *u, const double *pt, const double *pl, int64_t model,
                             double hs, int64_t substeps);

void {p}_sil_period({p}_state *s, {p}_plant_fn plant, int ratio, int ideal, const double i_act[4],
                    const double *dist, double *xs, const double *pt, const double *pl, int64_t model, double hs,
                    int64_t substeps, double *i_rec, double *v_rec);

void {p}_sil_period({p}_state *s, {p}_plant_fn plant, int ratio, int ideal, const double i_act[4],
                    const double *dist, double *xs, const double *pt, const double *pl, int64_t model, double hs,
                    int64_t substeps, double *i_rec, double *v_rec)
{{
    {p}_real ic[4], im[4], v[4] = {{0, 0, 0, 0}};
    double u[12];
    int k, j;
    for (j = 0; j < 4; ++j) ic[j] = ({p}_real)i_act[j];
    for (k = 0; k < ratio; ++k) {{
        for (j = 0; j < 4; ++j) {{
            double meas = ideal ? i_act[j] : xs[8 + j];
            i_rec[4 * k + j] = meas;
            im[j] = ({p}_real)meas;
        }}
        if (!ideal) {p}_current_step(s, ic, im, v);
        for (j = 0; j < 4; ++j) {{
            u[j] = i_act[j];
            u[4 + j] = (double)v[j];
            u[8 + j] = dist[4 * k + j];
            v_rec[4 * k + j] = (double)v[j];
        }}
        plant(xs, u, pt, pl, model, hs, substeps);
    }}
}}
"""
