"""H∞ design files (TOML): one :class:`~scaralab.synthesis.hinf.HinfDesign` per file.

Layout::

    format = "scaralab-hinf-design"
    version = 1
    axis = "shoulder"
    gamma = 1.18          # achieved ‖[W_S S; W_KS KS; W_T T]‖∞
    gamma_bound = 1.18    # the γ the controller was computed for
    gamma_optimal = 1.17  # slycot's bisection estimate of the optimum
    stable = true
    [spec]                # design_hinf's arguments and derived numbers (delay, current_lag, shift, ...), SI
    [controller]          # K: e → v, continuous state space
    A = [[...], ...]
    B = [[...], ...]
    C = [[...]]
    D = [[...]]
    [weights.W_S]         # also W_KS, W_T: state spaces (W_S is a chain of first-order sections)
    A = [[...], ...]
    B = [[...], ...]
    C = [[...]]
    D = [[...]]
    [margins]             # LoopMargins of L = G·K (unshifted plant); inf is written as TOML inf

Floats are written with their shortest round-trip representation, so :func:`load_design` rebuilds the controller
(and the weights) bit for bit; the plants and the generalized plant are re-formed from the spec and the weights
exactly as :func:`~scaralab.synthesis.design_hinf` formed them. python-control is imported on first use only.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from ..errors import ConfigFileError
from .robot_file import read_table, write_table

__all__ = ["save_design", "load_design", "DESIGN_FORMAT", "DESIGN_VERSION"]

DESIGN_FORMAT = "scaralab-hinf-design"
DESIGN_VERSION = 1

_SPEC_KEYS = {
    "axis": str,
    "bandwidth_hz": float,
    "peak_sensitivity": float,
    "roll_off_hz": float,
    "pose": list,
    "dt": float,
    "delay_samples": int,
    "integral": bool,
    "shift": float,
    "error_scale": float,
    "delay": float,
    "current_lag": float,
    "mass_jj": float,
    "acceleration_limit": float,
    "pade_order": int,
    "relaxation": float,
}
#: spec keys added later, read with these defaults from older files (W_S's order: 3 with integral action, else 2)
_OPTIONAL_SPEC_KEYS = {"weight_order": int, "complementary": bool}
_WEIGHTS = ("W_S", "W_KS", "W_T")


def _matrix(m) -> list[list[float]]:
    import numpy as np

    a = np.atleast_2d(np.asarray(m, dtype=float))
    return [[float(x) for x in row] for row in a]


def _ss_lists(sys) -> dict[str, list[list[float]]]:
    import control as ct

    sys = ct.ss(sys)
    return {name: _matrix(getattr(sys, name)) for name in ("A", "B", "C", "D")}


def save_design(design, path: str | os.PathLike) -> Path:
    """Write ``design`` (an :class:`~scaralab.synthesis.hinf.HinfDesign`) to the TOML file ``path``, atomically."""
    path = Path(path)
    if path.suffix.lower() != ".toml":
        raise ConfigFileError(str(path), f"unknown file type {path.suffix!r}: design files are .toml")
    k = design.controller
    spec = {}
    for key, value in dict(design.spec).items():
        spec[key] = [float(x) for x in value] if isinstance(value, (list, tuple)) else value
    data: dict[str, Any] = {
        "format": DESIGN_FORMAT,
        "version": DESIGN_VERSION,
        "axis": design.axis,
        "gamma": float(design.gamma),
        "gamma_bound": float(design.gamma_bound),
        "gamma_optimal": float(design.gamma_optimal),
        "stable": bool(design.stable),
        "spec": spec,
        "controller": _ss_lists(k),
        "weights": {name: _ss_lists(design.weights[name]) for name in _WEIGHTS if name in design.weights},
        "margins": {key: float(v) for key, v in design.margins.as_dict().items()},
    }
    return write_table(path, data)


def _get(path: Path, table: dict, key: str, kind, where: str = ""):
    full = f"{where}{key}"
    if key not in table:
        raise ConfigFileError(str(path), f"{full}: is required but missing")
    value = table[key]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigFileError(str(path), f"{full} = {value!r}: must be a number")
        return float(value)
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConfigFileError(str(path), f"{full} = {value!r}: must be an integer")
    if kind is not int and not isinstance(value, kind):
        what = {bool: "true or false", str: "a string", dict: "a table", list: "a list"}.get(kind, kind.__name__)
        raise ConfigFileError(str(path), f"{full} = {value!r}: must be {what}")
    return value


def _read_matrix(path: Path, table: dict, key: str, shape: tuple[int | None, int | None], where: str):
    import numpy as np

    rows = _get(path, table, key, list, where)
    try:
        a = np.array(rows, dtype=float)
    except (TypeError, ValueError):
        raise ConfigFileError(str(path), f"{where}{key}: must be a list of equal-length lists of numbers") from None
    if a.size == 0:  # an empty matrix fits only a shape with no entries (an order-0 block)
        want = (shape[0] or 0, shape[1] or 0)
        if want[0] * want[1]:
            raise ConfigFileError(str(path), f"{where}{key} is empty: must be {want[0]}×{want[1]}")
        a = a.reshape(want)
    if a.ndim != 2:
        raise ConfigFileError(str(path), f"{where}{key}: must be a matrix (list of rows), got {a.ndim} axes")
    for ax, want in enumerate(shape):
        if want is not None and a.shape[ax] != want:
            raise ConfigFileError(str(path), f"{where}{key} has shape {a.shape}: expected {shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigFileError(str(path), f"{where}{key}: must be finite")
    return a


def _read_ss(path: Path, table: dict, where: str):
    """A SISO state space from the table's A, B, C, D (``where``: the table's dotted name with a trailing dot)."""
    import control as ct

    a = _read_matrix(path, table, "A", (None, None), where)
    n = a.shape[0]
    if a.shape != (n, n):
        raise ConfigFileError(str(path), f"{where}A has shape {a.shape}: must be square")
    b = _read_matrix(path, table, "B", (n, 1), where)
    c = _read_matrix(path, table, "C", (1, n), where)
    d = _read_matrix(path, table, "D", (1, 1), where)
    return ct.ss(a, b, c, d)


def load_design(path: str | os.PathLike):
    """Read a design file written by :func:`save_design` back into an ``HinfDesign``.

    The controller's A, B, C, D and the weights' coefficients come back exactly; the plants (true and shifted)
    and the generalized plant are re-formed from the spec as :func:`~scaralab.synthesis.design_hinf` forms them.
    Raises :class:`ConfigFileError` naming the path for a missing, unreadable, garbled or incomplete file.
    """
    from ..synthesis import hinf

    path = Path(path)
    if path.suffix.lower() != ".toml":
        raise ConfigFileError(str(path), f"unknown file type {path.suffix!r}: design files are .toml")
    data = read_table(path)
    fmt = data.get("format")
    if fmt != DESIGN_FORMAT:
        raise ConfigFileError(str(path), f"format = {fmt!r}: not a design file (expected {DESIGN_FORMAT!r})")
    version = _get(path, data, "version", int)
    if version != DESIGN_VERSION:
        raise ConfigFileError(str(path), f"version = {version!r}: this scaralab reads version {DESIGN_VERSION}")
    axis = _get(path, data, "axis", str)
    spec_t = _get(path, data, "spec", dict)
    spec = {key: _get(path, spec_t, key, kind, "spec.") for key, kind in _SPEC_KEYS.items()}
    spec["weight_order"] = 3 if spec["integral"] else 2
    spec["complementary"] = True
    spec.update({key: _get(path, spec_t, key, kind, "spec.") for key, kind in _OPTIONAL_SPEC_KEYS.items()
                 if key in spec_t})  # fmt: skip
    unknown = sorted(set(spec_t) - set(_SPEC_KEYS) - set(_OPTIONAL_SPEC_KEYS))
    if unknown:
        raise ConfigFileError(str(path), f"spec: unknown keys {', '.join(unknown)}")
    if spec["axis"] != axis:
        raise ConfigFileError(str(path), f"spec.axis = {spec['axis']!r} differs from axis = {axis!r}")
    controller = _read_ss(path, _get(path, data, "controller", dict), "controller.")
    weights_t = _get(path, data, "weights", dict)
    weights = {
        name: _read_ss(path, _get(path, weights_t, name, dict, "weights."), f"weights.{name}.")
        for name in _WEIGHTS
        if name != "W_T" or spec["complementary"]
    }
    margins_t = _get(path, data, "margins", dict)
    fields = [f.name for f in hinf.LoopMargins.__dataclass_fields__.values()]
    margins = hinf.LoopMargins(**{f: _get(path, margins_t, f, float, "margins.") for f in fields})
    gamma = _get(path, data, "gamma", float)
    gamma_bound = _get(path, data, "gamma_bound", float)
    gamma_optimal = _get(path, data, "gamma_optimal", float)
    stable = _get(path, data, "stable", bool)
    for key in ("gamma", "gamma_bound", "gamma_optimal"):
        v = locals()[key]
        if not (math.isfinite(v) and v > 0):
            raise ConfigFileError(str(path), f"{key} = {v!r}: must be a finite number > 0")
    try:
        g_true = hinf.design_plant(spec["delay"], spec["current_lag"], shift=0.0, pade_order=spec["pade_order"])
        g_shift = hinf.design_plant(
            spec["delay"], spec["current_lag"], shift=spec["shift"], pade_order=spec["pade_order"]
        )
        p = hinf.augmented_plant(g_shift, weights["W_S"], weights["W_KS"], weights.get("W_T"))
    except ValueError as exc:  # "shift = -1.0 rad/s: …" → spec.shift = …, the dotted path of the key
        text = str(exc)
        key = text.split(" = ", 1)[0]
        raise ConfigFileError(str(path), f"spec.{text}" if key in spec_t else f"spec: {text}") from None
    from types import MappingProxyType

    return hinf.HinfDesign(
        axis=axis,
        controller=controller,
        gamma=gamma,
        gamma_bound=gamma_bound,
        gamma_optimal=gamma_optimal,
        generalized_plant=p,
        weights=MappingProxyType(weights),
        plant=g_true,
        design_plant=g_shift,
        margins=margins,
        stable=stable,
        spec=MappingProxyType(spec),
    )
