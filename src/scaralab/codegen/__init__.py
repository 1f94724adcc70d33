"""C99 export of a scenario's servo controller, checked tick for tick against the compiled law (docs/codegen.md).

``export_c(scenario, out_dir, precision)`` writes the controller (``<prefix>.h``, ``<prefix>.c``), its test vectors,
a C harness and a Makefile (:mod:`.export`); :func:`run_sil` runs the compiled export as the controller in the
simulator, back to back with the law's compiled step (:mod:`.sil`); :func:`advise_formats` proposes the Q
formats of the fixed-point export (``precision="fixed"``) from a simulated run and checks them by emulating the
integer arithmetic (:mod:`.advisor`, :mod:`.fixed`, :mod:`.fixed_ct`, :mod:`.fixed_emit`). The C of each law lives
beside its module (``control/laws/<law>.c``, :meth:`~scaralab.control.laws.ControlLaw.c_source`), the shared
blocks beside theirs (``control/blocks.c``, ``model/kernels.c``); this package generates the declarations around
them (:mod:`.constants`, :mod:`.names`), assembles the files (:mod:`.emit`), compiles and loads them (:mod:`.build`).
Layer: after ``sim`` (the vectors and the back-to-back run simulate), beside ``io``.
"""

from .advisor import FormatAdvice, SignalAdvice, advise_formats, check_formats
from .build import C_FLAGS, CLibrary, compile_library, find_compiler
from .constants import Precision
from .errors import CompileFailed, CompilerMissing, ExportError, FormatError
from .export import FIXED, ExportedController, export_c
from .sil import BackToBack, SilRun, run_sil

__all__ = [
    "export_c",
    "ExportedController",
    "FIXED",
    "advise_formats",
    "check_formats",
    "FormatAdvice",
    "SignalAdvice",
    "FormatError",
    "Precision",
    "run_sil",
    "SilRun",
    "BackToBack",
    "CLibrary",
    "compile_library",
    "find_compiler",
    "C_FLAGS",
    "ExportError",
    "CompilerMissing",
    "CompileFailed",
]
