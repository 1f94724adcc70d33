"""The robustness study (PD against PD plus robust): computed torque with its PID outer loop against the same with
its H∞ outer loops, over seeded model error and disturbances (:data:`ROBUST_DISTURBANCES`), realistic conditions.

Both variants have the same closed-loop bandwidth and integral action (``scaralab.synthesis.matched_hinf``); the
measure is the PID peak error ÷ the H∞ one (> 1: the robust loop is better), median over the seeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...model.kinematics import forward_kinematics, jacobian
from ...model.records import JOINT_NAMES, Robot
from ...sim.conditions import AxisDisturbance, Disturbances
from ...viz import page as pg
from ...viz.formatting import format_ratio, number
from .base import Comparison, Spread, Study, StudyJob, comparison_entry, mismatch_draws

__all__ = ["ROBUST_DISTURBANCES", "RobustnessStudy", "RobustnessResult"]

_ROT = JOINT_NAMES[:3]
_PAIR = ("computed_torque", "computed_torque_hinf")
_SEEDS = 2000  #: this study's seeds: spec.seed + 2000 onwards

#: Disturbances of the robustness study: name → what it is.
ROBUST_DISTURBANCES = {
    "none": "no disturbance",
    "blade_step": "a 5 N step force on the blade, perpendicular to the arm at the start pose (joint torques "
    "J(q₀)ᵀF), at half the move",
    "elbow_sine": "a 0.5 N·m, 8 Hz sine torque on the elbow",
}


def _blade_step(robot: Robot, q0: np.ndarray, at: float) -> Disturbances:
    """A 5 N step force on the blade, perpendicular to the arm's reach at ``q0``, as joint torques J(q₀)ᵀF."""
    p = forward_kinematics(robot, q0[:3])
    direction = np.array([-p[1], p[0]]) / max(float(np.hypot(p[0], p[1])), 1e-9)
    tau = jacobian(robot, q0[:3])[:2, :].T @ (5.0 * direction)
    return Disturbances(**{a: AxisDisturbance(step=float(t), step_time=at) for a, t in zip(_ROT, tau)})


def disturbance(name: str, robot: Robot, move) -> Disturbances:
    """The disturbance called ``name`` (a key of :data:`ROBUST_DISTURBANCES`) on ``move``."""
    if name == "blade_step":
        return _blade_step(robot, move.q_start, 0.5 * move.move_time)
    if name == "elbow_sine":
        return Disturbances(elbow=AxisDisturbance(sine_amplitude=0.5, sine_frequency=8.0))
    if name == "none":
        return Disturbances()
    raise ValueError(f"disturbance = {name!r}: must be one of {', '.join(ROBUST_DISTURBANCES)}")


@dataclass(frozen=True)
class RobustnessResult:
    """move → (spread, disturbance) → one comparison per seed, and their :class:`Spread` per rotary axis."""

    points: dict[str, dict[tuple[float, str], tuple[Comparison, ...]]]
    summary: dict[str, dict[tuple[float, str], dict[str, Spread]]]
    seeds: int
    torque_constant_error: float

    def medians(self) -> list[float]:
        """Every (move, spread, disturbance, axis) median that is finite."""
        return [sp.median for per in self.summary.values() for row in per.values() for sp in row.values()
                if math.isfinite(sp.median)]  # fmt: skip


