"""The cycle-time study: what each controller of the reproduction is worth in seconds on one transfer move.

``scaralab throughput`` searches every move of a transfer cycle for the fastest time scale that still settles
(:mod:`scaralab.cycle.search`: dependent rounds, minutes for four controllers). This study is its cheap, fixed
counterpart inside the reproduction's one batch: the radial extend of the paper robot's blade out to a station
and its retract back (both empty; the station on the line at 0°, at 88 % of the stretched tool reach — 0.66 m on
the paper robot, ``examples/stations/fab.toml``'s chamber — the retracted pose folded), each planned as
``scaralab plan`` plans it (S-curve, the robot's speed limits) and played at a fixed grid of time scales
(:data:`GRID`: k × the planned duration, k = 2^(n/3) for n = −4 … 3), every controller of the reproduction (the
cascades with velocity feedforward) under the reproduction's realistic conditions, model error and seed: 80 runs
of 0.2–1.3 s. Each run is judged by the throughput's rules (:meth:`scaralab.analysis.handoff.MoveRunner.judge`, the
default :class:`ThroughputSpec`: the wafer centre within 50 µm in the plane and 20 µm in z of the end point no
later than 50 ms after the end of the move, held for 10 ms; no current command at its drive's limit).

Per controller and move the study picks the **fastest grid scale from which every slower grid scale passes** (a
scale that passes below one that fails is not taken: the boundary flickers, ``docs/throughput.md``), and its time
until in position; the answer is only as fine as the grid (26 % between neighbours): the true minimum lies between
the picked scale and the next faster one, but for the flicker. ``scaralab throughput`` finds it to 0.5 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ...analysis.handoff import Candidate, Move, MoveRunner, ThroughputSpec, moves_of
from ...model.kinematics import tool_reach
from ...model.records import Robot
from ...sim.simulate import Scenario
from ...trajectory.stations import Station, StationKind, StationMap, plan_transfer
from ...viz import page as pg
from ..paper import CONTROLLERS, LAW_CONTROLLERS, Feedforward
from .base import Study, StudyJob

__all__ = ["CycleTimeStudy", "CycleTimeResult", "GRID", "STATION_REACH_FRACTION", "cycle_time_moves"]

#: the time scales every controller is run at (k × the planned duration): 2^(n/3), n = −4 … 3, i.e. 0.397 … 2,
#: 26 % apart, the plan (k = 1) among them
GRID: tuple[float, ...] = tuple(float(2.0 ** (n / 3)) for n in range(-4, 4))
#: the station's radius as a share of the stretched tool reach (0.66 m of 0.75 m on the paper robot)
STATION_REACH_FRACTION = 0.88
#: the handoff rules (the throughput's defaults)
SPEC = ThroughputSpec()
#: the two moves, by the key the study uses: the plan's labels
_MOVES = {"extend": "pick station / extend", "retract": "place station / retract"}


def _station(robot: Robot) -> StationMap:
    zlo, zhi = robot.limits.z.position
    radius = STATION_REACH_FRACTION * (tool_reach(robot).r_max)
    return StationMap((Station("station", StationKind.CHAMBER, 0.0, radius, 0.5 * (zlo + zhi)),))


def cycle_time_moves(robot: Robot) -> dict[str, Move]:
    """The study's moves on ``robot``: ``"extend"`` (out to the station, empty) and ``"retract"`` (back from it
    after the place, empty), as ``plan_transfer`` plans ``"pick station, place station"``."""
    plan = plan_transfer(robot, _station(robot), "pick station, place station", wafer=None)
    by_label = {m.label: m for m in moves_of(plan.trajectory)}
    return {key: by_label[label] for key, label in _MOVES.items()}


def _feedforward(controller: str) -> Feedforward | None:
    return None if controller in LAW_CONTROLLERS else Feedforward.VELOCITY


@dataclass(frozen=True)
class CycleTimeResult:
    """``candidates[(move, controller)]``: one :class:`Candidate` per grid scale (:data:`GRID` order); the planned
    durations of the moves [s]."""

    grid: tuple[float, ...]
    planned: dict[str, float]
    candidates: dict[tuple[str, str], tuple[Candidate, ...]]
    controllers: tuple[str, ...]

    def pick(self, move: str, controller: str) -> Candidate | None:
        """The fastest grid scale from which every slower grid scale passes; None if the slowest fails."""
        best = None
        for c in reversed(self.candidates[(move, controller)]):
            if not c.feasible:
                break
            best = c
        return best

    def faster_reason(self, move: str, controller: str) -> str:
        """Why the grid scale just faster than the pick fails ("" when the pick is the fastest scale)."""
        cands = self.candidates[(move, controller)]
        best = self.pick(move, controller)
        i = len(cands) if best is None else cands.index(best)
        return cands[i - 1].reason if i > 0 else ""

    def time(self, controller: str) -> float:
        """Extend + retract until in position at the picked scales [s]; NaN if a move passes at no grid scale."""
        picks = [self.pick(m, controller) for m in self.planned]
        return math.nan if any(p is None for p in picks) else float(sum(p.in_position for p in picks))


def _failed(k: float, planned: float) -> Candidate:
    return Candidate(k, k * planned, False, "diverged", math.nan, math.nan, math.inf, math.inf, math.nan, "")


class CycleTimeStudy(Study):
    """The study (module docstring) of ``controllers`` (default: every controller of the reproduction; the first is
    the one the savings are counted against)."""

    name = "cycle_time"
    title = "The controllers compared in cycle time"

    def __init__(self, controllers: tuple[str, ...] = CONTROLLERS):
        unknown = [c for c in controllers if c not in CONTROLLERS]
        if unknown or not controllers:
            raise ValueError(f"controllers = {controllers!r}: must be some of {', '.join(CONTROLLERS)}")
        self.controllers = tuple(controllers)

    def jobs(self, setup):
        spec, robot = setup.spec, setup.robot
        out = []
        for mname, move in cycle_time_moves(robot).items():
            for ctrl in self.controllers:
                base = Scenario(robot=robot, trajectory=move.trajectory, servo=setup.servo(ctrl, _feedforward(ctrl)),
                                conditions=setup.realistic, mismatch=spec.mismatch, duration=move.planned_duration,
                                seed=spec.seed, name=f"cycle time/{mname}/{ctrl}")  # fmt: skip
                runner = MoveRunner(base, SPEC, move)
                for k in GRID:
                    sc = runner.scenario_for(k)
                    out.append(
                        StudyJob((mname, ctrl, k), sc if spec.safety is None else replace(sc, safety=spec.safety))
                    )
        return out

    def measure(self, job, result):
        # the run's trajectory is the move played at scale k: judged as that move at scale 1, the scale put back
        mname, _, k = job.key
        played = Move(0, _MOVES[mname], mname, False, job.scenario.trajectory)
        return replace(MoveRunner(job.scenario, SPEC, played).judge(1.0, result), scale=k)

    def result(self, rep, outcomes):
        moves = cycle_time_moves(rep.robot)
        cands = {}
        for mname, move in moves.items():
            for ctrl in self.controllers:
                row = []
                for k in GRID:
                    o = outcomes[(mname, ctrl, k)]
                    row.append(_failed(k, move.planned_duration) if isinstance(o, str) else o)
                cands[(mname, ctrl)] = tuple(row)
        return CycleTimeResult(GRID, {m: mv.planned_duration for m, mv in moves.items()}, cands, self.controllers)

    def table(self, rep, result: CycleTimeResult) -> pg.Table:
        base = result.time(result.controllers[0])
        rows = []
        for ctrl in result.controllers:
            cells = []
            for m in result.planned:
                p = result.pick(m, ctrl)
                if p is None:
                    cells.append(f"none up to {result.grid[-1]:.3g}×")
                else:
                    why = result.faster_reason(m, ctrl)
                    cells.append(f"{p.scale:.3g}× → {p.in_position:.3f} s" + (f" ({why} at the next)" if why else ""))
            t = result.time(ctrl)
            saved = "—" if ctrl == result.controllers[0] or math.isnan(t) or math.isnan(base) else f"{base - t:+.3f}"
            rows.append((ctrl, *cells, "—" if math.isnan(t) else f"{t:.3f}", saved))
        header = (
            "controller",
            f"extend ({result.planned['extend']:.3f} s planned)",
            f"retract ({result.planned['retract']:.3f} s planned)",
            "extend + retract [s]",
            f"saved vs {result.controllers[0]} [s]",
        )
        grid = ", ".join(f"{k:.3g}" for k in result.grid)
        return pg.Table(
            header,
            tuple(rows),
            f"The fastest grid scale from which every slower one meets the handoff tolerance, and the time until in "
            f"position there (the move plus its settling, plus the 10 ms dwell). Grid: k = {grid} × the planned "
            f"duration (26 % apart): each answer is within one grid step of the true minimum, which "
            f"`scaralab throughput` finds to 0.5 %. In parentheses the rule the next faster grid scale breaks.",
        )

    def figures(self, rep, result: CycleTimeResult):
        from ...viz.throughput_plots import plot_scale_grid

        series = {
            m: {
                ctrl: (
                    [c.scale for c in result.candidates[(m, ctrl)]],
                    [c.plane_error for c in result.candidates[(m, ctrl)]],
                    [c.feasible for c in result.candidates[(m, ctrl)]],
                )
                for ctrl in result.controllers
            }
            for m in result.planned
        }
        picks = {
            m: {ctrl: (None if (p := result.pick(m, ctrl)) is None else p.scale) for ctrl in result.controllers}
            for m in result.planned
        }
        fig = plot_scale_grid(series, plane_tolerance=SPEC.plane_tolerance, picks=picks)
        return {
            "cycle_time_grid": (
                fig,
                "The blade's extend and retract played at the grid's time scales: per controller the wafer centre's "
                "plane error held for the dwell within the settle window, against the scale (< 1: faster than "
                "planned); filled: the run meets every rule, crosses: it breaks one (the tolerance, the z "
                "tolerance or a current limit); ringed: the pick, the fastest scale from which every slower one "
                "passes. Dashed: the 50 µm tolerance.",
            )
        }

    def blocks(self, rep, result: CycleTimeResult):
        r = _station(rep.robot).stations[0].radius
        return [
            pg.Heading(self.title, 2),
            pg.Para(
                f"Each controller on the radial extend of the blade out to a station at {r:.3g} m and its retract "
                "back to the folded pose (empty, planned as `scaralab plan` plans them), played at a fixed grid of "
                "time scales under the realistic conditions, the model error and the seed of the main runs, each "
                "run judged by the throughput's rules: the wafer centre within 50 µm in the plane and 20 µm in z "
                "of the end point no later than 50 ms after the move, held for 10 ms, and no current command at "
                "its drive's limit. The gains are the headline's (Table 2's cascade, computed torque matched to it "
                "in bandwidth), whose margins Loop analysis gives (a fraction of a dB on the paper robot). This is "
                "one move pair on a coarse grid, not a cycle: `scaralab throughput STATIONS --scenario SCENARIO "
                "--compare` searches every move of a transfer cycle to 0.5 % and gives wafers per hour, with every "
                "controller tuned to one spec and certified (`docs/throughput.md`)."
            ),
            self.table(rep, result),
            pg.FigureRef("cycle_time_grid", ""),
        ]

    def findings(self, rep, result: CycleTimeResult):
        base, dec = result.controllers[0], "decoupled_feedforward"
        if dec not in result.controllers or dec == base:
            return []
        tb, td = result.time(base), result.time(dec)
        if math.isnan(tb) or math.isnan(td):
            return []
        return [
            f"In cycle time (the blade's radial extend and retract, each at the fastest of a grid of time scales "
            f"26 % apart that meets the handoff tolerance): the decoupled cascade is in position after {td:.3f} s "
            f"against {tb:.3f} s for {base}, {tb - td:.3f} s saved per station visit (`scaralab throughput` "
            "searches a whole transfer cycle)."
        ]

    def document(self, result: CycleTimeResult):
        out = {
            "measure": "the fastest grid scale (× the planned duration) from which every slower one meets the "
            "handoff tolerance (50 µm plane, 20 µm z, within 50 ms, held 10 ms; no current limit), and the time "
            "until in position there",
            "grid": list(result.grid),
            "planned_duration_s": dict(result.planned),
            "controllers": {},
        }
        for ctrl in result.controllers:
            entry = {}
            for m in result.planned:
                p = result.pick(m, ctrl)
                entry[m] = {
                    "scale": None if p is None else p.scale,
                    "in_position_s": None if p is None else p.in_position,
                    "next_faster_fails_by": result.faster_reason(m, ctrl),
                    "reasons": [c.reason for c in result.candidates[(m, ctrl)]],
                }
            t = result.time(ctrl)
            entry["extend_plus_retract_s"] = None if math.isnan(t) else t
            out["controllers"][ctrl] = entry
        return out
