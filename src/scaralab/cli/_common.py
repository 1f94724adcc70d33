"""What every command shares: one way to report an error and exit."""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape

__all__ = ["fail", "check_out_dir", "check_out_file"]


def _current_context():
    """The running command's context: typer ≥ 0.16 runs on its own copy of click (``typer._click``)."""
    try:
        from typer._click.globals import get_current_context
    except ImportError:  # typer on the click package
        from click import get_current_context
    return get_current_context(silent=True)


def fail(exc: BaseException) -> NoReturn:
    """Print ``error: <message>`` on stderr (the message verbatim: brackets such as ``[mm]`` are not markup) and
    exit with status 2; with ``scaralab --debug …`` the Python traceback first."""
    import traceback

    con = Console(stderr=True, soft_wrap=True)
    ctx = _current_context()
    root = ctx.find_root() if ctx is not None else None
    if root is not None and isinstance(root.obj, dict) and root.obj.get("debug"):
        con.print("".join(traceback.format_exception(exc)), markup=False, highlight=False)
    con.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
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


def check_out_file(out, *, force: bool = False, option: str = "--out") -> None:
    """Refuse an output file before any work: a folder of that name, an existing file unless ``force`` (the
    command's --force), or a folder it cannot be written into (:func:`check_out_dir`)."""
    from pathlib import Path

    from ..errors import ScaralabError

    out = Path(out)
    if out.exists() and (out.is_dir() or not force):
        why = "is a folder" if out.is_dir() else "exists (--force overwrites it)"
        raise ScaralabError(f"{option} {out}: {why}")
    check_out_dir(out.parent if str(out.parent) else Path("."), option)
