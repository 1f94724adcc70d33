"""Numbers as a report prints them: fixed significant digits without an exponent where the digits fit, ratios
beyond 10⁴ as "> 10⁴" (an error at numerical zero), settling times in words where a number would mislead
(tests/test_report_facts.py)."""

from __future__ import annotations

import math

__all__ = ["number", "format_ratio", "settling", "ratio_for_json", "RATIO_CEILING", "RATIO_ABOVE_CEILING"]

#: ratios above this are printed (and written to metrics.json) as "> 10⁴": the error divided by is at numerical
#: zero, and the quotient's digits say nothing
RATIO_CEILING = 1e4


def number(x, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits: '37700', not '3.77e+04'; '—' for None or NaN, '∞' for inf."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    if x == 0:
        return "0"
    rounded = float(f"{x:.{digits}g}")
    if 10 ** (digits - 1) <= abs(rounded) < 1e6:  # no exponent where the digits fit
        return f"{rounded:.0f}"
    return f"{x:.{digits}g}"


def format_ratio(r: float) -> str:
    """A ratio for a table: '4.25×', '> 10⁴' beyond ten thousand (an error at numerical zero), '—' if undefined."""
    if r is None or math.isnan(r):
        return "—"
    if math.isinf(r) or r > RATIO_CEILING:
        return "> 10⁴"
    r3 = float(f"{r:.3g}")
    if r3 >= 100.0:  # three significant digits without an exponent: '5540×', not '5.54e+03×'
        return f"{r3:.0f}×"
    return f"{r:.3g}×"


def settling(t: float) -> str:
    """A settling time for a table: 'in position at the move's end' for 0 (inside the band from the move's end on,
    not '0.000 s'), 'not within the run' where it never settles."""
    if math.isnan(t):
        return "not within the run"
    return "in position at the move's end" if t == 0.0 else f"{t:.3f} s"


#: how metrics.json writes a ratio beyond :data:`RATIO_CEILING` (a string where a number would be noise)
RATIO_ABOVE_CEILING = "> 1e4"


def ratio_for_json(r: float):
    """A ratio for metrics.json: the number up to 10⁴, ``"> 1e4"`` beyond it (or ∞: an error at numerical zero),
    None where undefined (NaN) — the rule of :func:`format_ratio`, so every output says the same."""
    if r is None or (isinstance(r, float) and math.isnan(r)):
        return None
    r = float(r)
    if r > RATIO_CEILING:
        return RATIO_ABOVE_CEILING
    return r
