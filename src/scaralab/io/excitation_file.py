"""Excitation trajectories in scenario files: ``[trajectory] kind = "fourier"`` ↔ :class:`FourierTrajectory`.

The table, SI units (docs/identification.md, "Excitation")::

    [trajectory]
    kind = "fourier"
    base_hz = 0.1                  # fundamental frequency f [Hz]; one period lasts 1/f
    periods = 1                    # whole periods played
    q0 = [0.0, 0.0, 0.0, 0.175]    # mean position per axis [rad, rad, rad, m] (the centre, not the start)
    a = [[...], [...], [...], [...]]   # per axis N velocity amplitudes [rad/s; m/s for z] of the cosine of q̇
    b = [[...], [...], [...], [...]]   # per axis N velocity amplitudes of the sine of q̇; N = harmonics

q̇_j(t) = Σ_k a_jk·cos(2πkft) + b_jk·sin(2πkft); every axis must satisfy Σ_k a_jk = 0 and Σ_k k·b_jk = 0 (rest at
the start and end). :func:`save_excitation` writes a design as a complete scenario file that ``scaralab simulate``
runs.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .._files import atomic_write_text
from ..control.laws import LAWS
from ..errors import ParameterError
from ..field_units import unit_of
from ..model.presets import paper_robot
from ..model.records import JOINT_NAMES, Robot
from ..trajectory.fourier import FourierTrajectory
from ..trajectory.joint import MAX_MOVE_TIME

__all__ = ["fourier_of", "fourier_table", "save_excitation", "FOURIER_KEYS"]

#: the keys of a ``kind = "fourier"`` trajectory table
FOURIER_KEYS = ("kind", "base_hz", "periods", "q0", "a", "b")


def _number(v: Any, path: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError([(path, f"= {v!r}: must be a finite number")])
    return float(v)


def _coefficients(spec: dict, key: str) -> list[list[float]]:
    v = spec.get(key)
    path = f"trajectory.{key}"
    if not isinstance(v, list) or len(v) != 4 or not all(isinstance(row, list) and row for row in v):
        raise ParameterError(
            [(path, f"= {v!r}: must be 4 lists (θS, θE, θW, z) of N >= 1 velocity amplitudes [rad/s, m/s]")]
        )
    return [[_number(e, f"{path}.{j}.{k}") for k, e in enumerate(row)] for j, row in enumerate(v)]


def fourier_of(spec: dict[str, Any], robot: Robot) -> FourierTrajectory:
    """The :class:`FourierTrajectory` a ``[trajectory] kind = "fourier"`` table describes (module docstring).

    Errors are :class:`~scaralab.errors.ParameterError` naming the key path (``trajectory.a.1``), the value and the
    rule; a series that leaves ``robot``'s position limits is refused, naming the axis, its range and the limits."""
    if not isinstance(spec, dict):
        raise ParameterError([("trajectory", f"= {spec!r}: must be a table of keys ([trajectory])")])
    unknown = sorted(set(spec) - set(FOURIER_KEYS))
    if unknown:
        raise ParameterError(
            [(f"trajectory.{unknown[0]}", f"is not a known key (known: {', '.join(sorted(FOURIER_KEYS))})")]
        )
    missing = [k for k in FOURIER_KEYS[1:] if k not in spec and k != "periods"]
    if missing:
        raise ParameterError([(f"trajectory.{missing[0]}", 'is required but missing (kind = "fourier")')])
    base_hz = _number(spec["base_hz"], "trajectory.base_hz")
    if base_hz <= 0:
        raise ParameterError([("trajectory.base_hz", f"= {base_hz!r}: must be a frequency > 0 Hz")])
    periods = spec.get("periods", 1)
    if isinstance(periods, bool) or not isinstance(periods, int) or periods < 1:
        raise ParameterError([("trajectory.periods", f"= {periods!r}: must be an integer >= 1")])
    if periods / base_hz > MAX_MOVE_TIME:  # as a move: beyond a day the dense sampling alone would not fit memory
        raise ParameterError(
            [("trajectory.base_hz", f"= {base_hz!r} with periods = {periods}: the excitation would last "
              f"{periods / base_hz:.6g} s, must be <= {MAX_MOVE_TIME:g} s (a day)")]
        )  # fmt: skip
    q0 = spec["q0"]
    if not isinstance(q0, list) or len(q0) != 4:
        raise ParameterError([("trajectory.q0", f"= {q0!r}: must be a list of 4 numbers (θS, θE, θW, z) [rad, m]")])
    q0 = [_number(e, f"trajectory.q0.{i}") for i, e in enumerate(q0)]
    a, b = _coefficients(spec, "a"), _coefficients(spec, "b")
    for key, rows in (("a", a), ("b", b)):
        if len({len(r) for r in rows}) != 1:
            lengths = ", ".join(str(len(r)) for r in rows)
            raise ParameterError(
                [(f"trajectory.{key}", f"has {lengths} harmonics per axis: give each axis the same N")]
            )
    if len(a[0]) != len(b[0]):
        raise ParameterError(
            [("trajectory.b", f"has {len(b[0])} harmonics per axis but a has {len(a[0])}: give the same number")]
        )
    try:
        traj = FourierTrajectory(q0, a, b, base_hz=base_hz, periods=periods)
    except ParameterError as exc:
        raise ParameterError([(f"trajectory.{p}" if p else "trajectory", m) for p, m in exc.problems]) from None
    with np.errstate(all="ignore"):  # an absurd base_hz overflows the jerk: refused below, not warned about
        ext = traj.with_periods(1).extrema()
    for j, (name, lim) in enumerate(zip(JOINT_NAMES, robot.limits.as_tuple())):
        lo, hi = lim.position
        unit = unit_of(f"limits.{name}.position")
        if ext.q_min[j] < lo - 1e-12 or ext.q_max[j] > hi + 1e-12:
            raise ParameterError(
                [
                    (
                        "trajectory",
                        f"{name} moves over [{ext.q_min[j]:.6g}, {ext.q_max[j]:.6g}] {unit}, outside its position "
                        f"limits [{lo:g}, {hi:g}] {unit}",
                    )
                ]
            )
        # the speed and the acceleration against the joint's limits (not finite: base_hz beyond any use)
        for what, peak, limit in (("velocity", ext.qd_max[j], lim.velocity), ("acceleration", ext.qdd_max[j],
                                                                            lim.acceleration)):  # fmt: skip
            if not peak <= limit * (1 + 1e-9):
                u = unit_of(f"limits.{name}.{what}")
                raise ParameterError(
                    [("trajectory", f"{name}'s {what} reaches {peak:.6g} {u}, beyond its limit {limit:g} {u} "
                      f"(limits.{name}.{what}): lower the amplitudes a, b or base_hz")]
                )  # fmt: skip
    return traj


