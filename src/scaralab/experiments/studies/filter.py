"""The filter study: independent ÷ decoupled peak error against the cut-off of the low-pass on the acceleration
feedforward (the paper's filter, Section IV), and what the filter alone costs under ideal conditions.

The independent cascade does not read the filtered signal, so each point's baseline is the main run of the
independent cascade (realistic, velocity feedforward; identical by construction) and only the decoupled cascade is
run at each cut-off (``ReproductionSpec.filter_cutoffs_hz``, None: no filter). Under ideal conditions one more run
without the filter shows how far the filter alone holds the ideal ratio down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...model.records import JOINT_NAMES
from ...sim.conditions import Mismatch
from ...viz import page as pg
from ...viz import plot_curves
from ...viz.formatting import format_ratio, number
from ..paper import CASCADES
from .base import Comparison, Study, StudyJob, comparison_entry

__all__ = ["FilterStudy", "FilterResult"]

_ROT = JOINT_NAMES[:3]
_IDEAL = "ideal, no filter"


@dataclass(frozen=True)
class FilterResult:
    """move → cut-off [Hz] (None: no filter) → comparison; move → the ideal comparison without the filter."""

    points: dict[str, dict[float | None, Comparison]]
    ideal_unfiltered: dict[str, Comparison]
    filter_hz: float | None  # the main runs' cut-off
    seed: int

    def relative_to_unfiltered(self) -> list[float]:
        """Each filtered point's ratio ÷ the unfiltered one, over both moves and the rotary axes (finite only)."""
        rel = []
        for per in self.points.values():
            off = per.get(None)
            if off is None:
                continue
            for fc, c in per.items():
                if fc is not None:
                    rel.extend(c.ratio[j] / off.ratio[j] for j in range(3) if off.ratio[j] > 0)
        return [r for r in rel if math.isfinite(r)]


class FilterStudy(Study):
    name = "filter"
    title = "The acceleration-feedforward filter"

    def jobs(self, setup):
        spec = setup.spec
        dec = CASCADES[1]
        out = []
        for mv in setup.moves:
            for fc in spec.filter_cutoffs_hz:
                sc = setup.scenario(mv, setup.servo(dec, acceleration_filter_hz=fc), setup.realistic, spec.mismatch,
                                    spec.seed, f"{mv.name}/filter {fc if fc is not None else 'off'}")  # fmt: skip
                out.append(StudyJob((mv.name, fc), sc))
            servo = setup.servo(dec, ideal_current=True, acceleration_filter_hz=None)
            sc = setup.scenario(mv, servo, setup.ideal, Mismatch(), spec.seed, f"{mv.name}/{_IDEAL}")
            out.append(StudyJob((mv.name, _IDEAL), sc))
        return out

    def result(self, rep, outcomes):
        points, ideal = {}, {}
        for mv in rep.moves:
            base = rep.run(mv.name, CASCADES[0]).metrics
            points[mv.name] = {
                fc: Comparison.of(base, outcomes[(mv.name, fc)], labels=CASCADES, seed=rep.spec.seed)
                for fc in rep.spec.filter_cutoffs_hz
            }
            ideal_base = rep.run(mv.name, CASCADES[0], conditions="ideal").metrics
            ideal[mv.name] = Comparison.of(ideal_base, outcomes[(mv.name, _IDEAL)], labels=CASCADES,
                                           seed=rep.spec.seed)  # fmt: skip
        return FilterResult(points, ideal, rep.spec.acceleration_filter_hz, rep.spec.seed)

    def figures(self, rep, result: FilterResult):
        figs = {}
        for mv in rep.moves:
            per = result.points[mv.name]
            finite = sorted(fc for fc in per if fc is not None)
            if not finite:
                continue
            curves = {a: np.array([per[fc].ratio[j] for fc in finite]) for j, a in enumerate(_ROT)}
            off = per.get(None)
            fig = plot_curves(
                np.array(finite, float),
                curves,
                xlabel="acceleration-feedforward low-pass cut-off [Hz]",
                ylabel="independent ÷ decoupled peak error [-]",
                title=f"{mv.title}: decoupling gain vs feedforward filter",
                logy=True,
                logx=True,
                reference_lines=None if off is None else {a: off.ratio[j] for j, a in enumerate(_ROT)},
                reference_lines_label="no filter",
            )
            figs[f"{mv.name}_filter"] = (
                fig,
                f"{mv.title}: peak-error ratio per axis against the cut-off of the low-pass on the acceleration "
                "feedforward (the paper's filter)"
                + ("; dotted: the same axis without the filter" if off else "")
                + f". Realistic conditions, seed {result.seed}.",
            )
        return figs

    def table(self, result: FilterResult, move: str) -> pg.Table:
        per = result.points[move]
        order = sorted(per, key=lambda fc: math.inf if fc is None else float(fc))
        rows = tuple(
            ("off" if fc is None else f"{float(fc):g} Hz", *(format_ratio(x) for x in per[fc].ratio[:3]),
             per[fc].failure)
            for fc in order
        )  # fmt: skip
        table = pg.Table(("cut-off", *_ROT, "note"), rows, "Ratio per axis against the feedforward filter's cut-off.")
        return pg.without_empty_notes(table)

    def blocks(self, rep, result: FilterResult):
        b: list = [
            pg.Heading(self.title, 2),
            pg.Para(
                "The cut-off of the low-pass on the acceleration feedforward varied, no filter included; the "
                "independent cascade does not read that signal, so its run is the main one. The main runs filter at "
                + (f"{number(result.filter_hz)} Hz." if result.filter_hz is not None else "no cut-off (no filter).")
            ),
        ]
        for mv in rep.moves:
            b.append(pg.FigureRef(f"{mv.name}_filter", ""))
            b.append(pg.Fold(f"{mv.title}: the filter study (table)", (self.table(result, mv.name),)))
        return b

    def findings(self, rep, result: FilterResult):
        out = []
        for mv in rep.moves:
            ideal = rep.ratios(mv.name, conditions="ideal")[CASCADES[1]]
            cut = f"the {number(result.filter_hz)} Hz feedforward filter" if result.filter_hz else "the sampling"
            out.append(
                f"Under ideal conditions the {mv.name} ratios are "
                + " / ".join(format_ratio(ideal[a]) for a in _ROT)
                + f", bounded there by {cut} (without the filter: "
                + " / ".join(format_ratio(x) for x in result.ideal_unfiltered[mv.name].ratio[:3])
                + ")."
            )
        rel = result.relative_to_unfiltered()
        if rel:
            out.append(
                "Feedforward filter: over the cut-offs studied, the ratio is "
                f"{min(rel):.2f}–{max(rel):.2f} times the unfiltered one (both moves, all axes): on this rigid model, "
                "which has no structural resonance, the filter buys nothing and a low cut-off costs decoupling by "
                "delaying the feedforward; the paper adds it against motor noise from high-frequency dynamics the "
                "model does not have."
            )
        return out

    def document(self, result: FilterResult):
        return {
            "measure": "main independent run's peak error / decoupled peak error at each cut-off (null: no filter)",
            "points": {
                move: [comparison_entry(c, value=fc, feedforward="velocity") for fc, c in per.items()]
                for move, per in result.points.items()
            },
            "ideal_unfiltered": {
                move: comparison_entry(c, value=None, feedforward="velocity")
                for move, c in result.ideal_unfiltered.items()
            },
        }
