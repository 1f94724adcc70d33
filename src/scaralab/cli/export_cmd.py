"""``scaralab export``: a saved run as Parquet or CSV, a robot as URDF or MJCF, a scenario's controller as C99."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from ..errors import ScaralabError
from ._common import check_out_file, fail

export_app = typer.Typer(
    rich_markup_mode=None,
    add_completion=False,
    no_args_is_help=True,
    help="Export to other formats: a saved run as Parquet or CSV, a robot as URDF or MJCF, a controller as C99.",
)


def _out_file(out: Path, suffixes: tuple[str, ...], what: str) -> Path:
    """``--out`` (required by the command) checked before any work: of a known type, not a folder, in a folder we
    can write."""
    if out.suffix.lower() not in suffixes:
        raise ScaralabError(f"--out = {out}: must name a {' or '.join(suffixes)} file ({what})")
    check_out_file(out, force=True)  # an export overwrites an older file, never a folder
    return out


@export_app.command("result")
def export_result(
    result: Path = typer.Argument(..., help="A saved run (.npz or .parquet)."),
    out: Path = typer.Option(
        ..., "--out", "-o", help="The file to write: .parquet (series, events, metadata) or .csv (series only)."
    ),
) -> None:
    """Write a saved run as Parquet or CSV: a column t and one column <series>.<axis> per signal, SI units."""
    from ..analysis.compare import load_result_file

    try:
        out = _out_file(out, (".parquet", ".csv"), "Parquet or CSV")
        res = load_result_file(result)
    except ScaralabError as exc:
        fail(exc)
    try:
        path = res.to_parquet(out) if out.suffix.lower() == ".parquet" else res.to_csv(out)
    except OSError as exc:
        fail(ScaralabError(f"{out}: cannot write: {exc}"))
    Console(highlight=False, soft_wrap=True).print(
        f"wrote {path}: {res.t.size} samples, {len(res.columns())} columns", markup=False
    )


_ROBOT_HELP = 'Robot file (.toml/.yaml), or "paper" for the built-in Table 3 robot.'


def _robot(robot: str):
    from ..io import load_robot
    from ..model import paper_robot

    return paper_robot() if robot == "paper" else load_robot(robot)


@export_app.command("urdf")
def export_urdf(
    robot: str = typer.Argument(..., help=_ROBOT_HELP),
    out: Path = typer.Option(..., "--out", "-o", help="The URDF file to write (.urdf or .xml)."),
) -> None:
    """Write a robot as URDF: links, joints z/shoulder/elbow/wrist with their limits, inertias (rotor inertias
    included), payload and tool frame (docs/interop.md)."""
    from ..io.robot_export import rigid_bodies, save_urdf

    try:
        out = _out_file(out, (".urdf", ".xml"), "URDF")
        rob = _robot(robot)
        path = save_urdf(rob, out)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    except OSError as exc:
        fail(ScaralabError(f"{out}: cannot write: {exc}"))
    _summary(path, rob, rigid_bodies(rob))


@export_app.command("mjcf")
def export_mjcf(
    robot: str = typer.Argument(..., help=_ROBOT_HELP),
    out: Path = typer.Option(..., "--out", "-o", help="The MJCF file to write (.xml or .mjcf)."),
    timestep: float = typer.Option(6.25e-5, "--timestep", help="The model's integration step [s] (RK4)."),
) -> None:
    """Write a robot as an MJCF (MuJoCo) model: the bodies of the URDF, a motor per joint, gravity, RK4, no
    contacts (docs/interop.md)."""
    from ..io.robot_export import rigid_bodies, save_mjcf

    try:
        out = _out_file(out, (".xml", ".mjcf"), "MJCF")
        rob = _robot(robot)
        path = save_mjcf(rob, out, timestep=timestep)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    except OSError as exc:
        fail(ScaralabError(f"{out}: cannot write: {exc}"))
    _summary(path, rob, rigid_bodies(rob))


def _summary(path: Path, robot, bodies) -> None:
    moving = sum(b.mass for b in bodies)
    Console(highlight=False, soft_wrap=True).print(
        f"wrote {path}: {robot.name}, {len(bodies)} bodies ({', '.join(b.name for b in bodies)}), "
        f"{moving:.6g} kg on the Z axis",
        markup=False,
    )


@export_app.command("c")
def export_c_command(
    scenario: Path = typer.Argument(..., help="A scenario file (.toml/.yaml) whose servo controller to export."),
    out: Path = typer.Option(..., "--out", "-o", help="The folder to write (replaced if an earlier export)."),
    precision: str = typer.Option("double", "--precision", "-p", help="Arithmetic: double, float32 or fixed."),
    margin: float = typer.Option(
        2.0, "--margin", help="Fixed point: each Q format's range over the signal's peak on the run (>= 1)."
    ),
    integrator_deadband: bool = typer.Option(
        False,
        "--integrator-deadband",
        help="Fixed point: the integrators stop within one encoder count (a remedy for standstill hunting; changes "
        "the law).",
    ),
    prefix: str = typer.Option("scaralab_servo", "--prefix", help="Name of the files and prefix of the C functions."),
    vector_duration: float = typer.Option(0.25, "--vector-duration", help="Seconds of the run in the test vectors."),
) -> None:
    """Write the scenario's servo controller as dependency-free C99 (init, servo step, current-loop step, a state
    struct the caller owns), with test vectors, a C harness and a Makefile: `make test` in the folder checks the C
    against the vectors (docs/codegen.md). With --precision fixed the format advisor runs the scenario first
    (its whole run, twice: double and the fixed-point emulation) and prints its table of the shoulder's signals."""
    from ..codegen import export_c
    from ..io import load_scenario

    try:
        sc = load_scenario(scenario)
        advice = None
        if precision == "fixed":
            from ..codegen import advise_formats

            advice = advise_formats(sc, margin=margin, integrator_deadband=integrator_deadband)
        done = export_c(
            sc, out, precision, prefix=prefix, vector_duration=vector_duration, source=scenario, formats=advice
        )
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    except OSError as exc:
        fail(ScaralabError(f"{out}: cannot write: {exc}"))
    console = Console(highlight=False, soft_wrap=True)
    kind = getattr(done.precision, "value", done.precision)
    console.print(
        f"wrote {done.folder}: law {done.law}, {kind}, {', '.join(p.name for p in done.files.values())}"
        f" ({done.vector_samples} servo samples of test vectors; `make -C {done.folder} test` checks them)",
        markup=False,
    )
    if advice is not None:
        console.print(advice.text(axes=("shoulder",)), markup=False)
        bound = ", ".join(f"{k} {v:.3g}" for k, v in advice.command_bound.items())
        cost = " ".join(f"{c:+.3g}" for c in advice.tracking_cost_counts)
        console.print(
            f"commands' largest |fixed - double| / peak: {bound}; peak tracking error, fixed - double, in encoder "
            f"counts per axis: {cost}; overflows: {advice.overflows}",
            markup=False,
        )
