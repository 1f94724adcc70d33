"""The paper's experiments (He, Mai et al., IEEE Access 7, 2019), reproduced on a robot and compared fairly.

Two moves:

* ``folded_to_extended`` — the simulation study of Section IV (Figs. 11–13): folded (wrist over the shoulder, the
  blade along +x) to fully extended along +x, "the most critical" move, where coupling and inertia matter most;
* ``shoulder_0_180`` — the experiment of Section V (Figs. 15–17): the shoulder turns 0 → 180° while the elbow and
  wrist hold (they are disturbed only through the coupling), followed by ``settle_time`` of holding.

Controllers (:data:`CONTROLLERS`): the independent-joint cascade (the paper's non-decoupled baseline), the same
cascade plus the inverse-dynamics decoupling feedforward, computed torque with a PID outer loop whose bandwidth
is matched axis by axis to the cascade's closed position loop at the extended pose
(:func:`scaralab.synthesis.matched_computed_torque`),
and computed torque with per-axis H∞ outer loops on the rotary axes ("PD plus robust", Section III-B): mixed
sensitivity designs (:func:`scaralab.synthesis.design_hinf`, integral action from W_S) matched to the same
closed-loop bandwidth (:func:`scaralab.synthesis.matched_hinf`), designed once at the extended pose (the largest
inertia, so the tightest acceleration limit), the Z axis keeping its PID.

Fairness rule: a compared pair differs only in what is compared. Both cascades run one :class:`Feedforward`
setting at a time — ``NONE`` (the paper's structure as drawn) or ``VELOCITY`` (q̇_d into both speed commands, as a
drive runs) — and neither has an acceleration feedforward of its own; the headline ratio (independent ÷
decoupled) is taken under ``VELOCITY``. The attribution separates what velocity feedforward alone buys, what
decoupling alone buys, and both together, each against the same baseline run (independent, ``NONE``).

Conditions: ``realistic`` (the default; :func:`realistic_conditions`) quantised encoders, velocity estimated from
them, simulated 16 kHz current loops, joint friction, one servo sample of computation delay and a seeded model
mismatch of the controller's nominal robot; ``ideal`` (:func:`ideal_conditions`) for contrast. Nothing here is
tuned to land on the paper's figures: the report states the conditions and where the results fall.
"""

from __future__ import annotations

import enum
import math
import multiprocessing as mp
import platform
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from importlib import metadata as _md
from typing import Callable, Sequence

import numpy as np
from pydantic import Field, field_validator

from .._version import __version__
from ..analysis.loops import default_frequencies, loop_analysis, pose_sweep
from ..analysis.metrics import RunMetrics, ratios, run_metrics
from ..control.servo import (
    AxisCascadeGains,
    AxisPD,
    CascadeGains,
    ComputedTorqueGains,
    OuterLoops,
    ServoConfig,
    Table2Reading,
)
from ..errors import ParameterError
from ..model.records import JOINT_NAMES, Record, Robot
from ..sim.batch import default_workers, iter_simulate, warm_up
from ..sim.conditions import Conditions, Mismatch
from ..sim.result import SimulationResult
from ..sim.safety import Safety
from ..sim.simulate import Scenario, SimulationDiverged
from ..synthesis.bandwidth import matched_computed_torque
from ..synthesis.discrete import outer_loop
from ..synthesis.matching import matched_hinf
from ..trajectory import TimeLaw, joint_move
from ..trajectory.base import Trajectory
from ..trajectory.limits import stretch_to_limits
from ..tuning.spec import PlantSet

__all__ = [
    "CASCADES",
    "CONTROLLERS",
    "LAW_CONTROLLERS",
    "PAPER_REPORTED",
    "Feedforward",
    "Move",
    "ReproductionSpec",
    "Run",
    "Setup",
    "StudyOutcome",
    "Reproduction",
    "paper_moves",
    "realistic_conditions",
    "ideal_conditions",
    "reproduce",
]

#: Controllers compared, in report order (the robust H∞ outer loop joins this list).
CONTROLLERS: tuple[str, ...] = (
    "independent",
    "decoupled_feedforward",
    "computed_torque",
    "computed_torque_hinf",
    "dob",
)
#: The control law (scaralab.control.laws) each controller runs.
_LAW = {
    "independent": "independent",
    "decoupled_feedforward": "decoupled_feedforward",
    "computed_torque": "computed_torque",
    "computed_torque_hinf": "computed_torque",
    "dob": "dob",
}
#: The compared pair of the headline: the independent cascade and the same cascade with the decoupling feedforward.
CASCADES: tuple[str, str] = ("independent", "decoupled_feedforward")
#: Controllers whose law tracks q̇_d by itself (no feedforward setting applies).
LAW_CONTROLLERS = frozenset({"computed_torque", "computed_torque_hinf"})
_ROTARY = JOINT_NAMES[:3]
_TWO_PI = 2.0 * math.pi

