"""The errors of the C export."""

from __future__ import annotations

from ..errors import ScaralabError

__all__ = ["ExportError", "CompilerMissing", "CompileFailed", "FormatError"]


class ExportError(ScaralabError, ValueError):
    """A controller that cannot be exported as asked (a precision that does not exist, a gain that is not finite,
    a folder that cannot be written)."""


class CompilerMissing(ScaralabError, RuntimeError):
    """No C compiler on this machine (the back-to-back run compiles the export with the system's ``cc``)."""


class CompileFailed(ScaralabError, RuntimeError):
    """The C compiler refused the exported code; the message carries its diagnostics."""


class FormatError(ExportError):
    """A fixed-point format that cannot hold a signal: no 32-bit Q format holds its range with the margin at the
    needed resolution, or the chosen format overflows on the run. ``signal`` names it (``"w of the shoulder"``)."""

    def __init__(self, message: str, signal: str = ""):
        super().__init__(message)
        self.signal = signal
