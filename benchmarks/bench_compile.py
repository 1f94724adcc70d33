"""Compile time: what a newcomer and CI wait for (issue "control laws as plug-ins").

Each case runs in a fresh subprocess with an empty ``NUMBA_CACHE_DIR`` (a new machine, as far as numba knows):

* ``variants`` — one short run per case, in one process, in this order, each timed (the first pays for the shared
  kernels: dynamics, blocks, metrics); then the same runs in a second process, which loads them from the cache:
  - ``independent/ideal``: the cascade on the ideal plant (the first loop variant: it compiles the plant too);
  - ``computed_torque/ideal``, ``dob/ideal``: another law's loop variant (the plant already compiled);
  - ``independent/realistic``, ``computed_torque/realistic``, ``dob/realistic``: a second plant model (simulated
    windings and friction) for laws already compiled: the plant model is a run-time argument of the loop, so these
    compile nothing (the time is the run's);
  - ``independent/realistic+safety``: the safety variant of the loop (and the safety form of the plant).
* ``reproduce_quick`` — ``scaralab reproduce --quick`` as a subprocess on an empty cache (every compile it needs),
  wall time; target ≤ 120 s on 2 cores.

The fresh clone's test command (``make test`` in a new clone with a new virtual environment) is timed by CI on every
submission and recorded in the closing notes; run it by hand with ``--fresh-clone``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REPRODUCE_TARGET_S = 120.0
TEST_COMMAND_TARGET_S = 360.0

_CASES = """
import json, sys, time
import numpy as np
import scaralab
from scaralab.control import ServoConfig
from scaralab.sim import Scenario, Safety
from scaralab.sim.conditions import Conditions
from scaralab.trajectory import TimeLaw, joint_move

robot = scaralab.paper_robot()
move = joint_move(robot, [0, 0, 0, 0.1], [0.5, 0.3, -0.2, 0.12], law=TimeLaw.QUINTIC, duration=0.1)
ideal = Conditions(ideal_sensors=True, ideal_velocity=True, friction=False)
real = Conditions(ideal_sensors=False, ideal_velocity=False, friction=True, delay_samples=1)
out = {}
for name, law, cond, ideal_current, safety in (
    ("independent/ideal", "independent", ideal, True, None),
    ("computed_torque/ideal", "computed_torque", ideal, True, None),
    ("dob/ideal", "dob", ideal, True, None),
    ("independent/realistic", "independent", real, False, None),
    ("computed_torque/realistic", "computed_torque", real, False, None),
    ("dob/realistic", "dob", real, False, None),
    ("independent/realistic+safety", "independent", real, False, Safety()),
):
    sc = Scenario(robot, move, servo=ServoConfig(law=law, ideal_current_loop=ideal_current), conditions=cond,
                  duration=0.12, safety=safety)
    t = time.perf_counter()
    scaralab.simulate(sc)
    out[name] = time.perf_counter() - t
print(json.dumps(out))
"""


def _fresh_env(cache: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT / "src")}
    return env


def _variants() -> dict:
    with tempfile.TemporaryDirectory() as cache:
        runs = []
        for _ in range(2):  # cold (compiles), then warm (loads the cache)
            out = subprocess.run([sys.executable, "-c", _CASES], env=_fresh_env(cache), capture_output=True,
                                 text=True, check=True)  # fmt: skip
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return {"cold_s": runs[0], "warm_s": runs[1]}


def _reproduce_quick() -> dict:
    scaralab = Path(sys.executable).with_name("scaralab")
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        subprocess.run([str(scaralab), "reproduce", "--quick", "--out", str(Path(out) / "rep")], env=_fresh_env(cache),
                       capture_output=True, text=True, check=True)  # fmt: skip
        wall = time.perf_counter() - t
    return {"wall_s": wall, "target_s": REPRODUCE_TARGET_S, "meets_target": wall <= REPRODUCE_TARGET_S}


def _fresh_clone() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        clone = Path(tmp) / "clone"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        t = time.perf_counter()
        proc = subprocess.run(["make", "test"], cwd=clone, capture_output=True, text=True)
        wall = time.perf_counter() - t
    tail = proc.stdout.strip().splitlines()[-1:] if proc.stdout else []
    return {"wall_s": wall, "exit": proc.returncode, "last_line": tail, "target_s": TEST_COMMAND_TARGET_S}


def run() -> dict:
    out = {"variants": _variants(), "reproduce_quick": _reproduce_quick()}
    if "--fresh-clone" in sys.argv:
        out["fresh_clone_make_test"] = _fresh_clone()
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
