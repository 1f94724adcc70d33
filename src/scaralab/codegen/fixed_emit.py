"""The fixed-point C emitter: the header and source of a scenario's law (the cascade, computed torque with the PID
outer loop) in 32-bit fixed point on a :class:`~scaralab.codegen.fixed.Design` (the advisor's formats,
:mod:`.advisor`).

The interface is the double/float export's (``init``, ``step``, ``current_step`` on double inputs and outputs in SI
units: the conversion to and from the Q formats is the first and last operation of each call, where a drive reads
its encoder and writes its PWM) plus ``<prefix>_load``, which sets the state from a law's state in SI units (a
settled start). The state is int32_t in each field's format; the model torque ``tauff`` is double (the float
part). The C is ``codegen/fixed_ops.c`` (the operations), ``codegen/fixed_common.c`` (the sensing, the current
loop) and the law's servo step (``codegen/fixed_cascade.c``, ``codegen/fixed_computed_torque.c``); here the formats
and constants are generated, each with its meaning, unit, format and (from an advice) the observed peak.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model import kernels
from ..model.records import JOINT_NAMES
from .constants import Precision, comment, constant_declarations, provenance, state_struct_tail
from .emit import _IDENT, CSources, _keep_used, _signatures, header_text
from .errors import ExportError
from .fixed import Design
from .names import fields

__all__ = ["FIXED_C", "DEADBAND_NOTE", "emit_fixed"]

#: the C every fixed-point law shares (the operations, the sensing, the current loop); the law's servo step is its
#: :class:`~scaralab.codegen.fixed.FixedLaw`'s ``c_file``
FIXED_C = Path(__file__).with_name("fixed_common.c")
#: the integer operations every fixed-point source starts with
FIXED_OPS_C = Path(__file__).with_name("fixed_ops.c")
#: the state-space block (computed torque's state-space outer loop)
FIXED_SS_C = Path(__file__).with_name("fixed_statespace.c")
DYNAMICS_C = Path(kernels.__file__).with_suffix(".c")


DEADBAND_NOTE = (
    "the integrators stop while their input is within one encoder count (DB_E, DB_EV): a remedy for standstill "
    "hunting, not the law's arithmetic (the law integrates every error)"
)


def _arr(values, ctype: str = "int") -> str:
    return "{" + ", ".join(str(int(v)) for v in values) + "}"


def _q(n: int) -> str:
    return f"Q{31 - int(n)}.{int(n)}"


def _signal_lines(design: Design, advice) -> list[str]:
    out = ["/* ---- the signals' Q formats: fraction bits n of Q(31-n).n per axis {shoulder, elbow, wrist, z} ---- */"]
    active = design.signals()
    for name, unit, meaning, _ in design.spec.signals:
        fr = design.frac[name]
        parts = []
        for j in range(4):
            rng = (2**31 - 1) * 2.0 ** -int(fr[j])
            peak = ""
            if advice is not None and name in active:
                peak = f" peak {advice.signal(name, j).peak:.3g},"
            parts.append(f"{JOINT_NAMES[j]} {_q(fr[j])} ({peak} range {rng:.3g})".replace("( ", "("))
        margin = f"; margin {advice.margin:g} over the observed peak" if advice is not None else ""
        used = "" if name in active else " (not computed by this configuration)"
        out.append(f"/* {name}: {comment(meaning)} [{unit}; m for z]{used}: {'; '.join(parts)}{margin} */")
        out.append(f"static const int N_{name.upper()}[4] = {_arr(fr)};")
    return out


def _constant_lines(design: Design) -> list[str]:
    out = ["", "/* ---- the constants in fixed point: K_<NAME>[4] (int32_t) of NK_<NAME>[4] fraction bits ---- */"]
    for name, meaning in design.spec.gains:
        vals = ", ".join(f"{v:.9g}" for v in design.value[name])
        out.append(f"/* {name}: {comment(meaning)} = {{{vals}}} */")
        out.append(f"static const int32_t K_{name.upper()}[4] = {_arr(design.k[name])};")
        out.append(f"static const int NK_{name.upper()}[4] = {_arr(design.nk[name])};")
    out.append("\n/* ---- the limits in their signals' formats ---- */")
    for name, sig, meaning in design.spec.limits:
        vals = ", ".join(f"{v:.9g}" for v in design.limit_value[name])
        beyond = [JOINT_NAMES[j] for j in range(4) if design.limit[name][j] >= 2**31 - 1]
        note = f" (beyond the format's range on the {', '.join(beyond)}: never reached on the run)" if beyond else ""
        out.append(f"/* {name}: {comment(meaning)} = {{{vals}}}, in the format of {sig}{note} */")
        out.append(f"static const int32_t L_{name.upper()}[4] = {_arr(design.limit[name])};")
    out.append("\n/* ---- the integrators' input dead bands in their input signals' formats (-1: none) ---- */")
    for name, v in design.deadband.items():
        what = {
            "e": "the position integral stops while |e| <= one encoder count",
            "ev": "the speed integral stops while |ev| <= the velocity estimate's step for one count",
        }[name]
        note = what if np.any(v >= 0) else "none: the law's integrators"
        out.append(f"/* DB_{name.upper()}: {note} */")
        out.append(f"static const int32_t DB_{name.upper()}[4] = {_arr(v)};")
    kt = ", ".join(repr(float(v)) for v in design.kt)
    out.append("\n/* the nominal torque constant [N m/A or N/A] of the float part's tau / K_t */")
    out.append(f"static const double KT_D[4] = {{{kt}}};")
    return out


def _block_lines(design: Design) -> list[str]:
    """The state-space outer loops' tables per axis (order 0: the PID): [A B] row-major, n rows of n + 2, and
    [C D], each coefficient as int32 with the shift of its term to the row's result format."""
    m = len(design.spec.block_states)
    size_a, size_c = m * (m + 2), m + 2
    blocks = design.blocks or (None,) * 4
    tabs = {"SS_KA": [], "SS_SA": [], "SS_KC": [], "SS_SC": []}
    notes = []
    for j, b in enumerate(blocks):
        for name, arr, size in (
            ("SS_KA", b.ka if b else None, size_a),
            ("SS_SA", b.sa if b else None, size_a),
            ("SS_KC", b.kc if b else None, size_c),
            ("SS_SC", b.sc if b else None, size_c),
        ):
            vals = [] if arr is None else np.asarray(arr).ravel().tolist()
            tabs[name].append(_arr(vals + [0] * (size - len(vals))))
        if b is not None:
            p = b.poles()
            notes.append(
                f"/* {JOINT_NAMES[j]}: order {b.order}; quantised poles within {p.distance:.3g} of the "
                f"design's (bound {p.bound:.3g}), spectral radius {p.radius:.12g} */"
            )
    out = [
        "",
        "/* ---- the state-space outer loops (order SS_N[j], 0: the PID): [A B] row-major, n rows of n + 2 "
        "coefficients (int32_t, each in the finest format that holds it) with the shift of each term to the row's "
        "state format (SS_KA, SS_SA), and [C D] to v's (SS_KC, SS_SC) ---- */",
        *notes,
        f"static const int SS_N[4] = {_arr([b.order if b else 0 for b in blocks])};",
    ]
    for name, size in (("SS_KA", size_a), ("SS_SA", size_a), ("SS_KC", size_c), ("SS_SC", size_c)):
        ctype = "int32_t" if name.startswith("SS_K") else "int"
        out.append(f"static const {ctype} {name}[4][{size}] = {{{', '.join(tabs[name])}}};")
    return out  # fmt: skip


