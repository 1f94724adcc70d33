"""The interface of a study of the reproduction, and the records its results are built from.

A study is one object (a :class:`Study`) that says

* which runs it needs (:meth:`Study.jobs`: scenarios planned against the reproduction's :class:`Setup`, each under a
  key of the study's own);
* what it measured (:meth:`Study.result`: a typed result record built once from the runs' metrics — or from what
  :meth:`Study.measure` takes from each run, for a study with a rule of its own — with the main runs of the
  reproduction at hand for a baseline);
* how it is shown (:meth:`Study.figures`, :meth:`Study.blocks`, :meth:`Study.findings`) and written
  (:meth:`Study.document`: its entry in ``metrics.json`` → ``studies``).

:func:`scaralab.experiments.reproduce` runs the studies it is given (default: :func:`default_studies`) beside its
main runs; the report and ``metrics.json`` iterate over the same list. A new study is one module and one entry in
that list (or one more object passed to ``reproduce``: tests/test_studies.py adds a toy study without editing the
package).

One aggregation rule for every ratio over seeds (:class:`Spread`): median, minimum and maximum over the finite
ratios; a ratio that is not finite (a diverged run: NaN; an error at numerical zero: ∞) is left out and counted, and
the count is printed beside the statistics. The figure and the table of a study show the same :class:`Spread`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Hashable, Literal

import numpy as np

from ...analysis.metrics import RunMetrics, ratios
from ...model.records import JOINT_NAMES
from ...sim.conditions import Mismatch
from ...sim.simulate import Scenario
from ...viz.formatting import ratio_for_json

if TYPE_CHECKING:  # the types only: the reproduction imports the studies, not the other way round at import time
    from ...sim.result import SimulationResult
    from ...viz.page import Block
    from ..paper import Reproduction, Setup

__all__ = ["Study", "StudyJob", "Comparison", "Spread", "comparison_entry", "mismatch_draws"]


@dataclass(frozen=True)
class StudyJob:
    """One run a study needs: its scenario, under a key of the study's own (unique within the study)."""

    key: Hashable
    scenario: Scenario


@dataclass(frozen=True)
class Comparison:
    """Two runs compared: ``baseline`` ÷ ``other`` peak error per axis (how many times smaller ``other``'s is), the
    controllers they ran (``labels``), and the failure of either (then the ratio is NaN)."""

    baseline: RunMetrics | None
    other: RunMetrics | None
    labels: tuple[str, str] = ("independent", "decoupled_feedforward")
    seed: int = 0
    failure: str = ""

    @classmethod
    def of(cls, baseline: RunMetrics | str, other: RunMetrics | str, **kw) -> "Comparison":
        """From two outcomes, each a run's metrics or the message of its divergence."""
        if isinstance(baseline, str) or isinstance(other, str):
            failure = baseline if isinstance(baseline, str) else other
            return cls(None, None, failure=str(failure), **kw)
        return cls(baseline, other, **kw)

    @property
    def ratio(self) -> tuple[float, float, float, float]:
        """Per axis (shoulder, elbow, wrist, z); NaN where a run failed (scaralab.analysis.ratios' conventions)."""
        if self.baseline is None or self.other is None:
            return (math.nan,) * 4
        r = ratios(self.baseline, self.other)
        return tuple(r[a] for a in JOINT_NAMES)  # type: ignore[return-value]


@dataclass(frozen=True)
class Spread:
    """Median, minimum and maximum of a ratio over seeds — over the finite values only; ``excluded`` counts the
    others (a diverged run, an error at numerical zero). NaN statistics where no value is finite."""

    median: float
    low: float
    high: float
    n: int
    excluded: int

    @classmethod
    def of(cls, values: Sequence[float]) -> "Spread":
        v = np.asarray(list(values), float)
        ok = v[np.isfinite(v)]
        if ok.size == 0:
            return cls(math.nan, math.nan, math.nan, 0, int(v.size))
        return cls(float(np.median(ok)), float(ok.min()), float(ok.max()), int(ok.size), int(v.size - ok.size))

    def as_dict(self) -> dict[str, float | int]:
        return {"median": self.median, "min": self.low, "max": self.high, "n": self.n, "excluded": self.excluded}


