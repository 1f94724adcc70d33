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
from ..experiments.paper import CONTROLLERS, PAPER_REPORTED, ROBUST_DISTURBANCES, Feedforward, Reproduction, Run
from ..model.records import JOINT_NAMES
from ..sim.batch import map_forked
from ..viz import figure_png_svg_bytes, plot_curves, plot_errors, plot_metric_bars, plot_response
from ..viz.loop_plots import plot_loop_bode, plot_margins_vs_pose, plot_singular_values
from . import page as pg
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


def _f(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    if x == 0:
        return "0"
    rounded = float(f"{x:.{digits}g}")
    if 10 ** (digits - 1) <= abs(rounded) < 1e6:  # no exponent where the digits fit: '37700', not '3.77e+04'
        return f"{rounded:.0f}"
    return f"{x:.{digits}g}"


def format_ratio(r: float) -> str:
    """A ratio for a table: '4.25×', '> 10⁴' beyond ten thousand (an error at numerical zero), '—' if undefined."""
    if r is None or math.isnan(r):
        return "—"
    if math.isinf(r) or r > 1e4:
        return "> 10⁴"
    r3 = float(f"{r:.3g}")
    if r3 >= 100.0:  # three significant digits without an exponent: '5540×', not '5.54e+03×'
        return f"{r3:.0f}×"
    return f"{r:.3g}×"


def _settle(t: float) -> str:
    """A settling time for a table: 'in position at the move's end' for 0 (inside the band from the move's end on,
    not '0.000 s'), 'not within the run' where it never settles."""
    if math.isnan(t):
        return "not within the run"
    return "in position at the move's end" if t == 0.0 else f"{t:.3f} s"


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
        pts = [p for p in rep.sweep(mv.name, "model_error")]
        spreads = sorted({float(p.value) for p in pts})
        if spreads:
            med, lo, hi = {}, {}, {}
            for j, a in enumerate(_ROT):
                vals = [[p.ratio[j] for p in pts if p.value == s] for s in spreads]
                med[a] = np.array([np.nanmedian(v) if np.any(np.isfinite(v)) else np.nan for v in vals])
                lo[a] = np.array([np.nanmin(v) if np.any(np.isfinite(v)) else np.nan for v in vals])
                hi[a] = np.array([np.nanmax(v) if np.any(np.isfinite(v)) else np.nan for v in vals])
            seeds = rep.spec.sensitivity_seeds
            fig = plot_curves(
                np.array(spreads) * 100,
                med,
                xlabel="model error: spread of link masses, inertias, centroids [± %]",
                ylabel="independent ÷ decoupled peak error [-]",
                title=f"{mv.title}: decoupling gain vs model error",
                logy=True,
                bands={a: (lo[a], hi[a]) for a in _ROT} if seeds > 1 else None,
                reference_band=(4.0, 20.0, "paper: 4–20×"),
            )
            figs[f"{mv.name}_model_error"] = (
                fig,
                f"{mv.title}: peak-error ratio per axis against the model error (median over {seeds} seeds"
                + (", band: min–max" if seeds > 1 else "")
                + f"; torque-constant error {rep.spec.torque_constant_error:+.0%} throughout; realistic conditions, "
                "velocity feedforward in both cascades). Shaded: the paper's 4–20×.",
            )
        fpts = rep.sweep(mv.name, "filter")
        finite = [p for p in fpts if p.value is not None]
        if finite:
            x = np.array([float(p.value) for p in finite])
            order = np.argsort(x)
            curves = {a: np.array([finite[i].ratio[j] for i in order]) for j, a in enumerate(_ROT)}
            fig = plot_curves(
                x[order],
                curves,
                xlabel="acceleration-feedforward low-pass cut-off [Hz]",
                ylabel="independent ÷ decoupled peak error [-]",
                title=f"{mv.title}: decoupling gain vs feedforward filter",
                logy=True,
            )
            ax = fig.axes[0]
            ax.set_xscale("log")
            off = [p for p in fpts if p.value is None]
            if off:
                for j, line in enumerate(ax.get_lines()[: len(_ROT)]):
                    ax.axhline(off[0].ratio[j], color=line.get_color(), linestyle=":", linewidth=1.0)
            figs[f"{mv.name}_filter"] = (
                fig,
                f"{mv.title}: peak-error ratio per axis against the cut-off of the low-pass on the acceleration "
                "feedforward (the paper's filter); dotted lines: no filter. Realistic conditions, seed "
                f"{rep.spec.seed}.",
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
                _f(d["target_bandwidth_rad_s"] / _TWO_PI),
                _f(d["bandwidth_rad_s"] / _TWO_PI),
                _f(d["ws_crossover_hz"]),
                _f(d["roll_off_hz"]),
                _f(d["gamma"], 4) + ("" if d["gamma"] <= 1.0 else " (> 1: weights not met)"),
                f"{d['order']} ({d['discrete_order']})",
                _f(20.0 * math.log10(d["margin_gain_margin"])) if d["margin_gain_margin"] > 0 else "—",
                _f(d["margin_phase_margin"]),
                _f(d["margin_delay_margin"] * 1e3),
                _f(d["margin_peak_sensitivity"]),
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


def _robust_summary(rep: Reproduction) -> dict[tuple[str, str, float], tuple[float, float, float]]:
    """(experiment, disturbance, spread) → median PD ÷ H∞ peak-error ratio per rotary axis over the seeds."""
    out = {}
    for mv in rep.moves:
        pts = rep.sweep(mv.name, "robust")
        keys = sorted({(p.disturbance, float(p.value)) for p in pts})
        for dist, spread in keys:
            sel = [p for p in pts if p.disturbance == dist and float(p.value) == spread]
            med = tuple(float(np.nanmedian([p.ratio[j] for p in sel])) for j in range(3))
            out[(mv.name, dist, spread)] = med
    return out


def _robust_table(rep: Reproduction) -> pg.Table:
    rows = tuple(
        (exp, dist, f"± {spread * 100:g} %", *(format_ratio(x) for x in med))
        for (exp, dist, spread), med in _robust_summary(rep).items()
    )
    return pg.Table(
        ("experiment", "disturbance", "model error", *_ROT),
        rows,
        f"Computed torque: PID peak error ÷ H∞ peak error (> 1: the robust loop is better), median over "
        f"{rep.spec.robust_seeds} seeds; realistic conditions, torque-constant error "
        f"{rep.spec.torque_constant_error:+.0%}.",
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
    return [(c, *(format_ratio(r[c][a]) for a in _ROT)) for c in CONTROLLERS[1:]]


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


def _model_error_summary(rep: Reproduction, exp: str) -> dict[float, dict[str, tuple[float, float, float]]]:
    """spread → axis → (median, min, max) of the ratio over the seeds (NaN-aware)."""
    out: dict[float, dict[str, tuple[float, float, float]]] = {}
    pts = rep.sweep(exp, "model_error")
    for s_ in sorted({float(p.value) for p in pts}):
        row = {}
        for j, a in enumerate(_ROT):
            v = np.array([p.ratio[j] for p in pts if float(p.value) == s_], float)
            v = v[np.isfinite(v)]
            row[a] = (float(np.median(v)), float(v.min()), float(v.max())) if v.size else (math.nan,) * 3
        out[s_] = row
    return out


def _model_error_table(rep: Reproduction, exp: str) -> pg.Table:
    rows = []
    for s_, row in _model_error_summary(rep, exp).items():
        rows.append(
            (f"± {s_ * 100:g} %", *(f"{format_ratio(m)} ({_f(lo)}–{_f(hi)})" for m, lo, hi in (row[a] for a in _ROT)))
        )
    failures = [p.failure for p in rep.sweep(exp, "model_error") if p.failure]
    cap = f"Ratio per axis, median (min–max) over {rep.spec.sensitivity_seeds} seeds."
    if failures:
        cap += f" {len(failures)} runs diverged: {failures[0]}"
    return pg.Table(("model error", *_ROT), tuple(rows), cap)


def _without_empty_notes(table: pg.Table) -> pg.Table:
    """``table`` without its "note" column where no row has a note."""
    if "note" not in table.header:
        return table
    k = table.header.index("note")
    if any(row[k] for row in table.rows):
        return table
    drop = lambda cells: tuple(c for i, c in enumerate(cells) if i != k)  # noqa: E731
    return pg.Table(drop(table.header), tuple(drop(r) for r in table.rows), table.caption)


def _filter_table(rep: Reproduction, exp: str) -> pg.Table:
    pts = sorted(rep.sweep(exp, "filter"), key=lambda p: math.inf if p.value is None else float(p.value))
    rows = tuple(
        ("off" if p.value is None else f"{float(p.value):g} Hz", *(format_ratio(x) for x in p.ratio[:3]), p.failure)
        for p in pts
    )
    return _without_empty_notes(
        pg.Table(("cut-off", *_ROT, "note"), rows, "Ratio per axis against the feedforward filter's cut-off.")
    )


def _conditions_table(rep: Reproduction) -> pg.Table:
    rows = []
    for mv in rep.moves:
        ideal = rep.ratios(mv.name, conditions="ideal")["decoupled_feedforward"]
        real = rep.ratios(mv.name)["decoupled_feedforward"]
        rows.append((mv.name, "ideal (none on)", *(format_ratio(ideal[a]) for a in _ROT)))
        for p in rep.sweep(mv.name, "conditions"):
            rows.append((mv.name, f"only {str(p.value).replace('_', ' ')}", *(format_ratio(x) for x in p.ratio[:3])))
        rows.append((mv.name, "realistic (all on)", *(format_ratio(real[a]) for a in _ROT)))
    return pg.Table(
        ("experiment", "conditions", *_ROT),
        tuple(rows),
        "Independent ÷ decoupled peak error, velocity feedforward in both cascades, starting from the ideal case and "
        "switching one realistic condition on at a time.",
    )


def _limiting_condition(rep: Reproduction, exp: str, axis: str) -> tuple[str, float]:
    j = _ROT.index(axis)
    pts = [p for p in rep.sweep(exp, "conditions") if math.isfinite(p.ratio[j])]
    if not pts:
        return "—", math.nan
    p = min(pts, key=lambda q: q.ratio[j])
    return str(p.value).replace("_", " "), p.ratio[j]


def _units_table(rep: Reproduction) -> pg.Table:
    rows = []
    for mv in rep.moves:
        for p in rep.sweep(mv.name, "units"):
            for name, m in (("independent", p.independent), ("decoupled_feedforward", p.decoupled)):
                if m is None:
                    rows.append((mv.name, str(p.value), p.feedforward.value, name, "diverged", "", "", p.failure))
                    continue
                pk = "/".join(_f(m.axes[a].peak_error_rad * 1e3) for a in _ROT)
                st = "/".join(
                    "—" if math.isnan(m.axes[a].settling_time_s) else f"{m.axes[a].settling_time_s:.2f}" for a in _ROT
                )
                end = "/".join(_f(abs(m.axes[a].end_error_rad) / _quantum(rep, a), 2) for a in _ROT)
                rows.append((mv.name, str(p.value), p.feedforward.value, name, pk, st, end, ""))
            rows.append(
                (
                    mv.name,
                    str(p.value),
                    p.feedforward.value,
                    "ratio",
                    "/".join(format_ratio(x) for x in p.ratio[:3]),
                    "",
                    "",
                    "",
                )
            )
    return _without_empty_notes(
        pg.Table(
            (
                "experiment",
                "Table 2 reading",
                "velocity feedforward",
                "controller",
                "peak |e| S/E/W [mrad]",
                "settling S/E/W [s] (— : not within the run)",
                "|end e| S/E/W [counts]",
                "note",
            ),
            tuple(rows),
            "Each reading of the unstated Table 2 units, both cascades, each feedforward setting, realistic conditions "
            "(motor data unchanged).",
        )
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
            "The ratios above rest on Table 2's cascade as the project reads it, whose worst loop-at-a-time margins "
            f"over {n_plants} plants (the poses and payloads below) are GM "
            + " / ".join(f"{_f(t2[a]['gm_db'], 2)}" for a in _ROT)
            + " dB, PM "
            + " / ".join(f"{_f(t2[a]['pm_deg'], 2)}" for a in _ROT)
            + "°, M_s "
            + " / ".join(f"{_f(t2[a]['ms'], 3)}" for a in _ROT)
            + " (shoulder / elbow / wrist; the tuner's 360-point grid): a loop no drive engineer would commission. "
            "Here each controller is instead tuned by scaralab.tune to one specification — GM ≥ "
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
    mrows.append(("Table 2 (as read)", *cells, "fails the spec", "—"))
    blocks.append(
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
    blocks.append(
        pg.Table(
            ("move", *(f"{a}: tuned / Table 2 [mrad]" for a in _ROT)),
            tuple(prow),
            "Peak following error of the independent cascade, tuned to the spec against Table 2's gains (same "
            "conditions). Table 2's loop, on the edge of stability, follows more tightly where it is stiffer; the "
            "tuned loop pays for its margins in following error.",
        )
    )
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
    b.append(
        pg.Table(
            ("experiment / controller", *_ROT),
            tuple(
                (f"{exp}: {row[0]}", *row[1:])
                for exp in names
                for row in _ratio_rows(rep, exp, "realistic", Feedforward.VELOCITY)
            ),
            "Ratios independent ÷ controller, peak error, realistic conditions, velocity feedforward in both cascades.",
        )
    )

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
                "data are listed below.",
                "Ideal (contrast): exact position and velocity, ideal current loop, no friction, no delay, exact "
                "model.",
                f"Servo: {fx.servo_rate} position/speed loops, Table 2 gains on every axis under the series "
                "reading (integral rates, K_i = P·I; D = 10 ms; see Appendix A), acceleration feedforward low-passed "
                f"at {_f(spec.acceleration_filter_hz)} Hz (the paper's filter).",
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
    b.append(
        pg.Table(
            ("quantity", *JOINT_NAMES, "source"),
            drive_rows(rep.robot),
            f"Drive data of the simulated robot ({rep.robot.name}) per axis, Z's units in brackets, "
            + (
                "with the source of each value (the paper gives none of them)."
                if fx.paper_robot
                else "as its robot file gives them."
            ),  # fmt: skip
        )
    )
    ct_rows = []
    for exp, design in rep.computed_torque_design.items():
        for a in _ROT:
            d = design[a]
            ct_rows.append(
                (
                    exp,
                    a,
                    _f(d["cascade_bandwidth_rad_s"] / _TWO_PI),
                    _f(d["natural_frequency_rad_s"] / _TWO_PI),
                    _f(d["integral_per_s3"]),
                )  # fmt: skip
            )
    b.append(
        pg.Table(
            ("experiment", "axis", "cascade bandwidth [Hz]", "computed-torque ωn/2π [Hz]", "K_i [1/s³]"),
            tuple(ct_rows),
            "Computed torque matched to the cascade (T = L/(1+L) of each, −3 dB).",
        )
    )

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
        b.append(pg.FigureRef(f"{mv.name}_attribution", ""))
        b.append(pg.Heading("Ideal conditions", 3))
        b.append(pg.FigureRef(f"{mv.name}_ideal", ""))
        b.append(
            pg.Fold(
                "Metrics and ratios under ideal conditions (tables)",
                (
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

    b.append(pg.Heading("Sensitivity", 2))
    b.append(
        pg.Para(
            "The paper's 4–20× depends on how well the controller's model matches the arm: decoupling removes the "
            "coupling only as far as M̂, Ĉ and Ĝ are right. The model-error study redraws the mismatch per seed at "
            "each spread (the torque-constant error stays), both cascades with the same seed. The filter study "
            "varies the cut-off of the low-pass on the acceleration feedforward, including no filter; the "
            "independent cascade does not read that signal, so its run is the main one."
        )
    )
    for mv in rep.moves:
        b.append(pg.FigureRef(f"{mv.name}_model_error", ""))
        b.append(pg.FigureRef(f"{mv.name}_filter", ""))
        b.append(pg.Fold(f"{mv.title}: the model-error and filter studies (tables)",
                         (_model_error_table(rep, mv.name), _filter_table(rep, mv.name))))  # fmt: skip
    b.append(pg.Heading("What limits the ratio", 3))
    b.append(
        pg.Para(
            "The ideal case with one realistic condition switched on at a time shows which one holds the decoupling "
            "gain down. Friction, which neither controller models, acts on both cascades alike and so caps the "
            "ratio of the axes it loads; model and torque-constant errors leave coupling that the feedforward does "
            "not cancel."
        )
    )
    b.append(pg.Fold("One realistic condition at a time (table)", (_conditions_table(rep),)))

    b.extend(_hinf_blocks(rep))
    b.extend(_loop_blocks(rep))

    b.append(pg.Heading("Against the paper", 2))
    b.extend(_paper_comparison(rep))

    b.extend(_event_blocks(rep))

    b.append(pg.Heading("Appendix A: the units of Table 2", 2))
    units_para = pg.Para(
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
    b.append(pg.Fold("Each reading of the unstated Table 2 units (text and table)", (units_para, _units_table(rep))))

    b.append(pg.Heading("Appendix B: configuration, versions, files", 2))
    files = pg.Bullets(
        (
            "metrics.json / metrics.csv: every metric of every kept run, the ratios, attribution and sweeps.",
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

    rows = [
        (
            "decoupled peak error, folded → extended (Figs. 11–13), shoulder",
            f"≈ {paper_fe['shoulder']} rad",
            f"{fe.metrics.axes['shoulder'].peak_error_rad:.2g} rad",
        ),
        ("… elbow", f"≈ {paper_fe['elbow']} rad", f"{fe.metrics.axes['elbow'].peak_error_rad:.2g} rad"),
        ("… wrist", f"≈ {paper_fe['wrist']} rad", f"{fe.metrics.axes['wrist'].peak_error_rad:.2g} rad"),
        ("error reduction, shoulder move (Figs. 15–17), shoulder", "4–8×", format_ratio(r["shoulder"])),
        ("… elbow", "≈ 20×", format_ratio(r["elbow"])),
        ("… wrist", "4–8×", format_ratio(r["wrist"])),
        ("steady state (from the start), independent", "≈ 2 s", steady(ind)),
        ("steady state (from the start), decoupled", "≈ 2 s, similar speed", steady(dec)),
    ]
    out: list[pg.Block] = [pg.Table(("quantity", "paper", "this reproduction (realistic)"), tuple(rows))]
    lo, hi = 4.0, 20.0
    inside = [a for a in _ROT if lo <= r[a] <= hi]
    ideal = rep.ratios("shoulder_0_180", conditions="ideal")["decoupled_feedforward"]
    unfiltered = rep.sweep("shoulder_0_180", "ideal_filter")
    limits = {a: _limiting_condition(rep, "shoulder_0_180", a) for a in _ROT}
    summary = _model_error_summary(rep, "shoulder_0_180")
    spreads = sorted(summary)
    trend = ""
    if len(spreads) >= 2:
        s0, s1 = spreads[0], spreads[-1]
        trend = (
            " Against the model error (median over seeds), the shoulder move's ratio goes from "
            + " / ".join(format_ratio(summary[s0][a][0]) for a in _ROT)
            + f" at ± {s0 * 100:g} % to "
            + " / ".join(format_ratio(summary[s1][a][0]) for a in _ROT)
            + f" at ± {s1 * 100:g} % (shoulder / elbow / wrist)."
        )
    out.append(
        pg.Bullets(
            (
                f"Ratios: {', '.join(inside) if inside else 'no axis'} of the shoulder move fall inside the paper's "
                f"4–20×; the elbow's {format_ratio(r['elbow'])} is below the paper's ≈ 20×. Under ideal conditions the "
                "ratios are " + " / ".join(format_ratio(ideal[a]) for a in _ROT) + ", bounded there by the "
                f"{_f(rep.spec.acceleration_filter_hz)} Hz feedforward filter"
                + (
                    " (without it: " + " / ".join(format_ratio(x) for x in unfiltered[0].ratio[:3]) + ")"
                    if unfiltered
                    else ""
                )
                + ". Of the realistic conditions taken one at a time, the one that "
                "holds each axis lowest is "
                + ", ".join(f"{a}: {limits[a][0]} ({format_ratio(limits[a][1])})" for a in _ROT)
                + "."
                + trend
                + " The conditions were not tuned to land on the paper's numbers: the ±10 % spread "
                "and the −5 % torque-constant error are stated assumptions about a CAD-based model and catalogue "
                "motor data, and the friction is the robot file's.",
                "Simulated peak errors (Figs. 11–13): the paper's 0.1 rad shoulder error with decoupling would be "
                "5.7° — 75 mm at the tool — which no stable reading of Table 2 on this model produces (the largest, "
                "with the 'parallel' reading and no velocity feedforward, is tens of mrad: Appendix A); its printed "
                "equations and unstated Simulink drive data (errata in docs/errata.md) leave its simulation "
                "unreproducible in absolute terms. The ratios, which the paper reports from its experiment, are the "
                "comparable quantity.",
                "Settling: with the default reading both cascades are in position within a fraction of a second of "
                "the move's end, which with the 1.5 s move is 'steady state in about 2 s' from the start, as the "
                "paper says; under the 'parallel' reading without velocity feedforward the error left after the "
                "move decays with τ ≈ 10 s (Appendix A).",
                _filter_sentence(rep),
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
    summary = _robust_summary(rep)
    vals = [x for med in summary.values() for x in med if math.isfinite(x)]
    wins = sum(1 for x in vals if x > 1.05)
    losses = sum(1 for x in vals if x < 1 / 1.05)
    by_dist = {}
    for (exp, dist, spread), med in summary.items():
        by_dist.setdefault(dist, []).extend(x for x in med if math.isfinite(x))
    dist_text = "; ".join(
        f"{d}: median {format_ratio(float(np.median(v)))} (range {_f(min(v))}–{_f(max(v))})"
        for d, v in by_dist.items()
        if v
    )
    return [
        pg.Heading("PD plus robust: H∞ outer loops", 2),
        pg.Para(
            "The paper's 'three PD plus robust controllers' (Section III-B): computed torque whose outer loop on each "
            "rotary axis is a mixed-sensitivity H∞ controller (W_S with integral action from the bandwidth and the "
            "peak sensitivity, W_KS from the acceleration the drive can give, W_T from the roll-off), compiled into "
            f"the servo as a 10th-order state-space block (Tustin at {facts(rep).servo_rate}). It runs as the "
            "controller 'computed_torque_hinf' in every table above. The Z axis keeps its PID."
        ),
        _hinf_table(rep),
        pg.Heading("Does the robust loop beat PD alone?", 3),
        pg.Para(
            "Both computed-torque variants, with the same closed-loop bandwidth and integral action, over seeded "
            "model error and disturbances ("
            + "; ".join(f"{k}: {v}" for k, v in ROBUST_DISTURBANCES.items())
            + "). Of the "
            f"{len(vals)} (experiment, disturbance, model error, axis) cases, the H∞ loop has a peak error more than "
            f"5 % smaller in {wins} and more than 5 % larger in {losses}; by disturbance, "
            + dist_text
            + ". "
            + _verdict(wins, losses, len(vals))
        ),
        pg.Fold("Every case of the robustness study (table)", (_robust_table(rep),)),
    ]


def _verdict(wins: int, losses: int, n: int) -> str:
    if n == 0:
        return "No case was run."
    if wins >= 2 * max(losses, 1) and wins > n / 2:
        return "Under these conditions the robust loop is the better one in most cases."
    if losses >= 2 * max(wins, 1) and losses > n / 2:
        return "Under these conditions PD alone is the better one in most cases: the robust design buys no accuracy."
    return "Neither loop dominates under these conditions: which one is better depends on the axis and the case."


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
            "simulator to 0.01 %). The independent cascade's weakest loop is the "
            f"{axis} at the {pose} pose: gain margin {_f(gm)} dB, phase margin {_f(pm)}°. "
            + _edge_sentence(fx, gm)
            + f"Computed torque's weakest loop: {axis_ct} at the {pose_ct} pose, {_f(gm_ct)} dB and {_f(pm_ct)}°. "
            "The "
            "coupling figures show why decoupling helps: the cascade's axes answer each other's references, computed "
            "torque's hardly at all."
        ),
        pg.Fold("Every controller's margins at the folded and extended poses (table)", (_loops_table(rep),)),
        pg.FigureRef("loops_bode_extended", ""),
        pg.FigureRef("loops_coupling_folded", ""),
        pg.FigureRef("loops_coupling_folded_ct", ""),
        *[pg.FigureRef(f"loops_margins_{c}", "") for c in rep.pose_sweeps],
        pg.Fold("Margins from folded to extended (table)", (_pose_sweep_table(rep),)),
    ]


def _edge_sentence(fx, gm_db: float) -> str:
    """What the weakest margin means, said only where it holds: a loop within 1 dB of instability."""
    if not (math.isfinite(gm_db) and gm_db < 1.0):
        return ""
    why = ("With the assumed drives (torque constants chosen for stability without delay), "
           if fx.paper_robot else "With these drives, ")  # fmt: skip
    return (why + f"{fx.delay} leaves the cascade's fast speed loops at the edge of stability where the effective "
            "inertia is smallest (a fraction of a dB of gain margin). ")  # fmt: skip


def _filter_sentence(rep: Reproduction) -> str:
    """How the feedforward filter's cut-off moves the ratio, relative to no filter, over both moves and axes."""
    rel = []
    for mv in rep.moves:
        pts = rep.sweep(mv.name, "filter")
        off = [p for p in pts if p.value is None]
        if not off:
            continue
        for p in pts:
            if p.value is not None:
                rel.extend(p.ratio[j] / off[0].ratio[j] for j in range(3) if off[0].ratio[j] > 0)
    rel = [r for r in rel if math.isfinite(r)]
    if not rel:
        return "Feedforward filter: not studied in this run."
    return (
        "Feedforward filter: over the cut-offs studied, the ratio is "
        f"{min(rel):.2f}–{max(rel):.2f} times the unfiltered one (both moves, all axes): on this rigid model, which "
        "has no structural resonance, the filter buys nothing and a low cut-off costs decoupling by delaying the "
        "feedforward; the paper adds it against motor noise from high-frequency dynamics the model does not have."
    )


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
    # figures come with their captions; a figure without data (e.g. a study left empty) is left out
    blocks = [
        pg.FigureRef(b.name, figs[b.name][1]) if isinstance(b, pg.FigureRef) else b
        for b in report_blocks(rep)
        if not (isinstance(b, pg.FigureRef) and b.name not in figs)
    ]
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
