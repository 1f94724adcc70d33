"""``scaralab measure-frf``: the plant of one or more axes measured on the compiled closed loop at a pose, with the
analytic model beside it (frd.json, frd.csv, bode.png per axis)."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .._files import atomic_write_bytes
from ..errors import ScaralabError
from ._common import check_out_dir, fail


def parse_frf_pose(text: str, robot):
    """ "folded", "extended", ELBOW,WRIST [deg] (shoulder 0, z mid-stroke) or q1,q2,q3[,z] (rad, m)."""
    t = text.strip().lower()
    if t in ("folded", "extended"):
        return t
    try:
        values = [float(v) for v in t.split(",")]
    except ValueError:
        raise ScaralabError(f"--pose {text!r}: must be folded, extended, ELBOW,WRIST [deg] or q1,q2,q3[,z] [rad, m]")
    if len(values) not in (2, 3, 4) or not all(math.isfinite(v) for v in values):
        raise ScaralabError(f"--pose {text!r}: must be 2 (elbow, wrist [deg]), 3 or 4 (q [rad, m]) finite numbers")
    if len(values) == 2:
        z_mid = 0.5 * sum(robot.limits.z.position)
        return [0.0, math.radians(values[0]), math.radians(values[1]), z_mid]
    return values


def parse_drift(text: str) -> float | list[float]:
    """--drift: one speed or four, comma-separated."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ScaralabError(f"--drift = {text!r}: must be one speed or four, comma-separated numbers") from None
    if len(values) not in (1, 4):
        raise ScaralabError(f"--drift = {text!r}: {len(values)} values; must be one speed or four")
    return values[0] if len(values) == 1 else values


def measure_frf_command(
    scenario: Path = typer.Argument(..., help="Scenario file (.toml/.yaml): its servo, robot and conditions."),
    pose: str = typer.Option("extended", "--pose", help="folded | extended | ELBOW,WRIST [deg] | q1,q2,q3[,z]."),
    axis: str = typer.Option("shoulder,elbow,wrist", "--axis", help="Axes to measure, comma-separated."),
    out: Path = typer.Option(Path("frd"), "--out", "-o", help="Folder: one subfolder per axis."),
    signal: str = typer.Option("multisine", "--signal", help="multisine | chirp."),
    amplitude: float = typer.Option(None, "--amplitude", help="Peak of the injection [A] (default: limit / 10)."),
    periods: int = typer.Option(None, "--periods", help="Periods averaged per realisation."),
    realisations: int = typer.Option(None, "--realisations", help="Random-phase realisations (multisine)."),
    samples: int = typer.Option(2048, "--samples", help="Servo samples per period."),
    lines: int = typer.Option(60, "--lines", help="Excited lines, log-spaced (0: every line)."),
    f_min: float = typer.Option(None, "--f-min", help="Lowest line [Hz]."),
    f_max: float = typer.Option(None, "--f-max", help="Highest line [Hz] (below the servo Nyquist frequency)."),
    seed: int = typer.Option(None, "--seed", help="Seed of the random phases (default: the scenario's)."),
    drift: str = typer.Option(
        None,
        "--drift",
        help="Measure while moving at constant speed, so that Coulomb friction "
        "slides: one speed (the measured axis) or four, comma-separated [rad/s; m/s on z]; "
        "e.g. 0.1,0.1,0.1,0 with friction on (docs/tuning.md).",
    ),
) -> None:
    """Measure the loop-at-a-time plant (joint torque → measured position, the other axes closed) of each axis at a
    pose on the compiled closed loop by a multisine or chirp injection, with the analytic model beside it."""
    from ..analysis.frf import analytic_plant_of, measure_frf, model_difference
    from ..io import load_scenario
    from ..io.frd_file import write_frd
    from ..viz.frf_plots import plot_frd
    from ..viz.plots import figure_png_bytes

    con = Console()
    try:
        sc = load_scenario(scenario)
        q = parse_frf_pose(pose, sc.robot)
        names = [a.strip() for a in axis.split(",") if a.strip()]
        if not names:
            raise ScaralabError("--axis: name at least one axis")
        speeds = None if drift is None else parse_drift(drift)
        check_out_dir(out)
        table = Table("axis", "lines", escape("coherent (>0.9)"), escape("worst |Δ| [dB]"), escape("worst |Δ∠| [deg]"),
                      escape("inertia [kg·m²]"), escape("wall [s]"))  # fmt: skip
        for name in names:
            m = measure_frf(sc, pose=q, axis=name, signal=signal, amplitude=amplitude, periods=periods,
                            realisations=realisations, samples_per_period=samples, n_lines=lines or None,
                            f_min=f_min, f_max=f_max, seed=seed, drift=speeds)  # fmt: skip
            model = analytic_plant_of(sc, m)
            db, deg, n = model_difference(m, model, f_max_hz=m.servo_rate_hz / 8)
            folder = out / m.axis
            written = write_frd(m, folder, model=model)
            fig = plot_frd(m, model, title=f"{sc.name}: {m.axis} at q = ({', '.join(f'{v:.4g}' for v in m.q)})")
            atomic_write_bytes(folder / "bode.png", figure_png_bytes(fig))
            from ..tuning.frd import frd_inertia

            table.add_row(m.axis, str(m.frequencies.size), str(int(m.coherent().sum())), f"{db:.2f}", f"{deg:.2f}",
                          f"{frd_inertia(m):.4g}", f"{m.metadata['wall_s']:.3f}")  # fmt: skip
            con.print(f"saved {', '.join(str(p) for p in [*written, folder / 'bode.png'])}", markup=False,
                      highlight=False)  # fmt: skip
    except (ScaralabError, ValueError, OSError) as exc:
        fail(exc)
    con.print(f"[bold]{escape(sc.name)}[/]: measured plant vs the analytic linearisation up to f_servo/8, on lines "
              "with coherence > 0.9", highlight=False)  # fmt: skip
    con.print(table)
    if sc.conditions.friction and drift is None:
        con.print("note: friction on and no --drift: held still, the Coulomb/Stribeck friction sticks and the "
                  "measured plant is its describing function, not the linearisation (compared here with the "
                  "friction left out); measure with --drift 0.1,0.1,0.1,0 (docs/tuning.md)", markup=False,
                  highlight=False)  # fmt: skip
