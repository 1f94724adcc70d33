"""Write a :class:`~scaralab.experiments.Reproduction` to a self-contained folder.

``report.html`` (figures embedded, opens offline), ``report.md`` with ``figures/*.png|svg`` beside it,
``metrics.json`` and ``metrics.csv`` (layout in :mod:`scaralab.report.document`), ``config.json`` (the full
configuration of every kept run) and ``runs/<experiment>/<run>.npz`` (every kept run, so any time-series figure can
be redrawn; the sweeps' figures are drawn from ``metrics.json``). Every file is written atomically (a temporary
name, then a rename), so a failed write leaves the previous file intact.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._files import atomic_write_bytes
from ..experiments.paper import CONTROLLERS, PAPER_REPORTED, Feedforward, Reproduction, Run
from ..model.records import JOINT_NAMES
from ..sim.batch import map_forked
from ..viz import figure_png_svg_bytes, plot_errors, plot_metric_bars, plot_response
from ..viz import page as pg
from ..viz.formatting import format_ratio, number, settling
from ..viz.loop_plots import plot_loop_bode, plot_margins_vs_pose, plot_singular_values
from .document import CSV_COLUMNS, metrics_document, metrics_rows, run_path
from .facts import drive_rows, facts

__all__ = ["ReportFiles", "write_reproduction", "report_blocks", "reproduction_figures", "format_ratio"]

_ROT = JOINT_NAMES[:3]


@dataclass(frozen=True)
class ReportFiles:
    """Paths written by :func:`write_reproduction`."""

    folder: Path
    html: Path
    markdown: Path
    metrics_json: Path
    metrics_csv: Path
    config_json: Path
    runs: tuple[Path, ...]
    figures: tuple[Path, ...]


# --------------------------------------------------------------------------------------------------- formatting


_f = number
_settle = settling


def _quantum(rep: Reproduction, axis: str) -> float:
    j = JOINT_NAMES.index(axis)
    return rep.robot.drives.as_tuple()[j].encoder.quantum(rotary=j < 3)


# ----------------------------------------------------------------------------------------------------- figures


def reproduction_figures(rep: Reproduction) -> dict[str, tuple[object, str]]:
    """name → (matplotlib Figure, caption), in report order."""
    figs: dict[str, tuple[object, str]] = {}
    vel = Feedforward.VELOCITY
    for mv in rep.moves:
        ind = rep.run(mv.name, "independent")
        dec = rep.run(mv.name, "decoupled_feedforward")
        pair = {"independent": ind.result, "decoupled_feedforward": dec.result}
        cond = "realistic conditions, velocity feedforward in both cascades"
        if mv.name == "shoulder_0_180":
            fig = plot_response(pair, title=f"{mv.title}: response and error ({mv.paper_figures} analogue)")
            cap = (
                f"{mv.paper_figures} analogue: position (top; reference dashed) and tracking error (bottom) of each "
                f"rotary axis, independent vs decoupled cascade ({cond}); the move ends at {mv.move_time:.2f} s and "
                f"the run holds for {mv.settle_time:.1f} s after it."
            )
        else:
            fig = plot_errors(pair, title=f"{mv.title}: angle error ({mv.paper_figures} analogue)")
            cap = (
                f"{mv.paper_figures} analogue: tracking error of each rotary axis, decoupled vs non-decoupled "
                f"({cond}); the move ends at {mv.move_time:.2f} s."
            )
        figs[f"{mv.name}_paper"] = (fig, cap)
        allc = {c: rep.run(mv.name, c).result for c in CONTROLLERS}
        tenth = {a: 0.1 * _quantum(rep, a) for a in JOINT_NAMES}  # below a tenth of a count: quantisation noise
        figs[f"{mv.name}_controllers"] = (
            plot_errors(allc, log=True, floor=tenth, title=f"{mv.title}: all controllers, |error| (log scale)"),
            f"{mv.title}: |tracking error| of every controller on a log scale ({cond}; computed torque with its "
            "bandwidth-matched PID outer loop), down to a tenth of an encoder count.",
        )
        ideal = {c: rep.run(mv.name, c, conditions="ideal").result for c in CONTROLLERS}
        figs[f"{mv.name}_ideal"] = (
            plot_errors(ideal, log=True, title=f"{mv.title}: ideal conditions, |error| (log scale)"),
            f"{mv.title} under ideal conditions for contrast (exact model, exact position and velocity, no friction, "
            "no delay, ideal current loop).",
        )
        att_runs = {
            "baseline: independent, no feedforward": rep.run(mv.name, "independent", feedforward=Feedforward.NONE),
            "velocity feedforward alone": rep.run(mv.name, "independent", feedforward=vel),
            "decoupling alone": rep.run(mv.name, "decoupled_feedforward", feedforward=Feedforward.NONE),
            "both": rep.run(mv.name, "decoupled_feedforward", feedforward=vel),
        }
        table = {k: {a: r.metrics.axes[a].peak_error_rad * 1e3 for a in _ROT} for k, r in att_runs.items()}
        figs[f"{mv.name}_attribution"] = (
            plot_metric_bars(table, ylabel="peak |error| [mrad]", title=f"{mv.title}: attribution"),
            f"{mv.title}: peak error of the four cascade configurations of the attribution (realistic conditions).",
        )
    if rep.loops:
        fx = facts(rep)
        figs["loops_bode_extended"] = (
            plot_loop_bode(
                rep.loops["independent"]["extended"],
                axes=_ROT,
                title="Independent cascade, extended pose: loop-at-a-time open loops",
            ),
            "Bode plot of each rotary axis' loop of the independent cascade at the extended pose (loop broken at the "
            f"current command, the other axes closed; realistic sensing, {fx.current_loop_short}, {fx.delay_short}), "
            "margins marked.",
        )
        figs["loops_coupling_folded"] = (
            plot_singular_values(
                rep.loops["independent"]["folded"],
                title="Independent cascade, folded pose: singular values and coupling",
            ),
            "Independent cascade at the folded pose: singular values of the sensitivity and of the closed loop, and "
            "the largest coupling |q_j/q_ref,i| (i ≠ j) between axes — the coupling decoupling removes.",
        )
        figs["loops_coupling_folded_ct"] = (
            plot_singular_values(
                rep.loops["computed_torque"]["folded"],
                title="Computed torque, folded pose: singular values and coupling",
            ),
            "Computed torque (exact model) at the folded pose, for comparison with the cascade above.",
        )
    for ctrl, sweep in rep.pose_sweeps.items():
        figs[f"loops_margins_{ctrl}"] = (
            plot_margins_vs_pose(sweep, title=f"{ctrl}: margins from folded to extended"),
            f"{ctrl}: gain, phase and delay margins and bandwidth per axis against the elbow angle (wrist = −elbow), "
            "from folded (170°) to extended (0°); linearised with realistic sensing, windings and delay.",
        )
    for st in rep.studies:
        figs.update(st.study.figures(rep, st.result))
    return figs


# ------------------------------------------------------------------------------------------------------ tables


def _loops_table(rep: Reproduction) -> pg.Table:
    fx = facts(rep)
    rows = []
    for ctrl, per_pose in rep.loops.items():
        for pose, la in per_pose.items():
            for r in la.table():
                if r["axis"] == "z":
                    continue
                m = _margin_cells(r, ("gain_margin_db", "phase_margin_deg", "delay_margin_ms", "peak_sensitivity"))
                rows.append((ctrl, pose, r["axis"], *m, _f(r["bandwidth_hz"]), "stable" if la.stable else "UNSTABLE"))
    return pg.Table(
        ("controller", "pose", "axis", "GM [dB]", "PM [deg]", "delay margin [ms]", "M_s", "bandwidth [Hz]", "loop"),
        tuple(rows),
        f"Loop-at-a-time margins of the linearised servo (scaralab.loop_analysis; realistic sensing, "
        f"{fx.current_loop_short}, {fx.delay_short}, exact model; the decoupled cascade's feedback "
        "loops are the independent cascade's).",
    )


def _pose_sweep_table(rep: Reproduction) -> pg.Table:
    rows = []
    for ctrl, sweep in rep.pose_sweeps.items():
        for r in sweep.rows():
            if r["axis"] == "z":
                continue
            m = _margin_cells(r, ("gain_margin_db", "phase_margin_deg", "delay_margin_ms"))
            rows.append((ctrl, _f(r["elbow_deg"]), r["axis"], *m, _f(r["bandwidth_hz"])))
    return pg.Table(
        ("controller", "elbow [deg]", "axis", "GM [dB]", "PM [deg]", "delay margin [ms]", "bandwidth [Hz]"),
        tuple(rows),
        "Margins and bandwidth from folded (elbow 170°, wrist −170°) to extended (0°).",
    )


def _margin_cells(row: dict, keys) -> list[str]:
    """The margins of a table row as cells: "unstable" for every one where the closed loop is unstable (a margin
    of an unstable loop describes no stable loop)."""
    if not row.get("stable", True):  # and say where only the friction holds it (LoopAnalysis.friction_held)
        return ["unstable (friction-held)" if row.get("friction_held") else "unstable"] * len(keys)
    return [_f(row[k]) for k in keys]


def _weakest_loop(rep: Reproduction, ctrl: str) -> tuple[str, str, float, float]:
    """(pose, axis, gain margin dB, phase margin deg) of the loop with the smallest gain margin (an unstable loop
    is not weighed: its margins describe no stable loop; the loop table says "unstable")."""
    best = None
    for pose, la in rep.loops.get(ctrl, {}).items():
        for r in la.table():
            if r["axis"] == "z" or not r["stable"] or not math.isfinite(r["gain_margin_db"]):
                continue
            if best is None or r["gain_margin_db"] < best[2]:
                best = (pose, r["axis"], r["gain_margin_db"], r["phase_margin_deg"])
    return best or ("—", "—", math.nan, math.nan)


_TWO_PI = 2.0 * math.pi


def _hinf_table(rep: Reproduction) -> pg.Table:
    rows = []
    for a, d in rep.hinf_design.items():
        rows.append(
            (
                a,
                _f(d["target_bandwidth_hz"]),
                _f(d["bandwidth_hz"]),
                _f(d["ws_crossover_hz"]),
                _f(d["roll_off_hz"]),
                _f(d["gamma"], 4) + ("" if d["gamma"] <= 1.0 else " (> 1: weights not met)"),
                f"{d['order']} ({d['discrete_order']})",
                _f(d["gain_margin_db"]),
                _f(d["phase_margin_deg"]),
                _f(d["delay_margin_ms"]),
                _f(d["peak_sensitivity"]),
            )
        )
    return pg.Table(
        (
            "axis",
            "target bandwidth [Hz]",
            "achieved [Hz]",
            "W_S crossover [Hz]",
            "W_T roll-off [Hz]",
            "γ",
            "order (discrete)",
            "GM [dB]",
            "PM [deg]",
            "delay margin [ms]",
            "M_s",
        ),
        tuple(rows),
        "H∞ outer loops (mixed sensitivity S/KS/T on the double integrator with the computation delay as a Padé "
        "approximant and the current loop's lag; integrators shifted by ε for the synthesis, margins on the unshifted "
        "design plant), designed at the extended pose and matched to the cascade's closed-loop bandwidth there.",
    )


def _metrics_table(rep: Reproduction, exp: str, *, conditions: str, caption: str) -> pg.Table:
    rows = []
    for c in CONTROLLERS:
        r = rep.run(exp, c, conditions=conditions)
        for a in _ROT:
            m = r.metrics.axes[a]
            q = _quantum(rep, a)
            rows.append(
                (
                    c,
                    a,
                    _f(m.peak_error_rad * 1e3),
                    _f(m.peak_error_counts, 4),
                    _f(m.peak_error_um),
                    _f(m.rms_error_rad * 1e3),
                    _f(m.end_error_rad / q, 2),
                    _f(m.overshoot_rad / q, 3),
                    _settle(m.settling_time_s),
                    _f(m.peak_torque_nm),
                    _f(m.rms_torque_nm),
                    _f(m.peak_current_a),
                )
            )
    header = (
        "controller",
        "axis",
        "peak |e| [mrad]",
        "peak |e| [counts]",
        "peak at tool [µm]",
        "RMS e [mrad]",
        "end e [counts]",
        "overshoot [counts]",
        "settling",
        "peak τ [N·m]",
        "RMS τ [N·m]",
        "peak i [A]",
    )
    return pg.Table(header, tuple(rows), caption)


def _ratio_rows(rep: Reproduction, exp: str, conditions: str, ff: Feedforward) -> list[tuple[str, ...]]:
    r = rep.ratios(exp, conditions=conditions, feedforward=ff)
    return [(c, *(format_ratio(r[c][a]) for a in _ROT)) for c in CONTROLLERS if c != "independent"]


def _attribution_table(rep: Reproduction, exp: str) -> pg.Table:
    att = rep.attribution(exp)
    names = {
        "velocity_feedforward_alone": "velocity feedforward alone (independent + q̇_d)",
        "decoupling_alone": "decoupling alone (decoupled, no q̇_d)",
        "both": "both (decoupled + q̇_d)",
        "decoupling_given_velocity_feedforward": "decoupling given velocity feedforward (headline)",
    }
    rows = tuple((names[k], *(format_ratio(att[k][a]) for a in _ROT)) for k in names)
    return pg.Table(
        ("configuration", *_ROT),
        rows,
        "Peak-error reduction factors against the same baseline run (independent cascade, no velocity feedforward, "
        "realistic conditions); the last row is both ÷ velocity feedforward alone.",
    )


# ------------------------------------------------------------------------------------------------------- text


def _headline(rep: Reproduction, exp: str) -> str:
    r = rep.ratios(exp)["decoupled_feedforward"]
    return " / ".join(format_ratio(r[a]) for a in _ROT)


#: a point value of the paper's (the elbow's ≈ 20×) counts as met within this factor either way
_PAPER_POINT_TOLERANCE = 1.25


def _paper_range(exp: str, axis: str) -> tuple[float, float] | None:
    """The paper's ratio range for ``axis`` on ``exp`` (a point value widened by the tolerance), or its overall
    4–20× where it gives no figure for the axis; None where it reports no ratio for the move."""
    pr = PAPER_REPORTED.get(exp, {})
    lo, hi = pr.get("ratio_range", {}).get(axis, pr.get("overall_ratio_range", (4.0, 20.0)))
    if lo == hi:
        return lo / _PAPER_POINT_TOLERANCE, hi * _PAPER_POINT_TOLERANCE
    return lo, hi


def _paper_cell(exp: str, axis: str, decoupled_peak_rad: float) -> str:
    """The paper's figure for the axis: its ratio range, or its decoupled peak beside ours (both in mrad)."""
    pr = PAPER_REPORTED.get(exp, {})
    if axis in pr.get("ratio_range", {}):
        lo, hi = pr["ratio_range"][axis]
        return f"≈ {lo:g}×" if lo == hi else f"{lo:g}–{hi:g}×"
    if axis in pr.get("decoupled_peak_error_rad", {}):
        theirs = pr["decoupled_peak_error_rad"][axis]
        return (f"decoupled peak {theirs * 1e3:g} mrad, here {_f(decoupled_peak_rad * 1e3)} mrad "
                f"({format_ratio(theirs / decoupled_peak_rad)} smaller); no ratio given")  # fmt: skip
    return "—"


