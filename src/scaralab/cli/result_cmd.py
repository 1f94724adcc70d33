"""``scaralab plot`` (the standard figures of a saved run) and ``scaralab export result`` (a run as Parquet or CSV)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

from ..errors import ScaralabError
from ._common import check_out_dir, fail

export_app = typer.Typer(
    rich_markup_mode=None,
    add_completion=False,
    no_args_is_help=True,
    help="Export to other formats: a saved run as Parquet or CSV.",
)

#: the standard figures of one run: file stem → what it shows
FIGURES = {
    "errors": "tracking error per axis",
    "currents": "current command and winding current per axis",
    "torques": "torque command and feedforward per axis",
}


def plot(
    result: Path = typer.Argument(..., help="A saved run (.npz or .parquet)."),
    out: Path = typer.Option(Path("."), "--out", "-o", help="Folder for the figures (.png and .svg each)."),
) -> None:
    """Draw the standard figures of a saved run: tracking errors, currents and torques per axis."""
    from ..analysis.compare import load_result_file
    from ..viz import plot_drive_signals, plot_errors, save_figure

    try:
        res = load_result_file(result)
        check_out_dir(out)
    except ScaralabError as exc:
        fail(exc)
    name = str(res.metadata.get("scenario", result.stem))
    con = Console(highlight=False)
    figures = {
        "errors": plot_errors({name: res}, axes=("shoulder", "elbow", "wrist", "z"), title=f"{name}: tracking error"),
        "currents": plot_drive_signals(res, signal="current", title=f"{name}: currents"),
        "torques": plot_drive_signals(res, signal="torque", title=f"{name}: torques"),
    }
    for stem, fig in figures.items():
        try:
            png, svg = save_figure(fig, out / f"{result.stem}_{stem}")
        except OSError as exc:
            fail(ScaralabError(f"{out}: cannot write the {stem} figure: {exc}"))
        con.print(f"{FIGURES[stem]}: {png} (+ {svg.name})", markup=False)


@export_app.command("result")
def export_result(
    result: Path = typer.Argument(..., help="A saved run (.npz or .parquet)."),
    out: Optional[Path] = typer.Option(
        None, "--out", "-o", help="The file to write: .parquet (series, events, metadata) or .csv (series only)."
    ),
) -> None:
    """Write a saved run as Parquet or CSV: a column t and one column <series>.<axis> per signal, SI units."""
    from ..analysis.compare import load_result_file

    if out is None or out.suffix.lower() not in (".parquet", ".csv"):
        fail(ScaralabError(f"--out = {out}: must name a .parquet or .csv file"))
    try:
        res = load_result_file(result)
        if out.exists() and out.is_dir():
            raise ScaralabError(f"--out {out}: is a folder, not a file")
        check_out_dir(out.parent if str(out.parent) else Path("."))
    except ScaralabError as exc:
        fail(exc)
    try:
        path = res.to_parquet(out) if out.suffix.lower() == ".parquet" else res.to_csv(out)
    except OSError as exc:
        fail(ScaralabError(f"{out}: cannot write: {exc}"))
    Console(highlight=False).print(f"wrote {path}: {res.t.size} samples, {len(res.columns())} columns", markup=False)
