"""Software in the loop: the exported C controller run *as the controller* in the simulator, against scaralab's
plant, with the law's compiled step beside it on the same inputs, tick for tick.

:func:`run_sil` exports the scenario's controller (in memory), compiles it with the system's C compiler, and runs
:func:`scaralab.sim.outside.simulate_with_plant` with scaralab's own plant (:class:`~scaralab.sim.outside.
EnginePlant`: the engine's run, bit for bit, when the controller is the law's own) and a :class:`BackToBack`
controller: at every servo tick the C step and the compiled step get the same encoder readings and reference, at
every current-loop tick the same current command and measured current; the C commands drive the plant. The record
of both (:class:`SilRun`) gives the differences per command signal.
"""

from __future__ import annotations

import ctypes
import dataclasses
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..sim.outside import EnginePlant, LawController, ServoOutput, simulate_with_plant
from ..sim.result import SimulationResult
from ..sim.simulate import PreparedRun, prepare_run
from .build import CLibrary, compile_library
from .constants import Precision, scenario_digest
from .emit import emit
from .sil_plant import PERIOD_SOURCE_NAME, period_source, plant_tick

__all__ = ["BackToBack", "SilRun", "run_sil", "COMMANDS"]

#: the command signals compared: servo-rate current command and model torque, current-rate voltage command
COMMANDS = ("current", "model_torque", "voltage")


class BackToBack:
    """The C library as the loop's controller, the law's compiled step beside it on the same inputs (see the
    module). After the run, ``c`` and ``law`` hold each command signal: ``current`` and ``model_torque``
    (n_servo, 4), ``voltage`` (n_servo · ratio, 4; zeros with an ideal current loop).

    With a library that holds the SIL period loop (:func:`~scaralab.codegen.sil_plant.period_source`, as
    :func:`run_sil` builds it), :meth:`current_period` runs a whole servo period of current-loop ticks and plant
    steps in one C call (:func:`~scaralab.sim.outside.simulate_with_plant` uses it with scaralab's own plant);
    :meth:`current` is the same tick by tick, for any plant."""

    def __init__(self, lib: CLibrary):
        self.lib = lib
        self.twin = LawController()
        self._period = None
        try:
            fn = lib.function(f"{lib.sources.prefix}_sil_period")
        except AttributeError:
            return
        dp, i64 = ctypes.POINTER(ctypes.c_double), ctypes.c_int64
        fn.argtypes = [type(lib.state_pointer), ctypes.c_void_p, ctypes.c_int, ctypes.c_int, dp, dp, dp, dp, dp, i64,
                       ctypes.c_double, i64, dp, dp]  # fmt: skip
        fn.restype = None
        self._period = fn

    def reset(self, run: PreparedRun) -> None:
        self.lib.load_state(run.state)
        self.twin.reset(dataclasses.replace(run, state=run.state.copy()))
        self.ref = (run.ref_q, run.ref_qd, run.ref_qdd)
        n, r = run.n_servo, run.ratio
        self.ratio = r
        self.c = {"current": np.zeros((n, 4)), "model_torque": np.zeros((n, 4)), "voltage": np.zeros((n * r, 4))}
        self.law = {k: np.zeros_like(v) for k, v in self.c.items()}
        self.tick = 0
        self._plant = None

    def servo(self, n: int, q_meas: np.ndarray, qd_meas: np.ndarray) -> ServoOutput:
        rq, rqd, rqdd = self.ref
        lib = self.lib
        i_cmd = lib.step(q_meas, qd_meas, rq[n], rqd[n], rqdd[n]).astype(float)
        own = self.twin.servo(n, q_meas, qd_meas)
        self.c["current"][n] = i_cmd
        self.c["model_torque"][n] = lib.model_torque
        self.law["current"][n] = own.current
        self.law["model_torque"][n] = own.model_torque
        self.tick = n * self.ratio  # the current-loop tick of this servo sample's first current step
        return ServoOutput(i_cmd, lib.velocity_estimate.astype(float), lib.model_torque.astype(float))

    def current(self, i_cmd: np.ndarray, i_meas: np.ndarray) -> np.ndarray:
        v = self.lib.current_step(i_cmd, i_meas).astype(float)
        self.c["voltage"][self.tick] = v
        self.law["voltage"][self.tick] = self.twin.current(i_cmd, i_meas)
        self.tick += 1
        return v

    def current_period(self, plant: EnginePlant, i_act: np.ndarray, dist: np.ndarray, dt: float, ideal: bool):
        """One servo period against scaralab's ``plant``: per tick the C current step on the measured current, then
        the plant over the tick ``dt`` with ``i_act``, the voltage and the tick's row of ``dist`` (ratio, 4) held,
        in one C call; the compiled step's current loop then on the same measured currents. The plant's state at
        the end (12,), and the measured current and the voltage of the period's first tick (what the record
        holds); None where the library has no period loop (then the caller goes tick by tick)."""
        if self._period is None:
            return None
        r, k = self.ratio, self.tick
        if self._plant is not plant:  # the plant's parameters as C arrays, once per run
            self._plant = plant
            self._pt = np.ascontiguousarray(plant.pt, dtype=float)
            self._pl = np.ascontiguousarray(plant.pl, dtype=float)
            self._i_rec, self._v_rec, self._xs = np.zeros((r, 4)), np.zeros((r, 4)), np.zeros(16)
            self._i_act, self._dist = np.zeros(4), np.zeros((r, 4))
            dp = ctypes.POINTER(ctypes.c_double)
            self._ptrs = [getattr(self, name).ctypes.data_as(dp) for name in ("_i_act", "_dist", "_xs", "_pt", "_pl")]
            self._recs = [a.ctypes.data_as(dp) for a in (self._i_rec, self._v_rec)]
            self._fn = plant_tick().address
        xs = self._xs
        xs[:12], xs[12:] = plant.x, plant.z
        self._i_act[:], self._dist[:] = i_act, dist
        self._period(self.lib.state_pointer, self._fn, r, int(ideal), *self._ptrs, plant.model, dt / plant.substeps,
                     plant.substeps, *self._recs)  # fmt: skip
        plant.x, plant.z = tuple(xs[:12].tolist()), tuple(xs[12:].tolist())
        self.c["voltage"][k : k + r] = self._v_rec
        if not ideal:
            for sub in range(r):
                self.law["voltage"][k + sub] = self.twin.current(self._i_act, self._i_rec[sub])
        self.tick = k + r
        return xs[:12].copy(), self._i_rec[0].copy(), self._v_rec[0].copy()


