"""The C emitter: one header and one source file of a scenario's servo controller.

The source is assembled from the generated declarations (:mod:`.constants`) and the hand-written C that lives
beside its Python twin — the shared blocks (``control/blocks.c``), the nominal dynamics (``model/kernels.c``) and
the law's own step (its :meth:`~scaralab.control.laws.ControlLaw.c_source`) — and ends with the three public
functions::

    void <prefix>_init(<prefix>_state *s);                      /* the drive just enabled: every memory zero */
    void <prefix>_step(<prefix>_state *s, const <prefix>_pos q_meas[4], const <prefix>_real qd_meas[4],
                       const <prefix>_pos q_ref[4], const <prefix>_real qd_ref[4], const <prefix>_real qdd_ref[4],
                       <prefix>_real i_cmd[4]);                 /* one servo sample: the current command [A] */
    void <prefix>_current_step(<prefix>_state *s, const <prefix>_real i_cmd[4], const <prefix>_real i_meas[4],
                               <prefix>_real v_out[4]);         /* one current-loop sample: the voltage [V] */

A constant the law's code does not read is written as a comment (its value stays on record; C99 compilers warn
about an unused static constant).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ..control import blocks
from ..model import kernels
from .constants import Precision, constant_declarations, provenance, type_declarations
from .errors import ExportError
from .names import fields

__all__ = ["CSources", "emit", "BLOCKS_C", "DYNAMICS_C"]

BLOCKS_C = Path(blocks.__file__).with_suffix(".c")
DYNAMICS_C = Path(kernels.__file__).with_suffix(".c")

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class CSources:
    """The generated files' text: ``header`` (``<prefix>.h``) and ``source`` (``<prefix>.c``), and what they were
    made from."""

    prefix: str
    precision: Precision
    law: object
    digest: str
    header: str
    source: str
    servo_period: float
    current_loop_ratio: int
    accumulators: Precision = Precision.DOUBLE
    fixed: object = None  # the fixed-point Design (codegen/fixed.py) of a fixed-point export; None otherwise

    @property
    def header_name(self) -> str:
        return f"{self.prefix}.h"

    @property
    def source_name(self) -> str:
        return f"{self.prefix}.c"


def _signatures(prefix: str) -> tuple[str, str, str]:
    p = prefix
    return (
        f"void {p}_init({p}_state *s)",
        f"void {p}_step({p}_state *s, const {p}_pos q_meas[4], const {p}_real qd_meas[4], const {p}_pos q_ref[4],\n"
        f"    const {p}_real qd_ref[4], const {p}_real qdd_ref[4], {p}_real i_cmd[4])",
        f"void {p}_current_step({p}_state *s, const {p}_real i_cmd[4], const {p}_real i_meas[4], {p}_real v_out[4])",
    )


_STEP_NOTE = "s->axis[j].tauff holds the model torque, s->axis[j].west the velocity estimate"


def header_text(prefix, top, servo_period, ratio, types, *, defines=(), declarations=(), step_note=_STEP_NOTE) -> str:
    """The header of an export in any precision: the guard, the period macros (and ``defines``), the types, the
    three functions (and ``declarations`` before the step), with what each takes and gives."""
    guard = f"{prefix.upper()}_H"
    init, step, current = _signatures(prefix)
    return "\n".join(
        [
            top,
            f"#ifndef {guard}",
            f"#define {guard}",
            "",
            f"#define {prefix.upper()}_SERVO_PERIOD_S {servo_period!r} /* call {prefix}_step once per servo period */",
            f"#define {prefix.upper()}_CURRENT_LOOP_RATIO {ratio} /* {prefix}_current_step this many times per servo"
            " period, after its step */",
            *defines,
            "",
            types,
            "",
            "/* the drive just enabled: every loop memory zero (the first step starts the filters from its inputs) */",
            f"{init};",
            "",
            *declarations,
            "/* one servo sample: encoder positions q_meas [rad, m], measured velocities qd_meas (read only where the",
            " * scenario has a velocity sensor), the reference q_ref, qd_ref, qdd_ref of this sample -> the current",
            f" * command i_cmd [A]; {step_note} */",
            f"{step};",
            "",
            "/* one current-loop sample: the active current command and the measured winding current [A] -> the",
            " * voltage command v_out [V] (zero with an ideal current loop) */",
            f"{current};",
            "",
            f"#endif /* {guard} */",
            "",
        ]
    )


def _header(prefix, law, precision, top, servo_period, ratio, accumulators) -> str:
    types = type_declarations(prefix, law.layout, precision, accumulators)
    return header_text(prefix, top, servo_period, ratio, types)


def _keep_used(constants: str, code: str) -> str:
    """Each constant declaration the code does not read becomes a comment (see the module)."""
    out = []
    for line in constants.split("\n"):
        m = re.match(r"static const real_t ((?:CFG|K|NOM)_[A-Z0-9_]+)(\S*) = (.*?);(?: /\* (.*) \*/)?$", line)
        if m and not re.search(rf"\b{m.group(1)}\b", code):
            meaning = f" ({m.group(4)})" if m.group(4) else ""
            out.append(f"/* not read by this law: {m.group(1)}{m.group(2)} = {m.group(3)}{meaning} */")
        else:
            out.append(line)
    return "\n".join(out)


def emit(
    scenario, run, precision, *, prefix: str = "scaralab_servo", digest: str, accumulators="double", source=None
) -> CSources:
    """The header and source of ``scenario``'s controller with the arrays of its prepared ``run``
    (:func:`scaralab.sim.prepare_run`) in ``precision``. A law without C code is refused
    (:class:`~scaralab.control.laws.LawCapabilityMissing`, naming the law). ``accumulators``: the integrators'
    type, double (what an export writes); float32 only to measure what a float32 accumulator costs
    (benchmarks/bench_codegen.py, docs/codegen.md). ``source``: the scenario's file, named in the provenance."""
    precision = Precision.of(precision)
    accumulators = Precision.of(accumulators)
    if not _IDENT.match(prefix):
        raise ExportError(
            f"prefix = {prefix!r}: must be a C identifier (letters, digits, _; not starting with a digit)"
        )
    law = scenario.servo.control_law
    law_c = law.c_source()
    top = provenance(scenario, law, precision, digest, source=source, accumulators=accumulators)
    servo_period = scenario.servo.servo_period
    ratio = scenario.servo.current_loop_ratio
    header = _header(prefix, law, precision, top, servo_period, ratio, accumulators)
    has_eprev = any(f.name == "eprev" for f in fields(law.layout.state))
    fl = precision is Precision.FLOAT32
    code = "\n".join(
        [
            f"/* ---- {BLOCKS_C.name} ---- */",
            BLOCKS_C.read_text(),
            f"/* ---- {DYNAMICS_C.name} ---- */",
            DYNAMICS_C.read_text(),
            law_c,
            _api(prefix, law),
        ]
    )
    constants = constant_declarations(law, run.cfg, run.gains, run.p_nom, precision)
    source = "\n".join(
        [
            top,
            f'#include "{prefix}.h"',
            "#include <math.h>",
            "",
            f"typedef {prefix}_real real_t;",
            f"typedef {prefix}_pos pos_t;",
            f"typedef {prefix}_acc acc_t;",
            f"typedef {prefix}_axis sl_axis;",
            "#define RL(x) ((real_t)(x))",
            f"#define SL_COS {'cosf' if fl else 'cos'}",
            f"#define SL_SIN {'sinf' if fl else 'sin'}",
            f"#define SL_HAS_EPREV {1 if has_eprev else 0}",
            "",
            _keep_used(constants, code),
            "",
            code,
        ]
    )
    return CSources(prefix, precision, law, digest, header, source, servo_period, ratio, accumulators)


def _api(prefix: str, law) -> str:
    init, step, current = _signatures(prefix)
    zero = []
    for f in fields(law.layout.state):
        if f.array:
            zero.append(
                f"        for (k = 0; k < {f.count}; ++k) {{\n            s->axis[j].{f.name}[k] = 0;\n        }}"
            )
        else:
            zero.append(f"        s->axis[j].{f.name} = 0;")
    k_decl = "    int k;\n" if any(f.array for f in fields(law.layout.state)) else ""
    return "\n".join(
        [
            "/* ---- the public functions ---- */",
            f"{init}",
            "{",
            "    int j;",
            k_decl.rstrip("\n") if k_decl else "",
            "    for (j = 0; j < 4; ++j) {",
            *zero,
            "    }",
            "}",
            "",
            f"{step}",
            "{",
            "    int j;",
            f"    {law.c_entry}(s->axis, q_meas, qd_meas, q_ref, qd_ref, qdd_ref);",
            "    for (j = 0; j < 4; ++j) {",
            "        i_cmd[j] = s->axis[j].icmd;",
            "    }",
            "}",
            "",
            f"{current}",
            "{",
            "    sl_current_step(s->axis, i_cmd, i_meas, v_out);",
            "}",
            "",
        ]
    )
