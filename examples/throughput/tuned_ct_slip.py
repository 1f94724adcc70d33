"""Why computed torque tuned to the default spec slips the wafer on a z stroke at every speed (docs/throughput.md,
"The controllers compared at equal robustness").

The lower into chamber_a of fab.toml (the arm held still while z moves) is run at 1×, 4× and 16× its planned
duration with computed torque tuned by ``scaralab.tune`` (as ``scaralab throughput --compare`` tunes it) and with
Table 2's computed torque, under the example scenario's realistic conditions, with ideal sensors (no encoder
quantisation, the exact velocity), and without the model error. Prints the gains and, per case, the peak slip ratio
(the wafer's acceleration in the plane over the slip limit), the rule broken ("" none) and the peak current ratio.

    .venv/bin/python examples/throughput/tuned_ct_slip.py      # about a minute on 2 cores (the tuning cached)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from scaralab.cycle import MoveRunner, ThroughputSpec, controller_servo, moves_of, tuned_controllers
from scaralab.io import load_scenario
from scaralab.io.stations_file import load_stations
from scaralab.sim.conditions import Mismatch
from scaralab.trajectory import plan_transfer

HERE = Path(__file__).resolve().parent


def main() -> None:
    stations, options = load_stations(HERE.parent / "stations" / "fab.toml")
    sc = load_scenario(HERE / "scenario.toml")
    spec = ThroughputSpec()
    servos, _ = tuned_controllers(sc, cache=True, controllers=("computed_torque",))
    gains = {"tuned": servos["computed_torque"], "Table 2": controller_servo("computed_torque", sc.robot, sc.servo)}
    plan = plan_transfer(sc.robot, stations, "pick foup1, place chamber_a", wafer=spec.wafer, options=options)
    move = next(m for m in moves_of(plan.trajectory) if m.label == "place chamber_a / lower")
    for name, servo in gains.items():
        ct = servo.computed_torque
        print(f"{name}: ωn = " + ", ".join(f"{a.natural_frequency:.0f}" for a in ct.as_tuple()) + " rad/s")
        for cond, update in (("realistic", {}), ("ideal sensors", {"ideal_sensors": True, "ideal_velocity": True})):
            for error, mismatch in (("model error", sc.mismatch), ("no model error", Mismatch())):
                run = dataclasses.replace(sc, servo=servo, conditions=sc.conditions.model_copy(update=update),
                                          mismatch=mismatch)  # fmt: skip
                cands = MoveRunner(run, spec, move).run(np.array([1.0, 4.0, 16.0]))
                cells = ", ".join(f"{c.scale:g}×: slip {c.slip_ratio:.2f} {c.reason or 'ok'}" for c in cands)
                print(f"  {cond}, {error}: {cells}")


if __name__ == "__main__":
    main()