def fourier_table(traj: FourierTrajectory) -> dict[str, Any]:
    """The ``[trajectory]`` table of ``traj`` (floats written exactly: the file reads back to the bit)."""
    return {
        "kind": "fourier",
        "base_hz": float(traj.base_hz),
        "periods": int(traj.periods),
        "q0": [float(v) for v in traj.q0],
        "a": [[float(v) for v in row] for row in traj.a],
        "b": [[float(v) for v in row] for row in traj.b],
    }


def save_excitation(
    design,
    path: str | os.PathLike,
    *,
    robot_file: str | os.PathLike | None = None,
    controller: str = "decoupled_feedforward",
    name: str | None = None,
) -> Path:
    """Write ``design`` (an :class:`~scaralab.trajectory.excitation.ExcitationDesign`) as a scenario file (.toml)
    that ``scaralab simulate`` runs: ``[robot] file`` = ``robot_file`` relative to the scenario's folder (None: the
    built-in ``preset = "paper"``, only for the paper robot), the trajectory, ``[servo] law = controller`` (default
    the decoupled cascade) and duration = periods/base_hz. Written atomically; returns the path."""
    path = Path(path)
    if path.suffix.lower() != ".toml":
        raise ValueError(f"{path}: an excitation scenario file is .toml")
    if not isinstance(controller, str) or controller not in LAWS:
        raise ValueError(f"controller = {controller!r}: must be one of {', '.join(LAWS)}")
    robot = design.robot
    if robot_file is None:
        if robot != paper_robot():
            raise ValueError(
                f"robot_file = None stands for the built-in paper robot, but the design is for {robot.name!r}: "
                "give the robot file the design was made for"
            )
        robot_table = {"preset": "paper"}
    else:
        from .robot_file import load_robot

        robot_file = Path(robot_file)
        if load_robot(robot_file) != robot:
            raise ValueError(f"robot_file = {str(robot_file)!r}: describes another robot than the design's")
        rel = os.path.relpath(robot_file.resolve(), path.resolve().parent)
        robot_table = {"file": Path(rel).as_posix()}
    traj = design.trajectory
    data = {
        "name": name or f"excitation {robot.name}",
        "duration": float(traj.duration),
        "seed": 0,
        "robot": robot_table,
        "trajectory": fourier_table(traj),
        "servo": {"law": controller},
    }
    ratios = "; ".join(f"{qn} " + " ".join(f"{v:.3f}" for v in vals) for qn, vals in design.utilisation.items())
    header = (
        "# Excitation trajectory for identification, written by scaralab (docs/identification.md).\n"
        f"# {traj.harmonics} harmonics of {traj.base_hz:.6g} Hz, {traj.periods} period(s), margin {design.margin:g}, "
        f"seed {design.seed}\n"
        f"# condition number of the regressor: relative {design.condition:.6g} (start {design.initial_condition:.6g}), "
        f"raw {design.condition_raw:.6g}\n"
        f"# peak/limit per axis ({', '.join(JOINT_NAMES)}): {ratios}\n"
    )
    text = header + tomli_w.dumps(data)
    return atomic_write_text(path, text)
