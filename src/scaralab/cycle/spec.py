"""What a throughput study asks of every move: the handoff tolerance, the dwell, the settle window, the wafer, and
how the search runs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import ParameterError
from ..trajectory.limits import WaferGrip

__all__ = ["ThroughputSpec"]


@dataclass(frozen=True)
class ThroughputSpec:
    """The specification of a throughput study (SI units).

    plane_tolerance, z_tolerance : the wafer centre's handoff tolerance [m] in the plane (distance of the tool
        point from its target) and in z
    dwell : how long it must stay inside [s]; settle_window : how long after the end of the move it may take to
        come inside [s]
    wafer : the wafer and its grip (mass, pad friction, vacuum): the payload of carrying moves and the slip limit
    current_fraction, slip_fraction : the share of the drive's current limit and of the slip limit a move may use
        (1: up to the limit; less leaves a margin for model error and payload, ``scaralab.cycle.robustness``)
    schedule : the transfers ``"A -> B -> C"`` (``scaralab.cycle.schedule``); "" : the layout's default route
    slot : the FOUP slot served
    scale_min, scale_max : the first scan's range of the time scale (1 = the planned move); coarse : scales in it;
        refine : scales per refining round; rel_tol : the bracket's final width relative to the scale found;
        widen, max_widen : scales added (on the scan's spacing) each time the scan holds no bracket, and how often
    """

    plane_tolerance: float = 50e-6
    z_tolerance: float = 20e-6
    dwell: float = 0.010
    settle_window: float = 0.050
    wafer: WaferGrip = field(default_factory=WaferGrip)
    current_fraction: float = 1.0
    slip_fraction: float = 1.0
    schedule: str = ""
    slot: int = 1
    scale_min: float = 0.3
    scale_max: float = 1.0
    coarse: int = 5
    refine: int = 7
    rel_tol: float = 5e-3
    widen: int = 3
    max_widen: int = 4

    def __post_init__(self):
        problems = []

        def need(name, ok, rule):
            v = getattr(self, name)
            if not ok(v):
                problems.append((name, f"= {v!r}: {rule}"))

        pos = lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v > 0  # noqa: E731
        nonneg = lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v >= 0  # noqa: E731
        need("plane_tolerance", pos, "must be a finite length > 0 [m]")
        need("z_tolerance", pos, "must be a finite length > 0 [m]")
        need("dwell", nonneg, "must be a finite time >= 0 [s]")
        need("settle_window", nonneg, "must be a finite time >= 0 [s]")
        need("current_fraction", lambda v: pos(v) and v <= 1, "must be a number in (0, 1]")
        need("slip_fraction", lambda v: pos(v) and v <= 1, "must be a number in (0, 1]")
        need("scale_min", pos, "must be a finite number > 0")
        need("scale_max", lambda v: pos(v) and v > self.scale_min, "must be finite and > scale_min")
        need("coarse", lambda v: isinstance(v, int) and v >= 3, "must be a whole number >= 3")
        need("refine", lambda v: isinstance(v, int) and v >= 1, "must be a whole number >= 1")
        need("rel_tol", lambda v: pos(v) and v < 0.5, "must be a number in (0, 0.5)")
        need("max_widen", lambda v: isinstance(v, int) and v >= 0, "must be a whole number >= 0")
        need("widen", lambda v: isinstance(v, int) and v >= 1, "must be a whole number >= 1")
        need("slot", lambda v: isinstance(v, int) and v >= 1, "must be a whole number >= 1")
        if not isinstance(self.wafer, WaferGrip):
            problems.append(("wafer", f"= {self.wafer!r}: must be a WaferGrip"))
        if problems:
            raise ParameterError(problems)
