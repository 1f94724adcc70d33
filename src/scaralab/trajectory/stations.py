"""Stations around the robot and wafer-transfer sequences (pick, place, swap) as one labelled trajectory.

A station sits on a line through the shoulder axis: ``angle`` [rad] from +x, ``radius`` [m] of the wafer centre
(the tool point) when the blade is in, ``height`` [m] in robot z at which the blade just touches a wafer resting
there. A FOUP holds ``slots`` wafers, slot k at height ``height + (k − 1)·pitch``.

A pick at a station is four segments::

    approach  joint move to the retract pose in front of the station, blade ``lift/2`` below the wafer (empty)
    extend    radial move out to the station radius (empty)
    lift      Z up by ``lift``: the wafer is taken (carrying)
    retract   radial move back to the retract radius (carrying)

a place is the reverse (approach and extend carrying, blade ``lift/2`` above the rest height; lower; retract
empty), and ``swap A B`` is a pick at A followed by a place at B.
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass

import numpy as np

from ..model.kinematics import Elbow, inverse_kinematics, tool_reach
from ..model.records import Robot
from .base import Concatenation, Hold, Segment, Trajectory
from .cartesian import DEFAULT_FOLD_MARGIN, check_radial_path, folded_radius, radial_move, radial_pose
from .joint import PlanningError, joint_move
from .laws import SpeedSet, TimeLaw
from .limits import LimitReport, WaferGrip, check_limits, stretch_to_limits

__all__ = [
    "StationKind",
    "Station",
    "StationMap",
    "TransferOptions",
    "TransferStep",
    "TransferPlan",
    "parse_sequence",
    "plan_transfer",
    "UnreachableStationError",
]


class UnreachableStationError(PlanningError):
    """A station lies outside the radial reach of the blade or its height outside the Z travel."""


class StationKind(enum.Enum):
    FOUP = "foup"
    LOAD_LOCK = "load_lock"
    ALIGNER = "aligner"
    CHAMBER = "chamber"


@dataclass(frozen=True)
class Station:
    """One station. ``height`` is the slot-1 height for a FOUP; ``slots`` and ``pitch`` only matter for FOUPs."""

    name: str
    kind: StationKind
    angle: float
    radius: float
    height: float
    slots: int = 1
    pitch: float = 0.0

    def __post_init__(self):
        if not self.name or not re.fullmatch(r"[A-Za-z0-9_\-]+", self.name):
            raise ValueError(f"station name {self.name!r}: use letters, digits, '_' and '-' only")
        if not isinstance(self.kind, StationKind):
            raise ValueError(f"station {self.name}: kind = {self.kind!r} must be a StationKind")
        for attr in ("angle", "radius", "height", "pitch"):
            v = getattr(self, attr)
            if not math.isfinite(v):
                raise ValueError(f"station {self.name}: {attr} = {v!r} must be finite")
        if self.radius <= 0:
            raise ValueError(f"station {self.name}: radius = {self.radius!r} m must be > 0")
        if self.slots < 1:
            raise ValueError(f"station {self.name}: slots = {self.slots!r} must be >= 1")
        if self.slots > 1 and self.pitch <= 0:
            raise ValueError(f"station {self.name}: slot pitch = {self.pitch!r} m must be > 0 with {self.slots} slots")

    def slot_height(self, slot: int = 1) -> float:
        """Height of slot ``slot`` (1-based): height + (slot − 1)·pitch."""
        if not (1 <= slot <= self.slots):
            raise PlanningError(f"station {self.name} has slots 1..{self.slots}; slot {slot} does not exist")
        return self.height + (slot - 1) * self.pitch


@dataclass(frozen=True)
class TransferOptions:
    """How transfers are carried out.

    lift : Z travel that takes a wafer off / puts it down [m] (blade lift/2 below and above the rest height)
    retract_radius : tool radius of the retracted (travelling) pose [m]; None: the folded pose
    law : time law of every segment; unloaded / loaded : speed sets (None: the robot's limits, and for loaded a
        third of the accelerations); dwell : pause at the station after lift/lower [s]
    """

    lift: float = 0.008
    retract_radius: float | None = None
    law: TimeLaw = TimeLaw.SCURVE
    unloaded: SpeedSet | None = None
    loaded: SpeedSet | None = None
    dwell: float = 0.0
    elbow: Elbow = Elbow.POSITIVE
    fold_margin: float = DEFAULT_FOLD_MARGIN


@dataclass(frozen=True)
class StationMap:
    """The stations around one robot, by name."""

    stations: tuple[Station, ...]

    def __post_init__(self):
        names = [s.name for s in self.stations]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"station names must be unique: {', '.join(dup)} repeated")

    def __getitem__(self, name: str) -> Station:
        for s in self.stations:
            if s.name == name:
                return s
        raise PlanningError(f"no station named {name!r}; known: {', '.join(self.names)}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.stations)

    def check_reachable(self, robot: Robot, options: TransferOptions = TransferOptions()) -> None:
        """Raise :class:`UnreachableStationError` naming the first station the robot cannot serve."""
        for s in self.stations:
            _check_station(robot, s, options)


@dataclass(frozen=True)
class TransferStep:
    """One step of a sequence: ``action`` in {"pick", "place"} at ``station`` (slot for FOUPs)."""

    action: str
    station: str
    slot: int = 1

    @property
    def label(self) -> str:
        return f"{self.action} {self.station}" + (f":{self.slot}" if self.slot != 1 else "")


def parse_sequence(text: str) -> tuple[TransferStep, ...]:
    """Parse ``"pick foup1:5, place chamber_a, swap chamber_a loadlock"`` into steps (swap → pick then place)."""
    steps: list[TransferStep] = []
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            continue
        words = item.split()
        verb = words[0].lower()
        args = words[1:]
        if verb in ("pick", "place") and len(args) == 1:
            steps.append(_step(verb, args[0], item))
        elif verb == "swap" and len(args) == 2:
            steps.append(_step("pick", args[0], item))
            steps.append(_step("place", args[1], item))
        else:
            raise PlanningError(
                f"sequence item {item!r}: expected 'pick STATION[:SLOT]', 'place STATION[:SLOT]' "
                "or 'swap FROM[:SLOT] TO[:SLOT]'"
            )
    if not steps:
        raise PlanningError("the sequence is empty")
    return tuple(steps)


def _step(verb, target, item):
    name, _, slot = target.partition(":")
    if slot:
        if not slot.isdigit() or int(slot) < 1:
            raise PlanningError(f"sequence item {item!r}: slot {slot!r} must be a whole number >= 1")
        return TransferStep(verb, name, int(slot))
    return TransferStep(verb, name)


def _retract_radius(robot, options):
    if options.retract_radius is not None:
        return options.retract_radius
    return folded_radius(robot, margin=options.fold_margin, elbow=options.elbow)


def _check_station(robot: Robot, s: Station, options: TransferOptions) -> None:
    reach = tool_reach(robot)
    r_in = _retract_radius(robot, options)
    r3 = robot.links.wrist.length
    r1, r2 = robot.links.shoulder.length, robot.links.elbow.length
    r_max = r3 + r1 + r2
    if s.radius > r_max or s.radius < r3 + abs(r1 - r2):
        raise UnreachableStationError(
            f"station {s.name} ({s.kind.value}) at radius {s.radius:.6g} m is unreachable: the blade, held along "
            f"the line, reaches tool radii {r3 + abs(r1 - r2):.6g}..{r_max:.6g} m (reach {reach.r_max:.6g} m)"
        )
    try:
        check_radial_path(robot, s.angle, r_in, s.radius)
    except PlanningError as exc:
        raise UnreachableStationError(
            f"station {s.name} ({s.kind.value}) at radius {s.radius:.6g} m (reach {reach.r_max:.6g} m): {exc}"
        ) from None
    path = _radial_path_angles(robot, s, r_in, options.elbow)
    for axis, fits in _turn_shifts(robot, path).items():
        if not fits:
            raise _no_branch_error(robot, s, path, axis, "")
    zlo, zhi = robot.limits.z.position
    heights = (s.slot_height(1) - options.lift / 2, s.slot_height(s.slots) + options.lift / 2)
    if heights[0] < zlo or heights[1] > zhi:
        raise UnreachableStationError(
            f"station {s.name} ({s.kind.value}) needs z {heights[0]:.6g}..{heights[1]:.6g} m, outside the Z "
            f"axis's limits [{zlo:g}, {zhi:g}] m"
        )


@dataclass(frozen=True)
class TransferPlan:
    """A planned sequence: one trajectory with labelled segments, its cycle time and the limit report."""

    trajectory: Trajectory
    steps: tuple[TransferStep, ...]
    report: LimitReport
    wafer: WaferGrip | None

    @property
    def cycle_time(self) -> float:
        return self.trajectory.duration

    @property
    def segments(self) -> tuple[Segment, ...]:
        return self.trajectory.segments


def _speeds(robot, options):
    un = options.unloaded or SpeedSet.from_robot(robot)
    lo = options.loaded or SpeedSet.from_robot(
        robot, velocity_scale=0.6, acceleration_scale=0.33, linear_velocity=0.6, linear_acceleration=1.5, name="loaded"
    )
    return un, lo


_PATH_SAMPLES = 65  # radii at which a station's radial path is checked against the position limits


def _radial_path_angles(robot: Robot, s: Station, r_in: float, elbow: Elbow) -> np.ndarray:
    """(θS, θE, θW) along the radial path from the retracted pose in front of ``s`` out to the station, continuous
    from the front pose as :class:`~scaralab.trajectory.cartesian.RadialMove` unwraps it (the front pose's θS and
    θW wrapped into (−π, π]; z plays no part)."""
    q_front = radial_pose(robot, s.angle, r_in, 0.0, elbow=elbow)
    r = np.linspace(r_in, s.radius, _PATH_SAMPLES)
    pose = np.stack([r * math.cos(s.angle), r * math.sin(s.angle), np.full_like(r, s.angle)], -1)
    return inverse_kinematics(robot, pose, elbow=elbow, near=q_front[:3])


def _turn_shifts(robot: Robot, path: np.ndarray) -> dict[int, list[float]]:
    """Per axis (θS: 0, θW: 2), the whole-turn shifts 2πk that put the whole ``path`` inside its position limits."""
    lims = robot.limits.as_tuple()
    out: dict[int, list[float]] = {}
    for i in (0, 2):
        lo, hi = lims[i].position
        a, b = float(path[:, i].min()), float(path[:, i].max())
        out[i] = [2 * math.pi * k for k in range(-3, 4) if lo <= a + 2 * math.pi * k and b + 2 * math.pi * k <= hi]
    return out


def _no_branch_error(robot: Robot, s: Station, path: np.ndarray, axis: int, what: str) -> UnreachableStationError:
    lo, hi = robot.limits.as_tuple()[axis].position
    a, b = float(path[:, axis].min()), float(path[:, axis].max())
    name = ("shoulder", "elbow", "wrist")[axis]
    return UnreachableStationError(
        f"{what}station {s.name} ({s.kind.value}) at {math.degrees(s.angle):.6g}°: its radial path needs the {name} "
        f"over {a:.5g}..{b:.5g} rad (a span of {b - a:.4g} rad), and no whole-turn shift of it fits inside the "
        f"{name}'s position limits [{lo:g}, {hi:g}] rad"
    )


def _front_pose_within_limits(
    robot: Robot, s: Station, r_in: float, z: float, ref, *, elbow: Elbow, what: str
) -> np.ndarray:
    """The retracted pose in front of ``s`` at height ``z``, with θS and θW shifted by whole turns so that the whole
    radial path out to the station (and back) lies inside their position limits; among those shifts the one nearest
    to ``ref`` (the previous pose: the shortest approach move), or, with no ``ref``, nearest to the front pose
    wrapped into (−π, π]. :class:`UnreachableStationError` naming the station where no shift fits."""
    path = _radial_path_angles(robot, s, r_in, elbow)
    q = radial_pose(robot, s.angle, r_in, z, elbow=elbow)
    shifts = _turn_shifts(robot, path)
    for i in (0, 2):
        if not shifts[i]:
            raise _no_branch_error(robot, s, path, i, what)
        target = q[i] if ref is None else ref[i]
        q[i] = q[i] + min(shifts[i], key=lambda d: abs(q[i] + d - target))
    return q


def _z_move(robot, q, z_to, speed, law, *, label, carrying):
    q1 = np.array(q, dtype=float)
    q1[3] = z_to
    return joint_move(robot, q, q1, law=law, speed=speed, label=label, carrying=carrying, kind="lift")


def plan_transfer(
    robot: Robot,
    stations: StationMap,
    sequence,
    *,
    wafer: WaferGrip | None = WaferGrip(),
    options: TransferOptions = TransferOptions(),
    start=None,
    stretch: bool = False,
    dt: float = 1e-3,
) -> TransferPlan:
    """Plan ``sequence`` (text or steps) as one trajectory; check it against every limit; optionally stretch.

    ``start`` is the initial joint vector (default: folded, facing the first station, at its approach height).
    The blade starts empty; picking with a wafer on board or placing with none is an error.
    """
    steps = parse_sequence(sequence) if isinstance(sequence, str) else tuple(sequence)
    un, lo = _speeds(robot, options)
    law = options.law
    r_in = _retract_radius(robot, options)
    half = options.lift / 2
    pieces: list[Trajectory] = []
    carrying = False
    q = None if start is None else np.array(start, dtype=float)
    for step in steps:
        st = stations[step.station]
        _check_station(robot, st, options)
        h = st.slot_height(step.slot)
        lab = step.label
        if step.action == "pick":
            if carrying:
                raise PlanningError(f"{lab}: the blade already carries a wafer")
            z_in, z_out = h - half, h + half
        elif step.action == "place":
            if not carrying:
                raise PlanningError(f"{lab}: the blade carries no wafer to place")
            z_in, z_out = h + half, h - half
        else:
            raise PlanningError(f"{lab}: unknown action {step.action!r}")
        speed_in = lo if carrying else un
        q_front = _front_pose_within_limits(robot, st, r_in, z_in, q, elbow=options.elbow, what=f"{lab}: ")
        if q is None:
            q = q_front.copy()
        pieces.append(
            joint_move(robot, q, q_front, law=law, speed=speed_in, label=f"{lab} / approach", carrying=carrying)
        )
        ext = radial_move(
            robot,
            st.angle,
            r_in,
            st.radius,
            z=z_in,
            law=law,
            speed=speed_in,
            elbow=options.elbow,
            near=q_front,
            label=f"{lab} / extend",
            carrying=carrying,
        )
        pieces.append(ext)
        q_at = ext.end
        carrying_after = step.action == "pick"
        pieces.append(
            _z_move(
                robot, q_at, z_out, lo, law, label=f"{lab} / {'lift' if carrying_after else 'lower'}", carrying=True
            )
        )
        if options.dwell > 0:
            qz = q_at.copy()
            qz[3] = z_out
            pieces.append(Hold(qz, options.dwell, label=f"{lab} / dwell", carrying=carrying_after))
        carrying = carrying_after
        q_at = q_at.copy()
        q_at[3] = z_out
        back = radial_move(
            robot,
            st.angle,
            st.radius,
            r_in,
            z=z_out,
            law=law,
            speed=lo if carrying else un,
            elbow=options.elbow,
            near=q_at,
            label=f"{lab} / retract",
            carrying=carrying,
        )
        pieces.append(back)
        q = back.end
    kept = [p for p in pieces if p.duration > 0] or pieces[:1]
    traj = Concatenation(kept)
    if stretch:
        traj, report = stretch_to_limits(robot, traj, wafer=wafer, dt=dt)
    else:
        report = check_limits(robot, traj, wafer=wafer, dt=dt)
    return TransferPlan(traj, steps, report, wafer)
