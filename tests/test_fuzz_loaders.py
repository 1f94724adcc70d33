"""Fuzzing the file loaders: mutated and random files give a valid record or a ScaralabError, never another
exception (a TypeError, KeyError, AttributeError … from deep inside would be a crash a user sees as a traceback),
and every refusal reads as written for a user (``helpers.assert_clean_message``: no NumPy or Python repr, no
source-code path, no doubled path).

Each example mutates one of the shipped example files at one place — a value replaced by a value of another kind
(string, boolean, integer, huge or non-finite float, list, table), a key removed, an unknown key added — or writes
random text or bytes under the file's name. Drive logs (``load_drive_log``) are fuzzed alike: a valid CSV log with
one cell, line or header name mutated, or random text or bytes as .csv, .parquet or .npz; their refusals must also
state each value with its unit.
"""

from __future__ import annotations

import copy
import math
import shutil
import tempfile
import tomllib
import warnings
from pathlib import Path

import pytest
import tomli_w
from helpers import assert_clean_message
from hypothesis import given, settings
from hypothesis import strategies as st

from scaralab.errors import ScaralabError
from scaralab.io import load_design, load_robot, load_scenario
from scaralab.io.drive_log import load_drive_log
from scaralab.io.stations_file import load_stations
from scaralab.sweeps import load_sweep

ROOT = Path(__file__).resolve().parents[1]
FILES = {
    "robot": ROOT / "examples" / "robots" / "paper.toml",
    "scenario": ROOT / "examples" / "scenarios" / "shoulder_180_decoupled_feedforward.toml",
    "radial": ROOT / "examples" / "scenarios" / "radial_extend_decoupled_feedforward.toml",
    "safety": ROOT / "examples" / "scenarios" / "shoulder_180_drive_safety.toml",
    "stations": ROOT / "examples" / "stations" / "fab.toml",
    "sweep": ROOT / "benchmarks" / "sweeps" / "ct_ideal_mass.toml",
}
LOADERS = {
    "robot": load_robot,
    "scenario": load_scenario,
    "radial": load_scenario,
    "safety": load_scenario,
    "stations": load_stations,
    "sweep": load_sweep,
    "excitation": load_scenario,
    "design": load_design,
}

#: an excitation scenario (``[trajectory] kind = "fourier"``, docs/identification.md): two harmonics of 0.2 Hz, each
#: axis at rest at the start and end (Σ a = 0, Σ k·b = 0)
_EXCITATION = {
    "name": "excitation",
    "duration": 5.0,
    "robot": {"preset": "paper"},
    "trajectory": {
        "kind": "fourier",
        "base_hz": 0.2,
        "periods": 1,
        "q0": [0.0, 0.5, 0.0, 0.175],
        "a": [[0.2, -0.2], [0.1, -0.1], [0.3, -0.3], [0.01, -0.01]],
        "b": [[0.2, -0.1], [0.2, -0.1], [0.1, -0.05], [0.02, -0.01]],
    },
    "servo": {"law": "decoupled_feedforward"},
}


def _design_tree() -> dict:
    """A design file's table: an H∞ outer loop of the elbow (about a second to design)."""
    import scaralab
    from scaralab.io import save_design
    from scaralab.synthesis import design_hinf

    d = design_hinf(scaralab.paper_robot(), "elbow", bandwidth_hz=10.0, pose=[0, 0, 0, 0.1], dt=2.5e-4, analyse=False)
    with tempfile.TemporaryDirectory() as tmp:
        return tomllib.loads(save_design(d, Path(tmp) / "d.toml").read_text(encoding="utf-8"))


_TREES: dict[str, dict] = {}


def _tree(kind: str) -> dict:
    """The valid table the mutations start from: a shipped example file's, or one made here (read once)."""
    if kind not in _TREES:
        if kind == "excitation":
            _TREES[kind] = copy.deepcopy(_EXCITATION)
        elif kind == "design":
            _TREES[kind] = _design_tree()
        else:
            _TREES[kind] = tomllib.loads(FILES[kind].read_text(encoding="utf-8"))
    return _TREES[kind]


_values = st.one_of(
    st.text(max_size=8),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e300, -1e-300, math.nan, math.inf]),
    st.lists(st.floats(-10, 10), max_size=5),
    st.lists(st.text(max_size=3), max_size=3),
    st.dictionaries(st.text(min_size=1, max_size=4), st.integers(), max_size=2),
)