#: What the paper reports, for the side-by-side table (values as printed).
PAPER_REPORTED = {
    "folded_to_extended": {
        "source": "Section IV, Figs. 11–13 (Simulink simulation)",
        "decoupled_peak_error_rad": {"shoulder": 0.1, "elbow": 0.001, "wrist": 0.007},
    },
    "shoulder_0_180": {
        "source": "Section V, Figs. 15–17 (experiment on the robot)",
        "ratio_range": {"shoulder": (4.0, 8.0), "elbow": (20.0, 20.0), "wrist": (4.0, 8.0)},
        "overall_ratio_range": (4.0, 20.0),
        "steady_state_s": 2.0,
        "note": "both controllers reach steady state in about 2 s with roughly equal response speed; the elbow "
        "error falls by as much as 20×, shoulder and wrist by roughly 4–8×",
    },
}


class Feedforward(enum.Enum):
    """The velocity-feedforward setting shared by both cascades of a compared pair."""

    NONE = "none"  #: no feedforward into the speed loop in either cascade (the paper's structure as drawn)
    VELOCITY = "velocity"  #: q̇_d into the speed command of both cascades (as a drive runs)


_NYQUIST_HZ = ServoConfig().servo_rate_hz / 2


def _distinct(values: tuple, what: str) -> tuple:
    seen = []
    for v in values:
        if v in seen:
            raise ValueError(f"holds the {what} {v!r} twice: every value must be distinct")
        seen.append(v)
    return values


class ReproductionSpec(Record):
    """How the reproduction is run; every number is stated in the report.

    seed : seed of the model mismatch (and of every run's scenario)
    settle_time : how long each run continues after its move ends [s]
    model_spread : U(1 − s, 1 + s) factor on every link mass, inertia and centroid of the controller's model
    torque_constant_error : relative error of the controller's torque constants (−0.05: 5 % low)
    delay_samples : computation delay of the servo output [servo samples]
    settle_counts, settle_hold : in position = inside ±settle_counts encoder counts for settle_hold seconds
    safety : drive safety functions applied to every run (docs/safety.md); None: none. Their events are listed in
        the report; a run they stop is compared like any other (its errors then include the stop)
    acceleration_filter_hz : low-pass on the acceleration feedforward (the paper's filter, Section IV)
    sensitivity_spreads, sensitivity_seeds : model errors of the sensitivity study and seeds per spread
    filter_cutoffs_hz : cut-offs of the filter study (None: no filter)
    readings : Table 2 readings of the units appendix
    robust_spreads, robust_seeds : model errors and seeds of the robustness study (PD against PD plus robust)
    hinf_candidates : W_S crossovers tried per axis to match the H∞ loop's bandwidth
    pose_sweep_points : poses of the loop analysis' sweep from folded to extended
    equal_robustness : also tune every controller to one spec and compare them at equal robustness
        (:mod:`scaralab.experiments.equal_robustness`)
    tuning_plants : the plants of that spec (default: the tuning spec's 6 elbow × 4 wrist angles × 3 payloads)
    """

    seed: int = Field(default=1, ge=0)
    settle_time: float = Field(default=2.0, gt=0.0)
    model_spread: float = Field(default=0.10, ge=0.0, lt=1.0)
    torque_constant_error: float = Field(default=-0.05, gt=-1.0, lt=1.0)
    delay_samples: int = Field(default=1, ge=0)
    settle_counts: float = Field(default=20.0, gt=0.0)
    settle_hold: float = Field(default=0.05, gt=0.0)
    acceleration_filter_hz: float | None = Field(default=100.0, gt=0.0)
    sensitivity_spreads: tuple[float, ...] = (0.0, 0.025, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30)
    sensitivity_seeds: int = Field(default=5, ge=1)
    filter_cutoffs_hz: tuple[float | None, ...] = (None, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)
    readings: tuple[Table2Reading, ...] = tuple(Table2Reading)
    robust_spreads: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3)
    robust_seeds: int = Field(default=3, ge=1)
    hinf_candidates: int = Field(default=7, ge=1)
    pose_sweep_points: int = Field(default=6, ge=2)
    safety: Safety | None = None
    equal_robustness: bool = True
    tuning_plants: PlantSet = PlantSet()

    @field_validator("sensitivity_spreads", "robust_spreads")
    @classmethod
    def _spreads(cls, v):
        for s in v:
            if not (0.0 <= s < 1.0):
                raise ValueError(f"holds {s!r}: every spread must be >= 0 and < 1")
        return _distinct(v, "spread")

    @field_validator("filter_cutoffs_hz")
    @classmethod
    def _cutoffs(cls, v):
        for fc in v:
            if fc is not None and not (0.0 < fc < _NYQUIST_HZ):
                raise ValueError(f"holds {fc!r}: every cut-off must be > 0 and < {_NYQUIST_HZ:g} Hz (servo Nyquist)")
        return _distinct(v, "cut-off")

    @field_validator("readings")
    @classmethod
    def _readings(cls, v):
        return _distinct(v, "reading")

    @field_validator("acceleration_filter_hz")
    @classmethod
    def _filter(cls, v):
        if v is not None and v >= _NYQUIST_HZ:
            raise ValueError(f"= {v!r}: must be < {_NYQUIST_HZ:g} Hz (servo Nyquist)")
        return v

    @classmethod
    def quick(cls, **changes) -> "ReproductionSpec":
        """Shorter runs and coarser studies (for CI and a first look)."""
        base = dict(
            settle_time=0.4,
            sensitivity_spreads=(0.0, 0.1, 0.3),
            sensitivity_seeds=1,
            filter_cutoffs_hz=(None, 20.0, 100.0),
            readings=(Table2Reading.SERIES, Table2Reading.PARALLEL),
            robust_spreads=(0.1,),
            robust_seeds=1,
            hinf_candidates=5,
            pose_sweep_points=2,
            # extended and folded, no wafer and the heavy end effector: the extremes of the shoulder's inertia
            tuning_plants=PlantSet(elbow_deg=(0.0, 150.0), wrist_deg=(0.0,), payloads_kg=(0.0, 1.0)),
        )
        return cls(**{**base, **changes})

    @property
    def mismatch(self) -> Mismatch:
        return Mismatch(random_spread=self.model_spread, torque_constant=1.0 + self.torque_constant_error)


