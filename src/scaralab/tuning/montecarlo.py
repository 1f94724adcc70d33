"""The tuned controller checked under model error: a Monte-Carlo sweep of its scenario (the sweep engine) and the
exact loop analysis with drawn controller models.

The certificate of :func:`scaralab.tune` checks the loops on the plant set with the scenario's one nominal model.
This check draws the controller's model error instead: ``samples`` runs of the tuned scenario file through the
sweep engine (:func:`scaralab.sweep`), each with its own draw of the mismatch (every link mass, inertia and centroid
of the nominal robot scaled by U(1 ± ``spread``)) and a payload mass drawn over the spec's payload range; from them
the distributions of the peak following error (encoder counts) and of the settling time per axis. And the margins:
the exact loop analysis at each axis' binding plant, with the nominal robot of ``margin_draws`` mismatch draws, the
worst GM / PM / M_s against the spec. It passes when every drawn loop meets the spec and no run diverged.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from ..model.records import JOINT_NAMES
from ..sim.conditions import Mismatch, nominal_robot
from ..sim.simulate import Scenario
from .plants import scenario_parts
from .tune import TuningResult, _exact_margins, spec_failures
from .tuner import conditions_for

__all__ = ["MonteCarloCheck", "monte_carlo_check", "SimulatorCheck", "simulator_check", "SWEEP_RESOLUTION"]


@dataclasses.dataclass(frozen=True)
class MonteCarloCheck:
    """What :func:`monte_carlo_check` measured (module docstring); quantiles over the finished runs."""

    samples: int
    spread: float
    payload_kg: tuple[float, float]
    diverged: int
    peak_error_counts: dict[str, dict[str, float]]  # axis -> p50, p95, max
    settling_s: dict[str, dict[str, float]]  # axis -> p50, p95, max (nan: not settled), not_settled
    margin_draws: int
    min_gain_margin_db: dict[str, float]
    min_phase_margin_deg: dict[str, float]
    max_peak_sensitivity: dict[str, float]
    unstable_draws: int
    failures: tuple[str, ...]
    wall_s: float

    @property
    def passed(self) -> bool:
        return not self.failures and self.diverged == 0 and self.unstable_draws == 0

    def to_dict(self) -> dict:
        def num(x):
            x = float(x)
            return None if math.isnan(x) else (("inf" if x > 0 else "-inf") if math.isinf(x) else x)

        out = dataclasses.asdict(self)
        for key in ("min_gain_margin_db", "min_phase_margin_deg", "max_peak_sensitivity"):
            out[key] = {a: num(v) for a, v in out[key].items()}
        for key in ("peak_error_counts", "settling_s"):
            out[key] = {a: {k: num(v) for k, v in d.items()} for a, d in out[key].items()}
        out["passed"] = self.passed
        return out


def _quantiles(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"p50": math.nan, "p95": math.nan, "max": math.nan}
    return {"p50": float(np.quantile(x, 0.5)), "p95": float(np.quantile(x, 0.95)), "max": float(np.max(x))}


def monte_carlo_check(result: TuningResult, scenario: Scenario, tuned_file: str | Path, *, samples: int = 100,
                      spread: float = 0.1, seed: int = 0, margin_draws: int = 8,
                      workers: int | None = None) -> MonteCarloCheck:  # fmt: skip
    """Check ``result`` (tuned on ``scenario``, written to ``tuned_file`` by
    :func:`~scaralab.tuning.tune.write_tuned_scenario`) under drawn model error (module docstring)."""
    from ..sweeps import sweep, sweep_from_dict

    if not (isinstance(samples, int) and samples >= 1):
        raise ValueError(f"samples = {samples!r}: must be an integer >= 1")
    if not (0.0 <= spread < 1.0):
        raise ValueError(f"spread = {spread!r}: must be >= 0 and < 1 (a relative model error)")
    if not (isinstance(margin_draws, int) and margin_draws >= 0):
        raise ValueError(f"margin_draws = {margin_draws!r}: must be an integer >= 0")
    t0 = time.perf_counter()
    tuned_file = Path(tuned_file).resolve()
    pay = result.spec.plants.payloads_kg
    lo, hi = float(min(pay)), float(max(pay))
    params: dict = {"mismatch.random_spread": {"values": [spread]}}
    params["payload.mass"] = {"distribution": "uniform", "low": lo, "high": hi} if hi > lo else {"values": [lo]}
    sw = sweep_from_dict({"scenario": tuned_file.name, "samples": samples, "seed": seed, "parameters": params,
                          "name": "tuning-monte-carlo"}, base=tuned_file.parent)  # fmt: skip
    res = sweep(sw, None, workers=workers, figures=False)
    ok = res.ok()
    peak = {a: _quantiles(res.column(f"peak_error_counts.{a}")[ok]) for a in JOINT_NAMES}
    settling = {}
    for a in JOINT_NAMES:
        st = res.column(f"settling_time_s.{a}")[ok]
        settling[a] = {**_quantiles(st), "not_settled": int(np.sum(~np.isfinite(st)))}
    # the margins with drawn controller models, at each axis' binding plant
    servo, robot, _, cond = scenario_parts(scenario)
    cond_t, delay = conditions_for(result.spec, cond)
    labels = {b.plant for b in result.binding}
    plants = [p for p in result.plants if p.label in labels]
    rng = np.random.default_rng(seed)
    worst = {k: {a: (math.inf if k != "ms" else 0.0) for a in JOINT_NAMES} for k in ("gm", "pm", "ms")}
    unstable = 0
    mism = Mismatch(random_spread=spread)
    for _ in range(margin_draws):
        nominal = nominal_robot(robot, mism, rng)
        for p in plants:
            got = _exact_margins((result.config, p.robot, p.q, cond_t, nominal, delay))
            if got is None:
                unstable += 1
                continue
            for a, (gm, pm, _dm, ms) in zip(JOINT_NAMES, got):
                worst["gm"][a] = min(worst["gm"][a], gm)
                worst["pm"][a] = min(worst["pm"][a], pm)
                worst["ms"][a] = max(worst["ms"][a], ms)
    failures = spec_failures(worst, result.spec)
    return MonteCarloCheck(samples, spread, (lo, hi), int(np.sum(~ok)), peak, settling, margin_draws, worst["gm"],
                           worst["pm"], worst["ms"], unstable, tuple(failures), time.perf_counter() - t0)  # fmt: skip


#: how far a margin measured on the simulator may fall short of the exact one by the measurement alone: its lines
#: are log-spaced, so a crossing is interpolated (GM) and |1/(1 + L)| is read at the lines only (M_s a lower
#: bound); tests/test_frf.py measures GM within 1 dB, PM within 1°, M_s within 3 % of loop_analysis
SWEEP_RESOLUTION = {"gm_db": 1.0, "pm_deg": 1.0, "ms_rel": 0.03}


@dataclasses.dataclass(frozen=True)
class SimulatorCheck:
    """The tuned loops' margins measured on the compiled simulator by multisine sweeps
    (:func:`scaralab.tuning.frd.simulated_margins`) at poses between the grid points (:func:`simulator_check`)."""

    plants: tuple[str, ...]
    gain_margin_db: dict[str, float]  # axis -> worst over the plants
    phase_margin_deg: dict[str, float]
    peak_sensitivity: dict[str, float]
    failures: tuple[str, ...]
    conditions: str
    wall_s: float

    @property
    def passed(self) -> bool:
        return not self.failures

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["passed"] = self.passed
        return out


def _midpoint_near(values, v) -> float:
    v_sorted = sorted(values)
    mids = [0.5 * (a + b) for a, b in zip(v_sorted[:-1], v_sorted[1:])] or v_sorted
    return min(mids, key=lambda m: abs(m - v))


def simulator_check(result: TuningResult, scenario: Scenario, *, seed: int = 0) -> SimulatorCheck:
    """Measure the tuned rotary loops on the compiled simulator at the poses between the grid points next to each
    axis' binding plant (the elbow and wrist midpoints nearest to it, at its payload): a multisine injected at the
    axis' torque with the other axes closed, the open loop estimated (H1) and its margins on the coherent lines.

    Conditions: the scenario's velocity estimate, windings and delay, with the encoder quantisation and the
    Coulomb/Stribeck friction off. Quantised, the loop's response above a few hundred Hz is below one encoder count
    and its coherence falls under 0.9 where a phase crossover lies (measured: the shoulder at 600–780 Hz with the
    tuned cascade), so its gain margin cannot be read; held still, the Coulomb friction sticks and the sweep
    measures its describing function, 1.4–5.5 dB off the linearisation (tests/test_frf.py; a measurement with
    friction needs the drift of :func:`scaralab.analysis.frf.measure_frf`, whose arc would blur the between-grid
    poses checked here). A margin passes within the measurement's resolution
    (:data:`SWEEP_RESOLUTION`); an axis whose crossover still falls in a band of low coherence fails, naming it."""
    from ..analysis.frf import FrfError
    from .frd import simulated_margins
    from .plants import plant_set
    from .spec import PlantSet

    t0 = time.perf_counter()
    servo, robot, nominal, cond = scenario_parts(scenario)
    cond_t, delay = conditions_for(result.spec, cond)
    cond_t = cond_t.model_copy(update={"friction": False, "delay_samples": delay, "ideal_sensors": True})
    ps = result.spec.plants
    chosen = {}
    for b in result.binding[:3]:
        p = next(p for p in result.plants if p.label == b.plant)
        key = (_midpoint_near(ps.elbow_deg, p.elbow_deg), _midpoint_near(ps.wrist_deg, p.wrist_deg), p.payload_kg,
               p.inertia_error)  # fmt: skip
        chosen.setdefault(key, []).append(b.axis)
    worst = {k: {} for k in ("gm", "pm", "ms")}
    labels, unread = [], []
    for (elbow, wrist, payload, err), axes in chosen.items():
        one = PlantSet(elbow_deg=(elbow,), wrist_deg=(wrist,), payloads_kg=(payload,), payload_offset=ps.payload_offset,
                       inertia_errors=(err,))  # fmt: skip
        p = plant_set(robot, one)[0]
        labels.append(p.label)
        sc = dataclasses.replace(scenario, robot=p.robot, nominal=nominal, servo=result.config, conditions=cond_t,
                                 seed=seed)  # fmt: skip
        got = {}
        for a in ("shoulder", "elbow", "wrist"):
            try:
                got.update(simulated_margins(sc, pose=p.q, axes=(a,)))
            except FrfError as exc:
                unread.append(f"{a} at {p.label}: not measured ({exc})")
        for a, m in got.items():
            worst["gm"][a] = min(worst["gm"].get(a, math.inf), m.gain_margin_db)
            worst["pm"][a] = min(worst["pm"].get(a, math.inf), m.phase_margin_deg)
            worst["ms"][a] = max(worst["ms"].get(a, 0.0), m.peak_sensitivity)
    failures = unread + spec_failures(worst, result.spec, resolution=SWEEP_RESOLUTION)
    enc = "ideal" if cond_t.ideal_sensors else "quantised"
    vel = "exact" if cond_t.ideal_velocity else "estimated"
    conditions = f"{cond_t.delay_samples} sample(s) of delay, {enc} encoders, {vel} velocity, Coulomb/Stribeck off"
    return SimulatorCheck(tuple(labels), worst["gm"], worst["pm"], worst["ms"], tuple(failures), conditions,
                          time.perf_counter() - t0)  # fmt: skip
