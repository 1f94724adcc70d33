"""Sweep files: a base scenario, a number of samples and a seed, and parameters drawn at random or set on grids.

The format is documented in ``docs/sweeps.md``. In outline::

    scenario = "../scenarios/ct_ideal.toml"   # relative to this file
    samples = 10000                           # random draws per grid point
    seed = 7
    design = "random"                         # or "lhs" (Latin hypercube over the random parameters)
    [parameters."robot.links.elbow.mass"]
    distribution = "uniform"                  # uniform (low, high), normal (mean, std),
    low = 4.5                                 # lognormal (median, sigma), choice (values, weights)
    high = 6.5
    [parameters."mismatch.random_spread"]
    values = [0.0, 0.05, 0.1]                 # a grid: every value, crossed with every other grid

The design (which values each sample gets) is a pure function of the file: :func:`design` draws any subset of
sample ids from the seed alone, so a chunk, a resumed sweep and a Dask worker all see the rows of the same table.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigFileError, ParameterError, ScaralabError
from ..io.robot_file import read_table

__all__ = [
    "Parameter",
    "SweepSpec",
    "Design",
    "load_sweep",
    "sweep_from_dict",
    "design",
    "sample_seed",
    "DISTRIBUTIONS",
]

#: distribution name → its keys (required, optional)
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ()),
    "lognormal": (("median", "sigma"), ()),
    "choice": (("values",), ("weights",)),
}
_TOP_KEYS = {
    "scenario",
    "samples",
    "seed",
    "design",
    "chunk_size",
    "scheduler",
    "name",
    "metrics",
    "parameters",
    "baseline",
}
_METRIC_KEYS = {"settle_counts": 20.0, "settle_hold": 0.05, "end_window": 0.05}
#: keys that do not change the result table (left out of the hash a resume compares)
_RESULT_NEUTRAL = {"scheduler"}
_U_EDGE = 2.0**-54  # unit draws are kept inside (0, 1) so that normal and lognormal quantiles stay finite


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError([(where, f"= {v!r}: must be a finite number")])
    return float(v)


@dataclass(frozen=True)
class Parameter:
    """One swept quantity: a path into the scenario or robot, and either a grid (``values``) or a distribution."""

    path: str
    distribution: str | None  # None: a grid
    values: tuple = ()
    low: float = math.nan
    high: float = math.nan
    mean: float = math.nan
    std: float = math.nan
    median: float = math.nan
    sigma: float = math.nan
    weights: tuple[float, ...] = ()

    @property
    def is_grid(self) -> bool:
        return self.distribution is None

    @property
    def representative(self) -> Any:
        """A typical value (grid: the first; uniform: the middle; normal: the mean; lognormal: the median)."""
        if self.is_grid or self.distribution == "choice":
            return self.values[0]
        return {
            "uniform": 0.5 * (self.low + self.high),
            "normal": self.mean,
            "lognormal": self.median,
        }[self.distribution]

    def from_unit(self, u: np.ndarray) -> list:
        """The values at the quantiles ``u`` ∈ (0, 1) (inverse CDF)."""
        from scipy.special import ndtri

        u = np.clip(np.asarray(u, float), _U_EDGE, 1.0 - _U_EDGE)
        if self.distribution == "uniform":
            return list(self.low + u * (self.high - self.low))
        if self.distribution == "normal":
            return list(self.mean + self.std * ndtri(u))
        if self.distribution == "lognormal":
            return list(self.median * np.exp(self.sigma * ndtri(u)))
        if self.distribution == "choice":
            w = np.asarray(self.weights if self.weights else [1.0] * len(self.values), float)
            edges = np.cumsum(w) / w.sum()
            idx = np.minimum(np.searchsorted(edges, u, side="right"), len(self.values) - 1)
            return [self.values[i] for i in idx]
        raise ValueError(f"{self.path}: a grid has no distribution to draw from")


def _parameter(path: str, table: Any) -> Parameter:
    where = f'parameters."{path}"'
    if not isinstance(table, dict):
        raise ParameterError([(where, "must be a table: distribution = ... with its keys, or values = [...] (a grid)")])
    dist = table.get("distribution")
    if dist is None:
        if set(table) != {"values"}:
            extra = sorted(set(table) - {"values"})
            if "values" not in table:
                raise ParameterError([(where, "needs 'distribution' (with its keys) or 'values' (a grid)")])
            raise ParameterError([(f"{where}.{extra[0]}", "is not a key of a grid (a grid has only 'values')")])
        return Parameter(path, None, values=_values(table["values"], f"{where}.values"))
    if not isinstance(dist, str) or dist not in DISTRIBUTIONS:
        raise ParameterError([(f"{where}.distribution", f"= {dist!r}: must be one of {', '.join(DISTRIBUTIONS)}")])
    required, optional = DISTRIBUTIONS[dist]
    known = {"distribution", *required, *optional}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ParameterError(
            [(f"{where}.{unknown[0]}", f"is not a key of a {dist} distribution (keys: {', '.join(sorted(known))})")]
        )
    missing = [k for k in required if k not in table]
    if missing:
        raise ParameterError([(f"{where}.{missing[0]}", f"is required by a {dist} distribution")])
    if dist == "choice":
        values = _values(table["values"], f"{where}.values")
        weights: tuple[float, ...] = ()
        if "weights" in table:
            w = table["weights"]
            if not isinstance(w, list) or len(w) != len(values):
                raise ParameterError([(f"{where}.weights", f"must be a list of {len(values)} numbers (one per value)")])
            weights = tuple(_number(x, f"{where}.weights") for x in w)
            if any(x < 0 for x in weights) or sum(weights) <= 0:
                raise ParameterError([(f"{where}.weights", f"= {list(weights)}: must be >= 0 with a positive sum")])
        return Parameter(path, dist, values=values, weights=weights)
    nums = {k: _number(table[k], f"{where}.{k}") for k in required}
    if dist == "uniform" and not nums["low"] < nums["high"]:
        raise ParameterError([(f"{where}.high", f"= {nums['high']!r}: must be > low = {nums['low']!r}")])
    if dist == "normal" and nums["std"] < 0:
        raise ParameterError([(f"{where}.std", f"= {nums['std']!r}: must be >= 0")])
    if dist == "lognormal":
        if nums["median"] <= 0:
            raise ParameterError([(f"{where}.median", f"= {nums['median']!r}: must be > 0")])
        if nums["sigma"] < 0:
            raise ParameterError([(f"{where}.sigma", f"= {nums['sigma']!r}: must be >= 0")])
    return Parameter(path, dist, **nums)


def _kind(x: Any) -> str:
    if isinstance(x, bool):
        return "boolean"
    if isinstance(x, (int, float)):
        return "number"
    return "string" if isinstance(x, str) else type(x).__name__


def _values(v: Any, where: str) -> tuple:
    if not isinstance(v, list) or not v:
        raise ParameterError([(where, f"= {v!r}: must be a non-empty list")])
    for x in v:
        if isinstance(x, (dict, list)):
            raise ParameterError([(where, f"holds {x!r}: each value must be a number, a string or a boolean")])
        if isinstance(x, float) and not math.isfinite(x):
            raise ParameterError([(where, f"holds {x!r}: values must be finite")])
    kinds = sorted({_kind(x) for x in v})
    if len(kinds) > 1:
        raise ParameterError([(where, f"= {v!r} mixes {' and '.join(kinds)} values: one kind per list (a column)")])
    return tuple(v)


def _int(v: Any, where: str, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ParameterError([(where, f"= {v!r}: must be an integer >= {minimum}")])
    return int(v)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file. ``scenario_data`` is the base scenario file as read (paths in it relative to
    ``scenario_dir``); ``raw`` the sweep file as read (what its hash covers, with the scenario's content)."""

    scenario_path: Path
    scenario_dir: Path
    scenario_data: dict
    samples: int
    seed: int
    parameters: tuple[Parameter, ...]
    design: str = "random"
    chunk_size: int = 250
    scheduler: str | None = None
    name: str = "sweep"
    baseline: dict[str, Any] = field(default_factory=dict)
    settle_counts: float = 20.0
    settle_hold: float = 0.05
    end_window: float = 0.05
    raw: dict = field(default_factory=dict)
    source: Path | None = None
    base_dir: Path | None = None  # the folder ``scenario`` is relative to
    referenced: dict[str, str] = field(default_factory=dict)

    @property
    def grid(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.parameters if p.is_grid)

    @property
    def random(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.parameters if not p.is_grid)

    @property
    def grid_points(self) -> int:
        return math.prod(len(p.values) for p in self.grid)

    @property
    def total(self) -> int:
        """Number of samples: grid points × ``samples``."""
        return self.grid_points * self.samples

    def identity(self) -> dict:
        """What fixes the result table: the sweep file (less its scheduler), the base scenario as read, and the
        SHA-256 of each file the scenario names (a robot file, state-space design files)."""
        return {
            "sweep": {k: v for k, v in self.raw.items() if k not in _RESULT_NEUTRAL},
            "scenario": self.scenario_data,
            "files": dict(self.referenced),
        }

    @property
    def hash(self) -> str:
        """SHA-256 of :meth:`identity` as canonical JSON."""
        text = json.dumps(self.identity(), sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(text.encode()).hexdigest()


def sweep_from_dict(
    data: dict[str, Any], *, base: str | os.PathLike = ".", source: str | os.PathLike | None = None
) -> SweepSpec:
    """Validate a sweep table (as read from a file; paths relative to ``base``)."""
    base = Path(base)
    if not isinstance(data, dict):
        raise ParameterError([("", f"a sweep needs a table of keys, got {type(data).__name__}")])
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ParameterError([(unknown[0], f"is not a known key (known: {', '.join(sorted(_TOP_KEYS))})")])
    if "scenario" not in data:
        raise ParameterError([("scenario", "is required: the base scenario file, relative to the sweep file")])
    if not isinstance(data["scenario"], str):
        raise ParameterError([("scenario", f"= {data['scenario']!r}: must be a file path")])
    scenario_path = (base / data["scenario"]).resolve()
    try:
        scenario_data = read_table(scenario_path)
    except ConfigFileError as exc:
        raise ParameterError([("scenario", str(exc))]) from None
    samples = _int(data.get("samples", 1), "samples", 1)
    seed = _int(data.get("seed", 0), "seed", 0)
    chunk = _int(data.get("chunk_size", 250), "chunk_size", 1)
    design_kind = data.get("design", "random")
    if design_kind not in ("random", "lhs"):
        raise ParameterError([("design", f'= {design_kind!r}: must be "random" or "lhs" (Latin hypercube)')])
    scheduler = data.get("scheduler")
    if scheduler is not None and not isinstance(scheduler, str):
        raise ParameterError([("scheduler", f"= {scheduler!r}: must be a Dask scheduler address (a string)")])
    name = data.get("name", Path(source).stem if source else "sweep")
    if not isinstance(name, str):
        raise ParameterError([("name", f"= {name!r}: must be a string")])
    params_t = data.get("parameters", {})
    if not isinstance(params_t, dict):
        raise ParameterError([("parameters", "must be a table of parameter paths")])
    params = tuple(_parameter(path, t) for path, t in params_t.items())
    metrics = data.get("metrics", {})
    if not isinstance(metrics, dict):
        raise ParameterError([("metrics", "must be a table (settle_counts, settle_hold, end_window)")])
    bad = sorted(set(metrics) - set(_METRIC_KEYS))
    if bad:
        raise ParameterError([(f"metrics.{bad[0]}", f"is not a known key (known: {', '.join(_METRIC_KEYS)})")])
    mopts = {}
    for k, default in _METRIC_KEYS.items():
        v = _number(metrics.get(k, default), f"metrics.{k}")
        if v <= 0:
            raise ParameterError([(f"metrics.{k}", f"= {v!r}: must be > 0")])
        mopts[k] = v
    baseline = data.get("baseline", {})
    if not isinstance(baseline, dict):
        raise ParameterError([("baseline", 'must be a table of overrides, e.g. "servo.law" = "independent"')])
    for k, v in baseline.items():
        if isinstance(v, (dict, list)):
            raise ParameterError([(f'baseline."{k}"', f"= {v!r}: must be one value (a number, string or boolean)")])
    clash = sorted(set(baseline) & {p.path for p in params})
    if clash:
        raise ParameterError([(f'baseline."{clash[0]}"', "is also a swept parameter: a baseline sets fixed values")])
    return SweepSpec(
        base_dir=base.resolve(),
        referenced=_referenced_files(scenario_data, scenario_path.parent),
        scenario_path=scenario_path,
        scenario_dir=scenario_path.parent,
        scenario_data=scenario_data,
        samples=samples,
        seed=seed,
        parameters=params,
        design=design_kind,
        chunk_size=chunk,
        scheduler=scheduler,
        name=name,
        baseline=dict(baseline),
        raw=data,
        source=None if source is None else Path(source),
        **mopts,
    )


def _referenced_files(data: dict, base: Path) -> dict[str, str]:
    """SHA-256 of each file a scenario table names (``robot.file``, ``servo.outer.<axis>.file``), by name."""
    names = []
    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("file"), str):
        names.append(robot["file"])
    outer = (data.get("servo") or {}).get("outer") if isinstance(data.get("servo"), dict) else None
    if isinstance(outer, dict):
        names += [t["file"] for t in outer.values() if isinstance(t, dict) and isinstance(t.get("file"), str)]
    out = {}
    for name in names:
        try:
            out[name] = hashlib.sha256((base / name).read_bytes()).hexdigest()
        except OSError:
            out[name] = "unreadable"  # the scenario itself reports the missing file
    return out


