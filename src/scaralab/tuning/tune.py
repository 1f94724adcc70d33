"""``scaralab.tune``: a scenario's controller tuned to a specification, its certificate, and the tuned scenario file."""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np

from ..analysis.loops import loop_analysis
from ..control.servo import ServoConfig
from ..errors import ScaralabError
from ..model.records import JOINT_NAMES
from ..sim.batch import map_forked
from ..sim.simulate import Scenario
from .hinf_family import hinf_family, scenario_outer
from .plants import LoopMetrics, LoopSet, Plant, plant_set, scenario_parts
from .spec import PlantSet, TuningSpec
from .tuner import (
    Family,
    TuningInfeasible,
    cascade_family,
    computed_torque_family,
    conditions_for,
    constraint_values,
    dob_family,
    search,
)

__all__ = ["tune", "certify", "TuningResult", "Certificate", "TuningInfeasible", "NoTuningFamily", "tuned_scenario",
           "write_tuned_scenario", "TUNABLE_LAWS"]  # fmt: skip

#: the laws with a tuning family (tuner.py), and the family that tunes each
_FAMILIES = {
    "independent": cascade_family,
    "decoupled_feedforward": cascade_family,
    "computed_torque": computed_torque_family,
    "dob": dob_family,
}
TUNABLE_LAWS = tuple(_FAMILIES)

#: what the search demands beyond the spec on its grid (its margins are read off a 360-point grid by linear
#: interpolation; the exact analysis of the certificate differs from them by up to these on a sharp resonance,
#: tests/test_tuning.py), so that the exact check passes where the grid does
GRID_ALLOWANCE = {"gm_db": 0.3, "pm_deg": 1.0, "ms": 0.02}


class NoTuningFamily(ScaralabError, ValueError):
    """The law has no tuning family yet (tune names the laws that have one)."""


@dataclasses.dataclass(frozen=True)
class Binding:
    """The constraint closest to its limit on one axis, where it binds."""

    axis: str
    constraint: str
    value: float
    limit: float
    plant: str


@dataclasses.dataclass(frozen=True)
class Certificate:
    """The tuned loops checked by the exact loop analysis (:func:`scaralab.analysis.loops.loop_analysis`) at every
    plant of the set and at the poses between its grid points (the midpoints of the elbow and wrist grids, at every
    payload and inertia error): the worst margins per axis over all of them, and pass/fail against the spec."""

    plants_checked: int
    between_grid_points: int
    min_gain_margin_db: dict[str, float]
    min_phase_margin_deg: dict[str, float]
    min_delay_margin_s: dict[str, float]
    max_peak_sensitivity: dict[str, float]
    unstable: tuple[str, ...]
    failures: tuple[str, ...]
    wall_s: float

    @property
    def passed(self) -> bool:
        return not self.failures and not self.unstable


