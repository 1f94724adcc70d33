"""The reproduction as plain data: the ``metrics.json`` document and the ``metrics.csv`` rows.

``metrics.json`` layout (other tools read it; non-finite numbers are written as null)::

    {"experiments": {NAME: {"title", "paper_figures", "move": {...},
        "controllers": {CTRL: {"feedforward", "run", "tool_peak_error_um", ..., "axes": {AXIS: {metric: value}}}},
        "ratios": {CTRL: {AXIS: independent peak error / CTRL peak error}},
        "settings": {FF: {"controllers": {...}, "ratios": {...}}},
        "ideal": {"controllers": {...}, "ratios": {...}},
        "computed_torque_design": {AXIS: {...}}}},
     "attribution": {NAME: {"baseline": ..., "velocity_feedforward_alone": {AXIS}, "decoupling_alone": {AXIS},
                            "both": {AXIS}, "decoupling_given_velocity_feedforward": {AXIS}}},
     "studies": {STUDY: its document (scaralab.experiments.studies: model_error, filter, conditions, robust,
                 units, each with its "measure" and "points": {NAME: [...]}; cycle_time with its "measure",
                 "grid" and "controllers": {CONTROLLER: {MOVE: {...}, "extend_plus_retract_s": ...}})},
     "paper": {...}, "conditions": {...}, "spec": {...}, "versions": {...}, "wall_time_s": ...}

``controllers`` and ``ratios`` at the top of an experiment are those of the default (realistic) conditions under the
headline feedforward setting (velocity feedforward in both cascades), so they obey the fairness rule.
"""

from __future__ import annotations

import math
from typing import Any

from ..analysis.metrics import AXIS_METRIC_FIELDS, axis_metric_name
from ..experiments.paper import (
    CONTROLLERS,
    PAPER_REPORTED,
    Feedforward,
    Reproduction,
    Run,
    ideal_conditions,
    realistic_conditions,
)
from ..model.records import JOINT_NAMES
from ..viz.formatting import ratio_for_json
from .facts import drive_rows, facts

__all__ = ["metrics_document", "metrics_rows", "run_path", "json_number"]


def json_number(v: Any) -> Any:
    """A float for JSON: NaN and ±inf become None."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return json_number(obj)


def run_path(run: Run) -> str:
    """Where a kept run's result is saved, relative to the report folder."""
    return f"runs/{run.experiment}/{run.key}.npz"


def _axes_entry(axes: dict) -> dict:
    """Per axis its metrics under their names for that axis (Z: metres and newtons, analysis.axis_metric_name)."""
    return {a: {axis_metric_name(k, a): v for k, v in m.items()} for a, m in axes.items()}


def _ratio_entry(r: dict) -> dict:
    """A ratio per axis as metrics.json writes it (beyond 10⁴: the string "> 1e4"; viz.formatting.ratio_for_json)."""
    return {a: ratio_for_json(v) for a, v in r.items()}


def _run_entry(run: Run) -> dict:
    d = run.metrics.as_dict()
    return {
        "feedforward": run.feedforward.value if run.feedforward is not None else "law",
        "conditions": run.conditions,
        "run": run_path(run),
        "seed": run.scenario.seed,
        **{k: v for k, v in d.items() if k != "axes"},
        "axes": _axes_entry(d["axes"]),
    }


def _block(rep: Reproduction, exp: str, conditions: str, ff: Feedforward) -> dict:
    return {
        "controllers": {c: _run_entry(rep.run(exp, c, conditions=conditions, feedforward=ff)) for c in CONTROLLERS},
        "ratios": {c: _ratio_entry(r) for c, r in rep.ratios(exp, conditions=conditions, feedforward=ff).items()},
    }


