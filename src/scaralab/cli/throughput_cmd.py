"""``scaralab throughput``: wafers per hour of a layout's transfer schedule, every move the shortest that settles
in closed loop under a scenario's controller; optionally the controllers compared and the found moves re-run over
model errors and payloads. Writes the report into ``--out`` (only once everything is computed)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

from ..errors import ScaralabError
from ._common import check_out_dir, fail


def throughput_command(
    stations: Path = typer.Argument(..., help="Station file (.toml/.yaml), e.g. examples/stations/fab.toml."),
    scenario: Path = typer.Option(
        ...,
        "--scenario",
        "-s",
        help="Scenario file: robot, controller, conditions, mismatch and seed (its trajectory is not used).",
    ),
    out: Path = typer.Option(
        ..., "--out", "-o", help="Folder for report.html/.md, throughput.json, moves.csv, figures/."
    ),
    schedule: str = typer.Option(
        "",
        "--schedule",
        help="Transfers 'A -> B -> C' (default: the layout's FOUP -> aligner -> load lock -> chamber -> FOUP).",
    ),
    slot: int = typer.Option(1, "--slot", help="FOUP slot served."),
    plane_um: float = typer.Option(50.0, "--plane-um", help="Handoff tolerance of the wafer centre in the plane [µm]."),
    z_um: float = typer.Option(20.0, "--z-um", help="Handoff tolerance in z [µm]."),
    dwell_ms: float = typer.Option(10.0, "--dwell-ms", help="How long the wafer must stay inside [ms]."),
    window_ms: float = typer.Option(50.0, "--window-ms", help="Settle window after the end of a move [ms]."),
    wafer_mm: float = typer.Option(300.0, "--wafer", help="Wafer diameter [mm]."),
    mu: float = typer.Option(0.25, "--mu", help="Pad friction coefficient (slip limit)."),
    vacuum_kpa: float = typer.Option(0.0, "--vacuum-kpa", help="Vacuum under-pressure on the pads [kPa]."),
    pad_area_mm2: float = typer.Option(0.0, "--pad-area-mm2", help="Vacuum pad area [mm²]."),
    current_fraction: float = typer.Option(
        1.0, "--current-fraction", help="Share of the drive current limit a move may use (1: up to the limit)."
    ),
    slip_fraction: float = typer.Option(1.0, "--slip-fraction", help="Share of the slip limit a move may use."),
    compare: bool = typer.Option(
        False,
        "--compare/--no-compare",
        help="Also compare the independent cascade, the "
        "decoupled cascade, computed torque and the disturbance observer.",
    ),
    gains: str = typer.Option(
        "tuned",
        "--gains",
        help="With --compare: 'tuned' (each controller tuned by scaralab tune to one spec at every pose and payload, "
        "certified; the tunings cached) or 'table2' (the paper's Table 2 gains, margins a fraction of a dB).",
    ),
    samples: int = typer.Option(
        0, "--robustness", help="Re-run the found moves over this many draws of model error and payload (0: none)."
    ),
    spread: float = typer.Option(0.10, "--spread", help="Model error of the robustness draws: U(1 ± s) factors."),
    payload: str = typer.Option("0.8,1.2", "--payload", help="Range of the true wafer mass factor 'low,high'."),
    yield_: float = typer.Option(0.999, "--yield", help="Yield the robustness margin is for."),
    seed: int = typer.Option(0, "--seed", help="Seed of the robustness draws."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Threads for the runs (default: one per core)."),
) -> None:
    """Find the fastest cycle that still settles and write its report."""
    con = Console(soft_wrap=True)
    try:
        from ..cycle import ThroughputSpec, compare_controllers, robustness, throughput
        from ..cycle.report import write_report
        from ..io.scenario_file import load_scenario
        from ..io.stations_file import load_stations
        from ..trajectory import WaferGrip

        check_out_dir(out)
        try:
            lo, hi = (float(x) for x in payload.split(","))
        except ValueError:
            raise ScaralabError(f"--payload {payload!r}: expected 'low,high', e.g. 0.8,1.2") from None
        layout = load_stations(stations)
        sc = load_scenario(scenario)
        try:
            grip = WaferGrip(
                diameter=wafer_mm * 1e-3, friction=mu, vacuum_pressure=vacuum_kpa * 1e3, pad_area=pad_area_mm2 * 1e-6
            )
        except ValueError as exc:
            raise ScaralabError(f"wafer grip: {exc}") from None
        spec = ThroughputSpec(
            plane_tolerance=plane_um * 1e-6,
            z_tolerance=z_um * 1e-6,
            dwell=dwell_ms * 1e-3,
            settle_window=window_ms * 1e-3,
            current_fraction=current_fraction,
            slip_fraction=slip_fraction,
            wafer=grip,
            schedule=schedule,
            slot=slot,
        )
        result = throughput(layout, sc, spec, workers=workers)
        con.print(
            f"{result.controller}: cycle {result.cycle_time:.4f} s, {result.wafers_per_hour:.1f} wafers per hour "
            f"({result.schedule.text()}; planned {result.planned_cycle:.4f} s; {result.runs} runs, "
            f"{result.wall:.1f} s)",
            highlight=False,
            markup=False,
        )
        comp = None
        if compare:
            if gains not in ("tuned", "table2"):
                raise ScaralabError(f"--gains {gains!r}: must be 'tuned' or 'table2'")
            comp = compare_controllers(layout, sc, spec, workers=workers, gains=gains, cache=True)
            for name, r in comp.results.items():
                saved = comp.saved_per_cycle(name) if comp.baseline in comp.results else float("nan")
                con.print(
                    f"  {name}: {r.wafers_per_hour:.1f} wafers/h, cycle {r.cycle_time:.4f} s, saves "
                    f"{saved:.4f} s per cycle",
                    highlight=False,
                    markup=False,
                )
            for name, msg in comp.failures.items():
                con.print(f"  {name}: failed: {msg}", highlight=False, markup=False)
        rob = None
        if samples > 0:
            rob = robustness(
                result,
                sc,
                samples=samples,
                model_spread=spread,
                payload_range=(lo, hi),
                yield_=yield_,
                seed=seed,
                workers=workers,
            )
            con.print(
                f"robustness: {rob.miss_share * 100:.1f} % of {rob.samples} transfers miss; margin for "
                f"{rob.yield_ * 100:g} %: {rob.cycle_margin * 1e3:.1f} ms",
                highlight=False,
                markup=False,
            )
        inputs = {"stations": str(stations), "scenario": str(scenario)}
        paths = write_report(out, result, comparison=comp, robustness=rob, inputs=inputs)
        con.print(f"wrote {len(paths)} files into {out} (report: {out / 'report.html'})", highlight=False, markup=False)
    except (ScaralabError, ValueError, OSError) as exc:
        fail(exc)
