"""Write examples/logs/drive_export.csv: a short drive export in a drive's own units, for docs/identification.md.

A 2 s periodic excitation of the paper robot (``design_excitation``, seed 0) is simulated with realistic sensors;
the encoder readings are written as counts (4·10⁶ counts/rev on the rotary axes, 10⁷ counts/m on Z) and the
measured winding currents as amps, at 500 Hz, under the column names a drive export might use (``time_us``,
``<axis>_pos``, ``<axis>_iq``). The docs' conversion snippet turns it back into a scaralab drive log.

    PYTHONPATH=src python tools/make_drive_export_example.py
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

import scaralab
from scaralab.io.excitation_file import save_excitation
from scaralab.trajectory.excitation import design_excitation

OUT = Path(__file__).resolve().parents[1] / "examples" / "logs" / "drive_export.csv"
COUNTS = {"shoulder": 4e6 / (2 * np.pi), "elbow": 4e6 / (2 * np.pi), "wrist": 4e6 / (2 * np.pi), "z": 1e7}


def main() -> None:
    robot = scaralab.paper_robot()
    design = design_excitation(robot, duration=2.0, harmonics=3, seed=0)
    tmp = OUT.with_suffix(".scenario.toml")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    save_excitation(design, tmp)
    try:
        result = scaralab.simulate(scaralab.load_scenario(tmp))
    finally:
        tmp.unlink()
    step = max(1, round(2e-3 / float(result.t[1] - result.t[0])))  # 500 Hz
    rows = range(0, result.t.size, step)
    header = ["time_us"] + [f"{a}_{k}" for a in COUNTS for k in ("pos", "iq")]
    with OUT.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for i in rows:
            row = [f"{result.t[i] * 1e6:.0f}"]
            for j, per in enumerate(COUNTS.values()):
                row += [f"{np.round(result.q_meas[i, j] * per):.0f}", f"{result.current[i, j]:.5f}"]
            w.writerow(row)


if __name__ == "__main__":
    main()
