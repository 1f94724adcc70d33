"""``scaralab new robot``: a commented robot-file template to fill in."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from .._files import atomic_write_text
from ..errors import ParameterError, ScaralabError
from ._common import check_out_file, fail

new_app = typer.Typer(
    rich_markup_mode=None, add_completion=False, no_args_is_help=True, help="Start a new file from a template."
)


@new_app.command("robot")
def new_robot(
    name: str = typer.Argument(..., help="The robot's name."),
    out: Path = typer.Option(Path("robot.toml"), "--out", "-o", help="The robot file to write (.toml)."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing file."),
) -> None:
    """Write a commented robot file: the paper robot's values with every key's meaning and unit, to replace with
    your robot's."""
    from ..io.robot_template import robot_template

    try:
        if out.suffix.lower() != ".toml":
            raise ScaralabError(f"--out {out}: must be a .toml file")
        check_out_file(out, force=force)
        text = robot_template(name, file=out.name)
    except ParameterError as exc:
        fail(ScaralabError(f"robot name {name!r}: {exc}"))
    except ScaralabError as exc:
        fail(exc)
    atomic_write_text(out, text)
    Console(highlight=False).print(f"wrote {out}: check it with scaralab info --robot {out}", markup=False)