def _types(prefix: str, layout, design: Design) -> str:
    lines = [
        "#include <stdint.h>",
        "",
        "/* the interface type (double: inputs and outputs in SI units, converted at the entry and exit of each",
        " * call) */",
        f"typedef double {prefix}_real;",
        f"typedef double {prefix}_pos;",
        "",
        "/* one axis' controller state: the law's state slots (control/layout.py), each int32_t in its signal's Q",
        " * format (N_<SIGNAL> in the .c file); tauff, the float feedforward's torque, in double */",
        "typedef struct {",
    ]
    for f in fields(layout.state):
        if f.name == "tauff":
            lines.append(f"    double tauff; /* {comment(f.meaning)} */")
        elif f.name == "init":
            lines.append(f"    int32_t init; /* {comment(f.meaning)} */")
        elif f.name == "x" and design.spec.block_states:
            lines.append(f"    int32_t x[{f.count}]; /* {comment(f.meaning)}: x[i] in the format of x<i> (N_X<i>) */")
        elif f.name not in design.spec.field_format:  # the state-space outer loop's states without a block
            lines.append(f"    int32_t {f.name}[{f.count}]; /* {comment(f.meaning)}: unused (zero) in fixed point */")
        else:
            sig = design.spec.field_format[f.name]
            fmts = ", ".join(_q(n) for n in design.frac[sig])
            lines.append(f"    int32_t {f.name}; /* {comment(f.meaning)}: the format of {sig} ({fmts}) */")
    return "\n".join([*lines, *state_struct_tail(prefix)])


