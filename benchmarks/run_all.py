"""Run the benchmarks and write one JSON result per benchmark into ``benchmarks/results/``.

    python benchmarks/run_all.py             # every benchmarks/bench_*.py
    python benchmarks/run_all.py dynamics    # only bench_dynamics.py

Each ``bench_<name>.py`` defines ``run() -> dict``; its result is stored with machine information as
``results/<name>.json`` (overwritten on each run).
"""

from __future__ import annotations

import datetime as _dt
import importlib.util
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"

# Benchmark the checkout this file sits in: its src/ goes first on sys.path, so neither a missing install nor an
# editable install of another checkout decides which scaralab is timed (the path is recorded in each result).
if (ROOT / "src" / "scaralab").is_dir():
    sys.path.insert(0, str(ROOT / "src"))


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _git_revision() -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True, text=True, timeout=10
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def machine_info() -> dict:
    import numba
    import numpy

    import scaralab

    return {
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "scaralab_path": str(Path(scaralab.__file__).resolve().parent),
        "git_revision": _git_revision(),
    }


def discover() -> dict[str, Path]:
    return {p.stem[len("bench_") :]: p for p in sorted(HERE.glob("bench_*.py"))}


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str]) -> int:
    available = discover()
    names = [a for a in argv if not a.startswith("--")]  # options (e.g. --fresh-clone) are each benchmark's own
    wanted = names or list(available)
    unknown = [w for w in wanted if w not in available]
    if unknown:
        print(f"unknown benchmark(s) {unknown}; available: {sorted(available)}", file=sys.stderr)
        return 2
    RESULTS.mkdir(exist_ok=True)
    info = machine_info()
    ok = True
    for name in wanted:
        print(f"running {name} ...", flush=True)
        result = _load(name, available[name]).run()
        result["machine"] = info
        out = RESULTS / f"{name}.json"
        out.write_text(json.dumps(result, indent=2) + "\n")
        for case, r in result.get("results", {}).items():
            verdict = "" if "pass" not in r else ("  PASS" if r["pass"] else "  FAIL")
            print(
                f"  {case:18s} n={r.get('n_states', '?'):>8}  median {r['median_s']:.4f} s  "
                f"(min {r['min_s']:.4f}, max {r['max_s']:.4f}){verdict}"
            )
        print(f"  -> {out.relative_to(ROOT)}")
        ok = ok and result.get("pass", True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