def _flag(r: float, band: tuple[float, float] | None) -> str:
    if band is None or not math.isfinite(r):
        return ""
    if r < band[0]:
        return f"below ({band[0]:.3g}–{band[1]:.3g}×)"
    if r > band[1]:
        return f"above ({band[0]:.3g}–{band[1]:.3g}×)"
    return "inside"


def _headline_table(rep: Reproduction) -> pg.Table:
    """The first screen: per move and rotary axis, the paper's figure, the ratio with velocity feedforward in both
    cascades and as drawn (none), a flag against the paper's range, both cascades' peaks in counts and µm at the
    tool, and Table 2's gain margin where both moves end."""
    end_gm = {}
    if rep.loops and "extended" in rep.loops.get("independent", {}):
        end_gm = {r["axis"]: r for r in rep.loops["independent"]["extended"].table()}
    rows = []
    for mv in rep.moves:
        with_ff = rep.ratios(mv.name)["decoupled_feedforward"]
        drawn = rep.ratios(mv.name, feedforward=Feedforward.NONE)["decoupled_feedforward"]
        ind = rep.run(mv.name, "independent").metrics.axes
        dec = rep.run(mv.name, "decoupled_feedforward").metrics.axes
        for a in _ROT:
            band = _paper_range(mv.name, a) if "ratio_range" in PAPER_REPORTED.get(mv.name, {}) else (4.0, 20.0)
            gm = _margin_cells(end_gm[a], ("gain_margin_db",))[0] if a in end_gm else "—"
            rows.append((mv.name, a, _paper_cell(mv.name, a, dec[a].peak_error_rad), format_ratio(with_ff[a]),
                         format_ratio(drawn[a]),
                         _flag(with_ff[a], band), f"{_f(ind[a].peak_error_counts)} / {_f(ind[a].peak_error_um)}",
                         f"{_f(dec[a].peak_error_counts)} / {_f(dec[a].peak_error_um)}", gm))  # fmt: skip
    return pg.Table(
        (
            "move",
            "axis",
            "paper",
            "ratio, velocity ff",
            "ratio, as drawn",
            "against the paper",
            "independent peak [counts / µm at tool]",
            "decoupled peak [counts / µm at tool]",
            "Table 2 GM, extended [dB]",
        ),  # fmt: skip
        tuple(rows),
        "Independent ÷ decoupled peak following error at Table 2's gains, realistic conditions; 'velocity ff': both "
        "cascades with velocity feedforward (the headline), 'as drawn': neither (the paper's block diagram). "
        "Against the paper: the velocity-ff ratio against the paper's range for the axis (its ≈ 20× taken as "
        f"{20 / _PAPER_POINT_TOLERANCE:g}–{20 * _PAPER_POINT_TOLERANCE:g}×), or its overall 4–20× where it gives "
        "none. The last column: the independent cascade's loop-at-a-time gain margin at the extended pose, where "
        "both moves end.",
    )


