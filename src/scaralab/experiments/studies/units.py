"""The units study (the reproduction's appendix): each reading of Table 2's unstated units
(:class:`scaralab.control.Table2Reading`, ``ReproductionSpec.readings``), both cascades, both feedforward settings,
realistic conditions, the motor data unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...control.servo import Table2Reading
from ...model.records import JOINT_NAMES
from ...viz import page as pg
from ...viz.formatting import format_ratio, number
from ..paper import CASCADES, Feedforward
from .base import Comparison, Study, StudyJob, comparison_entry

__all__ = ["UnitsStudy", "UnitsResult"]

_ROT = JOINT_NAMES[:3]

_READINGS_TEXT = (
    "Table 2 prints P, I, D without units or the PID form. The readings measured here: 'series' (default) "
    "reads each I as an integral rate 1/T_i of the ideal form P·(e + I∫e), so K_i = P·I (position 1000 /s², "
    "speed 800 A/rad, current 5000 V/(A·s)), and D = 10 ms; 'series_td' the ideal form throughout, "
    "K_d = P·T_d = 1 s; 'parallel' I as a plain gain (position 10 /s², current 500 V/(A·s)), D = 10 ms; "
    "'parallel_d_seconds' the same with D = 10 s; 'integral_time_ms' I as an integral time in ms "
    "(K_i = P/T_i). With the smoothed friction map (the paper robot's until issue 20) the default was the "
    "only reading under which both cascades are in position within about 0.5 s of the end of either move, "
    "with or without velocity feedforward (steady state in about 2 s from the start of the 1.5 s shoulder "
    "move, as the paper says); with friction that does not damp at rest its loop rings where both moves end "
    "(the summary names the axes that never settle). It is the only reading whose current PI zero "
    "(I = 500 /s) sits on a realistic winding pole (L/R = 2 ms, the usual K_p/K_i = L/R design); the paper "
    "robot's windings are assumed so. Under 'parallel' the position integrator's zero is at 0.1 rad/s: with "
    "velocity feedforward the loops settle, without it (the paper's structure as drawn) the error after a "
    "move decays with τ ≈ 10 s. 'series_td' leaves a limit cycle of tens of counts, 'parallel_d_seconds' one "
    "of thousands, and 'integral_time_ms' drives the wrist into errors of tenths of a radian."
)


@dataclass(frozen=True)
class UnitsResult:
    """move → (reading, feedforward) → comparison of the two cascades under that reading."""

    points: dict[str, dict[tuple[Table2Reading, Feedforward], Comparison]]

    def point(self, move: str, reading: Table2Reading, feedforward: Feedforward) -> Comparison:
        return self.points[move][(reading, feedforward)]


class UnitsStudy(Study):
    name = "units"
    title = "The units of Table 2"
    placement = "appendix"

    def jobs(self, setup):
        spec = setup.spec
        out = []
        for mv in setup.moves:
            for rd in spec.readings:
                for ff in Feedforward:
                    for ctrl in CASCADES:
                        sc = setup.scenario(mv, setup.servo(ctrl, ff, reading=rd), setup.realistic, spec.mismatch,
                                            spec.seed, f"{mv.name}/{rd.value}/{ff.value}/{ctrl}")  # fmt: skip
                        out.append(StudyJob((mv.name, rd, ff, ctrl), sc))
        return out

    def result(self, rep, outcomes):
        return UnitsResult(
            {
                mv.name: {
                    (rd, ff): Comparison.of(
                        outcomes[(mv.name, rd, ff, CASCADES[0])],
                        outcomes[(mv.name, rd, ff, CASCADES[1])],
                        labels=CASCADES,
                        seed=rep.spec.seed,
                    )  # fmt: skip
                    for rd in rep.spec.readings
                    for ff in Feedforward
                }
                for mv in rep.moves
            }
        )

    def table(self, rep, result: UnitsResult) -> pg.Table:
        rows = []
        quanta = [d.encoder.quantum(rotary=True) for d in rep.robot.drives.as_tuple()[:3]]
        for move, per in result.points.items():
            for (rd, ff), c in per.items():
                for name, m in zip(CASCADES, (c.baseline, c.other)):
                    if m is None:
                        rows.append((move, rd.value, ff.value, name, "diverged", "", "", c.failure))
                        continue
                    pk = "/".join(number(m.axes[a].peak_error_rad * 1e3) for a in _ROT)
                    st = "/".join("—" if math.isnan(m.axes[a].settling_time_s) else f"{m.axes[a].settling_time_s:.2f}"
                                  for a in _ROT)  # fmt: skip
                    end = "/".join(number(abs(m.axes[a].end_error_rad) / q, 2) for a, q in zip(_ROT, quanta))
                    rows.append((move, rd.value, ff.value, name, pk, st, end, ""))
                rows.append((move, rd.value, ff.value, "ratio", "/".join(format_ratio(x) for x in c.ratio[:3]), "",
                             "", ""))  # fmt: skip
        header = (
            "experiment",
            "Table 2 reading",
            "velocity feedforward",
            "controller",
            "peak |e| S/E/W [mrad]",
            "settling S/E/W [s] (— : not within the run)",
            "|end e| S/E/W [counts]",
            "note",
        )
        return pg.without_empty_notes(
            pg.Table(
                header,
                tuple(rows),
                "Each reading of the unstated Table 2 units, both cascades, each feedforward setting, realistic "
                "conditions (motor data unchanged).",
            )
        )

    def blocks(self, rep, result: UnitsResult):
        return [
            pg.Heading(self.title, 2),
            pg.Fold(
                "Each reading of the unstated Table 2 units (text and table)",
                (pg.Para(_READINGS_TEXT), self.table(rep, result)),
            ),  # fmt: skip
        ]

    def document(self, result: UnitsResult):
        return {
            "measure": "independent peak error / decoupled peak error under each reading and feedforward setting",
            "points": {
                move: [comparison_entry(c, value=rd.value, feedforward=ff.value) for (rd, ff), c in per.items()]
                for move, per in result.points.items()
            },
        }
