"""The transfer schedule of a layout: the stations a wafer visits, in order, checked against the layout.

A schedule is written as transfers ``"A -> B"`` (a chain ``"A -> B -> C"`` is ``A -> B, B -> C``), separated by
commas. The wafer's route starts at the first transfer's source and follows, from each station, its one successor;
it ends at a station without one, or when it comes back to the start (the wafer returns to its FOUP: the tool's
cycle). Refused, each with a :class:`~scaralab.errors.ScheduleError` naming the stations:

* a station the layout does not have, a transfer from a station to itself;
* a station with two successors (the route would branch);
* a route that runs in a cycle that does not pass through the start (it would never end);
* a transfer the route never reaches from the start (no path joins it to the rest).

A single blade carries one wafer at a time, so each transfer ``A -> B`` is a pick at A and a place at B (the
single-blade swap); the robot then serves the next transfer from B.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ScheduleError
from ..trajectory.stations import StationKind, StationMap

__all__ = ["Schedule", "parse_transfers", "schedule_of", "default_schedule"]


@dataclass(frozen=True)
class Schedule:
    """A checked route: ``route[0]`` → ``route[1]`` → … (the last may be the first again: a closed cycle); FOUPs
    are served at slot ``slot``."""

    route: tuple[str, ...]
    slot: int = 1

    @property
    def transfers(self) -> tuple[tuple[str, str], ...]:
        return tuple(zip(self.route[:-1], self.route[1:]))

    @property
    def closed(self) -> bool:
        return len(self.route) > 2 and self.route[0] == self.route[-1]

    def text(self) -> str:
        return " -> ".join(self.route)

    def sequence(self, stations: StationMap) -> str:
        """The transfer as ``plan_transfer`` reads it: ``"pick foup1:5, place aligner, pick aligner, …"``."""

        def at(name: str) -> str:
            return f"{name}:{self.slot}" if stations[name].kind is StationKind.FOUP and self.slot != 1 else name

        return ", ".join(f"pick {at(a)}, place {at(b)}" for a, b in self.transfers)


def parse_transfers(text: str) -> tuple[tuple[str, str], ...]:
    """``"a -> b -> c, c -> d"`` → ``(("a", "b"), ("b", "c"), ("c", "d"))``."""
    edges: list[tuple[str, str]] = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        names = [n.strip() for n in item.split("->")]
        if len(names) < 2 or any(not n for n in names):
            raise ScheduleError(f"schedule item {item!r}: expected 'FROM -> TO' (or a chain 'A -> B -> C')")
        edges.extend(zip(names[:-1], names[1:]))
    if not edges:
        raise ScheduleError("the schedule is empty: give transfers 'FROM -> TO'")
    return tuple(edges)


def schedule_of(transfers, stations: StationMap, *, slot: int = 1) -> Schedule:
    """The route of ``transfers`` (text or ``(from, to)`` pairs) through ``stations``, checked (module docstring)."""
    edges = parse_transfers(transfers) if isinstance(transfers, str) else tuple(tuple(e) for e in transfers)
    if not edges:
        raise ScheduleError("the schedule is empty: give transfers 'FROM -> TO'")
    known = set(stations.names)
    nxt: dict[str, str] = {}
    for a, b in edges:
        for name in (a, b):
            if name not in known:
                raise ScheduleError(
                    f"schedule transfer {a} -> {b}: station {name!r} is not in the layout (known: "
                    f"{', '.join(stations.names)})"
                )
        if a == b:
            raise ScheduleError(f"schedule transfer {a} -> {b}: a station to itself is no transfer")
        if a in nxt and nxt[a] != b:
            raise ScheduleError(
                f"station {a} has two successors in the schedule ({nxt[a]} and {b}): a wafer's route cannot branch"
            )
        nxt[a] = b
    start = edges[0][0]
    route = [start]
    while route[-1] in nxt:
        b = nxt[route[-1]]
        if b == start:
            route.append(b)
            break
        if b in route:
            loop = route[route.index(b) :] + [b]
            raise ScheduleError(
                f"the schedule's route runs in a cycle that never returns to its start {start}: "
                f"{' -> '.join(loop)} (a wafer would circulate forever)"
            )
        route.append(b)
    used = set(zip(route[:-1], route[1:]))
    missed = [e for e in dict.fromkeys(edges) if e not in used]
    if missed:
        a, b = missed[0]
        raise ScheduleError(
            f"no path from {start} to the transfer {a} -> {b}: the route {' -> '.join(route)} never reaches station {a}"
        )
    if slot < 1:
        raise ScheduleError(f"slot = {slot!r}: must be a whole number >= 1")
    for name in route:
        st = stations[name]
        if st.kind is StationKind.FOUP and slot > st.slots:
            raise ScheduleError(f"slot = {slot}: station {name} has slots 1..{st.slots}")
    return Schedule(tuple(route), slot)


def default_schedule(stations: StationMap) -> str:
    """FOUP → aligner → load lock → chamber → back to the FOUP (the issue's route), each the layout's first of its
    kind (those it has): the wafer aligned, handed into the vacuum side through the load lock and processed in the
    chamber; a ScheduleError if it has no FOUP or nothing else."""
    first = {}
    for s in stations.stations:
        first.setdefault(s.kind, s.name)
    if StationKind.FOUP not in first:
        raise ScheduleError("the layout has no FOUP: give the schedule's transfers ('FROM -> TO')")
    order = [
        first[k]
        for k in (StationKind.FOUP, StationKind.ALIGNER, StationKind.LOAD_LOCK, StationKind.CHAMBER)
        if k in first
    ]
    if len(order) < 2:
        raise ScheduleError("the layout has a FOUP only: give the schedule's transfers ('FROM -> TO')")
    return " -> ".join(order + [order[0]])