def realistic_conditions(spec: ReproductionSpec) -> Conditions:
    """Quantised encoders, estimated velocity, friction, ``spec.delay_samples`` of computation delay."""
    return Conditions(ideal_sensors=False, ideal_velocity=False, friction=True, delay_samples=spec.delay_samples)


def ideal_conditions() -> Conditions:
    """Exact position and velocity sensing, no friction, no delay (and, in the servo, an ideal current loop)."""
    return Conditions(ideal_sensors=True, ideal_velocity=True, friction=False, delay_samples=0)


@dataclass(frozen=True)
class Move:
    """One of the paper's moves on a given robot: the reference, what it stands for, and the run length."""

    name: str
    title: str
    paper_figures: str
    trajectory: Trajectory
    settle_time: float

    @property
    def q_start(self) -> np.ndarray:
        return np.asarray(self.trajectory.sample(np.array([0.0])).q[0], float)

    @property
    def q_end(self) -> np.ndarray:
        return np.asarray(self.trajectory.sample(np.array([self.trajectory.duration])).q[0], float)

    @property
    def move_time(self) -> float:
        return float(self.trajectory.duration)

    @property
    def duration(self) -> float:
        return self.move_time + self.settle_time


def paper_moves(robot: Robot, *, settle_time: float = 2.0) -> tuple[Move, Move]:
    """The two moves on ``robot``: quintic, 1.0 s folded → extended and 1.5 s shoulder 0 → 180°, slowed down only
    if the robot's own limits need it, with the fold and the shoulder turn kept inside its joint ranges."""
    lim = robot.limits
    z = float(np.clip(0.1, *lim.z.position))
    fold = min(math.radians(170.0), lim.elbow.position[1] - 0.05)
    wrist = max(-fold, lim.wrist.position[0] + 0.05)
    turn = min(math.pi, lim.shoulder.position[1] - 0.05)
    folded = joint_move(
        robot, [0.0, fold, wrist, z], [0.0, 0.0, 0.0, z], law=TimeLaw.QUINTIC, duration=1.0, label="fold-extend"
    )
    shoulder = joint_move(
        robot, [0.0, 0.0, 0.0, z], [turn, 0.0, 0.0, z], law=TimeLaw.QUINTIC, duration=1.5, label="shoulder turn"
    )
    folded, _ = stretch_to_limits(robot, folded)
    shoulder, _ = stretch_to_limits(robot, shoulder)
    return (
        Move(
            "folded_to_extended",
            f"Folded → extended (elbow {math.degrees(fold):.0f}° → 0°, wrist {math.degrees(wrist):.0f}° → 0°)",
            "Figs. 11–13",
            folded,
            settle_time,
        ),
        Move(
            "shoulder_0_180",
            f"Shoulder 0 → {math.degrees(turn):.0f}°, elbow and wrist holding",
            "Figs. 15–17",
            shoulder,
            settle_time,
        ),
    )