class RobustnessStudy(Study):
    name = "robust"
    title = "PD against PD plus robust: does the H∞ outer loop beat PD alone?"

    def jobs(self, setup):
        spec = setup.spec
        out = []
        for mv in setup.moves:
            for s, mism, seed in mismatch_draws(spec, spec.robust_spreads, spec.robust_seeds, _SEEDS):
                for dname in ROBUST_DISTURBANCES:
                    cond = setup.realistic.model_copy(update={"disturbance": disturbance(dname, setup.robot, mv)})
                    for ctrl in _PAIR:
                        sc = setup.scenario(mv, setup.servo(ctrl, None), cond, mism, seed,
                                            f"{mv.name}/robust {s:g}/{dname}/seed {seed}/{ctrl}")  # fmt: skip
                        out.append(StudyJob((mv.name, s, dname, seed, ctrl), sc))
        return out

    def result(self, rep, outcomes):
        spec = rep.spec
        seeds = [spec.seed + _SEEDS + k for k in range(spec.robust_seeds)]
        points, summary = {}, {}
        for mv in rep.moves:
            per = {
                (s, d): tuple(
                    Comparison.of(
                        outcomes[(mv.name, s, d, seed, _PAIR[0])],
                        outcomes[(mv.name, s, d, seed, _PAIR[1])],
                        labels=_PAIR,
                        seed=seed,
                    )  # fmt: skip
                    for seed in seeds
                )
                for s in spec.robust_spreads
                for d in ROBUST_DISTURBANCES
            }
            points[mv.name] = per
            summary[mv.name] = {
                key: {a: Spread.of([c.ratio[j] for c in cs]) for j, a in enumerate(_ROT)} for key, cs in per.items()
            }
        return RobustnessResult(points, summary, spec.robust_seeds, spec.torque_constant_error)

    def table(self, result: RobustnessResult) -> pg.Table:
        rows = tuple(
            (move, d, f"± {s * 100:g} %", *(format_ratio(row[a].median) for a in _ROT))
            for move, per in result.summary.items()
            for (s, d), row in sorted(per.items(), key=lambda kv: (kv[0][1], kv[0][0]))
        )
        return pg.Table(
            ("experiment", "disturbance", "model error", *_ROT),
            rows,
            f"Computed torque: PID peak error ÷ H∞ peak error (> 1: the robust loop is better), median over "
            f"{result.seeds} seeds; realistic conditions, torque-constant error {result.torque_constant_error:+.0%}.",
        )

    def blocks(self, rep, result: RobustnessResult):
        vals = result.medians()
        wins = sum(1 for x in vals if x > 1.05)
        losses = sum(1 for x in vals if x < 1 / 1.05)
        by_dist: dict[str, list[float]] = {}
        for per in result.summary.values():
            for (_, d), row in per.items():
                by_dist.setdefault(d, []).extend(sp.median for sp in row.values() if math.isfinite(sp.median))
        dist_text = "; ".join(
            f"{d}: median {format_ratio(float(np.median(v)))} (range {number(min(v))}–{number(max(v))})"
            for d, v in by_dist.items()
            if v
        )
        return [
            pg.Heading(self.title, 2),
            pg.Para(
                "Both computed-torque variants (the H∞ design: above), with the same closed-loop bandwidth and "
                "integral action, over seeded model error and disturbances ("
                + "; ".join(f"{k}: {v}" for k, v in ROBUST_DISTURBANCES.items())
                + f"). Of the {len(vals)} (experiment, disturbance, model error, axis) cases, the H∞ loop has a peak "
                f"error more than 5 % smaller in {wins} and more than 5 % larger in {losses}; by disturbance, "
                + dist_text
                + ". "
                + verdict(wins, losses, len(vals))
            ),
            pg.Fold("Every case of the robustness study (table)", (self.table(result),)),
        ]

    def document(self, result: RobustnessResult):
        return {
            "measure": "computed_torque peak error / computed_torque_hinf peak error (> 1: H∞ better)",
            "points": {
                move: [
                    comparison_entry(c, value=s, disturbance=d, controllers=list(_PAIR))
                    for (s, d), cs in per.items()
                    for c in cs
                ]
                for move, per in result.points.items()
            },
        }


def verdict(wins: int, losses: int, n: int) -> str:
    """Which loop the cases favour, in words."""
    if n == 0:
        return "No case was run."
    if wins >= 2 * max(losses, 1) and wins > n / 2:
        return "Under these conditions the robust loop is the better one in most cases."
    if losses >= 2 * max(wins, 1) and losses > n / 2:
        return "Under these conditions PD alone is the better one in most cases: the robust design buys no accuracy."
    return "Neither loop dominates under these conditions: which one is better depends on the axis and the case."
