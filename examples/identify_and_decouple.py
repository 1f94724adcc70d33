"""The loop closed: a 20 % wrong model, an excitation, identification from the drive log, and decoupling again.

The decoupled cascade's gain over the independent one falls with the error of its model. This example starts the
controller's model 20 % wrong, designs an excitation for the paper robot (``design_excitation``), runs it on the
true robot with realistic sensors and drives, identifies the base parameters from the log (encoder positions and
noisy winding currents), and runs the paper's moves with the wrong, the identified and the exact model
(``scaralab.experiments.identification.close_the_loop``; ``docs/identification.md``).

    python examples/identify_and_decouple.py [model_error]
"""

from __future__ import annotations

import sys
import time

import numpy as np

import scaralab
from scaralab.experiments.identification import MODELS, close_the_loop
from scaralab.trajectory.excitation import design_excitation


def run(model_error: float = 0.2, *, periods: int = 3, seed: int = 0):
    robot = scaralab.paper_robot()
    design = design_excitation(robot, duration=10.0, harmonics=5, periods=periods, seed=seed)
    return design, close_the_loop(
        robot, design.trajectory, period=design.trajectory.period, periods=periods, model_error=model_error, seed=seed
    )


if __name__ == "__main__":
    error = float(sys.argv[1]) if len(sys.argv) > 1 else 0.2
    wall = time.perf_counter()
    design, lc = run(error)
    print(f"excitation: condition number {design.condition:.0f} (from {design.initial_condition:.0f}), "
          f"{lc.conditions['excitation_periods']} periods of {lc.conditions['period_s']:g} s")  # fmt: skip
    ident = lc.identification
    print(f"torque fit: RMS error {', '.join(f'{p:.2f}' for p in ident.fit.percent)} % of the RMS torque")
    for move, peaks in lc.peak_error.items():
        print(f"\n{move}: decoupled cascade's peak error [µrad] and ratio independent ÷ decoupled (θS, θE, θW)")
        for name in MODELS:
            err = np.round(peaks[name][:3] * 1e6, 1)
            ratio = np.round(lc.ratio[move][name][:3], 1)
            print(f"  {name:>10} model: {err}   ratio {ratio}")
    print(f"\n{time.perf_counter() - wall:.1f} s")