@dataclass(frozen=True)
class Run:
    """One simulated run of the reproduction, with the metrics computed from its time series."""

    experiment: str
    conditions: str  # "realistic" or "ideal"
    feedforward: Feedforward | None  # None for computed torque (which tracks q̇_d by its own law)
    controller: str
    scenario: Scenario
    result: SimulationResult
    metrics: RunMetrics

    @property
    def key(self) -> str:
        ff = self.feedforward.value if self.feedforward is not None else "law"
        return f"{self.conditions}_{ff}_{self.controller}"

    def peak(self) -> np.ndarray:
        return np.array([self.metrics.axes[a].peak_error_rad for a in JOINT_NAMES])


@dataclass(frozen=True)
class StudyOutcome:
    """A study the reproduction ran (a :class:`scaralab.experiments.studies.Study`) and its typed result."""

    study: object
    result: object


@dataclass(frozen=True)
class Reproduction:
    """Everything the reproduction ran and measured (data only: :mod:`scaralab.report` writes it to disk)."""

    spec: ReproductionSpec
    robot: Robot
    moves: tuple[Move, ...]
    runs: tuple[Run, ...]
    #: the studies run beside the main runs, in report order (scaralab.experiments.studies)
    studies: tuple[StudyOutcome, ...]
    computed_torque_design: dict[str, dict[str, dict[str, float]]]
    hinf_design: dict[str, dict]
    loops: dict[str, dict[str, object]]
    pose_sweeps: dict[str, object]
    versions: dict[str, str]
    wall_time_s: float
    quick: bool = False
    runs_simulated: int = 0
    #: the controllers tuned to one spec and compared (experiments.equal_robustness.EqualRobustness; None: not run)
    equal_robustness: object | None = None

    def run(
        self,
        experiment: str,
        controller: str,
        *,
        conditions: str = "realistic",
        feedforward: Feedforward | None = Feedforward.VELOCITY,
    ) -> Run:
        ff = None if controller in LAW_CONTROLLERS else feedforward
        for r in self.runs:
            if (r.experiment, r.controller, r.conditions, r.feedforward) == (experiment, controller, conditions, ff):
                return r
        raise KeyError(f"no run {experiment}/{conditions}/{ff}/{controller}")

    def ratios(
        self, experiment: str, *, conditions: str = "realistic", feedforward: Feedforward = Feedforward.VELOCITY
    ) -> dict[str, dict[str, float]]:
        """Independent ÷ controller peak error per axis, the independent cascade run with ``feedforward`` (for the
        decoupled cascade the same setting: the fairness rule)."""
        base = self.run(experiment, "independent", conditions=conditions, feedforward=feedforward).metrics
        return {
            c: ratios(base, self.run(experiment, c, conditions=conditions, feedforward=feedforward).metrics)
            for c in CONTROLLERS
            if c != "independent"
        }

    def attribution(self, experiment: str) -> dict[str, dict[str, float]]:
        """Peak-error reduction factors per axis under realistic conditions, all against the same baseline run
        (independent cascade, no feedforward): velocity feedforward alone, decoupling alone, both; and decoupling
        given velocity feedforward (both ÷ velocity feedforward alone, the headline ratio)."""
        base = self.run(experiment, "independent", feedforward=Feedforward.NONE).metrics
        vff = self.run(experiment, "independent", feedforward=Feedforward.VELOCITY).metrics
        dec = self.run(experiment, "decoupled_feedforward", feedforward=Feedforward.NONE).metrics
        both = self.run(experiment, "decoupled_feedforward", feedforward=Feedforward.VELOCITY).metrics
        return {
            "velocity_feedforward_alone": ratios(base, vff),
            "decoupling_alone": ratios(base, dec),
            "both": ratios(base, both),
            "decoupling_given_velocity_feedforward": ratios(vff, both),
        }

    def study(self, name: str):
        """The result of the study called ``name`` (KeyError naming the studies run where it was not run)."""
        for s in self.studies:
            if s.study.name == name:
                return s.result
        raise KeyError(f"no study {name!r} in this reproduction; it ran: {', '.join(self.study_names) or 'none'}")

    @property
    def study_names(self) -> tuple[str, ...]:
        return tuple(s.study.name for s in self.studies)