@dataclass(frozen=True)
class SilRun:
    """A back-to-back run: the closed-loop ``result`` with the C controller in the loop, the command signals of
    the C code (``c``) and of the compiled step on the same inputs (``law``), the precision and the build folder
    (None: a temporary one, removed)."""

    result: SimulationResult
    c: dict[str, np.ndarray]
    law: dict[str, np.ndarray]
    precision: Precision | str  # a Precision, or "fixed"
    folder: Path | None

    def difference_to_peak(self) -> dict[str, float]:
        """Per command signal: max over the run and the axes of |C − compiled| / (the compiled signal's peak on
        that axis); an axis whose signal is zero throughout counts only if the C code's is not (then inf)."""
        out = {}
        for name in COMMANDS:
            c, ref = self.c[name], self.law[name]
            peak = np.max(np.abs(ref), axis=0)
            diff = np.max(np.abs(c - ref), axis=0)
            rel = np.where(peak > 0, diff / np.where(peak > 0, peak, 1.0), np.where(diff > 0, np.inf, 0.0))
            out[name] = float(np.max(rel))
        return out


def run_sil(
    scenario,
    precision="double",
    *,
    folder: str | Path | None = None,
    prefix: str = "scaralab_servo",
    accumulators="double",
    formats=None,
) -> SilRun:
    """Export ``scenario``'s controller in ``precision``, compile it (into ``folder``; default a temporary one,
    removed afterwards) and run it back to back in the simulator (see the module). ``accumulators``: the
    integrators' type (:func:`~scaralab.codegen.emit.emit`; double, as an export writes them).

    ``precision="fixed"``: the fixed-point law on ``formats`` (a :class:`~scaralab.codegen.advisor.
    FormatAdvice` or its design; None: :func:`~scaralab.codegen.advisor.advise_formats` on the scenario), back to
    back with the law's compiled step in double: the differences are the fixed-point arithmetic's."""
    fixed = isinstance(precision, str) and precision == "fixed"
    run = prepare_run(scenario)
    digest = scenario_digest(scenario, run.nominal)
    if fixed:
        from .advisor import FormatAdvice, advise_formats, check_design
        from .fixed import check_law
        from .fixed_emit import emit_fixed

        spec = check_law(scenario)
        advice = advise_formats(scenario) if formats is None else formats
        design = advice.design if isinstance(advice, FormatAdvice) else advice
        check_design(spec, design)
        sources = emit_fixed(scenario, run, design, prefix=prefix, digest=digest)
    else:
        precision = Precision.of(precision)
        sources = emit(scenario, run, precision, prefix=prefix, digest=digest, accumulators=accumulators)
    with tempfile.TemporaryDirectory(prefix="scaralab-sil-") as tmp:
        build = Path(tmp) if folder is None else Path(folder)
        extra = {PERIOD_SOURCE_NAME: period_source(prefix)}  # the SIL period loop beside the export
        ctrl = BackToBack(CLibrary(compile_library(sources, build, extra), sources))  # loaded: the file may go
    result = simulate_with_plant(scenario, EnginePlant(scenario), controller=ctrl)
    return SilRun(result, ctrl.c, ctrl.law, precision, None if folder is None else Path(folder))
