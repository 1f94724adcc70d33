"""Speed of the main job: ``scaralab reproduce`` (the paper reproduction) warm, full and ``--quick``.

Each case runs ``python -m scaralab reproduce [--quick] --out <tmp>`` as a subprocess (this checkout's ``src/`` on
``PYTHONPATH``): once untimed, so the numba disk cache is filled, then ``REPEATS`` timed runs of the whole process
(start-up, every simulation, figures, report, metrics and saved runs). The simulation share is read from the
written ``metrics.json`` (``wall_time_s``).

Targets (issue "the paper reproduced"): warm full reproduction < 60 s, ``--quick`` < 15 s on 2 cores.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REPEATS = 3
TARGETS_S = {"full": 60.0, "quick": 15.0}


def _once(args: list[str], out: Path) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "scaralab", "reproduce", *args, "--out", str(out)],
        check=True,
        env=env,
        cwd=ROOT,
        capture_output=True,
    )
    wall = time.perf_counter() - t
    sim = json.loads((out / "metrics.json").read_text())["wall_time_s"]
    return wall, sim


def run() -> dict:
    results = {}
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for case, args in (("quick", ["--quick"]), ("full", [])):
            out = Path(tmp) / case
            _once(args, out)  # fills the compiled-code cache
            walls, sims = [], []
            for _ in range(REPEATS):
                w, s = _once(args, out)
                walls.append(w)
                sims.append(s)
            med = statistics.median(walls)
            passed = med < TARGETS_S[case]
            ok = ok and passed
            results[case] = {
                "median_s": med,
                "min_s": min(walls),
                "max_s": max(walls),
                "repeats": REPEATS,
                "samples_s": walls,
                "simulation_median_s": statistics.median(sims),
                "target_s": TARGETS_S[case],
                "pass": passed,
            }
    return {"benchmark": "reproduce", "results": results, "pass": ok}
