"""``scaralab excite``: design an excitation trajectory for identification and write it as a scenario file."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ..errors import ScaralabError
from ..model.records import JOINT_NAMES
from ._common import check_out_file, fail


def excite(
    robot: str = typer.Argument(..., help='Robot file (.toml/.yaml), or "paper" for the built-in Table 3 robot.'),
    out: Path = typer.Option(..., "--out", "-o", help="Scenario file to write (.toml); `scaralab simulate` runs it."),
    duration: float = typer.Option(10.0, "--duration", help="Length of one period [s] (when --base-hz is not given)."),
    harmonics: int = typer.Option(5, "--harmonics", help="Harmonics per axis (>= 2)."),
    base_hz: Optional[float] = typer.Option(None, "--base-hz", help="Fundamental frequency [Hz]; default 1/duration."),
    periods: int = typer.Option(1, "--periods", help="Whole periods the trajectory plays."),
    seed: int = typer.Option(0, "--seed", help="Seed of the multi-start (the design is deterministic per seed)."),
    margin: float = typer.Option(0.9, "--margin", help="Fraction of every limit the excitation may use (0 < m <= 1)."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing --out file."),
) -> None:
    """Design a periodic Fourier excitation that minimises the condition number of the identification regressor
    within the robot's position, velocity, acceleration and torque limits (times --margin); print the condition
    number and the limit margins per axis; write a scenario file (decoupled cascade) for `scaralab simulate`.
    Exit code 0 when every limit is met, 1 when the dense check finds one exceeded, 2 on bad input."""
    from ..io import load_robot
    from ..io.excitation_file import save_excitation
    from ..model import paper_robot
    from ..trajectory.excitation import EXCITATION_QUANTITIES, design_excitation

    try:
        if out.suffix.lower() != ".toml":
            raise ScaralabError(f"--out {out}: an excitation scenario file is .toml")
        check_out_file(out, force=force)
        rob = paper_robot() if robot == "paper" else load_robot(robot)
        d = design_excitation(
            rob,
            duration=duration,
            harmonics=harmonics,
            base_hz=base_hz,
            periods=periods,
            seed=seed,
            margin=margin,
        )
        path = save_excitation(d, out, robot_file=None if robot == "paper" else robot)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    except OSError as exc:
        fail(ScaralabError(f"--out {out}: cannot write there ({exc.strerror or exc})"))
    con = Console(highlight=False)
    traj = d.trajectory
    con.print(
        f"[bold]excitation[/] for {escape(rob.name)}: {traj.harmonics} harmonics of {traj.base_hz:.6g} Hz, "
        f"{traj.periods} period(s), {traj.duration:.6g} s; designed in {d.elapsed_s:.1f} s"
    )
    con.print(
        f"condition number of the regressor (relative: rows / effort, columns × |β|): "
        f"{d.initial_condition:.4g} → [bold]{d.condition:.4g}[/]   (raw: {d.initial_condition_raw:.4g} → "
        f"{d.condition_raw:.4g})"
    )
    solver = "converged" if d.success else "did not converge"
    con.print(f"optimiser: {solver} ({escape(d.status)}), {d.starts} starts, {d.resolves} re-solve(s)")
    t = Table("limit", *JOINT_NAMES, title=f"peak / limit (margin {d.margin:g}; position: into the half-range)")
    for qn in EXCITATION_QUANTITIES:
        t.add_row(qn, *(f"{v:.3f}" for v in d.utilisation[qn]))
    con.print(t)
    if d.within_margin:
        con.print(f"[green]all limits within {d.margin:g}[/]")
    else:
        con.print(f"[bold red]some peaks exceed the margin {d.margin:g}[/] (limits met: {d.within_limits})")
    con.print(f"saved {escape(str(path))}")
    if not d.within_limits:
        raise typer.Exit(code=1)
