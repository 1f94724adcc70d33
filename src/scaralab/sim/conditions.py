"""Simulation conditions: sensors, friction, delay, integration, disturbances and model mismatch."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from ..model.records import Record, Robot

__all__ = ["AxisDisturbance", "Disturbances", "Conditions", "Mismatch", "disturbance_signal", "nominal_robot"]


class AxisDisturbance(Record):
    """Torque (force on Z) disturbance on one axis [N·m or N]: a step, a sine and seeded white noise, summed.

    The noise is drawn once per base tick (zero-order hold) with standard deviation ``noise_std``.
    """

    step: float = 0.0
    step_time: float = Field(default=0.0, ge=0.0)
    sine_amplitude: float = 0.0
    sine_frequency: float = Field(default=0.0, ge=0.0, description="Hz")
    sine_phase: float = 0.0
    noise_std: float = Field(default=0.0, ge=0.0)


class Disturbances(Record):
    shoulder: AxisDisturbance = AxisDisturbance()
    elbow: AxisDisturbance = AxisDisturbance()
    wrist: AxisDisturbance = AxisDisturbance()
    z: AxisDisturbance = AxisDisturbance()

    def as_tuple(self):
        return (self.shoulder, self.elbow, self.wrist, self.z)

    @property
    def is_zero(self) -> bool:
        """No step, sine or noise on any axis (the disturbance signal is identically zero)."""
        return not any(d.step or d.sine_amplitude or d.noise_std for d in self.as_tuple())


class Conditions(Record):
    """How the run is made.

    ideal_sensors : the controller sees the true position (no encoder quantisation)
    ideal_velocity : the controller reads the true joint velocity (an ideal velocity sensor) instead of estimating
        it from encoder differences; with ``ideal_sensors`` this makes the sensing ideal
    friction : joint friction of the plant on/off (the controller never knows it)
    delay_samples : computation delay of the servo output, in servo samples
    substeps : RK4 steps per base tick (one current-loop period)
    settled_start : start with the loops holding the initial pose (gravity on Z carried by the integrators)
    runaway_factor : a joint faster than this multiple of its velocity limit stops the run as diverged
    initial_offset : the plant starts at the reference's first point plus this offset (rad, rad, rad, m)
    """

    ideal_sensors: bool = False
    ideal_velocity: bool = False
    friction: bool = True
    delay_samples: int = Field(default=0, ge=0)
    substeps: int = Field(default=1, ge=1)
    settled_start: bool = True
    runaway_factor: float = Field(default=20.0, gt=1.0)
    disturbance: Disturbances = Disturbances()
    initial_offset: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


class Mismatch(Record):
    """How the controller's *nominal* robot differs from the plant's *true* one.

    Factors multiply every link's mass / centroidal inertia / centroid distance; ``random_spread`` s draws a
    further independent factor U(1 − s, 1 + s) per quantity from the scenario seed. A uniform factor k on mass and
    inertia alike (com 1) scales the links' share of M, C and G by k (rotor inertias and payload stay as they are):
    the links' coupling *ratios* stay exact, so it is mostly a gain error, not a coupling error; use
    ``random_spread`` (per-link, per-quantity factors) to perturb the coupling (``tests/test_fidelity.py``).
    ``payload_known = False`` gives the controller an empty blade while the plant carries the payload.
    ``torque_constant`` scales the nominal motor constants.
    """

    mass: float = Field(default=1.0, gt=0.0)
    inertia: float = Field(default=1.0, gt=0.0)
    com: float = Field(default=1.0, gt=0.0)
    torque_constant: float = Field(default=1.0, gt=0.0)
    random_spread: float = Field(default=0.0, ge=0.0, lt=1.0)
    payload_known: bool = True

    @property
    def is_exact(self) -> bool:
        return (
            self.mass == self.inertia == self.com == self.torque_constant == 1.0
            and self.random_spread == 0.0
            and self.payload_known
        )


def nominal_robot(true: Robot, mismatch: Mismatch, rng: np.random.Generator) -> Robot:
    """The controller's model of ``true`` under ``mismatch`` (random factors drawn from ``rng``)."""
    if mismatch.is_exact:
        return true
    s = mismatch.random_spread

    def f() -> float:
        return float(rng.uniform(1 - s, 1 + s)) if s > 0 else 1.0

    links = {}
    for name, link in zip(("shoulder", "elbow", "wrist"), true.links.as_tuple()):
        com = min(link.com * mismatch.com * f(), link.length)
        links[name] = dict(
            length=link.length,
            com=com,
            inertia=link.inertia * mismatch.inertia * f(),
            mass=link.mass * mismatch.mass * f(),
        )
    data = true.model_dump()
    data["links"] = links
    arm = sum(v["mass"] for v in links.values())
    data["z_axis"] = dict(data["z_axis"], moving_mass=max(true.z_axis.moving_mass * mismatch.mass, arm))
    if not mismatch.payload_known:
        data["payload"] = dict(mass=0.0, offset=0.0, inertia=0.0)
    if true.drives is not None and mismatch.torque_constant != 1.0:
        for name in ("shoulder", "elbow", "wrist", "z"):
            motor = data["drives"][name]["motor"]
            motor["torque_constant"] *= mismatch.torque_constant
            # a smaller nominal constant keeps the nominal peak torque at the effort limit (the record requires it)
            motor["peak_current"] /= min(mismatch.torque_constant, 1.0)
    data["name"] = f"{true.name}-nominal"
    return type(true)(**data)


def disturbance_signal(dist: Disturbances, n_ticks: int, h: float, rng: np.random.Generator) -> np.ndarray:
    """Disturbance at each base tick t_k = k·h, (n_ticks, 4), held over the tick."""
    out = np.zeros((n_ticks, 4))
    if dist.is_zero:
        return out
    t = np.arange(n_ticks) * h
    for j, d in enumerate(dist.as_tuple()):
        if d.step:
            out[:, j] += np.where(t >= d.step_time, d.step, 0.0)
        if d.sine_amplitude:
            out[:, j] += d.sine_amplitude * np.sin(2 * np.pi * d.sine_frequency * t + d.sine_phase)
        if d.noise_std:
            out[:, j] += rng.normal(0.0, d.noise_std, n_ticks)
    return out
