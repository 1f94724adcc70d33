"""``scaralab plan``: plan a wafer-transfer sequence, print its segments, cycle time and limit margins; with
``--simulate``, run it under a controller (wafer picked and placed, in-position waits) and print the segment table."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .._files import atomic_write_text, atomic_write_with
from ..control.laws import LAWS
from ..errors import ScaralabError
from ..io import load_robot
from ..io.stations_file import load_stations
from ..model import paper_robot
from ..model.records import JOINT_NAMES
from ..trajectory import QUANTITIES, TrajectorySample, WaferGrip, plan_transfer
from ._common import check_out_dir, fail

_CONTROLLERS = tuple(LAWS)


def report_sequence(con: Console, res, out: Optional[Path] = None) -> None:
    """Print the per-segment table of a transfer-sequence run (nothing for another run); with ``out``, also write
    ``out/segments.json``."""
    if "sequence" not in res.metadata:
        return
    from ..analysis import segment_metrics

    sm = segment_metrics(res)
    t = Table(
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        collapse_padding=True,
        title=f"segments: times in s, settle in ms (in position: ±{sm.in_position_counts:g} counts for "
        f"{sm.in_position_time_s * 1e3:g} ms), peak |e| per axis during the move in encoder counts",
    )
    t.add_column("segment", no_wrap=True)
    for name in ("start", "move", "wait", "settle", "θS", "θE", "θW", "z"):
        t.add_column(name, justify="right", no_wrap=True)
    for s in sm.segments:
        settle = "" if s.settled is None else ("timeout" if not s.settled else f"{s.settle_time_s * 1e3:.0f}")
        cells = (f"{s.start_s:.3f}", f"{s.move_end_s - s.start_s:.3f}", f"{s.wait_s:.3f}", settle)
        t.add_row(escape(s.label), *cells, *(f"{v:.3g}" for v in s.peak_error_counts))
    con.print(t)
    con.print(
        f"[bold]cycle time[/] {sm.cycle_time_s:.4f} s simulated (in-position waits included), "
        f"{sm.planned_cycle_time_s:.4f} s planned"
    )
    if out is not None:
        atomic_write_text(out / "segments.json", json.dumps(sm.as_dict(), indent=2))
        con.print(f"saved {out / 'segments.json'}")


def save_samples(path: Path, s: TrajectorySample, labels: list[str]) -> None:
    """Write a sampled plan: .npz (arrays t, q, qd, qdd, segment) or .csv (one row per sample)."""
    suffix = path.suffix.lower()
    if suffix == ".npz":
        atomic_write_with(path, lambda fh: np.savez(fh, t=s.t, q=s.q, qd=s.qd, qdd=s.qdd, segment=np.array(labels)))
    elif suffix == ".csv":
        head = ["t"] + [f"{p}_{j}" for p in ("q", "qd", "qdd") for j in JOINT_NAMES] + ["segment"]
        lines = [",".join(head)]
        for k in range(len(s.t)):
            vals = [s.t[k], *s.q[k], *s.qd[k], *s.qdd[k]]
            lines.append(",".join(f"{v:.10g}" for v in vals) + f",{labels[k]}")
        atomic_write_text(path, "\n".join(lines) + "\n")
    else:
        raise ScaralabError(f"{path}: unknown output type {suffix!r}: use .csv or .npz")


def plan(
    stations: Path = typer.Argument(..., help="Station file (.toml/.yaml)."),
    sequence: str = typer.Option(
        ..., "--sequence", "-s", help='Steps, e.g. "pick foup1:5, place chamber_a, swap chamber_a loadlock".'
    ),
    robot: Optional[Path] = typer.Option(None, "--robot", "-r", help="Robot file; default: the paper's Table 3 robot."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Save the sampled plan (.csv or .npz)."),
    wafer: float = typer.Option(300.0, "--wafer", help="Wafer diameter [mm]; 0: no wafer (no slip check)."),
    friction: float = typer.Option(0.25, "--mu", help="Wafer–pad friction coefficient μ."),
    vacuum: float = typer.Option(0.0, "--vacuum-kpa", help="Vacuum under-pressure Δp [kPa] (0: friction only)."),
    pad_area: float = typer.Option(0.0, "--pad-area-mm2", help="Vacuum pad area [mm²]."),
    stretch: bool = typer.Option(True, help="Slow down the pieces that break a limit until they fit."),
    dt: float = typer.Option(250e-6, "--dt", help="Sampling period of the saved plan [s] (controller grid)."),
    simulate: bool = typer.Option(
        False, "--simulate", help="Also simulate the transfer (wafer picked and placed, in-position waits)."
    ),
    controller: str = typer.Option("independent", "--controller", help=f"With --simulate: {' | '.join(_CONTROLLERS)}."),
    payload_unknown: bool = typer.Option(
        False, "--payload-unknown", help="With --simulate: the controller's model never knows the wafer."
    ),
    in_position_counts: float = typer.Option(
        20.0, "--in-position-counts", help="With --simulate: in-position window ±N encoder counts."
    ),
    in_position_ms: float = typer.Option(
        50.0, "--in-position-ms", help="With --simulate: time inside the window [ms]."
    ),
) -> None:
    """Plan a transfer sequence: segments, cycle time, limit margins; optionally save the sampled plan.

    With --simulate the plan runs under --controller (Table 2 gains, realistic sensors, friction, simulated current
    loops) and the per-segment table follows; --out is then a folder for result.npz, metrics.json, segments.json.
    """
    try:
        if simulate:
            from ..control.servo import ServoConfig
            from ..sim import InPosition, Mismatch, SequenceScenario

            if controller not in _CONTROLLERS:
                raise ValueError(f"--controller = {controller!r}: must be one of {', '.join(_CONTROLLERS)}")
            rule = InPosition(counts=in_position_counts, time=in_position_ms * 1e-3)
            if out is not None:
                if out.suffix.lower() in (".csv", ".npz"):
                    raise ValueError(f"--out {out}: with --simulate, --out is a folder (result.npz, metrics.json, ...)")
                check_out_dir(out)
        rob = paper_robot() if robot is None else load_robot(robot)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"--dt = {dt!r} s: must be a finite sampling period > 0 (e.g. 250e-6)")
        smap, opts = load_stations(stations)
        grip = (
            WaferGrip(diameter=wafer * 1e-3, friction=friction, vacuum_pressure=vacuum * 1e3, pad_area=pad_area * 1e-6)
            if wafer > 0
            else None
        )
        result = plan_transfer(rob, smap, sequence, wafer=grip, options=opts, stretch=stretch)
        if simulate:
            scenario = SequenceScenario(
                robot=rob,
                trajectory=result.trajectory,
                plan=result,
                servo=ServoConfig(law=controller),
                mismatch=Mismatch(payload_known=not payload_unknown),
                name=f"plan {sequence}",
                in_position=rule,
            )
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    con = Console()
    t = Table("segment", "start [s]", "duration [s]", "wafer", title=f"plan on {rob.name}")
    for seg in result.segments:
        t.add_row(escape(seg.label), f"{seg.t_start:.4f}", f"{seg.duration:.4f}", "carried" if seg.carrying else "")
    con.print(t)
    con.print(f"[bold]cycle time[/] {result.cycle_time:.4f} s")
    rep = result.report
    t = Table("limit", *JOINT_NAMES, "blade", title="peak / limit (1 = at the limit)")
    for qname in QUANTITIES:
        vals = rep.utilisation[qname]
        cells = [f"{v:.3f}" for v in vals] + [""] if len(vals) == 4 else ["", "", "", "", f"{vals[0]:.3f}"]
        t.add_row(qname, *cells)
    con.print(t)
    if grip is not None:
        con.print(
            f"slip limit μ(g + a_z + Δp·A/m) = {float(grip.max_acceleration(rob.gravity)):.3f} m/s² with the blade "
            f"level (a_z = 0) ({wafer:g} mm wafer, {grip.payload_mass * 1e3:.0f} g)"
        )
    if rep.violations:
        con.print(f"[bold red]{len(rep.violations)} limit violation(s)[/]")
        for v in rep.violations:
            con.print(f"  {escape(str(v))}", highlight=False)
    else:
        con.print("[green]all limits met[/]")
    if simulate:
        _simulate(con, scenario, out)
    elif out is not None:
        s = result.trajectory.sample_grid(dt)
        bounds = np.array([seg.t_start for seg in result.segments])
        idx = np.clip(np.searchsorted(bounds, s.t, side="right") - 1, 0, len(bounds) - 1)
        labels = [result.segments[i].label for i in idx]
        try:
            save_samples(out, s, labels)
        except (ScaralabError, OSError) as exc:
            fail(exc)
        con.print(f"saved {len(s.t)} samples (dt = {dt:g} s) to {out}")
    if rep.violations:
        raise typer.Exit(code=1)


def _simulate(con: Console, scenario, out: Optional[Path]) -> None:
    """Run the planned transfer, print the whole-run and per-segment figures, save them under ``out``."""
    from ..analysis import tracking_metrics
    from ..sim import SimulationDiverged
    from ..sim import simulate as run

    try:
        res = run(scenario)
    except SimulationDiverged as exc:
        if out is not None:
            exc.result.save(out / "result.npz")
        fail(exc)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    m = tracking_metrics(res)
    t = Table("axis", "max |e|", "rms e", "peak |i_cmd| [A]", title=f"simulated under {res.metadata['controller']}")
    for j, name in enumerate(JOINT_NAMES):
        unit, f = ("µm", 1e6) if name == "z" else ("mrad", 1e3)
        t.add_row(
            name, f"{m.max_error[j] * f:.4g} {unit}", f"{m.rms_error[j] * f:.4g} {unit}", f"{m.peak_current[j]:.3g}"
        )
    con.print(t)
    report_sequence(con, res, out)
    for ev in res.events:
        con.print(f"event: {ev.kind} on {ev.axis} at {ev.time:.4f} s ({ev.detail})", highlight=False, markup=False)
    if out is not None:
        res.save(out / "result.npz")
        atomic_write_text(out / "metrics.json", json.dumps(m.as_dict(), indent=2))
        con.print(f"saved {out / 'result.npz'} and {out / 'metrics.json'}")