def _table2_unsettled(rep: Reproduction) -> str:
    """A sentence naming the rotary axes of the paper's moves whose Table-2 independent run never stays in position
    (the spec's settling criterion), or an empty string where all settle."""
    missing = [
        f"{mv.name} {a}"
        for mv in rep.moves
        for a in _ROT
        if not math.isfinite(rep.run(mv.name, "independent").metrics.axes[a].settling_time_s)
    ]
    if not missing:
        return ""
    return (
        f" At Table 2's gains the independent cascade never settles (±{rep.spec.settle_counts:g} counts held "
        f"{rep.spec.settle_hold * 1e3:g} ms) on {len(missing)} of {len(rep.moves) * len(_ROT)} rotary axes "
        f"({', '.join(missing)}): its loop rings after the move (Loop analysis, below; docs/reproduction.md, "
        "'Friction at rest')."
    )


def table2_margins_phrase(t2: dict, n_plants: int) -> str:
    """Table 2's worst loop-at-a-time margins over the tuning plants, in words: over the plants whose closed loop is
    stable, and first how many are unstable where any is (a margin of an unstable loop describes no loop)."""
    unstable = max((int(t2[a].get("unstable_plants", 0)) for a in _ROT), default=0)
    if unstable >= n_plants:
        return (f"whose linearised closed loop is unstable at every one of the {n_plants} plants (the poses and "
                "payloads below; in the simulation only friction holds it), so that it has no margins")  # fmt: skip
    if unstable:
        where = (f"whose linearised closed loop is unstable at {unstable} of the {n_plants} plants (the poses and "
                 "payloads below; in the simulation only friction holds it) and whose worst margins at the others "
                 "are")  # fmt: skip
    else:
        where = f"whose worst loop-at-a-time margins over {n_plants} plants (the poses and payloads below) are"
    return (
        where
        + " GM "
        + " / ".join(f"{_f(t2[a]['gm_db'], 2)}" for a in _ROT)
        + " dB, PM "
        + " / ".join(f"{_f(t2[a]['pm_deg'], 2)}" for a in _ROT)
        + "°, M_s "
        + " / ".join(f"{_f(t2[a]['ms'], 3)}" for a in _ROT)
        + " (shoulder / elbow / wrist; the tuner's 360-point grid)"
    )