@dataclasses.dataclass(frozen=True)
class TuningResult:
    """What :func:`tune` found: the tuned servo configuration, the family's parameters per axis, the loops on every
    plant of the set (grid margins), the binding constraint per axis, the objective and the certificate."""

    law: str
    spec: TuningSpec
    config: ServoConfig
    family: Family
    parameters: list[dict]
    plants: list[Plant]
    metrics: LoopMetrics
    binding: list[Binding]
    objective: dict[str, float]
    evaluations: int
    wall_s: float
    certificate: Certificate | None = None
    #: read back from the tuning cache (:mod:`scaralab.tuning.cache`); the wall times are those of the run that
    #: computed it
    from_cache: bool = False

    def to_dict(self) -> dict:
        """Plain data (JSON): the spec, the per-axis rows, the per-plant margins, the objective, the certificate."""
        m = self.metrics

        def num(x):
            x = float(x)
            return None if math.isnan(x) else (("inf" if x > 0 else "-inf") if math.isinf(x) else x)

        plants = []
        for i, p in enumerate(self.plants):
            plants.append({
                "elbow_deg": p.elbow_deg, "wrist_deg": p.wrist_deg, "payload_kg": p.payload_kg,
                "inertia_error": p.inertia_error, "stable": bool(m.stable[i]),
                **{f"{n}": {"gm_db": num(m.gm_db[i, j]), "pm_deg": num(m.pm_deg[i, j]), "dm_s": num(m.dm_s[i, j]),
                            "ms": num(m.ms[i, j]), "compliance": num(m.compliance[i, j]),
                            "bandwidth_hz": num(m.bandwidth[i, j] / (2 * math.pi))}
                   for j, n in enumerate(JOINT_NAMES)},
            })  # fmt: skip
        cert = None
        if self.certificate is not None:
            c = self.certificate
            cert = {"passed": c.passed, "plants_checked": c.plants_checked,
                    "between_grid_points": c.between_grid_points,
                    "min_gain_margin_db": {k: num(v) for k, v in c.min_gain_margin_db.items()},
                    "min_phase_margin_deg": {k: num(v) for k, v in c.min_phase_margin_deg.items()},
                    "min_delay_margin_s": {k: num(v) for k, v in c.min_delay_margin_s.items()},
                    "max_peak_sensitivity": {k: num(v) for k, v in c.max_peak_sensitivity.items()},
                    "unstable": list(c.unstable), "failures": list(c.failures), "wall_s": c.wall_s}  # fmt: skip
        return {
            "law": self.law,
            "spec": self.spec.to_dict(),
            "axes": [{k: (num(v) if isinstance(v, float) else v) for k, v in r.items()} for r in self.rows()],
            "objective": {k: (num(v) if isinstance(v, float) else v) for k, v in self.objective.items()},
            "evaluations": self.evaluations,
            "wall_s": self.wall_s,
            "plants": plants,
            "certificate": cert,
        }

    def rows(self) -> list[dict]:
        """One row per axis: the tuned gains' parameters, the worst margins on the set, the binding constraint."""
        m = self.metrics
        out = []
        for j, name in enumerate(JOINT_NAMES):
            b = self.binding[j]
            out.append({
                "axis": name,
                **self.parameters[j],
                "min GM [dB]": float(np.min(m.gm_db[:, j])),
                "min PM [deg]": float(np.min(m.pm_deg[:, j])),
                "min delay margin [ms]": 1e3 * float(np.min(m.dm_s[:, j])),
                "max M_s": float(np.max(m.ms[:, j])),
                "peak compliance": float(np.max(m.compliance[:, j])),
                "min bandwidth [Hz]": float(np.nanmin(m.bandwidth[:, j])) / (2 * math.pi),
                "binding": f"{b.constraint} {b.value:.3g} (limit {b.limit:.3g}) at {b.plant}",
            })  # fmt: skip
        return out


def _binding(m: LoopMetrics, spec: TuningSpec, plants: list[Plant]) -> list[Binding]:
    cv = constraint_values(m, spec)
    out = []
    for j, name in enumerate(JOINT_NAMES):
        a = spec.axis(j)
        limits = {"gain margin [dB]": a.min_gain_margin_db, "phase margin [deg]": a.min_phase_margin_deg,
                  "delay margin [s]": a.min_delay_margin_s, "peak sensitivity M_s": a.max_peak_sensitivity}  # fmt: skip
        best = None
        for cname, lim in limits.items():
            if cname == "delay margin [s]" and lim == 0.0:
                continue
            slack = cv[cname][:, j]
            # relative slack, so that dB, degrees and M_s compare
            rel = slack / max(abs(lim), 1e-12)
            i = int(np.argmin(rel))
            if best is None or rel[i] < best[0]:
                value = lim + slack[i] if cname != "peak sensitivity M_s" else lim - slack[i]
                best = (rel[i], Binding(name, cname, float(value), float(lim), plants[i].label))
        out.append(best[1])
    return out


def _tightened(spec: TuningSpec) -> TuningSpec:
    axes = {}
    for name, a in zip(JOINT_NAMES, spec.as_tuple()):
        axes[name] = a.model_copy(update={
            "min_gain_margin_db": a.min_gain_margin_db + GRID_ALLOWANCE["gm_db"],
            "min_phase_margin_deg": min(a.min_phase_margin_deg + GRID_ALLOWANCE["pm_deg"], 89.0),
            "max_peak_sensitivity": max(a.max_peak_sensitivity - GRID_ALLOWANCE["ms"], 1.0 + 1e-6),
        })  # fmt: skip
    return spec.model_copy(update=axes)


