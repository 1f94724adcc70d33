"""The workflow's heavier steps: an outside plant, an excitation design, an identification.

Cases (median, min and max seconds of ``REPEATS`` timed calls after one untimed warm-up):

* ``outside_engine_plant`` — ``scaralab.sim.simulate_with_plant`` of ``scenarios/ct_ideal.toml`` shortened to 0.5 s
  (2000 servo samples, 8000 ticks) against scaralab's own plant written as an outside one (the plant a test uses
  to prove the loop equals the engine); beside it the compiled ``simulate`` of the same scenario: what driving the
  controller from Python, one tick at a time, costs (``per_tick_us``).
* ``outside_mujoco`` — the same against MuJoCo (``examples/mujoco_plant.py``), when the crosscheck extra is
  installed.
* ``excitation`` — ``design_excitation`` of the paper robot (10 s period, 5 harmonics, margin 0.9, seed 0).
* ``identify`` — ``identify`` on a 3-period closed-loop run of that excitation (30 s at 4 kHz, 120 000 samples per
  axis), the first period skipped.

No targets: the figures are reported.
"""

from __future__ import annotations

import dataclasses
import runpy
import statistics
import time
from pathlib import Path

import numpy as np

import scaralab

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REPEATS = 5


def _time(fn, repeats=REPEATS) -> dict:
    fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return {"median_s": statistics.median(samples), "min_s": min(samples), "max_s": max(samples), "samples_s": samples}


def run() -> dict:
    from scaralab.identification import identify, log_from_result
    from scaralab.sim.outside import EnginePlant, simulate_with_plant
    from scaralab.trajectory.excitation import design_excitation

    out: dict = {}
    sc = scaralab.load_scenario(HERE / "scenarios" / "ct_ideal.toml")
    sc = dataclasses.replace(sc, duration=0.5)
    ticks = int(round(0.5 / sc.servo.base_period))
    out["outside_engine_plant"] = _time(lambda: simulate_with_plant(sc, EnginePlant(sc)))
    out["compiled_same_scenario"] = _time(lambda: scaralab.simulate(sc))
    out["outside_engine_plant"]["per_tick_us"] = out["outside_engine_plant"]["median_s"] / ticks * 1e6
    try:
        import mujoco  # noqa: F401

        example = runpy.run_path(str(ROOT / "examples" / "mujoco_plant.py"))
        msc = example["mujoco_scenario"](sc)
        out["outside_mujoco"] = _time(
            lambda: simulate_with_plant(msc, example["MujocoPlant"](msc.robot, msc.servo.base_period))
        )
        out["outside_mujoco"]["per_tick_us"] = out["outside_mujoco"]["median_s"] / ticks * 1e6
    except ImportError:
        out["outside_mujoco"] = {"skipped": "the crosscheck extra (mujoco) is not installed"}
    robot = scaralab.paper_robot()
    design = None

    def excite():
        nonlocal design
        design = design_excitation(robot, duration=10.0, harmonics=5, periods=3, seed=0)

    out["excitation"] = _time(excite, repeats=3)
    out["excitation"]["condition"] = float(design.condition)
    res = scaralab.simulate(scaralab.Scenario(robot=robot, trajectory=design.trajectory))
    log = log_from_result(res, robot, current_noise=0.02, rng=np.random.default_rng(0))
    out["identify"] = _time(lambda: identify(log, robot, period=10.0, skip=10.0))
    out["identify"]["samples_per_axis"] = int(log.t.size)
    return out
