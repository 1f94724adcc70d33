"""A throughput study on disk: ``report.html`` (self-contained), ``report.md``, ``throughput.json``, ``moves.csv``
and the figures, all rendered in memory first and written only then, each file whole (``_files``): a study that
fails writes nothing."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping
from pathlib import Path

from .._files import atomic_write_bytes
from ..viz import page as pg
from ..viz.throughput_plots import plot_controller_cycles, plot_cycle_spread, plot_scan, plot_timeline
from .study import ControllerComparison, Robustness, ThroughputResult

__all__ = ["report_blocks", "write_report", "scan_move"]

CSV_COLUMNS = (
    "controller",
    "index",
    "label",
    "phase",
    "carrying",
    "planned_duration_s",
    "scale",
    "duration_s",
    "in_position_s",
    "settle_s",
    "limit",
    "peak_current_ratio",
    "peak_slip_ratio",
    "plane_error_um",
    "z_error_um",
)


def _f(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{digits}g}"


def scan_move(result: ThroughputResult):
    """The move whose scan the report shows: the longest move the tolerance limits (else the longest move)."""
    tol = [m for m in result.moves if m.limit == "tolerance"]
    return max(tol or result.moves, key=lambda m: m.time)


def _phase_times(result: ThroughputResult) -> dict[str, float]:
    out: dict[str, float] = {}
    for m in result.moves:
        out[m.move.phase] = out.get(m.move.phase, 0.0) + m.time
    return out


def _figures(result, comparison, robustness) -> dict[str, tuple[object, str]]:
    figs = {}
    figs["timeline"] = (
        plot_timeline(
            result.timeline(),
            title=f"{result.controller}: one cycle, {result.cycle_time:.3f} s, {result.wafers_per_hour:.1f} wafers/h",
        ),
        "One cycle of the schedule per axis: each bar a move in which the axis travels (colour: the phase), hatched "
        "until the move is in position (settling within the window, then the dwell).",
    )
    m = scan_move(result)
    c = sorted(m.candidates, key=lambda c: c.scale)
    figs["scan"] = (
        plot_scan(
            [x.scale for x in c],
            [x.plane_error for x in c],
            [x.z_error for x in c],
            [x.feasible for x in c],
            [x.reason for x in c],
            plane_tolerance=result.spec.plane_tolerance,
            z_tolerance=result.spec.z_tolerance,
            found=m.found.scale,
            title=m.label,
        ),
        f"The search on {m.label!r}: every candidate run (coarse scan and refinements), the error held for the "
        "dwell within the settle window against the time scale; filled: feasible, crosses: not (shaded: the "
        "current or slip limit).",
    )
    if comparison is not None and comparison.results:
        wph = {n: r.wafers_per_hour for n, r in comparison.results.items()}
        figs["controllers"] = (
            plot_controller_cycles(wph, {n: _phase_times(r) for n, r in comparison.results.items()}),
            "The controllers on the same layout, schedule, conditions and specification: wafers per hour, and each "
            "cycle split by phase.",
        )
    if robustness is not None:
        figs["robustness"] = (
            plot_cycle_spread(
                robustness.cycle_times,
                nominal=result.cycle_time,
                margin=robustness.cycle_margin,
                yield_=robustness.yield_,
            ),
            f"The found moves re-run over {robustness.samples} draws of model error and payload: the cycle "
            "until in position at every move.",
        )
    return figs


def report_blocks(
    result: ThroughputResult,
    *,
    comparison: ControllerComparison | None = None,
    robustness: Robustness | None = None,
    inputs: Mapping[str, str] | None = None,
) -> list:
    """The report as page blocks (viz.page)."""
    spec = result.spec
    b: list = [pg.Heading("Throughput: the fastest transfer that still settles", 1)]
    src = "; ".join(f"{k}: {v}" for k, v in (inputs or {}).items())
    b.append(
        pg.Para(
            f"{src + '. ' if src else ''}Schedule {result.schedule.text()} (FOUP slot {result.schedule.slot}), single "
            f"blade: one wafer per cycle. Every move is the shortest that, simulated in closed loop under "
            f"{result.controller}, keeps the current commands below their limits, the wafer's acceleration below "
            f"the slip limit (μ = {spec.wafer.friction:g}) and brings the wafer centre within "
            f"{spec.plane_tolerance * 1e6:g} µm in the plane and {spec.z_tolerance * 1e6:g} µm in z no later than "
            f"{spec.settle_window * 1e3:g} ms after the move's end, held for {spec.dwell * 1e3:g} ms."
        )
    )
    b.append(
        pg.Table(
            (
                "controller",
                "cycle [s]",
                "wafers per hour",
                "planned cycle [s] (open-loop limits, no waits)",
                "runs",
                "wall [s]",
            ),
            (
                (
                    result.controller,
                    f"{result.cycle_time:.4f}",
                    f"{result.wafers_per_hour:.1f}",
                    f"{result.planned_cycle:.4f}",
                    str(result.runs),
                    f"{result.wall:.1f}",
                ),
            ),
        )
    )
    crit = result.critical()
    b.append(pg.Heading("Critical path", 2))
    b.append(
        pg.Para(
            "A single blade serves the route in series, so every move is on the critical path; the longest ones "
            "(and what stops each going faster: the constraint its next faster candidate broke):"
        )
    )
    b.append(pg.Bullets(tuple(f"{m.label}: {m.time:.4f} s ({m.limit})" for m in crit)))
    limits = {}
    for m in result.moves:
        limits[m.limit] = limits.get(m.limit, 0.0) + m.time
    b.append(
        pg.Para(
            "Cycle time by the constraint that limits each move: "
            + ", ".join(f"{k} {v:.3f} s" for k, v in sorted(limits.items(), key=lambda kv: -kv[1]))
            + "."
        )
    )
    b.append(pg.FigureRef("timeline", ""))
    b.append(
        pg.Fold(
            "Every move",
            (
                pg.Table(
                    (
                        "move",
                        "planned [s]",
                        "scale",
                        "duration [s]",
                        "in position [s]",
                        "limit",
                        "current/limit",
                        "slip/limit",
                        "plane [µm]",
                        "z [µm]",
                    ),
                    tuple(
                        (
                            m.label,
                            f"{m.move.planned_duration:.4f}",
                            f"{m.found.scale:.4f}",
                            f"{m.duration:.4f}",
                            f"{m.time:.4f}",
                            m.limit,
                            _f(m.found.current_ratio, 3),
                            _f(m.found.slip_ratio, 3),
                            _f(m.found.plane_error * 1e6, 3),
                            _f(m.found.z_error * 1e6, 3),
                        )
                        for m in result.moves
                    ),
                ),
            ),
        )
    )
    b.append(pg.Heading("The search", 2))
    b.append(
        pg.Para(
            f"One time scale per move (1 = the planned move): a coarse scan of {spec.coarse} scales "
            f"{spec.scale_min:g}..{spec.scale_max:g}×, then rounds of {spec.refine} inside the first feasible bracket "
            f"until it is narrower than {spec.rel_tol * 100:g} % (docs/throughput.md)."
        )
    )
    b.append(pg.FigureRef("scan", ""))
    if comparison is not None:
        b += _comparison_blocks(comparison)
    if robustness is not None:
        b += _robustness_blocks(result, robustness)
    return b


def _comparison_blocks(comp: ControllerComparison) -> list:
    b: list = [pg.Heading("Controllers compared in cycle time", 2)]
    if comp.gains == "tuned":
        gains = (
            "each controller tuned by scaralab.tune to the same specification at every plant of its set and "
            "certified (the reproduction's comparison at equal robustness: the two cascades share the tuned "
            "feedback gains, every cascade has the velocity feedforward)"
        )
    else:
        gains = (
            "Table 2's cascade (series reading) with velocity feedforward for both cascades and the disturbance "
            "observer's cascade, computed torque matched to it in bandwidth (the reproduction's controllers at "
            "Table 2's gains, whose margins are a fraction of a dB: `--gains tuned` compares them at equal "
            "robustness)"
        )
    b.append(
        pg.Para(
            f"Each controller on the same layout, schedule, conditions and specification; gains: {gains}. Savings "
            f"against {comp.baseline}."
        )
    )
    rows = []
    for n, r in comp.results.items():
        saved = comp.saved_per_cycle(n) if comp.baseline in comp.results else math.nan
        rows.append((n, f"{r.cycle_time:.4f}", f"{r.wafers_per_hour:.1f}", _f(saved, 4), str(r.runs)))
    for n, msg in comp.failures.items():
        rows.append((n, "—", "—", "—", msg))
    b.append(
        pg.Table(("controller", "cycle [s]", "wafers per hour", "saved per cycle [s]", "runs / failure"), tuple(rows))
    )
    if comp.margins:
        axes = ("shoulder", "elbow", "wrist")
        mrows = tuple(
            (n, *(f"{m[a]['gm_db']:.3g} / {m[a]['pm_deg']:.3g} / {m[a]['ms']:.3g}" for a in axes),
             "passed" if all(m[a]["passed"] for a in axes) else "FAILED")
            for n, m in comp.margins.items()
        )  # fmt: skip
        b.append(
            pg.Table(
                ("controller", *(f"{a}: GM [dB] / PM [deg] / M_s" for a in axes), "certificate"),
                mrows,
                "The tuned loops' worst certified margins over the tuning's plants and the poses between them.",
            )
        )
    b.append(pg.FigureRef("controllers", ""))
    if comp.baseline in comp.results and len(comp.results) > 1:
        names = [n for n in comp.results if n != comp.baseline]
        base = comp.results[comp.baseline]
        per = {n: comp.saved_per_move(n) for n in names}
        rows = tuple(
            (m.label, f"{m.time:.4f}", *(f"{per[n][i]:+.4f}" for n in names)) for i, m in enumerate(base.moves)
        )
        b.append(
            pg.Fold(
                "Seconds each move saves against " + comp.baseline,
                (pg.Table(("move", f"{comp.baseline} [s]", *names), rows),),
            )
        )
    return b


def _robustness_blocks(result: ThroughputResult, rob: Robustness) -> list:
    b: list = [pg.Heading("Robustness of the found moves", 2)]
    q = (
        f"the longest of the {rob.samples} sampled cycles, since a direct estimate of the {rob.yield_ * 100:g} % "
        f"quantile needs at least {rob.needed_samples} samples"
        if rob.quantile_is_max
        else f"the {rob.yield_ * 100:g} % quantile of the sampled cycles"
    )
    by = ", ".join(f"{k} {v * 100:.1f} %" for k, v in sorted(rob.miss_by_reason().items())) or "none"
    b.append(
        pg.Para(
            f"The found moves re-run over {rob.samples} draws: the controller's model with independent U(1 ± "
            f"{rob.model_spread:g}) factors on every link mass, inertia and centroid (a fresh seed each), the true "
            f"wafer's mass × U({rob.payload_range[0]:g}, {rob.payload_range[1]:g}) against the nominal wafer the "
            f"controller assumes. {rob.miss_share * 100:.1f} % of the transfers miss (at least one move out of "
            f"tolerance in its window, or over a limit; by rule: {by}). Margin to add to the cycle for a "
            f"{rob.yield_ * 100:g} % yield: {rob.cycle_margin * 1e3:.1f} ms ({q}, less the found "
            f"cycle {result.cycle_time:.4f} s). The margin is the waiting for position; a move over the slip "
            f"limit needs a slower move instead: keeping every sampled wafer on its pads would slow the cycle by "
            f"about {rob.slip_margin * 1e3:.1f} ms (the largest slip ratio per move, the acceleration falling as "
            f"1/k²), and a search with ThroughputSpec.current_fraction / slip_fraction below 1 builds such margins in."
        )
    )
    b.append(pg.FigureRef("robustness", ""))
    rows = tuple(
        (
            m.label,
            f"{m.miss_share * 100:.1f}",
            ", ".join(f"{k} {v * 100:.0f} %" for k, v in sorted(m.reasons.items())) or "—",
            f"{m.margin * 1e3:.1f}",
            _f(m.slip_ratio, 3),
            f"{m.slip_margin * 1e3:.1f}",
        )
        for m in rob.moves
    )
    header = ("move", "missed [%]", "by rule", "margin [ms]", "largest slip ratio", "slip margin [ms]")
    b.append(pg.Fold("Per move", (pg.Table(header, rows),)))
    return b


def _with_captions(blocks: list, figs: dict) -> list:
    out = []
    for blk in blocks:
        if isinstance(blk, pg.FigureRef) and blk.name in figs:
            out.append(pg.FigureRef(blk.name, figs[blk.name][1]))
        elif isinstance(blk, pg.FigureRef):
            continue
        else:
            out.append(blk)
    return out


def _png_svg(fig) -> tuple[bytes, bytes]:
    out = []
    for fmt in ("png", "svg"):
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt)
        out.append(buf.getvalue())
    return out[0], out[1]


def document(result, comparison=None, robustness=None, inputs=None) -> dict:
    return {
        "inputs": dict(inputs or {}),
        "spec": {
            "plane_tolerance_m": result.spec.plane_tolerance,
            "z_tolerance_m": result.spec.z_tolerance,
            "dwell_s": result.spec.dwell,
            "settle_window_s": result.spec.settle_window,
            "wafer": {
                "diameter_m": result.spec.wafer.diameter,
                "mass_kg": result.spec.wafer.payload_mass,
                "friction": result.spec.wafer.friction,
            },
        },
        "result": result.as_dict(),
        "comparison": None if comparison is None else comparison.as_dict(),
        "robustness": None if robustness is None else robustness.as_dict(),
    }


def _clean(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item"):  # NumPy scalars
        return _clean(obj.item())
    return obj


def write_report(
    out,
    result: ThroughputResult,
    *,
    comparison: ControllerComparison | None = None,
    robustness: Robustness | None = None,
    inputs: Mapping[str, str] | None = None,
) -> list[Path]:
    """Render everything, then write it into folder ``out`` (created if missing); returns the paths written."""
    out = Path(out)
    figs = _figures(result, comparison, robustness)
    files: dict[str, bytes] = {}
    images = {}
    for name, (fig, _) in figs.items():
        png, svg = _png_svg(fig)
        images[name] = png
        files[f"figures/{name}.png"] = png
        files[f"figures/{name}.svg"] = svg
    blocks = _with_captions(report_blocks(result, comparison=comparison, robustness=robustness, inputs=inputs), figs)
    files["report.md"] = pg.to_markdown(blocks).encode()
    files["report.html"] = pg.to_html(blocks, images, title="scaralab: throughput").encode()
    files["throughput.json"] = json.dumps(
        _clean(document(result, comparison, robustness, inputs)), indent=1, allow_nan=False
    ).encode()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    results = dict(comparison.results) if comparison is not None else {}
    results.setdefault(result.controller, result)
    for name, r in results.items():
        for m in r.moves:
            f = m.found
            w.writerow(
                (
                    name,
                    m.move.index,
                    m.label,
                    m.move.phase,
                    m.move.carrying,
                    m.move.planned_duration,
                    f.scale,
                    f.duration,
                    f.in_position,
                    m.settle,
                    m.limit,
                    f.current_ratio,
                    f.slip_ratio,
                    f.plane_error * 1e6,
                    f.z_error * 1e6,
                )
            )
    files["moves.csv"] = buf.getvalue().encode()
    return [atomic_write_bytes(out / rel, data) for rel, data in files.items()]
