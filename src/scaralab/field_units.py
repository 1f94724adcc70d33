"""The unit of every value a file or a record holds, by its dotted path: the one table error messages read.

A message states a value as ``quantity = value unit`` (``links.elbow.mass = -1 kg: must be > 0``). The records and
the loaders write ``quantity = value`` only; :func:`with_units`, which :class:`scaralab.errors.ParameterError` and
:class:`scaralab.errors.ConfigFileError` apply to every message, adds the unit from :data:`FIELD_UNITS` — so a unit
is written once, here, not typed into each message. A unit already written after a value is kept.

Patterns match the last components of a path (``robot.record.links.elbow.mass`` ends in ``links.*.mass``; the
longest matching pattern wins). ``*`` matches any one component; ``@`` an axis (shoulder, elbow, wrist, z) and ``#``
an index of q (0–3, 3 being z): where either stands, the entry's unit is a pair (rotary axes, the linear Z axis) and
the axis or index picks one. An empty unit marks a dimensionless quantity (a count, a ratio, a factor), stated as a
bare number. A sweep's ``parameters."P".low`` (``high``, ``mean``, ``std``, ``median``) has the unit of ``P``.

Inside one message, a bound that is not itself a field (``integral = 5 1/s³ must be < Kp·Kd = 3600 1/s³``) takes
the unit of the value stated before it.

This module holds data and string rules only; it imports nothing of scaralab, so the lowest layer can use it.
"""

from __future__ import annotations

import re
from functools import lru_cache

__all__ = ["FIELD_UNITS", "AXES", "unit_of", "pattern_of", "with_units", "known_units"]

#: the axes in the order of q
AXES = ("shoulder", "elbow", "wrist", "z")

_ROT_LIN = tuple[str, str]
_POS: _ROT_LIN = ("rad", "m")
_VEL: _ROT_LIN = ("rad/s", "m/s")
_ACC: _ROT_LIN = ("rad/s²", "m/s²")
_EFFORT: _ROT_LIN = ("N·m", "N")
_INERTIA: _ROT_LIN = ("kg·m²", "kg")
_DAMPING: _ROT_LIN = ("N·m·s/rad", "N·s/m")