def mismatch_draws(spec, spreads: Sequence[float], seeds: int, seed_offset: int) -> list[tuple[float, Mismatch, int]]:
    """(spread, mismatch, seed) of each seeded draw of the controller's model error: every link mass, inertia and
    centroid scaled by U(1 ± spread), the spec's torque-constant error throughout, seeds ``spec.seed + seed_offset``
    onwards (one set of seeds per study, so that two studies never share a draw by accident)."""
    return [
        (s, Mismatch(random_spread=s, torque_constant=1.0 + spec.torque_constant_error), spec.seed + seed_offset + k)
        for s in spreads
        for k in range(seeds)
    ]


def comparison_entry(c: Comparison, **fields: Any) -> dict:
    """A comparison as a ``metrics.json`` entry: ``fields`` (what the study varied), the seed, the ratio per axis
    (beyond 10⁴ the string "> 1e4"), both runs' peak errors (rad; Z in m) and settling times under their
    controllers' names, and the failure if any."""
    out: dict[str, Any] = {
        **fields,
        "seed": c.seed,
        "ratio": {a: ratio_for_json(r) for a, r in zip(JOINT_NAMES, c.ratio)},
    }
    for name, m in zip(c.labels, (c.baseline, c.other)):
        if isinstance(m, RunMetrics):
            out[f"{name}_peak_error"] = {a: m.axes[a].peak_error_rad for a in JOINT_NAMES}
            out[f"{name}_settling_time_s"] = {a: m.axes[a].settling_time_s for a in JOINT_NAMES}
    if c.failure:
        out["failure"] = c.failure
    return out


class Study(ABC):
    """One study of the reproduction (module docstring). Subclasses set :attr:`name` and :attr:`title` and
    implement :meth:`jobs`, :meth:`result`, :meth:`blocks` and :meth:`document`; :meth:`figures` and
    :meth:`findings` default to none."""

    #: its key: ``Reproduction.study(name)``, ``metrics.json`` → ``studies`` → name; figure names start with it
    name: ClassVar[str]
    #: one line for the report
    title: ClassVar[str]
    #: where the report places its blocks: with the other studies, or in the appendix
    placement: ClassVar[Literal["body", "appendix"]] = "body"

    @abstractmethod
    def jobs(self, setup: "Setup") -> list[StudyJob]:
        """The runs it needs, planned against the reproduction's setup (``setup.scenario``, ``setup.servo``)."""

    def measure(self, job: StudyJob, result: "SimulationResult") -> Any:
        """What :meth:`result` is given for the run of ``job`` that completed: None (the default) stands for the
        reproduction's servo metrics of the run (a :class:`RunMetrics`); a study that judges its runs by a rule of
        its own (the handoff tolerance at the wafer, say) returns its own record. Called once per run, as the
        batch returns it; a run that diverged gives the message of its divergence instead."""
        return None

    @abstractmethod
    def result(self, rep: "Reproduction", outcomes: Mapping[Hashable, Any]) -> Any:
        """Its typed result, built once from ``outcomes`` (job key → the run's metrics, or what :meth:`measure`
        returned for it, or the message of its divergence) and the main runs of ``rep`` (``rep.run``; ``rep`` has
        no study results yet)."""

    def figures(self, rep: "Reproduction", result: Any) -> dict[str, tuple[object, str]]:
        """name → (matplotlib Figure, caption); the report draws them and places each where a block names it."""
        return {}

    @abstractmethod
    def blocks(self, rep: "Reproduction", result: Any) -> list["Block"]:
        """Its part of the report (a heading of level 2 first), figures as ``FigureRef(name, "")``."""

    def findings(self, rep: "Reproduction", result: Any) -> list[str]:
        """Sentences for the report's "Against the paper": what the study says about the paper's figures."""
        return []

    @abstractmethod
    def document(self, result: Any) -> Any:
        """Its ``metrics.json`` entry (plain JSON types; non-finite numbers are written as null)."""
