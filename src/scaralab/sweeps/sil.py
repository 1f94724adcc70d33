"""A sweep with the exported C controller in the loop: a robustness study that runs the code the drive runs.

:func:`sil_sweep` builds each sample's scenario exactly as the sweep engine does (:class:`~scaralab.sweeps.apply.
ScenarioFactory` and the sweep's design: the same values and seeds), exports its controller, compiles it and runs
it back to back in the simulator (:func:`scaralab.codegen.run_sil`: the C code drives scaralab's plant, the law's
compiled step runs beside it on the same inputs). Each sample gives the closed loop's servo metrics with the C
controller and the largest difference of its commands from the compiled step's. The loop is a Python-level loop
over the ticks (about a second per second of run), not the batched compiled engine of :func:`scaralab.sweep`: a
study of tens of samples, not of thousands.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..analysis.metrics import RunMetrics, run_metrics
from ..codegen import Precision, run_sil
from ..sim.simulate import SimulationDiverged
from .apply import ScenarioFactory
from .spec import SweepSpec, design

__all__ = ["SilSample", "SilSweep", "sil_sweep"]


@dataclass(frozen=True)
class SilSample:
    """One sample: its id, parameter values and seed, the servo metrics of the closed loop with the C controller
    (None if it diverged, with the message in ``diverged``), and per command signal the largest difference of the C
    code's from the compiled step's, relative to the signal's peak on its axis."""

    sample: int
    values: dict[str, Any]
    seed: int
    metrics: RunMetrics | None
    difference_to_peak: dict[str, float]
    diverged: str = ""


@dataclass(frozen=True)
class SilSweep:
    """The samples of a :func:`sil_sweep`, in the order asked, and the precision."""

    precision: Precision
    samples: tuple[SilSample, ...]

    def table(self) -> list[dict[str, Any]]:
        """One plain row per sample: id, values, the tool's peak error [µm] with the C controller, the largest
        command difference of any signal, and the divergence message (empty when it ran)."""
        return [
            {
                "sample": s.sample,
                **s.values,
                "tool_peak_error_um": None if s.metrics is None else s.metrics.tool_peak_error_um,
                "c_difference_to_peak": max(s.difference_to_peak.values()) if s.difference_to_peak else None,
                "diverged": s.diverged,
            }
            for s in self.samples
        ]


def sil_sweep(
    spec: SweepSpec, precision: str | Precision = "double", *, samples=None, duration: float | None = None
) -> SilSweep:
    """Run the samples ``samples`` (ids; default every sample) of ``spec`` with the exported C controller in the
    loop (see the module); ``duration`` [s] shortens every run (default: each sample's own)."""
    precision = Precision.of(precision)
    plan = design(spec, samples)
    factory = ScenarioFactory(spec)
    out = []
    for sample in plan.ids:
        sample = int(sample)
        values, seed = plan.row(sample), plan.seed(sample)
        scenario = factory.scenario(values, seed=seed)
        if duration is not None:
            scenario = dataclasses.replace(scenario, duration=float(duration))
        try:
            sil = run_sil(scenario, precision)
        except SimulationDiverged as exc:
            out.append(SilSample(sample, values, seed, None, {}, str(exc)))
            continue
        out.append(SilSample(sample, values, seed, run_metrics(sil.result), sil.difference_to_peak()))
    return SilSweep(precision, tuple(out))
