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

__all__ = ["BackToBack", "SilRun", "run_sil", "COMMANDS"]

#: the command signals compared: servo-rate current command and model torque, current-rate voltage command
COMMANDS = ("current", "model_torque", "voltage")


class BackToBack:
    """The C library as the loop's controller, the law's compiled step beside it on the same inputs (see the
    module). After the run, ``c`` and ``law`` hold each command signal: ``current`` and ``model_torque``
    (n_servo, 4), ``voltage`` (n_servo · ratio, 4; zeros with an ideal current loop)."""

    def __init__(self, lib: CLibrary):
        self.lib = lib
        self.twin = LawController()

    def reset(self, run: PreparedRun) -> None:
        self.lib.load_state(run.state)
        self.twin.reset(dataclasses.replace(run, state=run.state.copy()))
        self.ref = (run.ref_q, run.ref_qd, run.ref_qdd)
        n, r = run.n_servo, run.ratio
        self.ratio = r
        self.c = {"current": np.zeros((n, 4)), "model_torque": np.zeros((n, 4)), "voltage": np.zeros((n * r, 4))}
        self.law = {k: np.zeros_like(v) for k, v in self.c.items()}
        self.tick = 0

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
        ctrl = BackToBack(CLibrary(compile_library(sources, build), sources))  # loaded: the file may go
    result = simulate_with_plant(scenario, EnginePlant(scenario), controller=ctrl)
    return SilRun(result, ctrl.c, ctrl.law, precision, None if folder is None else Path(folder))
