"""``scaralab identify``: the robot's base parameters from a drive log, an identified robot file, a report."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from ..errors import ScaralabError
from ._common import check_out_dir, check_out_file, fail


def identify(
    log: Path = typer.Argument(..., help="The drive log: .csv, .parquet or a scaralab .npz (docs/identification.md)."),
    robot: str = typer.Option(..., "--robot", "-r", help='The nominal robot file (.toml/.yaml), or "paper".'),
    out: Path = typer.Option(..., "--out", "-o", help="The identified robot file to write (.toml/.yaml)."),
    report: Optional[Path] = typer.Option(None, "--report", help="Folder for the report (report.html, figures)."),
    validate_log: Optional[Path] = typer.Option(None, "--validate", help="A second log to validate the model on."),
    period: Optional[float] = typer.Option(
        None, "--period", help="The excitation's period [s] when the log repeats it (default: from a scaralab run)."
    ),
    skip: float = typer.Option(0.0, "--skip", help="Drop the log's first seconds (a start transient) [s]."),
    cutoff_hz: Optional[float] = typer.Option(None, "--cutoff-hz", help="Low-pass cut-off [Hz] (default: 10 × band)."),
    allow_poorly_excited: bool = typer.Option(
        False,
        "--allow-poorly-excited",
        help="Write the robot even when a parameter's relative standard deviation exceeds the threshold "
        "(docs/identification.md); the report then carries a warning.",
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing robot file."),
) -> None:
    """Identify the base parameters from a drive log; write the identified robot file (and a report)."""
    from ..identification import identify as run_identification
    from ..identification import validate
    from ..io import load_robot, save_robot
    from ..io.drive_log import load_drive_log
    from ..model import paper_robot
    from ..report.identification import write_identification_report

    try:
        if out.suffix.lower() not in (".toml", ".yaml", ".yml"):
            raise ScaralabError(f"--out {out}: must be a .toml, .yaml or .yml robot file")
        check_out_file(out, force=force)
        if report is not None:
            check_out_dir(report, "--report")
        nominal = paper_robot() if robot == "paper" else load_robot(robot)
        data = load_drive_log(log, nominal)
        per = period if period is not None else data.info.get("period")
        ident = run_identification(
            data, nominal, period=per, skip=skip, cutoff_hz=cutoff_hz, allow_poorly_excited=allow_poorly_excited
        )
        validation = None
        if validate_log is not None:
            vdata = load_drive_log(validate_log, nominal)
            validation = validate(ident, vdata, period=vdata.info.get("period"))
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    con = Console(highlight=False, soft_wrap=True)
    t = Table("parameter", "unit", "nominal", "identified", "std", title=f"base parameters from {log.name}")
    for r in ident.table():
        t.add_row(r["name"], r["unit"], f"{r['nominal']:.6g}", f"{r['identified']:.6g}", f"{r['std']:.3g}")
    con.print(t)
    fit = ident.fit
    con.print("torque fit, RMS error / RMS torque: " + ", ".join(f"{p:.3g} %" for p in fit.percent), markup=False)
    if validation is not None:
        con.print("validation, RMS error / RMS torque: " + ", ".join(f"{p:.3g} %" for p in validation.percent),
                  markup=False)  # fmt: skip
    if ident.active_constraints:
        con.print(f"physical-consistency constraints active: {', '.join(ident.active_constraints)}", markup=False)
    for text in ident.warnings:
        Console(stderr=True, soft_wrap=True, highlight=False).print(f"warning: {text}", markup=False)
    try:
        save_robot(ident.robot, out)
        con.print(f"wrote {out}", markup=False)
        if report is not None:
            path = write_identification_report(
                ident, report, validation=validation, validation_name=str(validate_log) if validate_log else ""
            )
            con.print(f"report: {path}", markup=False)
    except OSError as exc:
        fail(ScaralabError(f"cannot write: {exc}"))