def _equal_robustness_blocks(rep: Reproduction) -> list[pg.Block]:
    """The summary's second comparison: every controller tuned to one spec (experiments.equal_robustness), with
    Table 2's margins over the same plants beside its ratios."""
    er = rep.equal_robustness
    if er is None:
        return []
    sp = er.spec
    a0 = sp.axis(0)
    n_plants = len(er.tuned["cascade"].plants)
    t2 = er.table2_margins
    blocks: list[pg.Block] = [pg.Heading("At equal robustness", 3)]
    blocks.append(
        pg.Para(
            "The ratios above rest on Table 2's cascade as the project reads it, "
            + table2_margins_phrase(t2, n_plants)
            + ": a loop no drive engineer would commission. Here each controller is instead tuned by scaralab.tune "
            "to one specification — GM ≥ "
            f"{a0.min_gain_margin_db:g} dB, PM ≥ {a0.min_phase_margin_deg:g}°, M_s ≤ {a0.max_peak_sensitivity:g} "
            f"on every axis at all {n_plants} plants (elbow {', '.join(f'{v:g}' for v in sp.plants.elbow_deg)}°; "
            f"wrist {', '.join(f'{v:g}' for v in sp.plants.wrist_deg)}°; payloads "
            f"{', '.join(f'{v:g}' for v in sp.plants.payloads_kg)} kg), objective: {sp.objective} — and "
            "certified by the exact loop analysis at those plants and between them; then run on both moves under "
            f"the same conditions ({er.conditions})."
        )
    )
    rows = []
    for mv in rep.moves:
        r = er.ratios(mv.name)
        for c, v in r.items():
            rows.append((f"{mv.name}: {c} (tuned)", *(format_ratio(float(v[j])) for j in range(3))))
        rows.append((f"{mv.name}: decoupled, Table 2 gains", *(format_ratio(float(v)) for v in
                     (rep.ratios(mv.name)["decoupled_feedforward"][a] for a in _ROT))))  # fmt: skip
    blocks.append(
        pg.Table(
            ("move / controller", *_ROT),
            tuple(rows),
            "Ratios independent ÷ controller, peak error, each side tuned to the same spec (the independent and the "
            "decoupled cascade share the tuned feedback gains and the velocity feedforward), with the Table 2 "
            "headline beside them. The paper reports 4–20×.",
        )
    )
    mrows = []
    for name, t in er.tuned.items():
        m = er.margins(name)
        c = t.certificate
        verdict = "passed" if c.passed else "FAILED: " + "; ".join(c.failures)
        cells = (f"{_f(m[a]['gm_db'], 3)} / {_f(m[a]['pm_deg'], 3)} / {_f(m[a]['ms'], 3)}" for a in _ROT)
        cost = f"{t.wall_s:.1f} / {c.wall_s:.1f} ({t.evaluations})" + (" cached" if t.from_cache else "")
        mrows.append((name, *cells, verdict, cost))
    cells = (f"{_f(t2[a]['gm_db'], 2)} / {_f(t2[a]['pm_deg'], 2)} / {_f(t2[a]['ms'], 3)}" for a in _ROT)
    n_unstable = max(int(t2[a].get("unstable_plants", 0)) for a in _ROT)
    verdict = "fails the spec" + (f" (unstable at {n_unstable} of {n_plants} plants)" if n_unstable else "")
    mrows.append(("Table 2 (as read)", *cells, verdict, "—"))
    details: list[pg.Block] = []
    details.append(
        pg.Table(
            (
                "tuning",
                *(f"{a}: GM [dB] / PM [deg] / M_s" for a in _ROT),
                "certificate",
                "search / certificate [s] (evaluations)",
            ),
            tuple(mrows),
            f"Worst margins over the {n_plants} plants and the poses between them (the certificate's exact loop "
            "analysis; Table 2's row: the tuner's grid over the same plants). \"cached\": read back from the tuning "
            "cache (the same inputs and source), with the times of the run that computed it.",
        )
    )
    prow = []
    for mv in rep.moves:
        tuned = er.peaks[mv.name]["independent"]
        t2p = er.table2_peaks[mv.name]
        prow.append((mv.name, *(f"{_f(tuned[j] * 1e3, 3)} / {_f(t2p[j] * 1e3, 3)}" for j in range(3))))
    details.append(
        pg.Table(
            ("move", *(f"{a}: tuned / Table 2 [mrad]" for a in _ROT)),
            tuple(prow),
            "Peak following error of the independent cascade, tuned to the spec against Table 2's gains (same "
            "conditions). Table 2's loop, on the edge of stability, follows more tightly where it is stiffer; the "
            "tuned loop pays for its margins in following error.",
        )
    )
    blocks.append(pg.Fold("Each tuning's certified margins, and what the tuned cascade pays in following error "
                          "(tables)", tuple(details)))  # fmt: skip
    return blocks