def _load_signature(prefix: str) -> str:
    return f"void {prefix}_load({prefix}_state *s, const double *v, int n_state)"


def _header(prefix, law, design, top, servo_period, ratio) -> str:
    return header_text(
        prefix, top, servo_period, ratio, _types(prefix, law.layout, design),
        defines=(f"#define {prefix.upper()}_FIXED_POINT 1 /* 32-bit fixed point, saturating; formats in {prefix}.c"
                 " */",),
        declarations=("/* set the state from a law's state in SI units: v[j * n_state + slot], the layout's slots (a "
                      "settled", " * start) */", f"{_load_signature(prefix)};", ""),
        step_note="s->axis[j].tauff holds the model torque (double), s->axis[j].west the velocity estimate\n"
                  " * (in its Q format)",
    )  # fmt: skip


def _api(prefix: str, law, design: Design) -> str:
    init, step, current = _signatures(prefix)
    flds = fields(law.layout.state)
    law_blocks = bool(design.spec.block_states)
    zero, load = [], []
    for f in flds:
        if f.array:
            zero.extend(f"        s->axis[j].{f.name}[{k}] = 0;" for k in range(f.count))
        else:
            zero.append(f"        s->axis[j].{f.name} = 0;")
    for f in flds:
        src = f"v[j * n_state + {f.slots[0]}]"
        if f.array and f.name == "x" and law_blocks:
            load.extend(f"        s->axis[j].x[{k}] = sl_fx_from(v[j * n_state + {slot}], N_X{k}[j]);"
                        for k, slot in enumerate(f.slots))  # fmt: skip
            continue
        if f.array:
            continue  # unused in fixed point: zero from init
        if f.name == "tauff":
            load.append(f"        s->axis[j].tauff = {src};")
        elif f.name == "init":
            load.append(f"        s->axis[j].init = {src} != 0.0 ? 1 : 0;")
        else:
            sig = design.spec.field_format[f.name].upper()
            load.append(f"        s->axis[j].{f.name} = sl_fx_from({src}, N_{sig}[j]);")
    return "\n".join([
        "/* ---- the public functions ---- */",
        init, "{", "    int j;", "    for (j = 0; j < 4; ++j) {", *zero, "    }", "}", "",
        _load_signature(prefix), "{", "    int j;", f"    {prefix}_init(s);", "    for (j = 0; j < 4; ++j) {", *load,
        "    }", "}", "",
        step, "{", "    int j;", "    sl_fixed_step(s->axis, q_meas, qd_meas, q_ref, qd_ref, qdd_ref);",
        "    for (j = 0; j < 4; ++j) {", "        i_cmd[j] = sl_fx_to(s->axis[j].icmd, N_I[j]);", "    }", "}", "",
        current, "{", "    sl_fixed_current_step(s->axis, i_cmd, i_meas, v_out);", "}", "",
    ])  # fmt: skip


