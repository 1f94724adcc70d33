"""``export_c``: a scenario's servo controller as C99 files in a folder, with its test vectors, harness and
Makefile — written whole or not at all."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .._version import __version__
from ..sim.simulate import prepare_run
from .constants import Precision, scenario_digest
from .emit import emit
from .errors import ExportError
from .harness import TOLERANCE, harness_source, makefile, record_vectors, vectors_text

__all__ = ["ExportedController", "export_c", "MANIFEST", "FIXED"]

#: the export's record of itself (its presence marks a folder an earlier export may replace)
MANIFEST = "export.json"
#: the fixed-point precision's name (export_c(..., precision=FIXED); docs/codegen.md)
FIXED = "fixed"


@dataclass(frozen=True)
class ExportedController:
    """What :func:`export_c` wrote: the folder, the files by role, and their provenance."""

    folder: Path
    files: dict[str, Path]
    law: str
    precision: Precision | str  # a Precision, or "fixed"
    digest: str
    vector_samples: int


def export_c(
    scenario,
    out_dir: str | os.PathLike,
    precision: str | Precision = "double",
    *,
    prefix: str = "scaralab_servo",
    vector_duration: float = 0.25,
    source: str | os.PathLike | None = None,
    formats=None,
    margin: float = 2.0,
) -> ExportedController:
    """Write ``scenario``'s servo controller as C99 into ``out_dir``: ``<prefix>.h`` and ``<prefix>.c`` (one
    ``init``, one servo-tick ``step``, one current-loop ``step``, a caller-owned state struct; the law's gains and
    the nominal robot as constants with their units and provenance), ``vectors.txt`` (the first
    ``vector_duration`` seconds of the run: the law's inputs and outputs), ``harness.c`` and a ``Makefile`` whose
    ``make test`` checks the C against the vectors, and ``export.json`` (provenance; ``source``, the scenario's
    file if it came from one, is named there and in every file's header comment).

    ``precision``: "double" or "float32" (arithmetic in float32; positions and integrators in double:
    docs/codegen.md). Refused before anything is written: a law without C code
    (:class:`~scaralab.control.laws.LawCapabilityMissing`, naming the law), an unknown precision, a gain that is
    not finite in the precision. The drive safety functions (``scenario.safety``) are not part of the export
    (``export.json`` says so; the vectors are recorded without them). The files are written into a temporary
    folder beside ``out_dir`` and renamed into place, so ``out_dir`` holds a whole export or is left as it was; an
    existing ``out_dir`` is replaced only if it is empty or an earlier export (it holds ``export.json``), and a
    folder that cannot be written is refused naming it (:class:`ExportError`).

    ``precision="fixed"``: the cascade (``independent``, ``decoupled_feedforward``) or computed torque with the PID
    or a state-space outer loop (its inverse dynamics in double: docs/codegen.md) in 32-bit fixed point on the
    Q formats of ``formats`` (a :class:`~scaralab.codegen.advisor.FormatAdvice` or its ``design``; None: the
    advisor's on this scenario with ``margin``), checked over the scenario's whole run by the integer emulation:
    a format that overflows on it is refused (:class:`FormatError`, naming the signal), as are another law
    (:class:`~scaralab.control.laws.LawCapabilityMissing`, naming it), a state-space outer loop whose quantised
    poles fail the check (:class:`ExportError`, naming the law, the axis and the block) and formats of another
    law's design. The test vectors are the emulation's, so ``make test``
    checks the C against the NumPy integer arithmetic (docs/codegen.md, "Fixed point")."""
    if isinstance(precision, str) and precision == FIXED:
        return _export_fixed(scenario, Path(out_dir), prefix, vector_duration, source, formats, margin)
    precision = Precision.of(precision)
    out = Path(out_dir)
    if not (isinstance(vector_duration, (int, float)) and vector_duration > 0):
        raise ExportError(f"vector_duration = {vector_duration!r} s: must be a number > 0")
    scenario.servo.control_law.c_source()  # a law without C code is refused first, by name
    _check_target(out)
    run = prepare_run(scenario)
    digest = scenario_digest(scenario, run.nominal)
    source = None if source is None else str(source)
    sources = emit(scenario, run, precision, prefix=prefix, digest=digest, source=source)
    vectors = record_vectors(scenario, vector_duration)
    texts = _texts(sources, vectors)
    manifest = _manifest(scenario, sources, vectors, texts, source, digest, prefix, precision.value,
                         TOLERANCE[precision])  # fmt: skip
    return _finish(out, texts, manifest, sources, precision, digest, vectors)


def _export_fixed(scenario, out: Path, prefix, vector_duration, source, formats, margin) -> ExportedController:
    from .advisor import FormatAdvice, advise_formats, check_design, check_formats
    from .fixed import check_law
    from .fixed_emit import emit_fixed

    if not (isinstance(vector_duration, (int, float)) and vector_duration > 0):
        raise ExportError(f"vector_duration = {vector_duration!r} s: must be a number > 0")
    spec = check_law(scenario)  # another law is refused first, by name
    _check_target(out)
    run = prepare_run(scenario)
    digest = scenario_digest(scenario, run.nominal)
    advice = advise_formats(scenario, margin=margin) if formats is None else formats
    design = advice.design if isinstance(advice, FormatAdvice) else advice
    check_design(spec, design)
    if not (isinstance(advice, FormatAdvice) and advice.digest == digest and advice.overflows == 0):
        check_formats(scenario, design)  # the formats over this scenario's whole run: an overflow is refused
    source = None if source is None else str(source)
    sources = emit_fixed(scenario, run, design, prefix=prefix, digest=digest, source=source,
                         advice=advice if isinstance(advice, FormatAdvice) else None)  # fmt: skip
    vectors = record_vectors(scenario, vector_duration, spec.fixed(design))
    texts = _texts(sources, vectors)
    manifest = _manifest(scenario, sources, vectors, texts, source, digest, prefix, FIXED,
                         TOLERANCE[sources.precision])  # fmt: skip
    manifest.update({
        "vectors_from": "the NumPy emulation of the fixed-point arithmetic (scaralab.codegen."
                        f"{spec.fixed.__module__.rsplit('.', 1)[-1]}.{spec.fixed.__name__})",
        "formats_fraction_bits": {name: [int(v) for v in fr] for name, fr in design.frac.items()},
        "split": spec.split(design) or "everything in fixed point",
        "integrator_deadband": {name: [int(x) for x in v] for name, v in design.deadband.items()}
        if design.has_deadband else None,
    })  # fmt: skip
    if isinstance(advice, FormatAdvice):
        manifest["formats_margin"] = advice.margin
        manifest["formats_from"] = {"scenario": advice.scenario, "duration_s": advice.duration,
                                    "scenario_sha256": advice.digest}  # fmt: skip
        manifest["command_bound_of_peak"] = advice.command_bound
    return _finish(out, texts, manifest, sources, FIXED, digest, vectors)


def _texts(sources, vectors) -> dict[str, tuple[str, str]]:
    """role → (file name, text) of an export's files but its manifest."""
    return {
        "header": (sources.header_name, sources.header),
        "source": (sources.source_name, sources.source),
        "vectors": ("vectors.txt", vectors_text(vectors, sources)),
        "harness": ("harness.c", harness_source(sources)),
        "makefile": ("Makefile", makefile(sources)),
    }


def _manifest(scenario, sources, vectors, texts, source, digest, prefix, precision: str, tolerance: float) -> dict:
    """The provenance every export's export.json holds."""
    return {
        "generator": f"scaralab {__version__}",
        "scenario": scenario.name,
        "scenario_file": source,
        "scenario_sha256": digest,
        "law": sources.law.name,
        "precision": precision,
        "prefix": prefix,
        "servo_period_s": sources.servo_period,
        "current_loop_ratio": sources.current_loop_ratio,
        "vector_samples": int(vectors.servo.shape[0]),
        "vector_tolerance_of_peak": tolerance,
        "files": {role: name for role, (name, _) in texts.items()},
        "safety_functions": "none" if scenario.safety is None else "not exported",
    }


def _finish(out: Path, texts, manifest, sources, precision, digest, vectors) -> "ExportedController":
    """Write the files whole (the manifest with them) and say what was written."""
    texts = {**texts, "manifest": (MANIFEST, json.dumps(manifest, indent=2) + "\n")}
    _write_whole(out, {name: text for name, text in texts.values()})
    return ExportedController(out, {role: out / name for role, (name, _) in texts.items()}, sources.law.name,
                              precision, digest, int(vectors.servo.shape[0]))  # fmt: skip


def _check_target(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ExportError(f"out_dir {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MANIFEST).is_file():
        raise ExportError(f"out_dir {out}: a folder that holds other files (an export replaces only an earlier export)")
    parent = out.resolve().parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ExportError(f"out_dir {out}: cannot write into {probe}")


def _write_whole(out: Path, files: dict[str, str]) -> None:
    """Write ``files`` into a temporary folder beside ``out``, then rename it to ``out`` (replacing an earlier
    export there); on any failure nothing of it is left."""
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".part", dir=parent))
    except OSError as exc:
        raise ExportError(f"out_dir {out}: cannot write there ({exc.strerror or exc})") from None
    old = None
    try:
        for name, text in files.items():
            (tmp / name).write_text(text, encoding="utf-8")
        os.chmod(tmp, 0o755)
        if out.exists():
            old = parent / f".{out.name}.{os.getpid()}.old"
            os.replace(out, old)
        os.replace(tmp, out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not out.exists():
            os.replace(old, out)
        raise ExportError(f"out_dir {out}: cannot write there ({exc.strerror or exc})") from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