def report_blocks(rep: Reproduction) -> list[pg.Block]:
    """The report's content, rendered to both Markdown and HTML."""
    spec = rep.spec
    mis = spec.mismatch
    names = [mv.name for mv in rep.moves]
    b: list[pg.Block] = [pg.Heading("scaralab: the paper reproduced — decoupled vs non-decoupled servo control", 1)]
    b.append(
        pg.Para(
            "He, Mai et al., Dynamic Modeling, Simulation, and Experimental Verification of a Wafer Handling SCARA "
            "Robot With Decoupling Servo Control, IEEE Access 7 (2019). Robot: "
            f"{rep.robot.name}. scaralab {rep.versions.get('scaralab')}, seed {spec.seed}"
            + (", QUICK run (shorter holds, coarser studies)" if rep.quick else "")
            + f". The reproduction ({rep.runs_simulated} simulated runs"
            + (", and the tunings of the comparison at equal robustness" if rep.equal_robustness is not None else "")
            + f") took {rep.wall_time_s:.1f} s."
        )
    )
    b.append(pg.Heading("Summary", 2))
    fe = "folded_to_extended"
    sh = "shoulder_0_180"
    b.append(_headline_table(rep))
    b.append(
        pg.Para(
            "Peak following-error ratio, independent cascade ÷ decoupled cascade (shoulder / elbow / wrist), under "
            "the default realistic conditions below, both cascades with the same velocity feedforward and no "
            f"acceleration feedforward of their own: {_headline(rep, sh)} on the shoulder 0 → 180° move (the "
            f"paper's experiment, Figs. 15–17) and {_headline(rep, fe)} on the folded → extended move (the paper's "
            "simulation study, Figs. 11–13). The paper reports 4–20×: elbow about 20×, shoulder and wrist "
            "roughly 4–8×." + _table2_unsettled(rep)
        )
    )
    att = rep.attribution(sh)
    b.append(
        pg.Para(
            "Most of what a naive comparison attributes to decoupling comes from velocity feedforward, which a "
            "decoupled drive needs (otherwise its speed loop, commanded to rest, fights the feedforward torque): on "
            f"the shoulder move, velocity feedforward alone cuts the moving shoulder's peak error "
            f"{format_ratio(att['velocity_feedforward_alone']['shoulder'])}, decoupling alone the held elbow's "
            f"{format_ratio(att['decoupling_alone']['elbow'])} and the wrist's "
            f"{format_ratio(att['decoupling_alone']['wrist'])}, both together "
            f"{format_ratio(att['both']['shoulder'])} / {format_ratio(att['both']['elbow'])} / "
            f"{format_ratio(att['both']['wrist'])}. The headline ratio compares like with like: decoupling given "
            "velocity feedforward in both."
        )
    )
    every = pg.Table(
        ("experiment / controller", *_ROT),
        tuple(
            (f"{exp}: {row[0]}", *row[1:])
            for exp in names
            for row in _ratio_rows(rep, exp, "realistic", Feedforward.VELOCITY)
        ),
        "Ratios independent ÷ controller, peak error, realistic conditions, velocity feedforward in both cascades.",
    )
    b.append(pg.Fold("Every controller at Table 2's gains, against the independent cascade (table)", (every,)))

    b.extend(_equal_robustness_blocks(rep))

    fx = facts(rep)
    b.append(pg.Heading("Conditions", 2))
    b.append(
        pg.Bullets(
            (
                f"Realistic (default): {fx.encoders}, {fx.velocity}, {fx.current_loop}, {fx.friction}, "
                f"{fx.delay}, and a seeded model mismatch of the controller's nominal robot: every link mass, "
                f"inertia and centroid scaled by an independent factor U(1 ± {mis.random_spread:g}), torque "
                f"constants {mis.torque_constant - 1:+.0%}. Friction is never in the controller's model. The drive "
                "data are listed below (folded).",
                "Ideal (contrast): exact position and velocity, ideal current loop, no friction, no delay, exact "
                "model.",
                f"Servo: {fx.servo_rate} position/speed loops, Table 2 gains on every axis under the series "
                "reading (integral rates, K_i = P·I; D = 10 ms; the appendix on Table 2's units), acceleration "
                f"feedforward low-passed at {_f(spec.acceleration_filter_hz)} Hz (the paper's filter).",
                "Computed torque: τ = M̂(q)(q̈_d + K_p e + K_d ė + K_i∫e) + Ĉq̇ + Ĝ with ζ = 1 and ωn chosen axis by "
                "axis so that its closed loop has the same −3 dB bandwidth as the cascade's position loop at the "
                "extended pose (M_jj, ideal current loop; the pose the H∞ outer loops are matched at, on both "
                "moves), and the cascade's integral rate K_i/K_p = 10 /s.",
                f"In position: inside ±{spec.settle_counts:g} encoder counts, held for {spec.settle_hold * 1e3:g} "
                "ms; settling times count from the end of the move.",
                "Each move is a quintic rest-to-rest reference; both cascades of a pair see the same reference, the "
                "same conditions, the same mismatch draw (same seed) and the same gains; they differ only in the "
                "decoupling feedforward.",
            )
        )
    )
    drive = pg.Table(
        ("quantity", *JOINT_NAMES, "source"),
        drive_rows(rep.robot),
        f"Drive data of the simulated robot ({rep.robot.name}) per axis, Z's units in brackets, "
        + (
            "with the source of each value (the paper gives none of them)."
            if fx.paper_robot
            else "as its robot file gives them."
        ),  # fmt: skip
    )
    b.append(pg.Fold("Drive data: every assumed value per axis and its source (table)", (drive,)))
    ct_rows = []
    for exp, design in rep.computed_torque_design.items():
        for a in _ROT:
            d = design[a]
            ct_rows.append(
                (
                    exp,
                    a,
                    _f(d["cascade_bandwidth_hz"]),
                    _f(d["natural_frequency_hz"]),
                    _f(d["integral_per_s3"]),
                )  # fmt: skip
            )
    ct = pg.Table(
        ("experiment", "axis", "cascade bandwidth [Hz]", "computed-torque ωn/2π [Hz]", "K_i [1/s³]"),
        tuple(ct_rows),
        "Computed torque matched to the cascade (T = L/(1+L) of each, −3 dB).",
    )
    b.append(pg.Fold("Computed torque matched to the cascade (table)", (ct,)))

    for mv in rep.moves:
        b.append(pg.Heading(f"{mv.title} ({mv.paper_figures})", 2))
        b.append(
            pg.Para(
                f"Quintic move of {mv.move_time:.2f} s from q = {np.round(mv.q_start, 4).tolist()} to "
                f"{np.round(mv.q_end, 4).tolist()} (rad, rad, rad, m), run for {mv.duration:.2f} s."
            )
        )
        b.append(pg.FigureRef(f"{mv.name}_paper", ""))
        b.append(pg.FigureRef(f"{mv.name}_controllers", ""))
        ratio_tables = tuple(
            pg.Table(
                ("controller", *_ROT),
                tuple(_ratio_rows(rep, mv.name, "realistic", ff)),
                f"Ratios independent ÷ controller, feedforward setting '{ff.value}' in both cascades "
                "(computed torque uses q̇_d in its own law).",
            )
            for ff in Feedforward
        )
        b.append(
            pg.Fold(
                "Every controller's metrics and ratios, realistic conditions (tables)",
                (
                    _metrics_table(
                        rep,
                        mv.name,
                        conditions="realistic",
                        caption="Realistic conditions, velocity feedforward in both cascades. Counts are encoder "
                        f"counts ({fx.count_quantum}); 'at tool' multiplies each joint's error by its lever arm to the "
                        "tool point.",
                    ),
                    *ratio_tables,
                ),
            )
        )
        b.append(pg.Heading("Attribution", 3))
        b.append(_attribution_table(rep, mv.name))
        b.append(pg.Fold("The attribution's four cascade runs (figure)", (pg.FigureRef(f"{mv.name}_attribution", ""),)))
        b.append(
            pg.Fold(
                "Ideal conditions, for contrast (figure and tables)",
                (
                    pg.FigureRef(f"{mv.name}_ideal", ""),
                    _metrics_table(rep, mv.name, conditions="ideal", caption="Ideal conditions."),
                    pg.Table(
                        ("controller", *_ROT),
                        tuple(_ratio_rows(rep, mv.name, "ideal", Feedforward.VELOCITY)),
                        "Ratios under ideal conditions: with an exact model decoupling is limited only by the "
                        "sampling and the acceleration filter.",
                    ),
                ),
            )
        )

    b.extend(_hinf_blocks(rep))
    b.extend(_loop_blocks(rep))
    for st in rep.studies:
        if st.study.placement == "body":
            b.extend(st.study.blocks(rep, st.result))

    b.append(pg.Heading("Against the paper", 2))
    b.extend(_paper_comparison(rep))

    b.extend(_event_blocks(rep))

    appendices = [st for st in rep.studies if st.study.placement == "appendix"]
    for letter, st in zip("ABCDEFGHIJKLMNOPQRSTUVWXYZ", appendices):
        blocks = st.study.blocks(rep, st.result)
        if blocks and isinstance(blocks[0], pg.Heading):  # its heading, lettered as an appendix
            text = blocks[0].text
            blocks = [pg.Heading(f"Appendix {letter}: {text[:1].lower()}{text[1:]}", 2), *blocks[1:]]
        b.extend(blocks)
    last = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"[len(appendices)]
    b.append(pg.Heading(f"Appendix {last}: configuration, versions, files", 2))
    files = pg.Bullets(
        (
            "metrics.json / metrics.csv: every metric of every kept run, the ratios, the attribution and every study ("
            + ", ".join(rep.study_names or ("none",))
            + ").",
            "runs/<experiment>/<conditions>_<feedforward>_<controller>.npz: the time series of every kept run "
            "(scaralab.load_result; scaralab compare).",
            "config.json: the full configuration of every kept run (servo, conditions, mismatch, seed).",
            "Versions: " + ", ".join(f"{k} {v}" for k, v in rep.versions.items()),
            f"Specification: {json.dumps(spec.model_dump(mode='json'))}",
        )
    )
    configs = tuple(pg.Details(f"{r.experiment} / {r.key}", json.dumps(_run_config(r), indent=1)) for r in rep.runs)
    b.append(pg.Fold("Files, versions, the specification and every kept run's configuration", (files, *configs)))
    return b


