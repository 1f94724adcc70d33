"""``scaralab size-drives``: size a robot's drives from its limits and inertias, print them, optionally save them."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from ..errors import ScaralabError
from ..io.robot_file import SIZED, load_robot, read_table, save_robot
from ..model.records import JOINT_NAMES
from ..model.sizing import SIZING_RULES, drive_checks, size_drives
from ._common import check_out_file, fail

_SUFFIXES = (".toml", ".yaml", ".yml")


def size_drives_command(
    robot: Path = typer.Argument(..., help="Robot file (.toml/.yaml): links, Z axis and limits; drives optional."),
    out: Optional[Path] = typer.Option(
        None, "--out", "-o", help="Write the robot with the sized drives to this robot file (.toml/.yaml)."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing --out file."),
    bus_voltage: float = typer.Option(320.0, "--bus-voltage", help="DC bus voltage [V]."),
    margin: float = typer.Option(1.2, "--margin", help="Peak torque over the effort limit (>= 1)."),
    continuous_fraction: float = typer.Option(
        1.0 / 3.0, "--continuous-fraction", help="Continuous over peak current (0 < f <= 1)."
    ),
) -> None:
    """Size the drives (motor, encoder, friction per axis) from the robot's effort and velocity limits and its
    inertias, print them with the checks they meet, and with --out write the robot file with those drives (the
    rules: docs/robot-file.md, "Drive sizing")."""
    try:
        if out is not None:
            if out.suffix.lower() not in _SUFFIXES:
                raise ScaralabError(f"--out {out}: must be a .toml, .yaml or .yml file")
            check_out_file(out, force=force)
        given = load_robot(robot)
        had_tables = isinstance(read_table(robot).get("drives"), dict)
        sized = size_drives(given, bus_voltage=bus_voltage, margin=margin, continuous_fraction=continuous_fraction)
        checks = drive_checks(sized)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    con = Console(highlight=False, soft_wrap=True)
    t = Table(
        "axis",
        "K_t = K_e",
        "R [Ω]",
        "L [mH]",
        "J_rotor",
        "I_peak [A]",
        "I_cont [A]",
        "K_t·I_peak",
        "counts",
        title=f"sized drives of {sized.name}: bus {bus_voltage:g} V, no friction",
        caption="rotary: N·m/A, kg·m², N·m, per rev; z: N/A, kg, N, per m",
    )
    for name, drive in zip(JOINT_NAMES, sized.drives.as_tuple()):
        m = drive.motor
        t.add_row(
            name,
            f"{m.torque_constant:.4g}",
            f"{m.resistance:.4g}",
            f"{m.inductance * 1e3:.4g}",
            f"{m.rotor_inertia:.3g}",
            f"{m.peak_current:.4g}",
            f"{m.continuous_current:.4g}",
            f"{m.peak_torque:.4g}",
            f"{drive.encoder.counts:.3g}",
        )
    con.print(t)
    t = Table(
        "axis",
        "J_min … J_max",
        "speed loop [rad/s]",
        "ω_c [rad/s]",
        "ω_c·T_c",
        "ω_c / fastest",
        "V needed",
        title="checks: Table 2 gains, 16 kHz current loop",
        caption="ω_c: current loop K_cp/L (aim: ≥ 4 × the fastest speed loop); V needed: K_e·v_max + R·I_peak",
    )
    for c in checks:
        t.add_row(
            c.axis,
            f"{c.inertia_min:.3g} … {c.inertia_max:.3g}",
            f"{c.speed_crossover[0]:.0f} … {c.speed_crossover[1]:.0f}",
            f"{c.current_bandwidth:.0f}",
            f"{c.current_loop_product:.2f}",
            f"{c.current_over_speed:.2g}",
            f"{c.voltage_needed:.3g} V",
        )
    con.print(t)
    con.print("rules (defaults; --bus-voltage, --margin, --continuous-fraction change theirs):", markup=False)
    for key, rule in SIZING_RULES.items():
        con.print(f"  {key}: {rule}", markup=False)
    if had_tables:
        con.print(f"note: {robot} has its own [drives.*] tables; the sized drives above replace them", markup=False)
    if out is None:
        con.print(
            f'write them with --out FILE, or size on loading with the top-level line drives = "{SIZED}"', markup=False
        )
        return
    try:
        save_robot(sized, out)
    except (ScaralabError, OSError) as exc:
        fail(ScaralabError(f"--out {out}: cannot write it ({exc})"))
    con.print(f"wrote {out}: the robot of {robot} with the sized drives", markup=False)
