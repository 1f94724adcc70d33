"""The C names of a law's slots: its :class:`~scaralab.control.layout.Layout` read as C declarations.

One source of truth: the generated state struct, the gain constants and the ctypes mirror of the struct are all
built from the law's layout, never typed by hand. A run of slots ``x0, x1, …, x{m−1}`` becomes one array ``x[m]``
(the state-space outer loop's states, its matrices, the Q-filter's sections); every other slot keeps its name.
Two kinds of slot are double in every precision: the previous measured position (``qprev``, of type ``pos_t``: a
float32 resolves about 0.24 µrad at π, a sixth of an encoder count) and the integrators' accumulators (``acc_t``:
the loops' integrals and the disturbance observer's Q-filter sections, whose increments per sample are a few
float32 rounding steps of the value they hold, so that a float32 accumulator drifts — measured, docs/codegen.md);
every other slot is of the arithmetic type ``real_t``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Field", "fields", "POSITION_SLOTS", "ACCUMULATOR_SLOTS"]

#: state slots that hold an absolute position (typed pos_t)
POSITION_SLOTS = frozenset({"qprev"})
#: state slots (or runs of slots, by their stem) that accumulate an integral (typed acc_t)
ACCUMULATOR_SLOTS = frozenset({"ip", "iv", "ic", "dob_z"})

_NUMBERED = re.compile(r"^(.*?)(\d+)$")


@dataclass(frozen=True)
class Field:
    """One C declaration: ``name`` (an array of ``count`` when ``array``), the layout slots it holds (their indices,
    in order), what the first slot means (the layout's unit or meaning) and whether it is a position."""

    name: str
    slots: tuple[int, ...]
    meaning: str
    array: bool
    kind: str = "real"  # "real", "pos" (POSITION_SLOTS) or "acc" (ACCUMULATOR_SLOTS)

    @property
    def count(self) -> int:
        return len(self.slots)


def _kind(name: str) -> str:
    return "pos" if name in POSITION_SLOTS else ("acc" if name in ACCUMULATOR_SLOTS else "real")


def fields(slots: tuple[tuple[str, str], ...]) -> tuple[Field, ...]:
    """The C fields of a layout's ``gains`` or ``state`` slots (see the module)."""
    out: list[Field] = []
    i = 0
    while i < len(slots):
        name, meaning = slots[i]
        m = _NUMBERED.match(name)
        if m and m.group(2) == "0":
            stem, k = m.group(1), i + 1
            while k < len(slots) and slots[k][0] == f"{stem}{k - i}":
                k += 1
            if k - i > 1:
                out.append(Field(stem, tuple(range(i, k)), meaning, True, _kind(stem)))
                i = k
                continue
        out.append(Field(name, (i,), meaning, False, _kind(name)))
        i += 1
    seen = [f.name for f in out]
    dup = sorted({n for n in seen if seen.count(n) > 1})
    if dup:
        raise ValueError(f"layout slots give the C name(s) {', '.join(dup)} twice")
    return tuple(out)
