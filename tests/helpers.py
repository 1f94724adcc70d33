"""Comparison helpers for the tests."""

from __future__ import annotations

import re

import numpy as np

from scaralab.field_units import known_units, unit_of


def max_rel_error(actual, expected) -> float:
    """Largest error of any component, relative to that component's largest magnitude over the batch.

    Components whose magnitude stays tiny (e.g. entries that vanish identically) are measured against 1e-4 of the
    largest magnitude of the whole array, so a planar torque is not judged against a far larger Z force.
    """
    actual = np.asarray(actual, float)
    expected = np.asarray(expected, float)
    assert actual.shape == expected.shape, (actual.shape, expected.shape)
    comp = (
        expected.reshape(-1, *expected.shape[-2:]) if expected.ndim >= 3 else expected.reshape(-1, expected.shape[-1])
    )
    act = actual.reshape(comp.shape)
    scale = np.max(np.abs(comp), axis=0)
    floor = max(float(np.max(scale)) * 1e-4, 1e-300)
    return float(np.max(np.abs(act - comp) / np.maximum(scale, floor)))


# ---- messages ---------------------------------------------------------------------------------------------------
#: what a message a user reads must never hold: NumPy and Python reprs of numbers and arrays
_REPRS = ("np.float64(", "np.float32(", "np.int64(", "np.int32(", "np.bool_(", "np.str_(", "array(", "dtype=")
#: a source-code location: a traceback line, a warning's origin, an installed or checked-out package's file
_SOURCE = re.compile(r'\.py"|\.py:\d|site-packages|/src/scaralab|Traceback \(most recent call last\)')
#: the same path twice in a row ("log.csv: log.csv: …")
_DOUBLED = re.compile(r"(?<!\S)(\S+): \1:")
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?nan|[-+]?inf"
#: a value message: "quantity = number unit" (a unit may hold a parenthesised group: V/(A·s))
_VALUE = re.compile(rf"(\S+) = ({_NUMBER})(?![\w.])(\s+(?:\([^\s()]*\)|[^\s,;:()])+)?")
UNITS = (
    frozenset("s rad m rad/s m/s rad/s² m/s² A N N·m kg kg·m kg·m² Hz % ° mm V Ω H N·m/A N/A N·m·s/rad N·s/m".split())
    | known_units()
)


#: a rule that says the value is of the wrong kind: the key takes no number (a table, a flag, a choice, a path)
_NOT_A_NUMBER = re.compile(
    r"^[:\s]*(?:must be (?:a table|true or false|one of|a file path|a string|a list|a non-empty list|a Dask|"
    r"\"|'|\d+ lists|steps)|must name|needs two values|is not one of|no such|unknown preset)"
)


def _unitless(quantity: str, rule: str) -> bool:
    """The quantity (a dotted path, as a message names it) has no unit: the table of field units lists it as a count
    or a ratio (unit ""), or it takes no number at all and the rule says so (``safety.z = 0: must be a table``)."""
    unit = unit_of(quantity.strip("'\""))
    return unit == "" or (unit is None and _NOT_A_NUMBER.match(rule) is not None)


def assert_clean_message(text: str, *, units: bool = False) -> None:
    """Fail unless ``text`` (an error message, or a command's output) reads as written for a user: no NumPy or
    Python repr (``np.float64(``, ``array(``), no source-code path (``.py"``, ``site-packages``,
    ``/src/scaralab``, a traceback), no path doubled (``log.csv: log.csv:``). With ``units``, every value it
    states as ``quantity = number`` is followed by its unit (one of :data:`UNITS`), unless the table of field units
    (:data:`scaralab.field_units.FIELD_UNITS`) lists its quantity as a count or a ratio, or the message refuses the
    number for a key that takes none (``safety.z = 0: must be a table``)."""
    for bad in _REPRS:
        assert bad not in text, f"a repr ({bad}) in: {text}"
    assert not _SOURCE.search(text), f"a source-code path in: {text}"
    doubled = _DOUBLED.search(text)
    assert doubled is None, f"the path {doubled.group(1)} doubled in: {text}"
    if units:
        for m in _VALUE.finditer(text):
            unit = (m.group(3) or "").strip()
            ok = unit in UNITS or _unitless(m.group(1), text[m.end() :])
            assert ok, f"{m.group(1)} = {m.group(2)} without its unit in: {text}"
