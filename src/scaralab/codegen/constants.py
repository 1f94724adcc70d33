"""The generated declarations of an exported controller: the numeric types, the state struct, the constants (the
law's gains, the loops' configuration, the nominal robot) with their units, and the provenance comment.

The values are the arrays the simulator's compiled loop reads (``ControlLaw.pack`` and :func:`scaralab.sim.
prepare_run`: the nominal robot drawn from the scenario's mismatch with its seed), printed so that they read back
exactly: in double the shortest decimal that round-trips the double, in float32 the shortest that round-trips the
float32 nearest to it.
"""

from __future__ import annotations

import enum
import hashlib
import json
import math

import numpy as np

from .._version import __version__
from ..control.layout import (
    C_ACC_ALPHA,
    C_ANTI_WINDUP,
    C_DT_CURRENT,
    C_DT_SERVO,
    C_IDEAL_CURRENT,
    C_VEL_ALPHA,
    C_VEL_MEASURED,
)
from ..model import kernels
from ..model.params import P_G, P_I1, P_I2, P_I3, P_L1, P_L2, P_L3, P_M1, P_M2, P_M3, P_MZ, P_R1, P_R2, P_R3
from ..model.records import JOINT_NAMES
from .errors import ExportError
from .names import Field, fields

__all__ = ["Precision", "literal", "type_declarations", "constant_declarations", "provenance", "scenario_digest"]


class Precision(enum.Enum):
    """The arithmetic type of the exported controller (positions and accumulators are double in both:
    :mod:`.names`)."""

    DOUBLE = "double"
    FLOAT32 = "float32"

    @property
    def c_type(self) -> str:
        return "double" if self is Precision.DOUBLE else "float"

    @property
    def numpy(self):
        return np.float64 if self is Precision.DOUBLE else np.float32

    @classmethod
    def of(cls, value) -> "Precision":
        if isinstance(value, cls):
            return value
        try:
            return cls(value)
        except ValueError:
            raise ExportError(
                f"precision = {value!r}: no such precision; the precisions are {', '.join(p.value for p in cls)}"
            ) from None


#: the loops' configuration: C name, cfg index, unit or meaning
CONFIG = (
    ("DT_SERVO", C_DT_SERVO, "servo period [s]"),
    ("DT_CURRENT", C_DT_CURRENT, "current-loop period [s]"),
    ("VEL_ALPHA", C_VEL_ALPHA, "velocity-estimate low-pass coefficient per servo sample [-] (1: plain difference)"),
    ("ACC_ALPHA", C_ACC_ALPHA, "reference-acceleration low-pass coefficient per servo sample [-] (1: no filter)"),
    ("IDEAL_CURRENT", C_IDEAL_CURRENT, "1: ideal current loop (the current step writes zero volts)"),
    ("ANTI_WINDUP", C_ANTI_WINDUP, "1: conditional integration in every PI/PID"),
    ("VEL_MEASURED", C_VEL_MEASURED, "1: the velocity is measured (qd_meas), 0: estimated from encoder differences"),
)

#: the nominal robot's packed parameters the dynamics read: C name, index, unit
NOMINAL = (
    ("R1", P_R1, "link 1 length [m]"),
    ("R2", P_R2, "link 2 length [m]"),
    ("R3", P_R3, "link 3 length [m]"),
    ("L1", P_L1, "link 1 centroid from its joint [m]"),
    ("L2", P_L2, "link 2 centroid from its joint [m]"),
    ("L3", P_L3, "link 3 centroid from its joint, payload folded in [m]"),
    ("I1", P_I1, "link 1 centroidal inertia plus its rotor [kg m^2]"),
    ("I2", P_I2, "link 2 centroidal inertia plus its rotor [kg m^2]"),
    ("I3", P_I3, "link 3 centroidal inertia plus its rotor, payload folded in [kg m^2]"),
    ("M1", P_M1, "link 1 mass [kg]"),
    ("M2", P_M2, "link 2 mass [kg]"),
    ("M3", P_M3, "link 3 mass, payload included [kg]"),
    ("MZ", P_MZ, "mass the Z axis moves, rotor included [kg]"),
    ("G", P_G, "gravity [m/s^2]"),
)
#: the dynamics' constants (model/kernels.py, _constants), computed here in double from the packed parameters
DERIVED = (
    ("A1", "I1 + m1 L1^2 + (m2 + m3) R1^2 [kg m^2]"),
    ("A2", "I2 + m2 L2^2 + m3 R2^2 [kg m^2]"),
    ("A3", "I3 + m3 L3^2 [kg m^2]"),
    ("B12", "(m2 L2 + m3 R2) R1 [kg m^2]"),
    ("B23", "m3 L3 R2 [kg m^2]"),
    ("B13", "m3 L3 R1 [kg m^2]"),
)


def comment(text: str) -> str:
    """``text`` safe inside a C comment."""
    return str(text).replace("*/", "* /")


def literal(value: float, precision: Precision, what: str) -> str:
    """``value`` as a C literal of ``precision`` that reads back exactly (see the module); a value that is not
    finite in that precision is refused, naming it."""
    v = float(value)
    if precision is Precision.FLOAT32:
        with np.errstate(over="ignore"):
            f = np.float32(v)
        if not np.isfinite(f):
            raise ExportError(f"{what} = {v!r}: not a finite float32 (|x| ≤ 3.4e38): cannot be exported as float32")
        text = str(f)
        return text + ("f" if any(c in text for c in ".e") else ".0f")
    if not math.isfinite(v):
        raise ExportError(f"{what} = {v!r}: not finite: cannot be exported")
    return repr(v)


