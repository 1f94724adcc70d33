"""``scaralab sweep``: run a sweep file (``scaralab sweep FILE --out DIR``), re-run one of its samples
(``scaralab sweep rerun DIR ID``), run samples with the exported C controller in the loop (``scaralab sweep sil
FILE --samples IDS``)."""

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


def _sample_ids(text: str) -> list[int]:
    try:
        ids = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ScaralabError(f"--samples {text!r}: must be sample ids separated by commas (e.g. 0,150)") from None
    if not ids:
        raise ScaralabError("--samples: give at least one sample id")
    return ids


@sweep_app.command("sil")
def sil_cmd(
    file: Path = typer.Argument(..., help="Sweep file (.toml/.yaml)."),
    samples: str = typer.Option(..., "--samples", "-s", help="Sample ids, comma-separated (e.g. 0,150)."),
    precision: str = typer.Option("double", "--precision", "-p", help="The C code's arithmetic: double or float32."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Shorten every run to this many seconds."),
    csv: Optional[Path] = typer.Option(None, "--csv", help="Also write the table as CSV."),
) -> None:
    """Run samples of a sweep with their controller exported as C99, compiled and in the loop, back to back with
    the compiled step (docs/codegen.md): the tool's peak error per sample and the C commands' largest difference."""
    import csv as csv_module
    import io

    from .._files import atomic_write_text
    from ..sweeps import load_sweep
    from ..sweeps.sil import sil_sweep

    try:
        ids = _sample_ids(samples)
        study = sil_sweep(load_sweep(file), precision, samples=ids, duration=duration)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    rows = study.table()
    table = Table("sample", "tool peak error [µm]", "C − compiled, of peak", "diverged")
    for r in rows:
        err = "" if r["tool_peak_error_um"] is None else f"{r['tool_peak_error_um']:.6g}"
        diff = "" if r["c_difference_to_peak"] is None else f"{r['c_difference_to_peak']:.2g}"
        table.add_row(str(r["sample"]), err, diff, r["diverged"])
    Console().print(table)
    if csv is not None:
        buf = io.StringIO()
        writer = csv_module.DictWriter(buf, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
        try:
            atomic_write_text(csv, buf.getvalue())
        except OSError as exc:
            fail(ScaralabError(f"--csv {csv}: cannot write: {exc}"))
        Console().print(f"wrote {csv}", markup=False)
