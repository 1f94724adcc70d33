"""The shortest closed-loop move: one move of a transfer, sped up or slowed down by one time scale, each candidate
simulated under the scenario's controller, the fastest one that meets every requirement kept.

A candidate is the planned move played ``k`` times slower (``time_scaled``: q(t/k), q̇/k, q̈/k², q⃛/k³), so one
number spans the law's speed: scaling its velocity, acceleration and jerk limits by 1/k, 1/k² and 1/k³ gives the
same profile, ``k`` times longer. A candidate is **feasible** when, simulated in closed loop (the scenario's
controller, conditions, model mismatch and seed; the wafer in the true plant on carrying moves; the rule and the
runner that judges it live in :mod:`scaralab.analysis.handoff`, below the reproduction, which judges with it too):

* no current command reaches its drive's limit (no ``current_limit`` event), nor, with ``spec.current_fraction``
  below 1, that share of it;
* on carrying moves the wafer centre's horizontal acceleration (second differences of the true plant's tool point
  at the servo samples) stays within the slip limit μ (g + z̈ + Δp·A/m) (times ``spec.slip_fraction``), z̈ the
  difference of the true Z velocity;
* the wafer centre (the tool point of the true joint angles) comes within the handoff tolerance of the move's end
  point, in the plane and in z, no later than the end of the move plus the settle window, and stays inside for the
  dwell.

The search (:func:`find_move`): a coarse scan of ``spec.coarse`` scales, log-spaced over [``scale_min``,
``scale_max``] (default 0.3 … 1: faster than the plan, whose speed sets are open-loop limits), all run in one batch
(``simulate_many``: the compiled loop on every core); the fastest feasible scale and its faster neighbour bracket
the optimum. Where the scan holds no such pair it goes on, ``spec.widen`` scales at a time on the same spacing,
slower (none passed) or faster (the fastest passed), up to ``max_widen`` times; each further round runs
``spec.refine`` scales spaced evenly inside the bracket
and keeps the fastest feasible one and the slowest infeasible one faster than it, until the bracket is narrower than
``spec.rel_tol`` of its upper end. Scanned from the fast side, the first feasible bracket is the optimum as long as
the feasible set is an interval [k*, ∞) on the scan's resolution; where it is not (a slower move that rings longer,
a current peak that a resonance raises), the bracket still holds the fastest feasible scale of the coarse grid and
every refinement keeps the fastest feasible candidate it meets, so an infeasible island inside the bracket cannot
move the answer to a slower scale. A feasible island faster than the fastest feasible coarse point and narrower
than the coarse spacing can be missed; ``tests/test_throughput.py`` checks the answer against a dense scan and
``docs/throughput.md`` shows the scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..analysis.handoff import Candidate, Move, MoveRunner, loaded_robot, moves_of
from ..errors import InfeasibleToleranceError, ThroughputError
from ..sim.batch import simulate_many

__all__ = [
    "Move",
    "Candidate",
    "MoveResult",
    "MoveRunner",
    "moves_of",
    "search_steps",
    "find_moves",
    "find_move",
    "loaded_robot",
]


@dataclass(frozen=True)
class MoveResult:
    """The fastest feasible candidate of one move and how it was found: the bracket (fastest infeasible scale, the
    found scale), the reason the faster side fails, every candidate run (in the order run) and the rounds."""

    move: Move
    found: Candidate
    bracket: tuple[float, float]
    limit: str
    candidates: tuple[Candidate, ...]
    rounds: int

    @property
    def label(self) -> str:
        return self.move.label

    @property
    def duration(self) -> float:
        return self.found.duration

    @property
    def time(self) -> float:
        """The move's time in the cycle: until in position (the next move starts then) [s]."""
        return self.found.in_position

    @property
    def settle(self) -> float:
        return self.found.in_position - self.found.duration