#: dotted-path pattern → unit ("" dimensionless; a pair: rotary axes, Z axis). SI inside; the edges' degrees,
#: millimetres and kilopascals where a file writes them so.
FIELD_UNITS: dict[str, str | _ROT_LIN] = {
    # ---- the robot (scaralab.model.records) ----------------------------------------------------------------------
    "links.*.length": "m",
    "links.*.com": "m",
    "links.*.inertia": "kg·m²",
    "links.*.mass": "kg",
    "z_axis.moving_mass": "kg",
    "z_axis.stroke": "m",
    "limits.@.position": _POS,
    "limits.@.position.*": _POS,
    "limits.@.velocity": _VEL,
    "limits.@.acceleration": _ACC,
    "limits.@.effort": _EFFORT,
    "payload.mass": "kg",
    "payload.offset": "m",
    "payload.inertia": "kg·m²",
    "payload.diameter": "m",
    "payload.wafer": "mm",  # a scenario's wafer diameter
    "rated_payload": "kg",
    "gravity": "m/s²",
    "drives.@.motor.torque_constant": ("N·m/A", "N/A"),
    "drives.@.motor.back_emf": ("V·s/rad", "V·s/m"),
    "drives.@.motor.resistance": "Ω",
    "drives.@.motor.inductance": "H",
    "drives.@.motor.rotor_inertia": _INERTIA,
    "drives.@.motor.peak_current": "A",
    "drives.@.motor.continuous_current": "A",
    "drives.@.motor.bus_voltage": "V",
    "drives.@.encoder.counts": ("counts/rev", "counts/m"),
    "drives.@.friction.viscous": _DAMPING,
    "drives.@.friction.coulomb": _EFFORT,
    "drives.@.friction.stribeck": _EFFORT,
    "drives.@.friction.stribeck_velocity": _VEL,
    "drives.@.friction.smoothing_velocity": _VEL,
    "drives.@.friction.bristle_stiffness": ("N·m/rad", "N/m"),
    "drives.@.friction.bristle_damping": _DAMPING,
    # ---- a scenario (scaralab.io.scenario_file) ------------------------------------------------------------------
    "duration": "s",
    "seed": "",
    "trajectory.move_time": "s",
    "trajectory.angle_deg": "°",
    "trajectory.r_start": "m",
    "trajectory.r_end": "m",
    "trajectory.z": "m",
    "trajectory.start.#": _POS,  # in degrees with angle_unit = "deg" (the loader says so)
    "trajectory.end.#": _POS,
    "trajectory.base_hz": "Hz",
    "trajectory.periods": "",
    "trajectory.q0.#": _POS,
    "trajectory.a.#.*": _VEL,
    "trajectory.b.#.*": _VEL,
    "trajectory.wafer": "mm",
    "trajectory.mu": "",
    "trajectory.vacuum_kpa": "kPa",
    "trajectory.pad_area_mm2": "mm²",
    "in_position.counts": "counts",
    "in_position.time": "s",
    "in_position.timeout": "s",
    "servo.servo_rate_hz": "Hz",
    "servo.current_loop_ratio": "",
    "servo.velocity_filter_hz": "Hz",
    "servo.acceleration_filter_hz": "Hz",
    "servo.speed_command_limit": "",  # a multiple of the velocity limit
    # the cascade's gains in parallel form (scaralab.control.servo's module docstring)
    "cascade.@.position_p": "1/s",
    "cascade.@.position_i": "1/s²",
    "cascade.@.position_d": "s",
    "cascade.@.derivative_filter": "s",
    "cascade.@.speed_p": ("A·s/rad", "A·s/m"),
    "cascade.@.speed_i": ("A/rad", "A/m"),
    "cascade.@.current_p": "V/A",
    "cascade.@.current_i": "V/(A·s)",
    "cascade.@.velocity_feedforward": "",
    "cascade.@.acceleration_feedforward": ("A·s²/rad", "A·s²/m"),
    "cascade.@.speed_schedule_inertia": _INERTIA,
    "computed_torque.@.natural_frequency": "rad/s",
    "computed_torque.@.damping": "",
    "computed_torque.@.integral": "1/s³",
    "outer.@.natural_frequency": "rad/s",
    "outer.@.damping": "",
    "outer.@.integral": "1/s³",
    "outer.@.dt": "s",
    "outer.@.order": "",
    "outer.@.bandwidth_hz": "Hz",
    "outer.@.peak_sensitivity": "",
    "outer.@.roll_off_hz": "Hz",
    "outer.@.delay_samples": "",
    "outer.@.prewarp_hz": "Hz",
    "outer.@.weight_order": "",
    "outer.@.max_gamma": "",
    "dob.@.nominal_inertia": _INERTIA,
    "dob.@.cutoff_hz": "Hz",
    "dob.@.order": "",
    "conditions.delay_samples": "",
    "conditions.substeps": "",
    "conditions.runaway_factor": "",  # a multiple of the velocity limit
    "conditions.initial_offset.#": _POS,
    "disturbance.@.step": _EFFORT,
    "disturbance.@.step_time": "s",
    "disturbance.@.sine_amplitude": _EFFORT,
    "disturbance.@.sine_frequency": "Hz",
    "disturbance.@.sine_phase": "rad",
    "disturbance.@.noise_std": _EFFORT,
    "mismatch.mass": "",  # factors on the nominal robot
    "mismatch.inertia": "",
    "mismatch.com": "",
    "mismatch.torque_constant": "",
    "mismatch.random_spread": "",
    "safety.sto_time": "s",
    "safety.quick_stop_time": "s",
    "safety.@.following_error": _POS,
    "safety.@.following_error_time": "s",
    "safety.@.position_limits": _POS,
    "safety.@.position_limits.*": _POS,
    "safety.@.velocity_limit": _VEL,
    "safety.@.thermal_time_constant": "s",
    "safety.@.i2t_derate": "",  # thermal loads: 1 is the steady state at the continuous current
    "safety.@.i2t_trip": "",
    "safety.@.derate_current": "A",
    "safety.@.quick_stop_deceleration": _ACC,
    "safety.@.brake_torque": _EFFORT,
    "safety.@.brake_delay": "s",
    # ---- stations (scaralab.io.stations_file) --------------------------------------------------------------------
    "stations.*.angle_deg": "°",
    "stations.*.radius": "m",
    "stations.*.height": "m",
    "stations.*.slot1_height": "m",
    "stations.*.slot_pitch": "m",
    "stations.*.slots": "",
    "transfer.lift": "m",
    "transfer.retract_radius": "m",
    "transfer.dwell": "s",
    # ---- an H∞ design file (scaralab.io.design_file) -------------------------------------------------------------
    "format": "",
    "version": "",
    "gamma": "",
    "gamma_bound": "",
    "gamma_optimal": "",
    "spec.bandwidth_hz": "Hz",
    "spec.peak_sensitivity": "",
    "spec.roll_off_hz": "Hz",
    "spec.dt": "s",
    "spec.delay_samples": "",
    "spec.shift": "rad/s",
    "spec.pose.#": _POS,
    # the design's axis is the file's top-level key, not in the path: these name both units
    "spec.error_scale": ("rad", "m"),
    "spec.mass_jj": _INERTIA,
    "spec.acceleration_limit": _ACC,
    "spec.delay": "s",
    "spec.current_lag": "s",
    "spec.pade_order": "",
    "spec.relaxation": "",
    "spec.weight_order": "",
    "margins.gain_margin": "",
    "margins.lower_gain_margin": "",
    "margins.phase_margin": "°",
    "margins.delay_margin": "s",
    "margins.crossover": "rad/s",
    "margins.peak_sensitivity": "",
    "margins.bandwidth": "rad/s",
    "margins.sensitivity_bandwidth": "rad/s",
    # ---- drive sizing's options (scaralab size-drives, scaralab.size_drives, scaralab.drive_checks) ------------------
    "size_drives.bus_voltage": "V",
    "size_drives.margin": "",
    "size_drives.continuous_fraction": "",
    "size_drives.speed_crossover": "rad/s",
    "size_drives.voltage_headroom": "",
    "size_drives.resistive_share": "",
    "size_drives.electrical_time_constant": "s",
    "size_drives.rotor_fraction": "",
    "size_drives.counts": "counts/rev",
    "size_drives.z_counts": "counts/m",
    "size_drives.speed_gain": "A·s/rad",
    "size_drives.current_gain": "V/A",
    "size_drives.current_loop_rate_hz": "Hz",
    "drive_checks.speed_gain": "A·s/rad",
    "drive_checks.current_gain": "V/A",
    "drive_checks.current_loop_rate_hz": "Hz",
    # ---- an excitation's design (scaralab excite, scaralab.design_excitation) ---------------------------------------
    "harmonics": "",
    "margin": "",
    # ---- identification's options (scaralab identify, scaralab.identify) -------------------------------------------
    "skip": "s",
    "period": "s",
    "cutoff_hz": "Hz",
    # ---- a sweep file (scaralab.sweeps.spec) ---------------------------------------------------------------------
    "samples": "",
    "chunk_size": "",
    "metrics.settle_counts": "counts",
    "metrics.settle_hold": "s",
    "metrics.end_window": "s",
}

