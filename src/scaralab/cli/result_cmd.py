"""``scaralab plot``: the standard figures of a saved run."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from ..errors import ScaralabError
from ._common import check_out_dir, fail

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