def state_struct_tail(prefix: str) -> list[str]:
    """The lines that close the per-axis struct and declare the controller's state of four axes."""
    return [
        f"}} {prefix}_axis;",
        "",
        "/* the controller's state: the caller owns it (no globals, no allocation); axes shoulder, elbow, wrist, z */",
        "typedef struct {",
        f"    {prefix}_axis axis[4];",
        f"}} {prefix}_state;",
    ]


def type_declarations(prefix: str, layout, precision: Precision, accumulators: Precision = Precision.DOUBLE) -> str:
    """The header's types: the arithmetic, position and accumulator types, one axis' state (the law's state slots
    as fields) and the controller's state (four axes)."""
    types = {"real": f"{prefix}_real", "pos": f"{prefix}_pos", "acc": f"{prefix}_acc"}
    lines = [
        f"/* the arithmetic type ({precision.value}), the type of absolute positions (double in every precision) and",
        f" * of the integrators' accumulators ({accumulators.value}) */",
        f"typedef {precision.c_type} {types['real']};",
        f"typedef double {types['pos']};",
        f"typedef {accumulators.c_type} {types['acc']};",
        "",
        "/* one axis' controller state: the law's state slots (control/layout.py), in its layout's order */",
        "typedef struct {",
    ]
    for f in fields(layout.state):
        ctype = types[f.kind]
        decl = f"{f.name}[{f.count}]" if f.array else f.name
        lines.append(f"    {ctype} {decl}; /* {comment(f.meaning)} */")
    return "\n".join([*lines, *state_struct_tail(prefix)])


def _per_axis(gains: np.ndarray, f: Field, precision: Precision, law_name: str, slot_names) -> str:
    rows = []
    for j in range(4):
        vals = [
            literal(gains[j, s], precision, f"{law_name} gain {slot_names[s]} of the {JOINT_NAMES[j]}") for s in f.slots
        ]
        rows.append("{" + ", ".join(vals) + "}" if f.array else vals[0])
    dims = f"[4][{f.count}]" if f.array else "[4]"
    return f"/* {f.meaning} */\nstatic const real_t K_{f.name.upper()}{dims} = {{{', '.join(rows)}}};"


def constant_declarations(law, cfg: np.ndarray, gains: np.ndarray, p_nom: np.ndarray, precision: Precision) -> str:
    """The .c file's constants: configuration CFG_*, the law's gains K_<SLOT>[4] (per axis: shoulder, elbow, wrist,
    z), the nominal robot NOM_*, each with its unit."""
    out = ["/* ---- the loops' configuration ---- */"]
    for name, idx, meaning in CONFIG:
        out.append(
            f"static const real_t CFG_{name} = {literal(cfg[idx], precision, f'configuration {name}')}; /* {meaning} */"
        )
    out.append("\n/* ---- the law's gains per axis {shoulder, elbow, wrist, z} (its Layout's slots and units) ---- */")
    slot_names = [n for n, _ in law.layout.gains]
    out.extend(_per_axis(gains, f, precision, law.name, slot_names) for f in fields(law.layout.gains))
    out.append("\n/* ---- the nominal robot (the controller's model; payload folded into link 3) ---- */")
    for name, idx, meaning in NOMINAL:
        out.append(
            f"static const real_t NOM_{name} = {literal(p_nom[idx], precision, f'nominal {name}')}; /* {meaning} */"
        )
    derived = kernels._constants.py_func(np.asarray(p_nom, float))
    for (name, meaning), value in zip(DERIVED, derived):
        out.append(f"static const real_t NOM_{name} = {literal(value, precision, f'nominal {name}')}; /* {meaning} */")
    return "\n".join(out)


def scenario_digest(scenario, nominal) -> str:
    """SHA-256 (first 16 hex digits) of the scenario's JSON: its name, seed, duration, true and nominal robot
    records, servo configuration, conditions, mismatch and file specification."""
    data = {
        "name": scenario.name,
        "seed": scenario.seed,
        "duration": scenario.duration,
        "robot": scenario.robot.to_dict(),
        "nominal": nominal.to_dict(),
        "servo": scenario.servo.model_dump(mode="json"),
        "conditions": scenario.conditions.model_dump(mode="json"),
        "mismatch": scenario.mismatch.model_dump(mode="json"),
        "spec": scenario.spec,
    }
    text = json.dumps(data, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def provenance(
    scenario, law, precision: Precision, digest: str, *, source=None, accumulators: Precision = Precision.DOUBLE
) -> str:
    """The comment every generated file starts with: what it is, from what (the scenario's name, its file when
    given, the hash of its JSON), by which version."""
    acc = "in double" if accumulators is Precision.DOUBLE else f"in {accumulators.value}"
    lines = [
        "/* Generated by scaralab (scaralab.export_c) -- do not edit; regenerate from the scenario instead.",
        f" *   scenario        : {comment(scenario.name)}",
        *([f" *   scenario file   : {comment(source)}"] if source is not None else []),
        f" *   scenario sha256 : {digest} (of its JSON: robots, servo, conditions, mismatch, seed)",
        f" *   scaralab        : {__version__}",
        f" *   control law     : {law.name} -- {comment(law.title)}",
        f" *   precision       : {precision.value} arithmetic, positions in double, integrators' accumulators {acc}",
        " *   units           : SI (rad, m, s, A, V, N m, N); axes shoulder, elbow, wrist, z",
        " * C99, no globals, no allocation, re-entrant: the caller owns the state. */",
    ]
    return "\n".join(lines)
