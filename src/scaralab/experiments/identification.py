"""The loop closed: a wrong model, an excitation run on the true robot, identification, and decoupling again.

:func:`close_the_loop` shows, on a robot, what identification buys the decoupled controller:

1. the controller's model starts ``model_error`` wrong: every link mass and centroidal inertia × (1 + error), every
   centroid × (1 − error) (torque constants exact: a torque-constant error scales every identified parameter
   alike and is a matter of the drive's calibration, not of the arm);
2. the excitation runs on the true robot under the decoupled cascade with that wrong model, with realistic
   sensors and drives (quantised encoders, estimated velocity, simulated current loops, friction, one sample of
   computation delay); the drive log is the encoder reading and the winding current plus white current-sensor
   noise (``current_noise`` A), converted with the torque constants;
3. the base parameters are identified from the log (the first period dropped, the rest averaged), and the
   identified robot built (the unseparable parameters from the wrong model);
4. the paper's moves run under the independent cascade and the decoupled cascade with each model — wrong,
   identified, exact — under the same realistic conditions; reported are the decoupled cascade's peak error per
   axis and the decoupling ratio (independent ÷ decoupled), before and after identification and with the exact
   model. The comparison differs only in the controller's model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..analysis.metrics import run_metrics
from ..control.servo import ServoConfig, Table2Reading
from ..identification import Identification, identify, log_from_result
from ..model.records import JOINT_NAMES, Robot, replace
from ..sim.conditions import Conditions
from ..sim.simulate import Scenario, simulate
from .paper import _LAW, Feedforward, _cascade, paper_moves

__all__ = ["LoopClosed", "close_the_loop", "wrong_model", "MODELS"]

#: the controller's models compared, in order
MODELS = ("wrong", "identified", "exact")


def wrong_model(robot: Robot, error: float) -> Robot:
    """``robot`` with every link mass and centroidal inertia × (1 + error) and every centroid × (1 − error)."""
    if not (np.isfinite(error) and -1.0 < error < 1.0):
        raise ValueError(f"model_error = {error!r}: must lie in (−1, 1)")
    links = {}
    for name, link in zip(("shoulder", "elbow", "wrist"), robot.links.as_tuple()):
        links[name] = {
            **link.to_dict(),
            "mass": link.mass * (1 + error),
            "inertia": link.inertia * (1 + error),
            "com": min(link.com * (1 - error), link.length),
        }
    arm = sum(link.mass for link in robot.links.as_tuple())
    z = {**robot.z_axis.to_dict(), "moving_mass": robot.z_axis.moving_mass + arm * error}
    return replace(robot, name=f"{robot.name}-{100 * error:+.0f}%", links=links, z_axis=z)


@dataclass(frozen=True)
class LoopClosed:
    """What :func:`close_the_loop` found: the models, the identification, and per move and model the decoupled
    cascade's peak error [rad, m] and the decoupling ratio (independent ÷ decoupled), per axis."""

    true: Robot = field(repr=False)
    wrong: Robot = field(repr=False)
    identification: Identification = field(repr=False)
    peak_error: dict[str, dict[str, np.ndarray]]
    ratio: dict[str, dict[str, np.ndarray]]
    independent_peak_error: dict[str, np.ndarray]
    conditions: dict

    @property
    def identified(self) -> Robot:
        return self.identification.robot


def _servo(ctrl: str, acceleration_filter_hz: float | None) -> ServoConfig:
    return ServoConfig(
        law=_LAW[ctrl],
        cascade=_cascade(Table2Reading.SERIES, Feedforward.VELOCITY),
        acceleration_filter_hz=acceleration_filter_hz,
    )


def close_the_loop(
    true: Robot,
    excitation,
    *,
    period: float,
    periods: int,
    model_error: float = 0.2,
    current_noise: float = 0.02,
    seed: int = 0,
    settle_time: float = 0.5,
    moves=None,
    acceleration_filter_hz: float | None = 100.0,
) -> LoopClosed:
    """Run the study of the module on ``true`` with the trajectory ``excitation`` (period ``period`` [s], run for
    ``periods`` periods); ``moves`` default to the paper's two (:func:`paper_moves`)."""
    if not (isinstance(periods, int) and periods >= 2):
        raise ValueError(f"periods = {periods!r}: must be an integer >= 2 (the first is dropped as the start)")
    wrong = wrong_model(true, model_error)
    cond = Conditions(ideal_sensors=False, ideal_velocity=False, friction=True, delay_samples=1)
    run = simulate(
        Scenario(
            robot=true,
            trajectory=excitation,
            servo=_servo("decoupled_feedforward", acceleration_filter_hz),
            conditions=cond,
            nominal=wrong,
            duration=period * periods,
            seed=seed,
            name="excitation",
        )
    )
    log = log_from_result(run, wrong, current_noise=current_noise, rng=np.random.default_rng(seed), name="excitation")
    ident = identify(log, wrong, period=period, skip=period)
    models = {"wrong": wrong, "identified": ident.robot, "exact": true}
    moves = paper_moves(true, settle_time=settle_time) if moves is None else moves
    peak, ratio, indep = {}, {}, {}
    for mv in moves:
        peak[mv.name], ratio[mv.name] = {}, {}

        def err(ctrl, nominal, mv=mv):
            sc = Scenario(
                robot=true,
                trajectory=mv.trajectory,
                servo=_servo(ctrl, acceleration_filter_hz),
                conditions=cond,
                nominal=nominal,
                duration=mv.duration,
                seed=seed,
                name=f"{mv.name}/{ctrl}",
            )
            axes = run_metrics(simulate(sc)).axes
            return np.array([axes[a].peak_error_rad for a in JOINT_NAMES])

        indep[mv.name] = err("independent", wrong)  # the independent cascade reads no model of the arm
        for name, nominal in models.items():
            peak[mv.name][name] = err("decoupled_feedforward", nominal)
            p = peak[mv.name][name]  # an axis that does not move (z here) has no error and no ratio: NaN
            ratio[mv.name][name] = np.divide(indep[mv.name], p, out=np.full(4, np.nan), where=p > 0)
    conditions = {
        "model_error": model_error,
        "current_noise_A": current_noise,
        "seed": seed,
        "excitation_periods": periods,
        "period_s": period,
        "conditions": cond.model_dump(mode="json"),
        "acceleration_filter_hz": acceleration_filter_hz,
        "axes": list(JOINT_NAMES),
    }
    return LoopClosed(true, wrong, ident, peak, ratio, indep, conditions)