#: event kinds that are notes on the servo, not actions of a drive safety function
_NOTE_EVENTS = ("current_limit",)
_EVENT_ROWS = 60


def _event_blocks(rep: Reproduction) -> list[pg.Block]:
    """The kept runs' events, shown when any occurred: the servo's current-limit notes and every drive safety
    function that acted (docs/safety.md)."""
    rows = [
        (f"{r.experiment} / {r.key}", e.axis, f"{e.time:.4f}", e.kind, e.detail)
        for r in rep.runs
        for e in r.result.events
    ]
    if not rows:
        return []
    acted = sum(1 for row in rows if row[3] not in _NOTE_EVENTS)
    safety = rep.spec.safety
    text = f"{len(rows)} events in the kept runs. " + (
        "Drive safety functions: none configured, so every event is a note that a current command reached its "
        "limit (the run goes on, saturated)."
        if safety is None
        else f"Drive safety functions configured ({json.dumps(safety.model_dump(mode='json'))}); "
        f"{acted} of the events are their actions (a stopped run's errors include the stop)."
    )
    blocks: list[pg.Block] = [pg.Heading("Drive events", 2), pg.Para(text)]
    shown = rows[:_EVENT_ROWS]
    caption = "Events of the kept runs, in time order per run"
    if len(rows) > len(shown):
        caption += f" (the first {len(shown)} of {len(rows)}; every event is in the runs' .npz files)"
    blocks.append(pg.Table(("run", "axis", "t [s]", "event", "detail"), tuple(shown), caption=caption))
    return blocks


