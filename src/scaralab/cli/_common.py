"""What every command shares: one way to report an error and exit."""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape

__all__ = ["fail"]


def fail(exc: BaseException) -> NoReturn:
    """Print ``error: <message>`` on stderr (the message verbatim: brackets such as ``[mm]`` are not markup) and
    exit with status 2."""
    Console(stderr=True, soft_wrap=True).print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
    raise typer.Exit(code=2)
