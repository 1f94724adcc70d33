"""Re-running one sample of a finished (or interrupted) sweep: its scenario file and its full result.

``rerun(DIR, ID)`` rebuilds the sweep from the copy of the sweep file kept in DIR's manifest (refusing if the base
scenario or a file it names changed since), writes the sample's scenario as a self-contained file (the robot
inline, file paths absolute) — which ``scaralab simulate`` runs to the same result — simulates it and saves
``result.npz``.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from pathlib import Path

from ..io.robot_file import write_table
from ..io.scenario_file import robot_of, scenario_from_dict
from ..sim.result import SimulationResult
from ..sim.simulate import SimulationDiverged, simulate
from .apply import ScenarioFactory
from .spec import SweepSpec, design, sweep_from_dict
from .store import SweepFolderError, describe_changes, load_manifest

__all__ = ["rerun", "RerunResult", "spec_of_folder"]


@dataclass(frozen=True)
class RerunResult:
    sample: int
    scenario_file: Path
    result_file: Path
    result: SimulationResult
    diverged: str = ""


def spec_of_folder(folder: str | os.PathLike) -> SweepSpec:
    """The sweep a folder was made by (from its manifest), checked against the files it names."""
    folder = Path(folder)
    manifest = load_manifest(folder)
    source = manifest.get("source")
    raw = manifest["identity"]["sweep"]
    base = manifest.get("base_dir") or (Path(source).parent if source else folder)
    spec = sweep_from_dict(raw, base=base, source=source)
    if spec.hash != manifest.get("hash"):
        changes = describe_changes(manifest["identity"], spec.identity())
        raise SweepFolderError(
            f"{folder}: the files of this sweep changed since it ran, so its samples cannot be rebuilt:\n  "
            + "\n  ".join(changes or ["(the content hash differs)"])
        )
    return spec


def _self_contained(data: dict, factory: ScenarioFactory) -> dict:
    """The scenario table with the robot inline and every other file path absolute."""
    data = copy.deepcopy(data)
    if "record" not in data.get("robot", {}):
        data["robot"] = {"record": robot_of(data, base=factory.base_dir).to_dict()}
    for table in (data.get("servo", {}).get("outer") or {}).values():
        if isinstance(table, dict) and "file" in table:
            table["file"] = str((factory.base_dir / table["file"]).resolve())
    return data


def rerun(folder: str | os.PathLike, sample: int, out: str | os.PathLike | None = None) -> RerunResult:
    """Write sample ``sample``'s scenario file and full result into ``out`` (default DIR/rerun/sample-<ID>)."""
    folder = Path(folder)
    spec = spec_of_folder(folder)
    if isinstance(sample, bool) or not isinstance(sample, int) or not 0 <= sample < spec.total:
        raise ValueError(f"sample = {sample!r}: must be an id from 0 to {spec.total - 1} (this sweep's samples)")
    plan = design(spec, [sample])
    factory = ScenarioFactory(spec)
    target = Path(out) if out is not None else folder / "rerun" / f"sample-{sample}"
    target.mkdir(parents=True, exist_ok=True)
    data = _self_contained(factory.data(plan.row(sample), seed=plan.seed(sample)), factory)
    data["name"] = f"{spec.name}-sample-{sample}"
    scenario_file = write_table(target / "scenario.toml", data)
    scenario = scenario_from_dict(data, base=target)
    diverged = ""
    try:
        result = simulate(scenario)
    except SimulationDiverged as exc:
        result, diverged = exc.result, str(exc)
    result_file = result.save(target / "result.npz")
    return RerunResult(sample, scenario_file, result_file, result, diverged)