def emit_fixed(scenario, run, design: Design, *, prefix: str = "scaralab_servo", digest: str, source=None,
               advice=None) -> CSources:  # fmt: skip
    """The header and source of ``scenario``'s law in fixed point on ``design`` (``advice``: the advisor's
    result it came from, whose peaks the constants' comments quote)."""
    if not _IDENT.match(prefix):
        raise ExportError(
            f"prefix = {prefix!r}: must be a C identifier (letters, digits, _; not starting with a digit)"
        )
    law = scenario.servo.control_law
    top = provenance(scenario, law, Precision.DOUBLE, digest, source=source)
    arith = (
        " *   precision       : fixed point (32-bit Q formats, int64 intermediates, saturating); interface in double"
    )
    lines = [arith if "precision       :" in ln else ln for ln in top.split("\n")]
    split = design.spec.split(design)
    if split is not None:
        lines.insert(-1, f" *   split           : {comment(split)}")
    if design.has_deadband:
        lines.insert(-1, f" *   dead band       : {comment(DEADBAND_NOTE)}")
    top = "\n".join(lines)
    header = _header(prefix, law, design, top, scenario.servo.servo_period, scenario.servo.current_loop_ratio)
    nominal = ""
    if design.decouple:
        decl = constant_declarations(law, run.cfg, run.gains, run.p_nom, Precision.DOUBLE)
        nom = "\n".join(ln for ln in decl.split("\n") if ln.startswith("static const real_t NOM_"))
        dynamics = DYNAMICS_C.read_text()
        title = "/* ---- the nominal robot of the float feedforward (payload folded into link 3) ---- */"
        nominal = "\n".join(["", title, _keep_used(nom, dynamics), "", f"/* ---- {DYNAMICS_C.name} ---- */", dynamics])
    src = "\n".join([
        top,
        f'#include "{prefix}.h"',
        "#include <math.h>",
        "#include <stdint.h>",
        "",
        f"typedef {prefix}_real real_t;",
        f"typedef {prefix}_pos pos_t;",
        f"typedef {prefix}_axis sl_axis;",
        "#define RL(x) ((real_t)(x))",
        "#define SL_COS cos",
        "#define SL_SIN sin",
        f"#define SL_FX_MEASURED {1 if design.measured else 0} /* the velocity is measured (qd_meas) */",
        f"#define SL_FX_IDEAL_CURRENT {1 if design.ideal_current else 0} /* ideal current loop: zero volts */",
        f"#define SL_FX_ANTI_WINDUP {1 if design.anti_windup else 0} /* conditional integration in every PI */",
        f"#define SL_FX_DECOUPLE {1 if design.decouple else 0} /* the nominal inverse dynamics runs, in double */",
        "",
        *_signal_lines(design, advice),
        *_constant_lines(design),
        *(_block_lines(design) if design.spec.block_states else []),
        nominal,
        "",
        f"/* ---- {FIXED_OPS_C.name} ---- */",
        FIXED_OPS_C.read_text(),
        f"/* ---- {FIXED_C.name} ---- */",
        FIXED_C.read_text(),
        *((f"/* ---- {FIXED_SS_C.name} ---- */", FIXED_SS_C.read_text()) if design.spec.block_states else ()),
        f"/* ---- {design.spec.c_file.name} ---- */",
        design.spec.c_file.read_text(),
        _api(prefix, law, design),
    ])  # fmt: skip
    return CSources(prefix, Precision.DOUBLE, law, digest, header, src, scenario.servo.servo_period,
                    scenario.servo.current_loop_ratio, fixed=design)  # fmt: skip