def metrics_document(rep: Reproduction) -> dict:
    """The ``metrics.json`` document of a reproduction (see the module docstring)."""
    experiments = {}
    attribution = {}
    for mv in rep.moves:
        head = _block(rep, mv.name, "realistic", Feedforward.VELOCITY)
        experiments[mv.name] = {
            "title": mv.title,
            "paper_figures": mv.paper_figures,
            "move": {
                "q_start": mv.q_start.tolist(),
                "q_end": mv.q_end.tolist(),
                "move_time_s": mv.move_time,
                "run_time_s": mv.duration,
                "law": "quintic",
            },
            "headline_feedforward": Feedforward.VELOCITY.value,
            **head,
            "settings": {ff.value: _block(rep, mv.name, "realistic", ff) for ff in Feedforward},
            "ideal": _block(rep, mv.name, "ideal", Feedforward.VELOCITY),
            "computed_torque_design": rep.computed_torque_design[mv.name],
        }
        attribution[mv.name] = {
            "baseline": "independent cascade, no velocity feedforward, realistic conditions",
            "measure": "baseline peak error / peak error of the configuration",
            **{k: _ratio_entry(r) for k, r in rep.attribution(mv.name).items()},
        }
    spec = rep.spec
    doc = {
        "experiments": experiments,
        "attribution": attribution,
        "studies": {st.study.name: st.study.document(st.result) for st in rep.studies},
        "hinf_design": rep.hinf_design,
        "loop_analysis": {
            ctrl: {pose: {"stable": la.stable, "axes": la.table()} for pose, la in per_pose.items()}
            for ctrl, per_pose in rep.loops.items()
        },
        "pose_sweeps": {ctrl: sw.rows() for ctrl, sw in rep.pose_sweeps.items()},
        "drive_data": [
            {"quantity": r[0], **dict(zip(JOINT_NAMES, r[1:5])), "source": r[5]} for r in drive_rows(rep.robot)
        ],
        "equal_robustness": None if rep.equal_robustness is None else rep.equal_robustness.to_dict(),
        "paper": PAPER_REPORTED,
        "conditions": {
            "realistic": {
                **realistic_conditions(spec).model_dump(mode="json"),
                "current_loop": facts(rep).current_loop,
                "mismatch": spec.mismatch.model_dump(mode="json"),
            },
            "ideal": {
                **ideal_conditions().model_dump(mode="json"),
                "current_loop": "ideal (current follows its command)",
                "mismatch": "none (exact model)",
            },
            "settle_counts": spec.settle_counts,
            "settle_hold_s": spec.settle_hold,
        },
        "spec": spec.model_dump(mode="json"),
        "robot": rep.robot.name,
        "quick": rep.quick,
        "versions": rep.versions,
        "wall_time_s": rep.wall_time_s,
    }
    return _clean(doc)


#: Columns of ``metrics.csv``, in order.
CSV_COLUMNS = (
    "experiment", "conditions", "feedforward", "controller", "axis", "position_unit", "effort_unit",
    *AXIS_METRIC_FIELDS, "run",
)  # fmt: skip


def metrics_rows(rep: Reproduction) -> list[dict]:
    """One row per kept run and axis (every metric of :class:`~scaralab.analysis.AxisMetrics`, its columns named
    for a rotary axis; ``position_unit`` and ``effort_unit`` say what a row's *_rad and *_nm columns hold)."""
    rows = []
    for run in rep.runs:
        for axis in JOINT_NAMES:
            m = run.metrics.axes[axis]
            rows.append(
                {
                    "experiment": run.experiment,
                    "conditions": run.conditions,
                    "feedforward": run.feedforward.value if run.feedforward is not None else "law",
                    "controller": run.controller,
                    "axis": axis,
                    # the columns are named for a rotary axis (rad, N·m); a Z row holds m and N
                    "position_unit": "m" if axis == "z" else "rad",
                    "effort_unit": "N" if axis == "z" else "N·m",
                    **{f: getattr(m, f) for f in AXIS_METRIC_FIELDS},
                    "run": run_path(run),
                }
            )
    return rows