def tune(scenario: Scenario, spec: TuningSpec | None = None, *, law: str | None = None, certify_result: bool = True,
         frequencies=None, workers: int | None = None, cache=None, schedule: bool = False,
         outer_loops: str | None = None, progress=None) -> TuningResult:  # fmt: skip
    """Tune ``scenario``'s controller (or the law ``law`` on its robot) to ``spec`` (default :class:`TuningSpec`)
    at every plant of the spec's set: the tuned :class:`ServoConfig` with the loops on every plant, the binding
    constraint per axis and (``certify_result``) the exact certificate. :class:`TuningInfeasible` names the binding
    constraint and the best value reachable where no gains of the law's family meet the spec;
    :class:`NoTuningFamily` where the law has no family. ``workers``: the certificate's processes (:func:`certify`).
    ``cache``: a folder (or True: the default one) to keep the result in and read it back from while nothing it
    depends on has changed (:mod:`scaralab.tuning.cache`); None: always computed. ``schedule``: a cascade law's speed
    loop with a gain schedule over the pose (speed gains ∝ M̂_jj(q), :func:`~scaralab.tuning.tuner.cascade_family`).
    ``outer_loops``: computed torque's outer loops to tune, ``"pid"`` or ``"hinf"`` (the tuner's H∞ family); None:
    the scenario's (H∞ where all its state-space outer loops are H∞ designs, else its PID). ``progress(stage, done,
    total)``, if given, is called as the work goes on: "plant sides" (done of total plants built), "search" (done
    candidates evaluated, total 0: not known ahead), "certificate" (0 of 1, then 1 of 1), "cache" (1 of 1: read
    back).
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: must be a Scenario, not {type(scenario).__name__}")
    spec = TuningSpec() if spec is None else spec
    if not isinstance(spec, TuningSpec):
        raise ValueError(f"spec: must be a TuningSpec, not {type(spec).__name__}")
    servo, robot, nominal, cond = scenario_parts(scenario)
    name = servo.law if law is None else law
    if name not in _FAMILIES:
        raise NoTuningFamily(
            f"law {name!r} has no tuning family yet; the laws tune() can tune: {', '.join(TUNABLE_LAWS)}"
        )
    # computed torque whose outer loops are H∞ (every state-space loop labelled "hinf"): the H∞ family
    # (tuning/hinf_family.py); other state-space outer loops have no family
    if outer_loops not in (None, "pid", "hinf"):
        raise ValueError(f"outer_loops = {outer_loops!r}: must be None (the scenario's), 'pid' or 'hinf'")
    if outer_loops is not None and name != "computed_torque":
        raise ValueError(f"outer_loops = {outer_loops!r}: computed torque's outer loops; law {name!r} has none")
    outer = [o for o in servo.outer.as_tuple() if o is not None] if name == "computed_torque" else []
    hinf = outer_loops == "hinf" or (outer_loops is None and bool(outer) and all(o.label == "hinf" for o in outer))
    if outer_loops == "pid":
        outer = []
        servo = servo.model_copy(update={"outer": type(servo.outer)()})
    if outer and not hinf:
        raise NoTuningFamily("computed torque with state-space outer loops other than H∞ has no tuning family: "
                             "tune() tunes its PID or H∞ (kind = \"hinf\") outer loops")  # fmt: skip
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: tuning needs motor data")
    t0 = time.perf_counter()
    base = servo.model_copy(update={"law": name, "params": None}) if name != servo.law else servo
    plants = plant_set(robot, spec.plants)
    if schedule and _FAMILIES[name] is not cascade_family:
        raise ValueError(f"schedule = True: a gain schedule over the pose is tuned for the cascade laws "
                         f"(independent, decoupled_feedforward), not for law {name!r}")  # fmt: skip
    cond_t, delay = conditions_for(spec, cond)
    if schedule:
        family = cascade_family(base, robot, plants, spec, schedule_nominal=nominal)
    elif hinf:
        family = hinf_family(base, nominal, plants, spec, delay)
    else:
        family = _FAMILIES[name](base, robot, plants, spec)

    def compute() -> TuningResult:
        seed_cfg = family.config(np.full(4, family.lo), family.shapes[0])
        report = progress if progress is not None else (lambda stage, done, total: None)
        loops = LoopSet(seed_cfg, nominal, plants, cond_t, delay, frequencies,
                        progress=lambda k, n: report("plant sides", k, n))  # fmt: skip
        found = search(loops, family, _tightened(spec), progress=lambda n: report("search", n, 0))
        m = found.metrics  # the loops of found.config on every plant (the search's last evaluation)
        objective = {
            "kind": spec.objective,
            **{f"{n} peak compliance": float(np.max(m.compliance[:, j])) for j, n in enumerate(JOINT_NAMES)},
            **{f"{n} min bandwidth [Hz]": float(np.nanmin(m.bandwidth[:, j])) / (2 * math.pi)
               for j, n in enumerate(JOINT_NAMES)},
        }  # fmt: skip
        params = [family.describe(found.scales, found.shapes[j])[j] for j in range(4)]
        result = TuningResult(name, spec, found.config, family, params, plants, m, _binding(m, spec, plants), objective,
                              found.evaluations, time.perf_counter() - t0)  # fmt: skip
        if certify_result:
            report("certificate", 0, 1)
            result = dataclasses.replace(result, certificate=certify(result, scenario, workers=workers))
            report("certificate", 1, 1)
        return result

    if cache is None or cache is False:
        return compute()
    from . import cache as _cache

    folder = _cache.cache_folder(cache)
    law_key = name + (" scheduled" if schedule else "") + (" hinf" if hinf else "")
    key = _cache.tuning_key(law_key, spec, base, robot, nominal, cond, frequencies)
    with _cache.entry_lock(folder, key):  # a second process tuning the same waits, then reads it
        entry = _cache.load_entry(folder, key)
        if entry is not None and (entry["certificate"] is not None or not certify_result):
            if progress is not None:
                progress("cache", 1, 1)
            return TuningResult(name, spec, entry["config"], family, entry["parameters"], plants, entry["metrics"],
                                entry["binding"], entry["objective"], entry["evaluations"], entry["wall_s"],
                                entry["certificate"] if certify_result else None, from_cache=True)  # fmt: skip
        result = compute()
        _cache.store_entry(folder, key, {
            "config": result.config, "parameters": result.parameters, "metrics": result.metrics,
            "binding": result.binding, "objective": result.objective, "evaluations": result.evaluations,
            "wall_s": result.wall_s, "certificate": result.certificate,
        })  # fmt: skip
    return result


def _between(plants: PlantSet) -> PlantSet:
    """The midpoints of the pose grid (elbow and wrist), at the same payloads and inertia errors."""

    def mids(v):
        v = sorted(v)
        return tuple(0.5 * (a + b) for a, b in zip(v[:-1], v[1:])) or tuple(v)

    return plants.model_copy(update={"elbow_deg": mids(plants.elbow_deg), "wrist_deg": mids(plants.wrist_deg)})


def _exact_margins(task) -> list[tuple[float, float, float, float]] | None:
    """The exact loop analysis of one plant: per axis (worst GM [dB] of the upper and lower margins, PM [°], delay
    margin [s], M_s), or None where the closed loop is unstable."""
    config, robot, q, cond, nominal, delay = task
    # the loop must be stable without the Coulomb/Stribeck friction: the friction's rest evaluation is not needed
    la = loop_analysis(config, robot, q, conditions=cond, nominal=nominal, delay_samples=delay, friction_check=False)
    if not la.stable:
        return None
    out = []
    for n in JOINT_NAMES:
        ax = la.axes[n]
        gm = ax.margins.gain_margin_db
        lgm = ax.margins.lower_gain_margin
        if not math.isnan(lgm):
            gm = min(gm, -20.0 * math.log10(lgm))
        out.append((gm, ax.margins.phase_margin_deg, ax.margins.delay_margin_s, ax.peak_sensitivity))
    return out


def spec_failures(worst: dict[str, dict[str, float]], spec: TuningSpec, *, resolution: dict | None = None) -> list[str]:
    """The spec's margins that ``worst`` misses: ``worst`` maps "gm" [dB], "pm" [°], "ms" and optionally "dm" [s]
    to {axis: worst value}; ``resolution`` (keys gm_db, pm_deg, ms_rel) lets a measured value fall short by that
    much (a measurement's resolution)."""
    r = {"gm_db": 0.0, "pm_deg": 0.0, "ms_rel": 0.0, **(resolution or {})}
    out = []
    for j, n in enumerate(JOINT_NAMES):
        a = spec.axis(j)
        if n in worst["gm"] and worst["gm"][n] < a.min_gain_margin_db - r["gm_db"]:
            out.append(f"{n}: gain margin {worst['gm'][n]:.3g} dB < {a.min_gain_margin_db:g} dB")
        if n in worst["pm"] and worst["pm"][n] < a.min_phase_margin_deg - r["pm_deg"]:
            out.append(f"{n}: phase margin {worst['pm'][n]:.3g} deg < {a.min_phase_margin_deg:g} deg")
        if "dm" in worst and n in worst["dm"] and worst["dm"][n] < a.min_delay_margin_s:
            out.append(f"{n}: delay margin {worst['dm'][n]:.3g} s < {a.min_delay_margin_s:g} s")
        if n in worst["ms"] and worst["ms"][n] > a.max_peak_sensitivity * (1.0 + r["ms_rel"]):
            out.append(f"{n}: M_s {worst['ms'][n]:.3g} > {a.max_peak_sensitivity:g}")
    return out


def certify(result: TuningResult, scenario: Scenario, *, workers: int | None = None) -> Certificate:
    """Check ``result``'s loops by the exact loop analysis at every plant of its set and between its grid points
    (:class:`Certificate`); ``workers``: processes (default: up to 2, the cores this process may use; 1: in this
    process)."""
    t0 = time.perf_counter()
    servo, robot, nominal, cond = scenario_parts(scenario)
    cond_t, delay = conditions_for(result.spec, cond)
    between = plant_set(robot, _between(result.spec.plants))
    worst = {k: {n: (math.inf if k != "ms" else 0.0) for n in JOINT_NAMES} for k in ("gm", "pm", "dm", "ms")}
    unstable, failures = [], []
    tasks = [(result.config, p.robot, p.q, cond_t, nominal, delay) for p in [*result.plants, *between]]
    labels = [p.label for p in [*result.plants, *between]]
    for label, got in zip(labels, map_forked(_exact_margins, tasks, workers, chunksize=max(1, len(tasks) // 8))):
        if got is None:
            unstable.append(label)
            continue
        for n, (gm, pm, dm, ms) in zip(JOINT_NAMES, got):
            worst["gm"][n] = min(worst["gm"][n], gm)
            worst["pm"][n] = min(worst["pm"][n], pm)
            worst["dm"][n] = min(worst["dm"][n], dm)
            worst["ms"][n] = max(worst["ms"][n], ms)
    failures += spec_failures(worst, result.spec)
    return Certificate(len(result.plants), len(between), worst["gm"], worst["pm"], worst["dm"], worst["ms"],
                       tuple(unstable), tuple(failures), time.perf_counter() - t0)  # fmt: skip


def tuned_scenario(result: TuningResult, scenario: Scenario) -> Scenario:
    """``scenario`` with the tuned servo configuration."""
    return dataclasses.replace(scenario, servo=result.config)


def write_tuned_scenario(result: TuningResult, scenario: Scenario, source: str | os.PathLike,
                         out: str | os.PathLike) -> Path:  # fmt: skip
    """Write the scenario file ``source`` with its ``[servo]`` table replaced by the tuned one to ``out`` (its file
    paths rewritten relative to ``out``'s folder). The file is written whole or not at all."""
    import tomli_w

    from ..io.scenario_file import servo_table

    src, dst = Path(source).resolve(), Path(out)
    data = copy.deepcopy(scenario.spec) if scenario.spec else {}
    data["servo"] = servo_table(result.config)
    if scenario_outer(result) is not None:  # H∞ loops as their design (weights, bandwidth), not compiled matrices
        data["servo"]["outer"] = scenario_outer(result)

    def rel(p: str) -> str:
        return os.path.relpath((src.parent / p).resolve(), dst.resolve().parent)

    robot = data.get("robot", {})
    if isinstance(robot, dict) and isinstance(robot.get("file"), str):
        robot["file"] = rel(robot["file"])
    traj = data.get("trajectory", {})
    if isinstance(traj, dict) and isinstance(traj.get("stations"), str):
        traj["stations"] = rel(traj["stations"])
    header = (
        f"# tuned by scaralab tune from {src.name}: law {result.law}, spec: {result.spec.describe()}\n"
        f"# certificate: {'passed' if result.certificate and result.certificate.passed else 'not passed'}\n"
    )
    text = header + tomli_w.dumps(data)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(dst.name + ".part")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(dst)
    return dst
