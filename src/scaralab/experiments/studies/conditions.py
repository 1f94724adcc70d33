"""The conditions study: which realistic condition holds the decoupling gain down.

From the ideal case (exact sensing, ideal current loop, no friction, no delay, exact model) one realistic condition
is switched on at a time (:data:`CONDITION_NAMES`), both cascades with velocity feedforward; the ideal and the
realistic main runs frame the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...model.records import JOINT_NAMES
from ...sim.conditions import Conditions, Mismatch
from ...viz import page as pg
from ...viz.formatting import format_ratio
from ..paper import CASCADES
from .base import Comparison, Study, StudyJob, comparison_entry

__all__ = ["CONDITION_NAMES", "ConditionsStudy", "ConditionsResult", "one_condition_at_a_time"]

_ROT = JOINT_NAMES[:3]

#: The realistic conditions, one at a time, in report order.
CONDITION_NAMES: tuple[str, ...] = (
    "encoders",
    "current_loop",
    "friction",
    "delay",
    "torque_constant_error",
    "link_parameter_error",
)


def one_condition_at_a_time(spec) -> dict[str, tuple[Conditions, Mismatch, bool]]:
    """name → (conditions, mismatch, ideal current loop) of the ideal case with one realistic condition on."""
    from ..paper import ideal_conditions

    ideal = ideal_conditions()
    exact = Mismatch()
    return {
        "encoders": (ideal.model_copy(update={"ideal_sensors": False, "ideal_velocity": False}), exact, True),
        "current_loop": (ideal, exact, False),
        "friction": (ideal.model_copy(update={"friction": True}), exact, True),
        "delay": (ideal.model_copy(update={"delay_samples": spec.delay_samples}), exact, True),
        "torque_constant_error": (ideal, Mismatch(torque_constant=1.0 + spec.torque_constant_error), True),
        "link_parameter_error": (ideal, Mismatch(random_spread=spec.model_spread), True),
    }


@dataclass(frozen=True)
class ConditionsResult:
    """move → condition name → comparison (the ideal case with that condition alone switched on)."""

    points: dict[str, dict[str, Comparison]]

    def limiting(self, move: str, axis: str) -> tuple[str, float]:
        """The condition that alone leaves ``axis`` the smallest ratio on ``move``, and that ratio."""
        j = _ROT.index(axis)
        pts = [(name, c.ratio[j]) for name, c in self.points[move].items() if math.isfinite(c.ratio[j])]
        if not pts:
            return "—", math.nan
        name, r = min(pts, key=lambda p: p[1])
        return name.replace("_", " "), r


class ConditionsStudy(Study):
    name = "conditions"
    title = "What limits the ratio: one realistic condition at a time"

    def jobs(self, setup):
        out = []
        for mv in setup.moves:
            for cname, (cond, mism, ideal_current) in one_condition_at_a_time(setup.spec).items():
                for ctrl in CASCADES:
                    sc = setup.scenario(mv, setup.servo(ctrl, ideal_current=ideal_current), cond, mism,
                                        setup.spec.seed, f"{mv.name}/only {cname}/{ctrl}")  # fmt: skip
                    out.append(StudyJob((mv.name, cname, ctrl), sc))
        return out

    def result(self, rep, outcomes):
        return ConditionsResult(
            {
                mv.name: {
                    cname: Comparison.of(
                        outcomes[(mv.name, cname, CASCADES[0])],
                        outcomes[(mv.name, cname, CASCADES[1])],
                        labels=CASCADES,
                        seed=rep.spec.seed,
                    )  # fmt: skip
                    for cname in CONDITION_NAMES
                }
                for mv in rep.moves
            }
        )

    def table(self, rep, result: ConditionsResult) -> pg.Table:
        rows = []
        for mv in rep.moves:
            ideal = rep.ratios(mv.name, conditions="ideal")[CASCADES[1]]
            real = rep.ratios(mv.name)[CASCADES[1]]
            rows.append((mv.name, "ideal (none on)", *(format_ratio(ideal[a]) for a in _ROT)))
            for cname, c in result.points[mv.name].items():
                rows.append((mv.name, f"only {cname.replace('_', ' ')}", *(format_ratio(x) for x in c.ratio[:3])))
            rows.append((mv.name, "realistic (all on)", *(format_ratio(real[a]) for a in _ROT)))
        return pg.Table(
            ("experiment", "conditions", *_ROT),
            tuple(rows),
            "Independent ÷ decoupled peak error, velocity feedforward in both cascades, starting from the ideal case "
            "and switching one realistic condition on at a time.",
        )

    def blocks(self, rep, result: ConditionsResult):
        limits = "; ".join(
            f"{mv.name}: " + ", ".join(f"{a} {n} ({format_ratio(r)})" for a in _ROT for n, r in
                                       [result.limiting(mv.name, a)])
            for mv in rep.moves
        )  # fmt: skip
        return [
            pg.Heading(self.title, 2),
            pg.Para(
                "The ideal case with one realistic condition switched on at a time shows which one holds the "
                "decoupling gain down. Friction, which neither controller models, acts on both cascades alike and "
                "so caps the ratio of the axes it loads; model and torque-constant errors leave coupling that the "
                f"feedforward does not cancel. The condition that alone holds each axis lowest: {limits}."
            ),
            pg.Fold("One realistic condition at a time (table)", (self.table(rep, result),)),
        ]

    def findings(self, rep, result: ConditionsResult):
        return [
            f"Of the realistic conditions taken one at a time, the one that holds each axis of {mv.name} lowest is "
            + ", ".join(f"{a}: {n} ({format_ratio(r)})" for a in _ROT for n, r in [result.limiting(mv.name, a)])
            + "."
            for mv in rep.moves
        ]

    def document(self, result: ConditionsResult):
        return {
            "measure": "independent peak error / decoupled peak error, the ideal case with one condition on",
            "points": {
                move: [comparison_entry(c, value=name, feedforward="velocity") for name, c in per.items()]
                for move, per in result.points.items()
            },
        }
