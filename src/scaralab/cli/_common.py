"""What every command shares: one way to report an error and exit."""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape

__all__ = ["fail", "check_out_dir"]


def fail(exc: BaseException) -> NoReturn:
    """Print ``error: <message>`` on stderr (the message verbatim: brackets such as ``[mm]`` are not markup) and
    exit with status 2."""
    Console(stderr=True, soft_wrap=True).print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
    raise typer.Exit(code=2)


def check_out_dir(out, option: str = "--out") -> None:
    """Refuse an output folder that cannot be written, before any run starts (a long run must not fail at its
    end): an existing file, a path that cannot be created, a folder without write permission."""
    from pathlib import Path

    from ..errors import ScaralabError

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ScaralabError(f"{option} {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".scaralab-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ScaralabError(f"{option} {out}: cannot write there ({exc.strerror or exc})") from None