def _paper_comparison(rep: Reproduction) -> list[pg.Block]:
    fe = rep.run("folded_to_extended", "decoupled_feedforward")
    paper_fe = PAPER_REPORTED["folded_to_extended"]["decoupled_peak_error_rad"]
    r = rep.ratios("shoulder_0_180")["decoupled_feedforward"]
    ind = rep.run("shoulder_0_180", "independent")
    dec = rep.run("shoulder_0_180", "decoupled_feedforward")
    move = rep.moves[1].move_time

    def steady(run: Run) -> str:
        ts = [run.metrics.axes[a].settling_time_s for a in _ROT]
        if any(math.isnan(t) for t in ts):
            return "not all axes within the run"
        return f"{move + max(ts):.2f} s"

    def peak(axis: str) -> str:
        return f"{_f(fe.metrics.axes[axis].peak_error_rad * 1e3)} mrad"

    rows = [
        ("decoupled peak error, folded → extended (Figs. 11–13), shoulder", f"≈ {paper_fe['shoulder'] * 1e3:g} mrad",
         peak("shoulder")),
        ("… elbow", f"≈ {paper_fe['elbow'] * 1e3:g} mrad", peak("elbow")),
        ("… wrist", f"≈ {paper_fe['wrist'] * 1e3:g} mrad", peak("wrist")),
        ("error reduction, shoulder move (Figs. 15–17), shoulder", "4–8×", format_ratio(r["shoulder"])),
        ("… elbow", "≈ 20×", format_ratio(r["elbow"])),
        ("… wrist", "4–8×", format_ratio(r["wrist"])),
        ("steady state (from the start), independent", "≈ 2 s", steady(ind)),
        ("steady state (from the start), decoupled", "≈ 2 s, similar speed", steady(dec)),
    ]  # fmt: skip
    out: list[pg.Block] = [pg.Table(("quantity", "paper", "this reproduction (realistic)"), tuple(rows))]
    lo, hi = 4.0, 20.0
    inside = [a for a in _ROT if lo <= r[a] <= hi]
    settled = [steady(ind), steady(dec)]
    if any(x.startswith("not") for x in settled):
        settle_text = (
            "Settling: at Table 2's gains not every axis of the shoulder move settles within the run (independent: "
            f"{settled[0]}; decoupled: {settled[1]}), where the paper reports steady state in about 2 s for both; "
            "the summary names the axes, and the loop analysis shows why (a fraction of a dB of gain margin where "
            "the move ends, which friction without damping at rest does not hold)."
        )
    else:
        settle_text = (
            f"Settling: steady state {settled[0]} (independent) and {settled[1]} (decoupled) from the start of the "
            f"{move:.2f} s move, against the paper's about 2 s for both."
        )
    findings = [f for st in rep.studies for f in st.study.findings(rep, st.result)]
    out.append(
        pg.Bullets(
            (
                f"Ratios: {', '.join(inside) if inside else 'no axis'} of the shoulder move fall inside the paper's "
                f"4–20×; the elbow's {format_ratio(r['elbow'])} against the paper's ≈ 20×. The conditions were not "
                f"tuned to land on the paper's numbers: the ±{rep.spec.model_spread * 100:g} % spread and the "
                f"{rep.spec.torque_constant_error:+.0%} torque-constant error are stated assumptions about a CAD-based "
                "model and catalogue motor data, and the friction is the robot file's.",
                *findings,
                "Simulated peak errors (Figs. 11–13): the paper's 0.1 rad shoulder error with decoupling would be "
                "5.7° — 75 mm at the tool — which no stable reading of Table 2 on this model produces (the largest, "
                "with the 'parallel' reading and no velocity feedforward, is tens of mrad: the appendix on Table 2's "
                "units); its printed equations and unstated Simulink drive data (errata in docs/errata.md) leave its "
                "simulation unreproducible in absolute terms. The ratios, which the paper reports from its "
                "experiment, are the comparable quantity.",
                settle_text,
                "Computed torque, matched to the cascade in reference bandwidth, is much softer against disturbances: "
                "the cascade's speed loop adds stiffness. Under realistic conditions its PID outer loop hunts "
                "against Coulomb and Stribeck friction (a stick-slip cycle of hundreds of counts after the move; "
                "with friction off it settles within a few counts), so it ends up worse than both cascades there, "
                "while under ideal conditions it tracks best. The paper does not report computed torque alone.",
            )
        )
    )
    return out


def _hinf_blocks(rep: Reproduction) -> list[pg.Block]:
    if not rep.hinf_design:
        return []
    return [
        pg.Heading("PD plus robust: H∞ outer loops", 2),
        pg.Para(
            "The paper's 'three PD plus robust controllers' (Section III-B): computed torque whose outer loop on each "
            "rotary axis is a mixed-sensitivity H∞ controller (W_S with integral action from the bandwidth and the "
            "peak sensitivity, W_KS from the acceleration the drive can give, W_T from the roll-off), compiled into "
            f"the servo as a state-space block (Tustin at {facts(rep).servo_rate}; orders in the table). It runs as "
            "the controller 'computed_torque_hinf' in every table above. The Z axis keeps its PID."
        ),
        _hinf_table(rep),
    ]


def _unstable_poses(rep: Reproduction, ctrl: str) -> list[tuple[str, bool]]:
    """(pose, friction-held) of each pose at which ``ctrl``'s linearised closed loop is unstable."""
    out = []
    for pose, la in rep.loops.get(ctrl, {}).items():
        if not la.stable:
            rows = [r for r in la.table() if r["axis"] != "z"]
            out.append((pose, any(r.get("friction_held") for r in rows)))
    return out


def _weakest_sentence(rep: Reproduction, ctrl: str, who: str, pose, axis, gm, pm) -> str:
    """The weakest stable loop of ``ctrl``, said after the poses where its loop is unstable (whose margins describe
    no loop), so that the sentence never calls a loop stable that is not."""
    bad = _unstable_poses(rep, ctrl)
    head = ""
    if bad:
        where = " and ".join(f"the {p} pose" + (" (held there only by friction in the simulation)" if held else "")
                             for p, held in bad)  # fmt: skip
        head = f"{who}'s linearised closed loop is unstable at {where}. "
    if not math.isfinite(gm):
        return head + (f"{who} has no stable loop among the poses analysed. " if bad else "")
    lead = "Of its stable loops the weakest" if bad else f"{who}'s weakest loop"
    return head + f"{lead} is the {axis} at the {pose} pose: gain margin {_f(gm)} dB, phase margin {_f(pm)}°. "


