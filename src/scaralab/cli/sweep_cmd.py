"""``scaralab sweep``: run a sweep file (``scaralab sweep FILE --out DIR``), re-run one of its samples
(``scaralab sweep rerun DIR ID``)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import click
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table
from typer.core import TyperGroup

from ..errors import ScaralabError
from ..model.records import JOINT_NAMES
from ._common import fail

__all__ = ["sweep_app"]


class _SweepGroup(TyperGroup):
    """``scaralab sweep FILE …`` runs ``scaralab sweep run FILE …``; ``scaralab sweep rerun …`` is the subcommand."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


sweep_app = typer.Typer(
    rich_markup_mode=None,
    cls=_SweepGroup,
    help="Monte-Carlo and grid sweeps: scaralab sweep SWEEP.toml --out DIR | scaralab sweep rerun DIR ID "
    "(see docs/sweeps.md).",
    no_args_is_help=True,
    add_completion=False,
)


@sweep_app.command("run")
def run(
    file: Path = typer.Argument(..., help="Sweep file (.toml/.yaml)."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for the chunks, samples.parquet, summary and figures."),
    resume: bool = typer.Option(False, "--resume", help="Continue the sweep in --out from its finished chunks."),
    workers: Optional[int] = typer.Option(None, "--workers", "-w", min=1, help="Threads (default: every core)."),
    scheduler: Optional[str] = typer.Option(
        None, "--scheduler", help="Dask scheduler address (tcp://host:8786): run the chunks on that cluster."
    ),
    csv: bool = typer.Option(False, "--csv", help="Also write samples.csv."),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Draw the summary figures."),
) -> None:
    """Run every sample of a sweep file (resumable; local cores or a Dask cluster)."""
    from ..sweeps import load_sweep, sweep
    from ..sweeps.kernel import batch_cache_present

    con = Console(stderr=True)
    try:
        spec = load_sweep(file)
        if scheduler is None and spec.scheduler is None and not batch_cache_present():
            con.print("[dim]first sweep on this machine: compiling the batched engine (about a minute, once)[/]")
        columns = (
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[rate]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
        )
        with Progress(*columns, console=con, transient=False) as bar:
            task = bar.add_task(f"sweep {spec.name}", total=spec.total, rate="")

            def progress(done: int, total: int, ran: int, elapsed: float) -> None:
                rate = f"{ran / elapsed:.0f} runs/s" if elapsed > 0 and ran else ""
                bar.update(task, completed=done, rate=rate)

            result = sweep(
                spec, out, resume=resume, workers=workers, scheduler=scheduler, progress=progress, csv=csv,
                figures=figures,
            )  # fmt: skip
    except (ScaralabError, ValueError, ConnectionError) as exc:
        fail(exc)
    except OSError as exc:  # the disk filled up or the folder vanished mid-sweep: finished chunks are kept
        fail(OSError(f"{exc}; the chunks finished so far are in {out} (continue with --resume)"))
    s = result.summary
    st = s["status"]
    out_con = Console()
    out_con.print(
        f"{s['samples']} samples: {st['ok']} ok, {st['diverged']} diverged, {st['invalid']} invalid; "
        f"{result.ran} run now in {result.wall_s:.1f} s ({result.runs_per_s:.0f} runs/s)"
    )
    table = Table(title="peak following error at the tool [µm] (finished runs)")
    for h in ("axis", "mean", "p50", "p95", "p99", "worst", "worst sample"):
        table.add_column(h, justify="right" if h != "axis" else "left")
    for a in JOINT_NAMES:
        m = s["statistics"][f"peak_error_um.{a}"]
        if not m["n"]:
            continue
        table.add_row(a, *(f"{m[k]:.4g}" for k in ("mean", "p50", "p95", "p99", "worst")), str(m["worst_sample"]))
    out_con.print(table)
    out_con.print(f"table: {escape(str(result.files['samples']))}; summary: {escape(str(result.files['summary_md']))}")


@sweep_app.command("rerun")
def rerun_cmd(
    folder: Path = typer.Argument(..., help="The sweep's --out folder."),
    sample: int = typer.Argument(..., min=0, help="Sample id (the 'sample' column)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Folder (default DIR/rerun/sample-ID)."),
) -> None:
    """Re-run one sample: write its scenario file (runs alike with scaralab simulate) and its full result.npz."""
    from ..analysis import run_metrics
    from ..sweeps import rerun

    try:
        r = rerun(folder, sample, out)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    con = Console()
    if r.diverged:
        con.print(f"[red]{escape(r.diverged)}[/]")
    else:
        m = run_metrics(r.result)
        peaks = ", ".join(f"{a} {m.axes[a].peak_error_um:.4g}" for a in JOINT_NAMES)
        con.print(f"sample {sample}: peak error at the tool [µm]: {peaks}")
    con.print(f"scenario: {escape(str(r.scenario_file))}\nresult: {escape(str(r.result_file))}")