#: a sweep parameter's keys that carry the swept quantity's unit (σ of a lognormal and the weights are ratios)
_SWEPT = ("low", "high", "mean", "std", "median", "values")
_SWEEP_PATH = re.compile(r'^(?:.*\.)?parameters\."([^"]+)"\.(\w+)$')
_LINEAR_INDEX = "3"


def _split(path: str) -> list[str]:
    """The components of a dotted path, a quoted component (a sweep's ``parameters."robot.links.elbow.mass"``) whole."""
    return [p for p in re.findall(r'"[^"]*"|[^.]+', path) if p]


@lru_cache(maxsize=4096)
def unit_of(path: str) -> str | None:
    """The unit of the value at the dotted ``path`` ("" dimensionless), or None when no entry of
    :data:`FIELD_UNITS` matches it (or its axis is not in the path)."""
    m = _SWEEP_PATH.match(path)
    if m:
        swept, key = m.groups()
        return unit_of(swept) if key in _SWEPT else ("" if key in ("sigma", "weights") else None)
    parts = _split(path)
    best: tuple[int, str | None] = (-1, None)
    for pattern, unit in FIELD_UNITS.items():
        pat = pattern.split(".")
        if len(pat) > len(parts) or len(pat) <= best[0]:
            continue
        tail = parts[len(parts) - len(pat) :]
        linear = None
        for want, got in zip(pat, tail):
            if want == "@":
                if got not in AXES:
                    break
                linear = got == "z"
            elif want == "#":
                if got not in ("0", "1", "2", "3"):
                    break
                linear = got == _LINEAR_INDEX
            elif want != "*" and want != got:
                break
        else:
            if isinstance(unit, tuple):
                chosen = None if linear is None else unit[1 if linear else 0]
            else:
                chosen = unit
            best = (len(pat), chosen)
    if best[0] >= 0 or not parts:
        return best[1]
    # a path shorter than every pattern (a record validated on its own: a Motor's continuous_current): the unit
    # when every pattern it could be the end of agrees on one that no axis chooses
    ends = {unit for pattern, unit in FIELD_UNITS.items() if _ends_with(pattern.split("."), parts)}
    only = ends.pop() if len(ends) == 1 else None
    return only if isinstance(only, str) else None


