"""The ``scaralab`` command."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from .._files import atomic_write_text
from .._version import __version__
from ..errors import ConfigFileError, ScaralabError
from ..io import load_robot
from ..model import PAPER_ROBOT_ASSUMPTIONS, PAPER_ROBOT_SOURCES, mass_matrix, paper_robot, tool_reach
from ..model.records import JOINT_NAMES, Robot
from ._common import check_out_dir, fail
from .analyze_cmd import analyze
from .compare_cmd import compare
from .design_cmd import design_app
from .excite_cmd import excite
from .export_cmd import export_app
from .frf_cmd import measure_frf_command
from .identify_cmd import identify
from .new_cmd import new_app
from .plan_cmd import plan
from .reproduce_cmd import reproduce
from .result_cmd import plot
from .size_cmd import size_drives_command
from .studio_cmd import studio
from .sweep_cmd import sweep_app
from .throughput_cmd import throughput_command
from .tune_cmd import tune

app = typer.Typer(
    rich_markup_mode=None,
    add_completion=False,
    no_args_is_help=True,
    help="scaralab: decoupling servo control of a direct-drive wafer-handling SCARA robot.",
)

_ROBOT_OPT = typer.Option(None, "--robot", "-r", help="Robot file (.toml/.yaml); default: the paper's Table 3 robot.")


def _robot(path: Optional[Path]) -> Robot:
    return paper_robot() if path is None else load_robot(path)


@app.callback(invoke_without_command=True)
def _root(
    ctx: typer.Context,
    version: bool = typer.Option(False, "--version", help="Print the version and exit."),
    debug: bool = typer.Option(False, "--debug", help="On an error, also print the Python traceback."),
) -> None:
    ctx.obj = {"debug": debug}
    if version:
        typer.echo(__version__)
        raise typer.Exit()


@app.command()
def info(
    robot: Optional[Path] = _ROBOT_OPT,
    check: bool = typer.Option(True, help="Run the dynamics self-check (closed form vs Newton–Euler vs Lagrange)."),
) -> None:
    """Summarise a robot: links, limits, payload, inertia range, and (by default) the dynamics self-check."""
    from ..model.selfcheck import dynamics_self_check

    try:
        rob = _robot(robot)
    except ScaralabError as exc:
        fail(exc)
    con = Console()
    con.print(f"[bold]robot[/] {rob.name}   reach {rob.reach:.3f} m   Z lifts {rob.total_moving_mass:.3f} kg")
    t = Table("link", "length R [m]", "com L [m]", "inertia I [kg·m²]", "mass m [kg]")
    for name, link in zip(JOINT_NAMES, rob.links.as_tuple()):
        t.add_row(name, f"{link.length:g}", f"{link.com:g}", f"{link.inertia:g}", f"{link.mass:g}")
    con.print(t)
    t = Table("joint", "position", "velocity", "acceleration", "effort")
    units = ("rad", "rad", "rad", "m")
    for name, lim, u in zip(JOINT_NAMES, rob.limits.as_tuple(), units):
        eff = "N" if u == "m" else "N·m"
        t.add_row(
            name,
            f"[{lim.position[0]:g}, {lim.position[1]:g}] {u}",
            f"{lim.velocity:g} {u}/s",
            f"{lim.acceleration:g} {u}/s²",
            f"{lim.effort:g} {eff}",
        )
    con.print(t)
    p = rob.payload
    con.print(f"payload: {p.mass:g} kg at {p.offset:g} m beyond the wrist, inertia {p.inertia:g} kg·m²")
    ext = mass_matrix(rob, np.zeros(3))
    fold = mass_matrix(rob, np.array([0.0, rob.limits.elbow.position[1], 0.0]))
    eig = np.linalg.eigvalsh(ext)
    reach = tool_reach(rob)
    con.print(
        f"M11 extended {ext[0, 0]:.4f} kg·m², folded {fold[0, 0]:.4f} kg·m² (×{ext[0, 0] / fold[0, 0]:.2f}); "
        f"eigenvalue spread extended ×{eig[-1] / eig[0]:.0f}; tool reach [{reach.r_min:.3f}, {reach.r_max:.3f}] m"
    )
    if robot is None:
        con.print("[bold]values from the paper[/]")
        for k, v in PAPER_ROBOT_SOURCES.items():
            con.print(f"  {k}: {v}", highlight=False)
        con.print("[bold]assumptions (not given by the paper)[/]")
        for k, v in PAPER_ROBOT_ASSUMPTIONS.items():
            con.print(f"  {k}: {v}", highlight=False)
    if check:
        res = dynamics_self_check(rob)
        status = "[green]PASS[/]" if res.passed else "[red]FAIL[/]"
        con.print(
            f"dynamics self-check on {res.n_states} random states (seed {res.seed}): {status}\n"
            f"  closed form vs Newton–Euler τ: {res.tau_closed_vs_rnea:.2e}\n"
            f"  closed form vs Lagrange τ: {res.tau_closed_vs_lagrange:.2e}, M: {res.mass_closed_vs_lagrange:.2e}, "
            f"C: {res.coriolis_closed_vs_lagrange:.2e}   (relative; tolerance {res.tolerance:.0e})"
        )
        if not res.passed:
            raise typer.Exit(code=1)


@app.command()
def derive(
    latex: bool = typer.Option(False, "--latex", help="Print LaTeX instead of plain text."),
    robot: Optional[Path] = _ROBOT_OPT,
) -> None:
    """Derive the equations of motion symbolically (Lagrange); check them against the closed form and Newton–Euler."""
    import sympy as sp

    from ..model.lagrange import derive as lagrange_derive
    from ..model.selfcheck import dynamics_self_check

    try:
        rob = _robot(robot)
    except ScaralabError as exc:
        fail(exc)
    model = lagrange_derive(simplify=True)
    fmt = sp.latex if latex else sp.sstr
    names = ("S", "E", "W", "z")
    typer.echo("# Lagrange: M(q) q'' + C(q, q') q' + G(q) = tau,  q = (theta_S, theta_E, theta_W, z)")
    typer.echo("# payload m_p at d_p beyond the wrist (inertia I_p); m_c = Z carriage mass")
    for i in range(4):
        for j in range(i, 4):
            e = model.M[i, j]
            if e != 0:
                typer.echo(f"M_{names[i]}{names[j]} = {fmt(e)}")
    for k in range(4):
        e = sp.factor_terms(sp.collect(sp.expand((model.C * sp.Matrix(model.qd))[k]), list(model.qd)))
        typer.echo(f"(C q')_{names[k]} = {fmt(e)}")
    for k in range(4):
        typer.echo(f"G_{names[k]} = {fmt(model.G[k])}")
    res = dynamics_self_check(rob, model=model)
    verdict = "agree" if res.passed else "DISAGREE"
    typer.echo(
        f"# closed form, Newton-Euler and Lagrange {verdict} on {res.n_states} random states of {rob.name}: "
        f"max relative difference tau {max(res.tau_closed_vs_rnea, res.tau_closed_vs_lagrange):.1e}, "
        f"M {res.mass_closed_vs_lagrange:.1e}, C {res.coriolis_closed_vs_lagrange:.1e} (tolerance {res.tolerance:.0e})"
    )
    if not res.passed:
        raise typer.Exit(code=1)


@app.command()
def errata() -> None:
    """Print the paper's printed equations against the derived model (the numbers of docs/errata.md)."""
    from ..model.paper_equations import (
        TYPICAL_Q,
        TYPICAL_QD,
        TYPICAL_QDD,
        errata_table,
        format_table,
        indefinite_fraction,
    )

    typer.echo(
        f"State: q = {TYPICAL_Q.tolist()} rad, q̇ = {TYPICAL_QD.tolist()} rad/s, "
        f"q̈ = {TYPICAL_QDD.tolist()} rad/s² (paper Table 3 robot)\n"
    )
    typer.echo(format_table(errata_table()))
    frac, low = indefinite_fraction()
    typer.echo(
        f"\nsym(M) of eqs. 19–27 not positive definite on {100 * frac:.1f} % of 10⁵ seeded random poses "
        f"(lowest eigenvalue {low:.4f} kg·m²)"
    )


