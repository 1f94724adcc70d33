"""``scaralab studio``: the tuning workbench in the browser (docs/studio.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..errors import ScaralabError
from ._common import fail


def studio(
    scenario: Optional[Path] = typer.Argument(
        None, help="Scenario file (.toml/.yaml) to tune; default: the paper's shoulder 0 → 180° move, Table 2 gains."
    ),
    port: int = typer.Option(0, "--port", "-p", help="Port on 127.0.0.1 (0: any free port)."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Do not open a browser; only print the address."),
    spec: Optional[Path] = typer.Option(
        None, "--spec", help="Tuning spec (TOML) whose margins colour pass/fail; default GM 8 dB, PM 45°, M_s 1.6."
    ),
) -> None:
    """Serve the tuning workbench on 127.0.0.1 (no network needed) and open it in the browser; Ctrl-C stops it."""
    import webbrowser

    from ..studio import Studio, session_from_file, start
    from ..tuning.spec import load_spec

    try:
        session = None if scenario is None else session_from_file(scenario)
        app = Studio(session, spec=None if spec is None else load_spec(spec))
        server, thread = start(app, port)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    except OSError as exc:
        fail(OSError(f"--port {port}: cannot listen on 127.0.0.1: {exc.strerror or exc}"))
    typer.echo(f"scaralab studio: {server.url}  (Ctrl-C stops it)")
    if not no_browser:
        webbrowser.open(server.url)
    try:
        thread.join()
    except KeyboardInterrupt:
        server.shutdown()
        typer.echo("stopped")