def _cascade(reading: Table2Reading, ff: Feedforward) -> CascadeGains:
    g = AxisCascadeGains.table2(reading, velocity_feedforward=1.0 if ff is Feedforward.VELOCITY else 0.0)
    return CascadeGains(shoulder=g, elbow=g, wrist=g, z=g)


def _ct_gains(robot: Robot, reading: Table2Reading, q) -> tuple[ComputedTorqueGains, dict[str, dict[str, float]]]:
    """Computed torque matched in closed-loop bandwidth to the cascade at pose ``q``, with the cascade's position
    integral rate (K_i/K_p = I of the position PID) so that both loops have integral action alike."""
    cascade = _cascade(reading, Feedforward.NONE)
    pd, bws = matched_computed_torque(robot, cascade, q)
    axes, design = {}, {}
    for name, p, g in zip(JOINT_NAMES, pd.as_tuple(), cascade.as_tuple()):
        rate = g.position_i / g.position_p if g.position_p > 0 else 0.0
        axes[name] = AxisPD(natural_frequency=p.natural_frequency, damping=p.damping, integral=rate * p.kp)
        design[name] = {  # one unit per quantity in every output: frequencies in Hz
            "cascade_bandwidth_hz": bws[name] / _TWO_PI,
            "natural_frequency_hz": p.natural_frequency / _TWO_PI,
            "damping": p.damping,
            "integral_per_s3": rate * p.kp,
        }
    return ComputedTorqueGains(**axes), design


def _hinf_loops(robot: Robot, spec: "ReproductionSpec", reading: Table2Reading) -> tuple[OuterLoops, dict]:
    """H∞ outer loops for the rotary axes, each matched to the cascade's closed-loop bandwidth at the extended pose
    (q = 0), discretised by Tustin at the servo period; the Z axis keeps its PID (no block)."""
    servo = ServoConfig()
    q0 = np.zeros(4)
    _, bws = matched_computed_torque(robot, _cascade(reading, Feedforward.NONE), q0)
    loops, summary = {}, {}
    for axis in JOINT_NAMES[:3]:
        d = matched_hinf(
            robot,
            axis,
            bws[axis],
            pose=q0,
            dt=servo.servo_period,
            delay_samples=spec.delay_samples,
            candidates=spec.hinf_candidates,
        )
        loops[axis] = outer_loop(d.controller, servo.servo_period, method="tustin", label="hinf")
        m = d.margins
        summary[axis] = {  # one unit per quantity in every output: frequencies in Hz, gain margins in dB
            "target_bandwidth_hz": bws[axis] / _TWO_PI,
            "bandwidth_hz": m.bandwidth / _TWO_PI,
            "ws_crossover_hz": d.spec["bandwidth_hz"],
            "peak_sensitivity_spec": d.spec["peak_sensitivity"],
            "roll_off_hz": d.spec["roll_off_hz"],
            "shift_rad_s": d.spec["shift"],  # the synthesis' ε shift of the integrators (a pole, not a bandwidth)
            "gamma": d.gamma,
            "order": int(d.controller.nstates),
            "discrete_order": loops[axis].order,
            "gain_margin_db": _db(m.gain_margin),
            "lower_gain_margin_db": _db(m.lower_gain_margin),
            "phase_margin_deg": m.phase_margin,
            "delay_margin_ms": m.delay_margin * 1e3,
            "crossover_hz": m.crossover / _TWO_PI,
            "peak_sensitivity": m.peak_sensitivity,
            "sensitivity_bandwidth_hz": m.sensitivity_bandwidth / _TWO_PI,
            "stable": d.stable,
        }
    return OuterLoops(**loops), summary


def _db(factor: float) -> float:
    """A gain margin factor in dB (inf stays inf; 0, "any reduction is safe", is −inf)."""
    return 20.0 * math.log10(factor) if factor > 0 else -math.inf


_FILTER_OF_SPEC = object()  # Setup.servo's default: the spec's acceleration filter (None means no filter)