def _ends_with(pattern: list[str], parts: list[str]) -> bool:
    if len(parts) >= len(pattern):
        return False
    tail = pattern[len(pattern) - len(parts) :]
    return tail[-1] == parts[-1] and all(w == g or w == "*" for w, g in zip(tail[:-1], parts[:-1]))


def pattern_of(path: str) -> str | None:
    """The :data:`FIELD_UNITS` pattern that gives ``path`` its unit (the longest that matches), or None."""
    m = _SWEEP_PATH.match(path)
    if m:
        swept, key = m.groups()
        return pattern_of(swept) if key in _SWEPT else (f"parameters.*.{key}" if key in ("sigma", "weights") else None)
    parts = _split(path)
    best = None
    for pattern in FIELD_UNITS:
        pat = pattern.split(".")
        if len(pat) > len(parts) or (best is not None and len(pat) <= len(best.split("."))):
            continue
        tail = parts[len(parts) - len(pat) :]
        if all(w == g or w == "*" or (w == "@" and g in AXES) or (w == "#" and g in "0123") for w, g in zip(pat, tail)):
            best = pattern
    return best


def _unit_near(path: str, name: str) -> str | None:
    """The unit of ``name`` stated in a message about ``path``: a field of ``path``, of a table above it (a sibling
    field, ``com`` in a message about ``links.shoulder.inertia``), or a path of its own."""
    parts = _split(path)
    for k in range(len(parts), -1, -1):
        unit = unit_of(".".join([*parts[:k], name]))
        if unit is not None:
            return unit
    return None


#: units a message may write by hand that no field has (a value shown in a derived unit is left as it is)
_OTHER_UNITS = frozenset("% µm ms mrad deg kHz mA mN·m GiB samples".split())


@lru_cache(maxsize=1)
def known_units() -> frozenset[str]:
    """Every unit :data:`FIELD_UNITS` names."""
    out = set()
    for unit in FIELD_UNITS.values():
        out.update(unit if isinstance(unit, tuple) else (unit,))
    return frozenset(out - {""})


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?nan|[-+]?inf"
_VALUE = rf"(?:{_NUMBER})(?![\w.])|\[\s*(?:(?:{_NUMBER})\s*(?:,\s*(?:{_NUMBER})\s*)*)?\]"
#: ``name = value`` inside a message: a name (dotted, or a quoted sweep path) and a number or a list of numbers
_NAME = r'(?:[A-Za-z_]\w*|"[^"\s]+")(?:\.(?:[A-Za-z_]\w*|\d+|"[^"\s]+"))*'
_STATED = re.compile(rf"(?<![^\s(\[])({_NAME})? ?= ({_VALUE})")
#: a unit after a value: a token of unit characters, parentheses allowed (V/(A·s))
_UNIT_TOKEN = re.compile(r"\s+((?:\([^\s()]*\)|[^\s,;:()\[\]])+)")


def with_units(path: str, message: str) -> str:
    """``message`` (about the value at ``path``, "" for a whole file) with the unit written after each value it
    states as ``= value`` (``= -1: must be > 0`` → ``= -1 kg: must be > 0``; ``com = 0.3 lies …`` →
    ``com = 0.3 m lies …``) where :data:`FIELD_UNITS` knows it and no unit follows already."""
    units = known_units() | _OTHER_UNITS
    out: list[str] = []
    pos = 0
    last: str | None = None
    for m in _STATED.finditer(message):
        name = m.group(1)
        if name is None and m.start() == 0:
            unit = unit_of(path) if path else None
        elif name is None:
            unit = last  # a bound that names no field (4·coulomb·√(2e)/stribeck_velocity = 12.3), in the unit before
        else:
            unit = _unit_near(path, name)
            if unit is None and "." not in name:
                unit = last  # a bound stated after a value (Kp·Kd = 3600), in that value's unit
        after = _UNIT_TOKEN.match(message, m.end())
        already = after is not None and (after.group(1) in units or after.group(1).rstrip(".") in units)
        out.append(message[pos : m.end()])
        if unit and not already:
            out.append(f" {unit}")
        pos = m.end()
        if unit is not None:
            last = unit
    out.append(message[pos:])
    return "".join(out)
