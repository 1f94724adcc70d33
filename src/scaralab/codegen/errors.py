"""The errors of the C export."""

from __future__ import annotations

from ..errors import ScaralabError

__all__ = ["ExportError", "CompilerMissing", "CompileFailed"]


class ExportError(ScaralabError, ValueError):
    """A controller that cannot be exported as asked (a precision that does not exist, a gain that is not finite,
    a folder that cannot be written)."""


class CompilerMissing(ScaralabError, RuntimeError):
    """No C compiler on this machine (the back-to-back run compiles the export with the system's ``cc``)."""


class CompileFailed(ScaralabError, RuntimeError):
    """The C compiler refused the exported code; the message carries its diagnostics."""