@dataclass(frozen=True)
class Setup:
    """What the main runs and every study plan their runs against: the robot, the spec, the moves, the realistic
    and the ideal conditions, and the servo of each controller (Table 2's cascade under a reading, computed torque
    matched to it, the H∞ outer loops)."""

    robot: Robot
    spec: ReproductionSpec
    moves: tuple[Move, ...]
    computed_torque: ComputedTorqueGains
    hinf: OuterLoops

    @property
    def realistic(self) -> Conditions:
        return realistic_conditions(self.spec)

    @property
    def ideal(self) -> Conditions:
        return ideal_conditions()

    def servo(
        self,
        controller: str,
        feedforward: Feedforward | None = Feedforward.VELOCITY,
        *,
        ideal_current: bool = False,
        reading: Table2Reading = Table2Reading.SERIES,
        acceleration_filter_hz=_FILTER_OF_SPEC,
    ) -> ServoConfig:
        """The servo of ``controller`` (one of :data:`CONTROLLERS`) with the cascade's velocity feedforward
        ``feedforward`` (None: the law's own, for computed torque), Table 2 under ``reading`` and the spec's
        acceleration filter unless one is given (None: no filter)."""
        if controller not in _LAW:
            raise ValueError(f"controller = {controller!r}: must be one of {', '.join(CONTROLLERS)}")
        acc = self.spec.acceleration_filter_hz if acceleration_filter_hz is _FILTER_OF_SPEC else acceleration_filter_hz
        return ServoConfig(
            law=_LAW[controller],
            cascade=_cascade(reading, feedforward or Feedforward.VELOCITY),
            computed_torque=self.computed_torque,
            outer=self.hinf if controller == "computed_torque_hinf" else OuterLoops(),
            ideal_current_loop=ideal_current,
            acceleration_filter_hz=acc,
        )

    def scenario(self, move: Move, servo: ServoConfig, conditions: Conditions, mismatch: Mismatch, seed: int,
                 name: str) -> Scenario:  # fmt: skip
        """One run of ``move`` (the spec's safety functions, if any, on every run)."""
        sc = _scenario(move, self.robot, servo, conditions, mismatch, seed, name)
        return sc if self.spec.safety is None else replace(sc, safety=self.spec.safety)


@dataclass(frozen=True)
class _Job:
    experiment: str
    conditions: str
    feedforward: Feedforward | None
    controller: str
    scenario: Scenario


def _scenario(move, robot, servo, conditions, mismatch, seed, name) -> Scenario:
    return Scenario(
        robot=robot,
        trajectory=move.trajectory,
        servo=servo,
        conditions=conditions,
        mismatch=mismatch,
        duration=move.duration,
        seed=seed,
        name=name,
    )


def _main_jobs(setup: Setup) -> list[_Job]:
    """The kept runs: every controller on both moves, realistic under both feedforward settings, ideal under the
    headline one (the contrast)."""
    jobs: list[_Job] = []
    spec = setup.spec
    for mv in setup.moves:
        for cond_name, cond, mism, ideal_current in (
            ("realistic", setup.realistic, spec.mismatch, False),
            ("ideal", setup.ideal, Mismatch(), True),
        ):
            for ctrl in CONTROLLERS:
                ffs = (None,) if ctrl in LAW_CONTROLLERS else (Feedforward.NONE, Feedforward.VELOCITY)
                for ff in ffs:
                    if cond_name == "ideal" and ff is Feedforward.NONE:
                        continue  # the contrast is shown under the headline setting only
                    name = f"{mv.name}/{cond_name}/{ff.value if ff else 'law'}/{ctrl}"
                    servo = setup.servo(ctrl, ff, ideal_current=ideal_current)
                    jobs.append(_Job(mv.name, cond_name, ff, ctrl, setup.scenario(mv, servo, cond, mism, spec.seed,
                                                                                  name)))  # fmt: skip
    return jobs


