"""How the project's browser tests and the studio's redraw benchmark start the system's Chromium: headless, without a
sandbox or a GPU, with no network but 127.0.0.1 (every other host name resolves to nothing) and none of Chromium's
background connections, in a fresh profile the caller makes. One list for both, so that the benchmark measures the
page as the tests drive it."""

from __future__ import annotations

__all__ = ["CHROMIUM_ARGS"]

#: Chromium's switches for a headless run on a machine with no display, no network and no profile of its own.
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
)
