"""The model-error study: independent ÷ decoupled peak error against the spread of the controller's model.

The decoupling feedforward removes the coupling only as far as its model M̂, Ĉ, Ĝ is right. At each spread of link
masses, inertias and centroids (``ReproductionSpec.sensitivity_spreads``) the mismatch is drawn anew for each of
``sensitivity_seeds`` seeds; both cascades of a pair run the same draw (same seed), the torque-constant error stays,
the conditions are realistic and both cascades have velocity feedforward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...model.records import JOINT_NAMES
from ...viz import page as pg
from ...viz import plot_curves
from ...viz.formatting import format_ratio, number
from ..paper import CASCADES
from .base import Comparison, Spread, Study, StudyJob, comparison_entry, mismatch_draws

__all__ = ["ModelErrorStudy", "ModelErrorResult"]

_ROT = JOINT_NAMES[:3]
_SEEDS = 1000  #: this study's seeds: spec.seed + 1000 onwards


@dataclass(frozen=True)
class ModelErrorResult:
    """move → spread → one comparison per seed, and their :class:`Spread` per rotary axis."""

    points: dict[str, dict[float, tuple[Comparison, ...]]]
    summary: dict[str, dict[float, dict[str, Spread]]]
    seeds: int
    torque_constant_error: float


class ModelErrorStudy(Study):
    name = "model_error"
    title = "Sensitivity to model error"

    def jobs(self, setup):
        spec = setup.spec
        out = []
        for mv in setup.moves:
            for s, mism, seed in mismatch_draws(spec, spec.sensitivity_spreads, spec.sensitivity_seeds, _SEEDS):
                for ctrl in CASCADES:
                    sc = setup.scenario(mv, setup.servo(ctrl), setup.realistic, mism, seed,
                                        f"{mv.name}/spread {s:g}/seed {seed}/{ctrl}")  # fmt: skip
                    out.append(StudyJob((mv.name, s, seed, ctrl), sc))
        return out

    def result(self, rep, outcomes):
        spec = rep.spec
        points, summary = {}, {}
        for mv in rep.moves:
            per = {}
            for s in spec.sensitivity_spreads:
                per[s] = tuple(
                    Comparison.of(
                        outcomes[(mv.name, s, seed, CASCADES[0])],
                        outcomes[(mv.name, s, seed, CASCADES[1])],
                        labels=CASCADES,
                        seed=seed,
                    )  # fmt: skip
                    for seed in (spec.seed + _SEEDS + k for k in range(spec.sensitivity_seeds))
                )
            points[mv.name] = per
            summary[mv.name] = {
                s: {a: Spread.of([c.ratio[j] for c in cs]) for j, a in enumerate(_ROT)} for s, cs in per.items()
            }
        return ModelErrorResult(points, summary, spec.sensitivity_seeds, spec.torque_constant_error)

    def figures(self, rep, result: ModelErrorResult):
        figs = {}
        for mv in rep.moves:
            summ = result.summary[mv.name]
            spreads = sorted(summ)
            if not spreads:
                continue
            med = {a: np.array([summ[s][a].median for s in spreads]) for a in _ROT}
            lo = {a: np.array([summ[s][a].low for s in spreads]) for a in _ROT}
            hi = {a: np.array([summ[s][a].high for s in spreads]) for a in _ROT}
            fig = plot_curves(
                np.array(spreads) * 100,
                med,
                xlabel="model error: spread of link masses, inertias, centroids [± %]",
                ylabel="independent ÷ decoupled peak error [-]",
                title=f"{mv.title}: decoupling gain vs model error",
                logy=True,
                ranges={a: (lo[a], hi[a]) for a in _ROT} if result.seeds > 1 else None,
                reference_band=(4.0, 20.0, "paper: 4–20×"),
            )
            figs[f"{mv.name}_model_error"] = (
                fig,
                f"{mv.title}: peak-error ratio per axis against the model error (median over {result.seeds} seeds"
                + (", bars: min–max" if result.seeds > 1 else "")
                + f"{_excluded(result, mv.name)}; torque-constant error {result.torque_constant_error:+.0%} "
                "throughout; realistic conditions, velocity feedforward in both cascades). Shaded: the paper's 4–20×.",
            )
        return figs

    def table(self, rep, result: ModelErrorResult, move: str) -> pg.Table:
        rows = []
        for s, row in result.summary[move].items():
            cells = (f"{format_ratio(sp.median)} ({number(sp.low)}–{number(sp.high)})" for sp in (row[a] for a in _ROT))
            rows.append((f"± {s * 100:g} %", *cells))
        failures = [c.failure for cs in result.points[move].values() for c in cs if c.failure]
        cap = f"Ratio per axis, median (min–max) over {result.seeds} seeds{_excluded(result, move)}."
        if failures:
            cap += f" {len(failures)} runs diverged: {failures[0]}"
        return pg.Table(("model error", *_ROT), tuple(rows), cap)

    def blocks(self, rep, result: ModelErrorResult):
        b: list = [
            pg.Heading(self.title, 2),
            pg.Para(
                "The paper's 4–20× depends on how well the controller's model matches the arm: decoupling removes the "
                "coupling only as far as M̂, Ĉ and Ĝ are right. Here the mismatch is redrawn per seed at each spread "
                "of link masses, inertias and centroids (the torque-constant error "
                f"{result.torque_constant_error:+.0%} stays), both cascades of a pair with the same draw."
            ),
        ]
        for mv in rep.moves:
            b.append(pg.FigureRef(f"{mv.name}_model_error", ""))
            b.append(pg.Fold(f"{mv.title}: the model-error study (table)", (self.table(rep, result, mv.name),)))
        return b

    def findings(self, rep, result: ModelErrorResult):
        out = []
        for mv in rep.moves:
            summ = result.summary[mv.name]
            spreads = sorted(summ)
            if len(spreads) < 2:
                continue
            s0, s1 = spreads[0], spreads[-1]
            out.append(
                f"Against the model error (median over seeds), the {mv.name} ratio goes from "
                + " / ".join(format_ratio(summ[s0][a].median) for a in _ROT)
                + f" at ± {s0 * 100:g} % to "
                + " / ".join(format_ratio(summ[s1][a].median) for a in _ROT)
                + f" at ± {s1 * 100:g} % (shoulder / elbow / wrist)."
            )
        return out

    def document(self, result: ModelErrorResult):
        return {
            "measure": "independent peak error / decoupled peak error, realistic conditions, velocity feedforward",
            "aggregation": "median, min and max over the seeds' finite ratios; 'excluded' counts the others",
            "points": {
                move: [comparison_entry(c, value=s, feedforward="velocity") for s, cs in per.items() for c in cs]
                for move, per in result.points.items()
            },
            "summary": {
                move: [{"value": s, **{a: sp.as_dict() for a, sp in row.items()}} for s, row in summ.items()]
                for move, summ in result.summary.items()
            },
        }


def _excluded(result: ModelErrorResult, move: str) -> str:
    n = sum(sp.excluded for row in result.summary[move].values() for sp in row.values())
    return f"; {n} non-finite ratios (diverged runs) left out" if n else ""