def _paths(tree, prefix=()):
    """Every (path, value) of a nested table, tables included."""
    out = []
    if isinstance(tree, dict):
        for k, v in tree.items():
            out.append((prefix + (k,), v))
            out += _paths(v, prefix + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out.append((prefix + (i,), v))
            out += _paths(v, prefix + (i,))
    return out


def _mutate(tree: dict, data) -> dict:
    tree = copy.deepcopy(tree)
    paths = _paths(tree)
    path, _ = data.draw(st.sampled_from(paths))
    parent = tree
    for key in path[:-1]:
        parent = parent[key]
    action = data.draw(st.sampled_from(["replace", "replace", "delete", "add"]))
    if action == "replace":
        parent[path[-1]] = data.draw(_values)
    elif action == "delete" and isinstance(parent, dict):
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[data.draw(st.text(min_size=1, max_size=6))] = data.draw(_values)
    return tree


#: the loaders whose every value message carries its unit (the rule of issue 23): all of them; a count or a ratio
#: (scaralab.field_units lists it as dimensionless) reads as a bare number
WITH_UNITS = frozenset(LOADERS)


def _load(kind: str, path: Path) -> None:
    try:
        LOADERS[kind](path)
    except ScaralabError as exc:  # a clear refusal is a valid outcome
        assert_clean_message(str(exc), units=kind in WITH_UNITS)


def _setup(tmp: Path, kind: str) -> Path:
    """A folder with the file (and, for a sweep, the scenario it names, at the same relative place)."""
    if kind == "sweep":
        (tmp / "sweeps").mkdir(parents=True, exist_ok=True)
        (tmp / "scenarios").mkdir(exist_ok=True)
        shutil.copy(ROOT / "benchmarks" / "scenarios" / "ct_ideal.toml", tmp / "scenarios" / "ct_ideal.toml")
        return tmp / "sweeps" / "sweep.toml"
    return tmp / f"{kind}.toml"


@settings(max_examples=300)
@given(kind=st.sampled_from(sorted(LOADERS)), data=st.data())
def test_mutated_files_load_or_are_refused_cleanly(tmp_path_factory, kind, data):
    tmp = tmp_path_factory.mktemp("fuzz")
    tree = _tree(kind)
    mutated = _mutate(tree, data)
    path = _setup(tmp, kind)
    path.write_text(tomli_w.dumps(mutated), encoding="utf-8")
    _load(kind, path)


def _numeric_keys(tree, prefix=()):
    """Every (path, number) leaf of a table, state-space matrices (mixed units, no one rule) left out."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            if k not in ("controller", "weights") or prefix:
                yield from _numeric_keys(v, prefix + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _numeric_keys(v, prefix + (i,))
    elif isinstance(tree, (int, float)) and not isinstance(tree, bool):
        yield prefix


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_every_numeric_key_set_to_a_bad_number_loads_or_is_refused_with_its_unit(tmp_path, kind):
    # deterministic, every key (the random fuzzer above reaches each only now and then), each set to one of a
    # negative number, NaN and a huge number in turn (the three over the keys of each file)
    tree = _tree(kind)
    n = 0
    for n, path in enumerate(_numeric_keys(tree)):
        mutated = copy.deepcopy(tree)
        parent = mutated
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = (-1.0, math.nan, 1e300)[n % 3]
        folder = tmp_path / str(n)
        folder.mkdir()
        file = _setup(folder, kind)
        file.write_text(tomli_w.dumps(mutated), encoding="utf-8")
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no NumPy warning reaches a user either
            _load(kind, file)
    assert n >= 3, n


def test_a_huge_wafer_is_refused_not_overflowed(tmp_path):
    # found by this file's fuzzer on a longer run: the wafer's mass (∝ diameter²) overflowed to an OverflowError
    tree = tomllib.loads(FILES["radial"].read_text(encoding="utf-8"))
    tree["payload"] = {"wafer": 2.6815615859885194e157}
    path = tmp_path / "radial.toml"
    path.write_text(tomli_w.dumps(tree), encoding="utf-8")
    with pytest.raises(ScaralabError, match=r"payload.wafer = 2.68\d*e\+157 mm: must be a wafer diameter in"):
        load_scenario(path)


@settings(max_examples=150)
@given(kind=st.sampled_from(sorted(LOADERS)), raw=st.one_of(st.binary(max_size=200), st.text(max_size=200)))
def test_random_content_is_refused_cleanly(tmp_path_factory, kind, raw):
    tmp = tmp_path_factory.mktemp("fuzz")
    path = _setup(tmp, kind)
    if isinstance(raw, str):
        path.write_text(raw, encoding="utf-8")
    else:
        path.write_bytes(raw)
    _load(kind, path)
    yaml_path = path.with_suffix(".yaml")
    if isinstance(raw, str):
        yaml_path.write_text(raw, encoding="utf-8")
    else:
        yaml_path.write_bytes(raw)
    _load(kind, yaml_path)


# ---- drive logs -------------------------------------------------------------------------------------------------
_ROBOT = load_robot(FILES["robot"])
_AXES = ("shoulder", "elbow", "wrist", "z")
_CELLS = st.one_of(
    st.text(max_size=6),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "", " ", "0x10", "1,2", "1_0", "+-1", "1e-320"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**20), 10**20).map(str),
)


def _csv_log(currents: bool) -> list[str]:
    """A valid 40-sample log: t at 500 Hz, small sinusoidal positions, torques or currents."""
    kind = "current" if currents else "tau"
    lines = [",".join(["t", *(f"q_{a}" for a in _AXES), *(f"{kind}_{a}" for a in _AXES)])]
    for k in range(40):
        t = k / 500
        q = [0.3 * math.sin(2 * math.pi * t + j) for j in range(3)] + [0.1 + 0.05 * math.sin(2 * math.pi * t)]
        tau = [2.0 * math.cos(2 * math.pi * t + j) for j in range(4)]
        lines.append(",".join(repr(v) for v in [t, *q, *tau]))
    return lines


def _mutate_csv(lines: list[str], data) -> list[str]:
    lines = list(lines)
    action = data.draw(st.sampled_from(["cell", "cell", "delete", "duplicate", "swap", "truncate", "header", "add"]))
    k = data.draw(st.integers(0, len(lines) - 1))
    if action == "cell":
        cells = lines[k].split(",")
        cells[data.draw(st.integers(0, len(cells) - 1))] = data.draw(_CELLS)
        lines[k] = ",".join(cells)
    elif action == "delete":
        del lines[k]
    elif action == "duplicate":
        lines.insert(k, lines[k])
    elif action == "swap":
        j = data.draw(st.integers(0, len(lines) - 1))
        lines[k], lines[j] = lines[j], lines[k]
    elif action == "truncate":
        lines = lines[: data.draw(st.integers(0, 3))] if data.draw(st.booleans()) else lines[:k]
    elif action == "header":
        names = lines[0].split(",")
        names[data.draw(st.integers(0, len(names) - 1))] = data.draw(
            st.text(max_size=8).filter(lambda x: "\n" not in x)
        )
        lines[0] = ",".join(names)
    else:
        lines = [line + "," + data.draw(_CELLS).replace("\n", " ") for line in lines]
    return lines


def _load_log(path: Path) -> None:
    try:
        load_drive_log(path, _ROBOT)
    except ScaralabError as exc:  # a clear refusal, its values with their units
        assert_clean_message(str(exc), units=True)
        assert str(exc).count(str(path)) == 1, str(exc)


@settings(max_examples=200)
@given(currents=st.booleans(), data=st.data())
def test_mutated_drive_logs_load_or_are_refused_cleanly(tmp_path_factory, currents, data):
    path = tmp_path_factory.mktemp("fuzz") / "log.csv"
    path.write_text("\n".join(_mutate_csv(_csv_log(currents), data)) + "\n", encoding="utf-8")
    _load_log(path)


@settings(max_examples=100)
@given(
    suffix=st.sampled_from([".csv", ".parquet", ".npz"]), raw=st.one_of(st.binary(max_size=200), st.text(max_size=200))
)
def test_random_drive_logs_are_refused_cleanly(tmp_path_factory, suffix, raw):
    path = tmp_path_factory.mktemp("fuzz") / f"log{suffix}"
    if isinstance(raw, str):
        path.write_text(raw, encoding="utf-8")
    else:
        path.write_bytes(raw)
    _load_log(path)


@settings(max_examples=40, deadline=None)
@given(currents=st.booleans(), data=st.data())
def test_the_identify_command_on_mutated_logs_exits_cleanly(tmp_path_factory, currents, data):
    from typer.testing import CliRunner

    from scaralab.cli.app import app

    tmp = tmp_path_factory.mktemp("fuzz")
    path = tmp / "log.csv"
    path.write_text("\n".join(_mutate_csv(_csv_log(currents), data)) + "\n", encoding="utf-8")
    out = tmp / "identified.toml"
    res = CliRunner().invoke(app, ["identify", str(path), "--robot", str(FILES["robot"]), "--out", str(out)])
    assert res.exit_code in (0, 2) and isinstance(res.exception, (SystemExit, type(None))), res.output
    if res.exit_code == 2:
        assert_clean_message(res.output, units=True)
        assert res.output.count(str(path)) <= 1, res.output