def search_steps(runner: MoveRunner):
    """The search of ``runner``'s move as a generator: it yields the scales it wants run next and is sent back
    their candidates (so that a driver can run the rounds of many moves in one batch); it returns the
    :class:`MoveResult` (module docstring). Raises :class:`InfeasibleToleranceError` when no scale up to the widened
    slow end meets the tolerance, :class:`ThroughputError` when another rule fails there."""
    spec = runner.spec
    grid = np.geomspace(spec.scale_min, spec.scale_max, spec.coarse)
    ratio = grid[1] / grid[0]  # the scan's spacing, kept when it widens
    lo, hi = float(grid[0]), float(grid[-1])
    tried: list[Candidate] = list((yield list(grid)))
    rounds = 1
    for _ in range(spec.max_widen):
        if any(c.feasible for c in tried) and not _sorted(tried)[0].feasible:
            break
        steps = ratio ** np.arange(1, spec.widen + 1)
        if not any(c.feasible for c in tried):  # even the slowest fails: slower still, on the same spacing
            ext = list(hi * steps)
            hi = ext[-1]
        else:  # the fastest passes: faster still
            ext = list(lo / steps[::-1])
            lo = ext[0]
        tried += yield ext
        rounds += 1
    ordered = _sorted(tried)
    ok = [c for c in ordered if c.feasible]
    if not ok:
        raise _infeasible(runner, ordered)
    best = ok[0]
    faster = [c for c in ordered if c.scale < best.scale]
    if not faster:  # feasible down to the fastest scale tried: the bracket is open on the fast side
        return MoveResult(
            runner.move, best, (math.nan, best.scale), "none within the scales tried", tuple(tried), rounds
        )
    bad = faster[-1]
    while (best.scale - bad.scale) > spec.rel_tol * best.scale:
        new = yield list(np.linspace(bad.scale, best.scale, spec.refine + 2)[1:-1])
        tried += new
        rounds += 1
        pool = _sorted([bad, best] + list(new))
        best = [c for c in pool if c.feasible][0]
        bad = [c for c in pool if c.scale < best.scale][-1]
    return MoveResult(runner.move, best, (bad.scale, best.scale), bad.reason, tuple(tried), rounds)


def find_moves(runners, *, workers: int | None = None) -> tuple[list[MoveResult], int]:
    """Every runner's search, its rounds run together: each round's candidates of all moves in one batch
    (``simulate_many``). Returns the results in the runners' order and the number of runs."""
    gens = [search_steps(r) for r in runners]
    results: list[MoveResult | None] = [None] * len(gens)
    pending = {i: g.send(None) for i, g in enumerate(gens)}
    runs = 0
    while pending:
        jobs = [(i, k) for i, scales in pending.items() for k in scales]
        outs = simulate_many([runners[i].scenario_for(k) for i, k in jobs], workers=workers)
        runs += len(jobs)
        got: dict[int, list[Candidate]] = {i: [] for i in pending}
        for (i, k), res in zip(jobs, outs):
            got[i].append(runners[i].judge(k, res))
        nxt = {}
        for i, cands in got.items():
            try:
                nxt[i] = gens[i].send(cands)
            except StopIteration as stop:
                results[i] = stop.value
        pending = nxt
    return results, runs  # type: ignore[return-value]


def find_move(runner: MoveRunner) -> MoveResult:
    """The fastest feasible scale of one move (:func:`search_steps`, its rounds run one batch each)."""
    return find_moves([runner], workers=runner.workers)[0][0]


def _sorted(cands) -> list[Candidate]:
    return sorted(cands, key=lambda c: c.scale)


def _infeasible(runner: MoveRunner, ordered: list[Candidate]) -> Exception:
    spec, move = runner.spec, runner.move
    slow = ordered[-1]
    tol = [c for c in ordered if c.reason == "tolerance"]
    if slow.reason == "tolerance" and tol:
        best = min(tol, key=lambda c: max(c.plane_error / spec.plane_tolerance, c.z_error / spec.z_tolerance))
        plane = best.plane_error / spec.plane_tolerance >= best.z_error / spec.z_tolerance
        direction = "plane" if plane else "z"
        floor = best.plane_error if plane else best.z_error
        tolerance = spec.plane_tolerance if plane else spec.z_tolerance
        return InfeasibleToleranceError(
            f"move {move.label!r}: no duration meets the {direction} tolerance {tolerance * 1e6:.4g} µm within "
            f"the {spec.settle_window * 1e3:.4g} ms settle window held for {spec.dwell * 1e3:.4g} ms: the smallest "
            f"error held is {floor * 1e6:.4g} µm (at {best.scale:.3g}× the planned {move.planned_duration:.4g} s; "
            f"scales {ordered[0].scale:.3g}..{slow.scale:.3g}× tried), largest following error on the "
            f"{best.worst_joint} axis",
            move=move.label,
            direction=direction,
            axis=best.worst_joint,
            floor=floor,
            tolerance=tolerance,
        )
    return ThroughputError(
        f"move {move.label!r}: no duration up to {slow.scale:.3g}× the planned {move.planned_duration:.4g} s is "
        f"feasible; the slowest fails by {slow.reason} (peak current {slow.current_ratio:.3g}× its limit, slip "
        f"{slow.slip_ratio:.3g}× its limit)"
    )