def versions() -> dict[str, str]:
    """Versions of scaralab, Python and the libraries that shape the numbers."""
    out = {"scaralab": __version__, "python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("numpy", "scipy", "numba", "control", "matplotlib", "pydantic"):
        try:
            out[pkg] = _md.version(pkg)
        except _md.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


ProgressFn = Callable[[int, int, str], None]


def reproduce(
    robot: Robot,
    spec: ReproductionSpec | None = None,
    *,
    quick: bool = False,
    progress: ProgressFn | None = None,
    tuning_cache=None,
    studies: Sequence | None = None,
) -> Reproduction:
    """Run the paper's experiments on ``robot`` (see the module docstring) and return what was measured.

    ``spec`` defaults to :class:`ReproductionSpec` (or its :meth:`~ReproductionSpec.quick` variant with
    ``quick``). ``progress(done, total, label)`` is called before each run. A main run that diverges raises
    :class:`~scaralab.sim.SimulationDiverged`; a study's run that diverges is given to the study as the message of
    its divergence (each study records it as a failed point). ``studies``: the studies run beside the main runs, in
    report order (:class:`scaralab.experiments.studies.Study` objects; default
    :func:`~scaralab.experiments.studies.default_studies`; ``()``: none).
    ``tuning_cache``: where the comparison at equal robustness keeps its tunings (``scaralab.tune``'s ``cache``:
    a folder, True for the default one; None: tuned afresh).
    """
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: the reproduction needs motor, encoder and friction data")
    if spec is None:
        spec = ReproductionSpec.quick() if quick else ReproductionSpec()
    wall = time.perf_counter()
    moves = paper_moves(robot, settle_time=spec.settle_time)
    if progress is not None:
        progress(0, 1, "designing the H∞ outer loops")
    hinf, hinf_summary = _hinf_loops(robot, spec, Table2Reading.SERIES)
    # computed torque's PID is matched at the extended pose, the pose the H∞ outer loops are matched at
    # (_hinf_loops): one matching pose for both outer loops, on both moves
    ct_gains, ct_design = _ct_gains(robot, Table2Reading.SERIES, np.zeros(4))
    setup = Setup(robot, spec, moves, ct_gains, hinf)
    studies = _checked_studies(studies)
    main_jobs = _main_jobs(setup)
    study_jobs = [(k, job) for k, st in enumerate(studies) for job in _checked_jobs(st, st.jobs(setup))]
    scenarios = [j.scenario for j in main_jobs] + [job.scenario for _, job in study_jobs]
    # the comparison at equal robustness: its tunings (a search and an exact certificate each, Python and NumPy on
    # one core) in worker processes beside the compiles and the main runs, forked before either starts, into the
    # tuning cache (a temporary one without ``tuning_cache``), from which equal_robustness reads them afterwards;
    # a tuning already in the cache is read back at once
    equal_pool = equal_jobs = equal_tmp = None
    cache = tuning_cache
    if spec.equal_robustness:
        from . import equal_robustness as _er  # it builds on this module

        if cache is None:
            equal_tmp = tempfile.TemporaryDirectory(prefix="scaralab-tunings-")
            cache = equal_tmp.name
        jobs_er = _er.tuning_jobs(robot, spec)
        if default_workers() > 1 and "fork" in mp.get_all_start_methods():
            try:
                equal_pool = ProcessPoolExecutor(max_workers=min(2, len(jobs_er)), mp_context=mp.get_context("fork"))
                # the longest first (the H∞ search: a few hundred syntheses), so that the two workers end together
                order = sorted(range(len(jobs_er)), key=lambda i: list(_er.TUNINGS)[i] != "computed_torque_hinf")
                equal_jobs = {list(_er.TUNINGS)[i]: equal_pool.submit(_er.run_tuning_job, jobs_er[i], cache)
                              for i in order}  # fmt: skip
            except OSError:  # pragma: no cover - a machine that cannot start the workers: tuned below, here
                equal_pool = equal_jobs = None
    # on a machine whose numba cache lacks the loop variants the runs need, they compile in one process per core
    # first (sim.batch.warm_up; nothing is started when the cache has them)
    compiling = warm_up(scenarios, workers=min(2, default_workers()), wait=False)
    if progress is not None and compiling.variants:
        progress(0, len(scenarios), f"compiling {compiling.variants} simulation loops (first run on this machine only)")
    compiling.wait()
    runs: list[Run] = []
    outcomes: list[dict] = [{} for _ in studies]

    def metrics(res) -> RunMetrics:
        return run_metrics(res, robot, settle_counts=spec.settle_counts, settle_hold=spec.settle_hold)

    # two runs at a time (threads: the compiled loop releases the GIL), results taken in plan order
    results = iter_simulate(scenarios, workers=min(2, default_workers()))
    for i, (sc, res) in enumerate(zip(scenarios, results)):
        if progress is not None:
            progress(i, len(scenarios), sc.name)
        if i < len(main_jobs):
            if isinstance(res, SimulationDiverged):
                raise res
            job = main_jobs[i]
            runs.append(Run(job.experiment, job.conditions, job.feedforward, job.controller, sc, res, metrics(res)))
            continue
        k, job = study_jobs[i - len(main_jobs)]
        if isinstance(res, SimulationDiverged):
            outcomes[k][job.key] = str(res)
            continue
        own = studies[k].measure(job, res)
        outcomes[k][job.key] = metrics(res) if own is None else own
    if progress is not None:
        progress(len(scenarios), len(scenarios), "done")
    loops, sweeps_of_poses = _loop_analyses(robot, spec, moves, hinf)
    equal = None
    if spec.equal_robustness:
        if progress is not None:
            progress(len(scenarios), len(scenarios), "tuning every controller to one spec (equal robustness)")
        try:
            here = set()
            if equal_jobs is not None:
                try:
                    for name, f in equal_jobs.items():
                        if not f.result():
                            here.add(name)
                except BrokenProcessPool:  # pragma: no cover - a worker killed: what it did not finish is tuned here
                    pass
                equal_pool.shutdown()
            if tuning_cache is None:  # a temporary cache: everything in it was tuned by this run
                here = set(_er.TUNINGS)
            equal = _er.equal_robustness(robot, reproduction=spec, cache=cache, tuned_here=frozenset(here))
        finally:
            if equal_tmp is not None:
                equal_tmp.cleanup()
    design = {mv.name: ct_design for mv in moves}
    partial = Reproduction(
        spec, robot, moves, tuple(runs), (), design, hinf_summary, loops, sweeps_of_poses, versions(), 0.0, quick
    )
    done = tuple(StudyOutcome(st, st.result(partial, outcomes[k])) for k, st in enumerate(studies))
    n_equal = 0 if equal is None else sum(len(p) + 1 for p in equal.peaks.values())
    return replace(partial, studies=done, wall_time_s=time.perf_counter() - wall,
                   runs_simulated=len(scenarios) + n_equal, equal_robustness=equal)  # fmt: skip


def _checked_studies(studies) -> tuple:
    """The studies to run (default: every shipped one), each a Study, their names distinct."""
    from .studies import Study, default_studies  # the studies build on this module

    if studies is None:
        return default_studies()
    studies = tuple(studies)
    names = []
    for st in studies:
        if not isinstance(st, Study):
            raise ParameterError(
                [("studies", f"holds {st!r}: every study must be a scaralab.experiments.studies.Study")]
            )
        if st.name in names:
            raise ParameterError([("studies", f"holds two studies named {st.name!r}: every name must be distinct")])
        names.append(st.name)
    return studies


def _checked_jobs(study, jobs) -> list:
    keys = set()
    for job in jobs:
        if job.key in keys:
            raise ParameterError([(f"study {study.name!r}", f"plans two runs under the key {job.key!r}: keys must "
                                  "be unique")])  # fmt: skip
        keys.add(job.key)
    return list(jobs)


def _loop_analyses(robot: Robot, spec: ReproductionSpec, moves, hinf: OuterLoops):
    """Linearised loops of every controller at the folded and extended poses (realistic sensing and windings, the
    computation delay, exact model), and the independent cascade's and computed torque's margins from folded to
    extended."""
    cond = realistic_conditions(spec)
    # 200 points (40 a decade) to the servo Nyquist frequency: the margins, peaks and bandwidths are refined between
    # grid points, so they equal those on the default 700-point grid
    grid = default_frequencies(ServoConfig(), 200)
    ct_gains, _ = _ct_gains(robot, Table2Reading.SERIES, np.zeros(4))
    loops: dict[str, dict[str, object]] = {}
    configs = {}
    for ctrl in CONTROLLERS:
        configs[ctrl] = ServoConfig(
            law=_LAW[ctrl],
            cascade=_cascade(Table2Reading.SERIES, Feedforward.VELOCITY),
            computed_torque=ct_gains,
            outer=hinf if ctrl == "computed_torque_hinf" else OuterLoops(),
            acceleration_filter_hz=spec.acceleration_filter_hz,
        )
        loops[ctrl] = {
            pose: loop_analysis(configs[ctrl], robot, pose, conditions=cond, frequencies=grid)
            for pose in ("folded", "extended")
        }
    sweeps = {
        ctrl: pose_sweep(configs[ctrl], robot, spec.pose_sweep_points, conditions=cond, frequencies=grid)
        for ctrl in ("independent", "computed_torque_hinf")
    }
    return loops, sweeps