@app.command()
def simulate(
    scenario: Path = typer.Argument(..., help="Scenario file (.toml/.yaml)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Folder for result.npz and metrics.json."),
    engine: str = typer.Option("compiled", help="compiled (numba) or reference (Python loop)."),
) -> None:
    """Run a scenario file and print its tracking metrics; with --out, save the run and the metrics."""
    import json

    from ..analysis import tracking_metrics
    from ..io import load_scenario
    from ..sim import Engine, SimulationDiverged
    from ..sim import simulate as run

    try:
        kind = Engine(engine)
    except ValueError:
        fail(ValueError(f"--engine = {engine!r}: must be one of {', '.join(e.value for e in Engine)}"))
    try:
        sc = load_scenario(scenario)
        if out is not None:
            check_out_dir(out)
    except ScaralabError as exc:
        fail(exc)
    try:
        res = run(sc, engine_kind=kind)
    except SimulationDiverged as exc:
        if out is not None:
            exc.result.save(out / "result.npz")
        fail(exc)
    except (ScaralabError, ValueError) as exc:
        fail(ConfigFileError(str(scenario), str(exc)))
    m = tracking_metrics(res)
    con = Console()
    con.print(
        f"[bold]{sc.name}[/]: {res.metadata['controller']}, {res.t.size} servo samples, "
        f"loop {res.metadata['wall_time_s'] * 1e3:.1f} ms ({kind.value}; the first run in a process includes loading "
        "the compiled loop)"
    )
    t = Table("axis", "max |e|", "rms e", "final e", "peak |i_cmd| [A]")
    for j, name in enumerate(JOINT_NAMES):
        unit, f = ("µm", 1e6) if name == "z" else ("mrad", 1e3)
        t.add_row(
            name,
            f"{m.max_error[j] * f:.4g} {unit}",
            f"{m.rms_error[j] * f:.4g} {unit}",
            f"{m.final_error[j] * f:.4g} {unit}",
            f"{m.peak_current[j]:.3g}",
        )
    con.print(t)
    from .plan_cmd import report_sequence  # a transfer sequence: its segment table (and DIR/segments.json)

    report_sequence(con, res, out)
    for ev in res.events:
        con.print(f"event: {ev.kind} on {ev.axis} at {ev.time:.4f} s ({ev.detail})", highlight=False, markup=False)
    if res.drive_state is not None:
        from ..sim.safety import drive_state_name

        states = ", ".join(f"{a} {drive_state_name(c)}" for a, c in zip(JOINT_NAMES, res.drive_state[-1]))
        con.print(f"drive states at the end (CiA 402): {states}", highlight=False, markup=False)
    if out is not None:
        res.save(out / "result.npz")
        atomic_write_text(out / "metrics.json", json.dumps(m.as_dict(), indent=2))
        con.print(f"saved {out / 'result.npz'} and {out / 'metrics.json'}")


app.command("plan")(plan)
app.command("throughput")(throughput_command)
app.command("excite")(excite)
app.command("identify")(identify)
app.command("reproduce")(reproduce)
app.add_typer(design_app, name="design")
app.command("compare")(compare)
app.command("analyze")(analyze)
app.command("tune")(tune)
app.command("measure-frf")(measure_frf_command)
app.add_typer(sweep_app, name="sweep")
app.command("plot")(plot)
app.add_typer(export_app, name="export")
app.add_typer(new_app, name="new")

app.command("size-drives")(size_drives_command)
app.command("studio")(studio)


def main() -> None:
    app()