def _loop_blocks(rep: Reproduction) -> list[pg.Block]:
    if not rep.loops:
        return []
    pose, axis, gm, pm = _weakest_loop(rep, "independent")
    pose_ct, axis_ct, gm_ct, pm_ct = _weakest_loop(rep, "computed_torque")
    fx = facts(rep)
    return [
        pg.Heading("Loop analysis", 2),
        pg.Para(
            "Each controller linearised at rest at the folded and extended poses (scaralab.loop_analysis: the true "
            f"mass matrix with rotor inertias, {fx.current_loop}, the {fx.servo_rate} servo laws, the velocity "
            f"estimate and {fx.delay_short}; exact at the servo samples, checked against sine sweeps of the "
            "simulator to 0.01 %). "
            + _weakest_sentence(rep, "independent", "The independent cascade", pose, axis, gm, pm)
            + _edge_sentence(fx, gm)
            + _weakest_sentence(rep, "computed_torque", "Computed torque", pose_ct, axis_ct, gm_ct, pm_ct)
            + "The coupling figures (folded below) show why decoupling helps: the cascade's axes answer each other's "
            "references, computed torque's hardly at all."
        ),
        pg.Fold("Every controller's margins at the folded and extended poses (table)", (_loops_table(rep),)),
        pg.FigureRef("loops_bode_extended", ""),
        *[pg.FigureRef(f"loops_margins_{c}", "") for c in rep.pose_sweeps if c == "independent"],
        pg.Fold(
            "The coupling between axes, cascade and computed torque, and the other margins from folded to extended "
            "(figures and table)",
            (
                pg.FigureRef("loops_coupling_folded", ""),
                pg.FigureRef("loops_coupling_folded_ct", ""),
                *[pg.FigureRef(f"loops_margins_{c}", "") for c in rep.pose_sweeps if c != "independent"],
                _pose_sweep_table(rep),
            ),
        ),
    ]


def _edge_sentence(fx, gm_db: float) -> str:
    """What the weakest margin means, said only where it holds: a loop within 1 dB of instability."""
    if not (math.isfinite(gm_db) and gm_db < 1.0):
        return ""
    why = ("With the assumed drives (torque constants chosen for stability without delay), "
           if fx.paper_robot else "With these drives, ")  # fmt: skip
    return (why + f"{fx.delay} leaves the cascade's fast speed loops at the edge of stability where the effective "
            "inertia is smallest (a fraction of a dB of gain margin). ")  # fmt: skip


def _run_config(r: Run) -> dict:
    md = r.result.metadata
    return {
        "scenario": md.get("scenario"),
        "seed": md.get("seed"),
        "duration": md.get("duration"),
        "move_time": md.get("move_time"),
        "controller": md.get("controller"),
        "servo_config": md.get("servo_config"),
        "conditions": md.get("conditions"),
        "mismatch": md.get("mismatch"),
        "nominal_robot": md.get("nominal_robot"),
        "robot": md.get("robot"),
        "run": run_path(r),
    }


# -------------------------------------------------------------------------------------------------------- write


def _render_all(figures: list) -> list[tuple[bytes, bytes]]:
    """PNG and SVG bytes of each figure, drawn by two worker processes where the machine has the cores (drawing is
    most of the report's time and matplotlib is single-threaded; :func:`scaralab.sim.batch.map_forked`)."""
    return map_forked(figure_png_svg_bytes, figures)


def _with_captions(blocks, figs) -> list:
    """The blocks with each figure's caption, folds included; a figure without data (a study left empty) is left
    out, and a fold left empty by that with it."""
    out = []
    for b in blocks:
        if isinstance(b, pg.FigureRef):
            if b.name in figs:
                out.append(pg.FigureRef(b.name, figs[b.name][1]))
        elif isinstance(b, pg.Fold):
            inner = _with_captions(b.blocks, figs)
            if inner:
                out.append(pg.Fold(b.summary, tuple(inner)))
        else:
            out.append(b)
    return out


def write_reproduction(rep: Reproduction, out: str | os.PathLike) -> ReportFiles:
    """Write the whole reproduction into folder ``out`` (created if missing) and return the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for r in rep.runs:
        (out / run_path(r)).parent.mkdir(parents=True, exist_ok=True)
    # the runs are compressed and written by a thread (zlib releases the GIL) while the figures are drawn
    with ThreadPoolExecutor(max_workers=1) as saver:
        saving = [saver.submit(r.result.save, out / run_path(r)) for r in rep.runs]
        figs = reproduction_figures(rep)
        rendered = _render_all([fig for fig, _ in figs.values()])
        runs = [f.result() for f in saving]
    blocks = _with_captions(report_blocks(rep), figs)
    images: dict[str, bytes] = {}
    fig_paths = []
    for name, (png, svg) in zip(figs, rendered):
        images[name] = png
        fig_paths.append(atomic_write_bytes(out / "figures" / f"{name}.png", png))
        fig_paths.append(atomic_write_bytes(out / "figures" / f"{name}.svg", svg))
    doc = metrics_document(rep)
    mj = atomic_write_bytes(out / "metrics.json", json.dumps(doc, indent=1, allow_nan=False).encode())
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    w.writeheader()
    for row in metrics_rows(rep):
        w.writerow(row)
    mc = atomic_write_bytes(out / "metrics.csv", buf.getvalue().encode())
    cj = atomic_write_bytes(
        out / "config.json",
        json.dumps(
            {"spec": rep.spec.model_dump(mode="json"), "runs": [_run_config(r) for r in rep.runs]},
            indent=1,
            default=str,
        ).encode(),
    )
    title = "scaralab: the paper reproduced"
    md = atomic_write_bytes(out / "report.md", pg.to_markdown(blocks).encode())
    ht = atomic_write_bytes(out / "report.html", pg.to_html(blocks, images, title=title).encode())
    return ReportFiles(out, ht, md, mj, mc, cj, tuple(runs), tuple(fig_paths))