def load_sweep(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a sweep file (.toml, .yaml or .yml), its parameter paths included; errors name the file
    and the key."""
    path = Path(path).resolve()
    data = read_table(path)
    try:
        spec = sweep_from_dict(data, base=path.parent, source=path)
        from .apply import ScenarioFactory

        ScenarioFactory(spec)  # every parameter path checked against the scenario and the robot
        return spec
    except ScaralabError as exc:
        raise ConfigFileError(str(path), str(exc)) from None


def sample_seed(sweep_seed: int, sample: int) -> int:
    """The scenario seed of sample ``sample``: the first 32-bit word of
    ``numpy.random.SeedSequence([sweep_seed, sample]).generate_state(1)``."""
    return int(np.random.SeedSequence([int(sweep_seed), int(sample)]).generate_state(1)[0])


@dataclass(frozen=True)
class Design:
    """Sample ids with their parameter values (per parameter, in the order of ``ids``) and scenario seeds."""

    ids: np.ndarray
    values: dict[str, list]
    seeds: np.ndarray

    def _pos(self, sample: int) -> int:
        ids = self.ids
        if 0 <= sample < len(ids) and ids[sample] == sample:  # the full design: position = id
            return int(sample)
        hit = np.flatnonzero(ids == sample)
        if not hit.size:
            raise KeyError(f"sample {sample} is not in this design")
        return int(hit[0])

    def row(self, sample: int) -> dict[str, Any]:
        """The parameter values of sample id ``sample``."""
        k = self._pos(sample)
        return {p: v[k] for p, v in self.values.items()}

    def seed(self, sample: int) -> int:
        """The scenario seed of sample id ``sample``."""
        return int(self.seeds[self._pos(sample)])


def _grid_point(spec: SweepSpec, g: int) -> tuple:
    """Values of the grids at grid point ``g`` (mixed radix, the last grid fastest)."""
    out = []
    for p in reversed(spec.grid):
        g, k = divmod(g, len(p.values))
        out.append(p.values[k])
    return tuple(reversed(out))


def _unit_draws(spec: SweepSpec, g: int) -> np.ndarray:
    """The (samples, P) quantiles of the random parameters at grid point ``g``."""
    from scipy.stats import qmc

    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, g]))
    if spec.design == "lhs":
        return qmc.LatinHypercube(d=len(spec.random), seed=rng).random(spec.samples)
    return rng.random((spec.samples, len(spec.random)))


def design(spec: SweepSpec, ids=None) -> Design:
    """The parameter values and seeds of samples ``ids`` (default: every sample, in id order).

    Sample id = g·samples + s for grid point g (the grids crossed in file order, the last varying fastest) and draw
    s. The draws: quantiles u ∈ (0, 1) per random parameter, from ``numpy.random.default_rng(SeedSequence([seed,
    g]))`` (``random``: ``rng.random((samples, P))``; ``lhs``: ``scipy.stats.qmc.LatinHypercube(d=P, seed=rng)``),
    mapped through each parameter's inverse CDF. Any subset of ids gets exactly its rows of the full design (only
    the grid points it touches are drawn), so a chunk, a resumed sweep and a Dask task agree with the whole.
    """
    n = spec.total
    ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(list(ids), dtype=np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= n):
        raise ValueError(f"sample ids must lie in 0 … {n - 1}")
    values: dict[str, list] = {p.path: [None] * ids.size for p in spec.parameters}
    g_of, s_of = np.divmod(ids, spec.samples)
    for g in np.unique(g_of):
        sel = np.flatnonzero(g_of == g)
        for p, v in zip(spec.grid, _grid_point(spec, int(g))):
            col = values[p.path]
            for k in sel:
                col[k] = v
        if spec.random:
            u = _unit_draws(spec, int(g))[s_of[sel]]
            for j, p in enumerate(spec.random):
                col = values[p.path]
                for k, v in zip(sel, p.from_unit(u[:, j])):
                    col[k] = v
    seeds = np.array([sample_seed(spec.seed, int(i)) for i in ids], dtype=np.int64)
    return Design(ids=ids, values={k: [_plain(x) for x in v] for k, v in values.items()}, seeds=seeds)


def _plain(x: Any) -> Any:
    """numpy scalars → Python scalars (for TOML, JSON and parquet)."""
    return x.item() if isinstance(x, np.generic) else x
