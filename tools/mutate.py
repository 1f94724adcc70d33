"""Mutation testing of scaralab, run on demand (``make mutate``; never in CI).

Each mutant is one small change to one source file of a git *snapshot* (``git archive REV``, extracted into a
temporary folder, so edits of the working tree during a run do not disturb it). The mutant is applied, the test
files that should notice it are run against the snapshot (``PYTHONPATH=<snapshot>/src``, ``-x -q -p
no:cacheprovider``) with a FRESH, empty ``NUMBA_CACHE_DIR`` and no bytecode cache, and the file is restored. A test
failure kills the mutant; a run that passes lets it survive (a gap in the tests, an equivalent mutant, or an effect
below what the tests can resolve). See ``docs/testing.md``.

Why not mutmut or cosmic-ray: mutmut 3 skips every decorated function (all the ``@njit`` kernels) and rewrites the
others into ``def f(*args, **kwargs)`` trampolines that dispatch on ``os.environ`` at call time, which numba cannot
compile; cosmic-ray rewrites the file in place but leaves numba's on-disk cache alone, so a cached kernel (or a
cached caller in another file holding an inlined copy of the mutated kernel) hides the mutant.

Two kinds of mutants:

* curated (``CURATED``): named, an exact text replacement that must apply exactly once, with the tests that should
  kill it: the project's known weak spots;
* generated: AST operators over chosen functions of the target files (``GENERATED_TARGETS``): + ↔ −, * ↔ /,
  < ↔ <=, > ↔ >=, numeric constants (c → 1.01·c, an integer c → c + 1, 0 → 1, 1 → 0 and 1 → 2), ``abs(x)`` → x,
  −x → x, each applied by replacing its exact source span (from the AST node positions), never by re-unparsing.

Results go to ``benchmarks/results/mutation.json`` (appended as each mutant finishes) and ``mutation.md``.

    python tools/mutate.py --list
    python tools/mutate.py --rev HEAD --sample 20 --seed 1
    python tools/mutate.py --only speed-integrator-removed
    python tools/mutate.py --resume                       # continue an interrupted run of the same revision
    python tools/mutate.py --rev NEW --rerun-survivors benchmarks/results/mutation.json
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import dataclasses
import datetime
import hashlib
import io
import json
import os
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_JSON = REPO / "benchmarks" / "results" / "mutation.json"
DEFAULT_MD = REPO / "benchmarks" / "results" / "mutation.md"
FORMAT = 1

# ---------------------------------------------------------------------------------------------------------------
# which tests should notice a change in which file (fast and most discriminating first: the runs use -x)

# the servo's compiled blocks and law steps (what control/kernels.py held until e1416a1)
_KERNEL_TESTS = (
    "tests/test_servo_filters.py",
    "tests/test_reference_loop.py",
    "tests/test_sim.py",
    "tests/test_servo_metrics.py",
    "tests/test_loops.py",
)
# the laws' packing, settled state and linear models (pack_controller and settled_state of control/servo.py until
# e1416a1) and the one-tick controller
_SERVO_TESTS = (*_KERNEL_TESTS, "tests/test_outside_plant.py")

TESTS_BY_FILE: dict[str, tuple[str, ...]] = {
    "src/scaralab/model/kernels.py": (
        "tests/test_dynamics_crosscheck.py",
        "tests/test_dynamics_properties.py",
        "tests/test_kinematics.py",
        "tests/test_drives.py",
    ),
    "src/scaralab/model/params.py": (
        "tests/test_drives.py",
        "tests/test_dynamics_crosscheck.py",
        "tests/test_dynamics_properties.py",
        "tests/test_sim.py",
    ),
    "src/scaralab/control/blocks.py": _KERNEL_TESTS,
    # each law module holds its compiled step and its packing, settled state and linear model
    "src/scaralab/control/laws/base.py": _SERVO_TESTS,
    "src/scaralab/control/laws/cascade.py": _SERVO_TESTS,
    "src/scaralab/control/laws/computed_torque.py": _SERVO_TESTS,
    "src/scaralab/control/laws/dob.py": _SERVO_TESTS,
    "src/scaralab/control/servo.py": _SERVO_TESTS,
    "src/scaralab/sim/engine.py": (
        "tests/test_reference_loop.py",
        "tests/test_sim.py",
        "tests/test_outside_plant.py",
        "tests/test_servo_metrics.py",
    ),
    "src/scaralab/trajectory/laws.py": (
        "tests/test_traj_joint.py",
        "tests/test_traj_bounds.py",
        "tests/test_traj_limits.py",
        "tests/test_traj_radial.py",
    ),
    "src/scaralab/trajectory/limits.py": (
        "tests/test_traj_limits.py",
        "tests/test_traj_joint.py",
        "tests/test_traj_stations.py",
    ),
}


@dataclasses.dataclass(frozen=True)
class Curated:
    """A named mutant: ``old`` (exact text, must occur exactly once in ``file``) becomes ``new``."""

    name: str
    file: str
    old: str
    new: str
    description: str
    tests: tuple[str, ...] = ()  # empty: TESTS_BY_FILE[file]


CURATED: tuple[Curated, ...] = (
    Curated(
        "velocity-filter-base-period",
        "src/scaralab/control/laws/base.py",
        "cfg[C_VEL_ALPHA] = low_pass_alpha(config.velocity_filter_hz, config.servo_period)",
        "cfg[C_VEL_ALPHA] = low_pass_alpha(config.velocity_filter_hz, config.base_period)",
        "ControlLaw.pack (every law's cfg; pack_controller delegates to it): the velocity filter's coefficient from "
        "the current-loop period, not the servo period",
    ),
    Curated(
        "accel-filter-base-period",
        "src/scaralab/control/laws/base.py",
        "cfg[C_ACC_ALPHA] = low_pass_alpha(config.acceleration_filter_hz, config.servo_period)",
        "cfg[C_ACC_ALPHA] = low_pass_alpha(config.acceleration_filter_hz, config.base_period)",
        "ControlLaw.pack (every law's cfg; pack_controller delegates to it): the acceleration-feedforward filter's "
        "coefficient from the current-loop period",
    ),
    Curated(
        "quintic-jerk-scaled",
        "src/scaralab/trajectory/laws.py",
        "f3 = 60 * (1 + x * (-6 + 6 * x))",
        "f3 = 1.01 * 60 * (1 + x * (-6 + 6 * x))",
        "QuinticShape.evaluate: the jerk s''' 1 % too large",
    ),
    Curated(
        "trapezoid-accel-scaled",
        "src/scaralab/trajectory/laws.py",
        "f2 = np.where(acc, a, 0.0)",
        "f2 = np.where(acc, 1.01 * a, 0.0)",
        "TrapezoidShape._half: the acceleration 1 % too large (position and velocity unchanged)",
    ),
    Curated(
        "gravity-into-scaled",
        "src/scaralab/model/kernels.py",
        "out[2] = 0.0\n    out[3] = p[P_MZ] * p[P_G]",
        "out[2] = 0.0\n    out[3] = 1.01 * p[P_MZ] * p[P_G]",
        "gravity_into: the Z axis' gravity force 1 % too large (bias_into keeps its own copy)",
    ),
    Curated(
        "speed-integrator-removed",
        "src/scaralab/control/laws/cascade.py",
        "i_unsat = s * (gains[j, G_KVP] * ev + gains[j, G_KVI] * state[j, S_IV]) + i_ff",
        "i_unsat = s * (gains[j, G_KVP] * ev + 0.0 * state[j, S_IV]) + i_ff",
        "cascade_currents (the cascades' and the disturbance observer's speed loop): the speed loop's integral term "
        "contributes nothing (the integral still accumulates)",
    ),
    Curated(
        "delay-one-extra-sample",
        "src/scaralab/sim/engine.py",
        "        line = np.zeros((max(delay, 1), 4))",
        "        delay = delay + 1\n        line = np.zeros((max(delay, 1), 4))",
        "the simulation loop (_compile_for.loop): one more servo sample of computation delay than configured, for "
        "every delay setting",
    ),
    Curated(
        "rotor-inertias-dropped",
        "src/scaralab/model/params.py",
        "p[P_I1], p[P_I2], p[P_I3] = s.inertia + j1, e.inertia + j2, i3 + j3",
        "p[P_I1], p[P_I2], p[P_I3] = s.inertia, e.inertia, i3",
        "pack: the direct-drive rotor inertias left out of the packed link inertias",
    ),
    Curated(
        "z-rotor-mass-dropped",
        "src/scaralab/model/params.py",
        "p[P_MZ] = robot.total_moving_mass + jz",
        "p[P_MZ] = robot.total_moving_mass",
        "pack: the Z forcer's moving mass left out of the packed Z mass",
    ),
)


@dataclasses.dataclass(frozen=True)
class Target:
    """Where generated mutants come from: the named functions (``Class.method`` for methods, ``outer.inner`` for
    nested functions; empty: every function of the file) minus the bodies of ``if`` statements whose condition
    reads one of ``skip_if_names`` (code only another test suite exercises, e.g. the loop's safety variants)."""

    functions: tuple[str, ...] = ()
    skip_if_names: tuple[str, ...] = ()


GENERATED_TARGETS: dict[str, Target] = {
    "src/scaralab/model/kernels.py": Target(),
    # control/kernels.py until e1416a1: the shared blocks and the law modules (control/laws/__init__.py, the
    # registry and the compile-time dispatch, holds no operator or constant to mutate)
    "src/scaralab/control/blocks.py": Target(),
    "src/scaralab/control/laws/base.py": Target(),
    "src/scaralab/control/laws/cascade.py": Target(),
    "src/scaralab/control/laws/computed_torque.py": Target(),
    "src/scaralab/control/laws/dob.py": Target(),
    "src/scaralab/sim/engine.py": Target(
        (
            "plant_arrays",
            "_coulomb_stribeck",
            "_axis",
            "plant_rhs",
            "_axpy",
            "_rk4_combine",
            "rk4_step",
            "_compile_for.loop",
        ),
        skip_if_names=("safe",),  # the drive safety functions: tests/test_safety.py
    ),
    "src/scaralab/trajectory/laws.py": Target(
        (
            "QuinticShape.peaks",
            "QuinticShape.evaluate",
            "TrapezoidShape.peaks",
            "TrapezoidShape._half",
            "DoubleSShape._vaj",
            "DoubleSShape._half",
            "_symmetric",
            "Profile.evaluate",
            "_shape_time",
            "optimal_profile",
        )
    ),
    "src/scaralab/trajectory/limits.py": Target(
        (
            "WaferGrip.max_acceleration",
            "LimitReport.margin",
            "_segment_times",
            "check_limits",
            "check_limits.worst",
            "blade_acceleration",
            "_stretch_one",
            "stretch_to_limits",
        )
    ),
}

# ---------------------------------------------------------------------------------------------------------------
# mutants


@dataclasses.dataclass(frozen=True)
class Mutant:
    """One change: bytes [start, end) of ``file`` (``old``) become ``new``; positions are byte offsets (AST column
    offsets are UTF-8 byte offsets, and the sources hold θ, ², …)."""

    id: str
    kind: str  # "curated" | "generated"
    file: str
    line: int
    start: int
    end: int
    old: str
    new: str
    description: str
    tests: tuple[str, ...]
    function: str = ""
    operator: str = ""
    context: str = ""  # generated: the changed line before → after
    problem: str = ""  # why it cannot be applied on this revision (a curated text not found once)

    @property
    def change(self) -> str:
        return self.context or f"{_one_line(self.old)} → {_one_line(self.new)}"


def _one_line(s: str) -> str:
    return " ⏎ ".join(part.strip() for part in s.splitlines()) if "\n" in s else s


class MutantError(Exception):
    """A mutant that cannot be applied as defined (not found, found more than once, text changed)."""


def curated_mutant(c: Curated, source: bytes) -> Mutant:
    """Locate ``c`` in ``source``: its text must occur exactly once."""
    old = c.old.encode()
    count = source.count(old)
    if count != 1:
        raise MutantError(f"{c.name}: {c.old!r} occurs {count} times in {c.file} (must be exactly once)")
    start = source.index(old)
    line = source.count(b"\n", 0, start) + 1
    return Mutant(
        id=c.name,
        kind="curated",
        file=c.file,
        line=line,
        start=start,
        end=start + len(old),
        old=c.old,
        new=c.new,
        description=c.description,
        tests=c.tests or TESTS_BY_FILE[c.file],
        function="",
        operator="curated",
    )


def apply_mutant(source: bytes, m: Mutant) -> bytes:
    """``source`` with ``m`` applied by exact span replacement; refuses when the span does not hold ``m.old``."""
    if m.problem:
        raise MutantError(m.problem)
    if source[m.start : m.end] != m.old.encode():
        raise MutantError(
            f"{m.id}: expected {m.old!r} at bytes {m.start}:{m.end} of {m.file}, found "
            f"{source[m.start : m.end].decode(errors='replace')!r}"
        )
    return source[: m.start] + m.new.encode() + source[m.end :]


class applied:
    """Context manager: ``m`` written into ``root / m.file`` (checked to still parse); the original bytes are
    written back on exit, whatever happens inside, and checked."""

    def __init__(self, root: Path, m: Mutant):
        self.path = Path(root) / m.file
        self.mutant = m
        self.original = b""

    def __enter__(self) -> Path:
        self.original = self.path.read_bytes()
        mutated = apply_mutant(self.original, self.mutant)
        try:
            ast.parse(mutated)
        except SyntaxError as exc:
            raise MutantError(f"{self.mutant.id}: the mutated {self.mutant.file} does not parse: {exc}") from exc
        self.path.write_bytes(mutated)
        return self.path

    def __exit__(self, *exc) -> None:
        self.path.write_bytes(self.original)
        if self.path.read_bytes() != self.original:  # pragma: no cover - a full disk, say
            raise RuntimeError(f"could not restore {self.path}")


# --- generated mutants ---------------------------------------------------------------------------------------

_BINOP = {ast.Add: ("+", "-"), ast.Sub: ("-", "+"), ast.Mult: ("*", "/"), ast.Div: ("/", "*")}
_CMPOP = {ast.Lt: ("<", "<="), ast.LtE: ("<=", "<"), ast.Gt: (">", ">="), ast.GtE: (">=", ">")}


class _Lines:
    """Byte offsets of (lineno, col_offset) positions of an AST of ``source`` (bytes)."""

    def __init__(self, source: bytes):
        self.source = source
        self.starts = [0]
        for i, b in enumerate(source):
            if b == 0x0A:
                self.starts.append(i + 1)

    def offset(self, lineno: int, col: int) -> int:
        return self.starts[lineno - 1] + col

    def span(self, node) -> tuple[int, int]:
        return self.offset(node.lineno, node.col_offset), self.offset(node.end_lineno, node.end_col_offset)

    def text(self, a: int, b: int) -> str:
        return self.source[a:b].decode()


def _operator_between(lines: _Lines, left, right, symbol: str) -> tuple[int, int] | None:
    """Span of the operator token ``symbol`` between the nodes ``left`` and ``right`` (parentheses, spaces, line
    continuations and comments may surround it); None when the text between them is anything else."""
    a = lines.offset(left.end_lineno, left.end_col_offset)
    b = lines.offset(right.lineno, right.col_offset)
    between = lines.text(a, b)
    stripped = re.sub(r"#[^\n]*", "", between)
    stripped = re.sub(r"[\s()\\]", "", stripped)
    if stripped != symbol:
        return None
    i = between.find(symbol)
    # a '#' comment could hold the symbol too: take the first occurrence outside comments
    while i >= 0 and "#" in between[:i].split("\n")[-1]:
        i = between.find(symbol, i + 1)
    if i < 0:  # pragma: no cover - stripped == symbol guarantees one
        return None
    start = a + len(between[:i].encode())
    return start, start + len(symbol.encode())


def _constant_mutations(value) -> list[tuple[str, object]]:
    """(operator name, new value) for a numeric constant."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return []
    if value == 0:
        return [("const 0→1", type(value)(1))]
    if value == 1:
        return [("const 1→0", type(value)(0)), ("const 1→2", type(value)(2))]
    if isinstance(value, int):
        return [("const c→c+1", value + 1)]
    return [("const c→1.01c", float(f"{value * 1.01:.12g}"))]


def _names_in(node) -> set[str]:
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}


def _functions(tree) -> dict[str, ast.AST]:
    """Qualified name → def node, for module-level functions, methods and nested functions."""
    out: dict[str, ast.AST] = {}

    def visit(body, prefix):
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                q = prefix + node.name
                out[q] = node
                visit(node.body, q + ".")
            elif isinstance(node, ast.ClassDef):
                visit(node.body, prefix + node.name + ".")

    visit(tree.body, "")
    return out


def _mutation_nodes(fn, skip_if_names: tuple[str, ...]):
    """(node, in_index) for the nodes of ``fn``'s body, not descending into nested defs, classes and lambdas (a
    nested function is its own target), the bodies of ``if`` statements reading ``skip_if_names`` (their ``else``
    is kept), docstrings, subscript indices or ``range(...)`` arguments (a changed index or loop bound reads or
    writes out of bounds in compiled code: a crash, not a test)."""
    skip = set(skip_if_names)

    def visit(node, parent, in_index):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            return
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            return  # a docstring
        if isinstance(node, ast.If) and skip and _names_in(node.test) & skip:
            for stmt in node.orelse:
                yield from visit(stmt, node, in_index)
            return
        if isinstance(parent, ast.Subscript) and node is parent.slice:
            in_index = True
        if isinstance(parent, ast.Call) and isinstance(parent.func, ast.Name) and parent.func.id == "range":
            in_index = in_index or node is not parent.func
        yield node, in_index
        for child in ast.iter_child_nodes(node):
            yield from visit(child, node, in_index)

    for stmt in fn.body:
        yield from visit(stmt, fn, False)


def generate_mutants(file: str, source: bytes, target: Target, tests: tuple[str, ...] = ()) -> list[Mutant]:
    """All generated mutants of ``target``'s functions in ``source`` (the text of ``file``), in source order.

    A mutant's id names the file, the function, the operator, the text changed and its occurrence among the
    function's mutants with the same operator and text: it survives edits elsewhere in the file, so a mutant set
    can be re-run on a later revision (``--rerun-survivors``)."""
    tree = ast.parse(source)
    lines = _Lines(source)
    fns = _functions(tree)
    names = target.functions or tuple(fns)
    missing = [n for n in names if n not in fns]
    if missing:
        raise MutantError(f"{file}: no function(s) {', '.join(missing)}")
    tests = tests or TESTS_BY_FILE[file]
    out: list[Mutant] = []
    for qual in names:
        raw: list[tuple[int, int, str, str, str]] = []  # start, end, old, new, operator
        for node, in_index in _mutation_nodes(fns[qual], target.skip_if_names):
            if isinstance(node, ast.BinOp) and type(node.op) in _BINOP:
                sym, rep = _BINOP[type(node.op)]
                span = _operator_between(lines, node.left, node.right, sym)
                if span:
                    raw.append((*span, sym, rep, f"binop {sym}→{rep}"))
            elif isinstance(node, ast.Compare):
                operands = [node.left, *node.comparators]
                for i, op in enumerate(node.ops):
                    if type(op) in _CMPOP:
                        sym, rep = _CMPOP[type(op)]
                        span = _operator_between(lines, operands[i], operands[i + 1], sym)
                        if span:
                            raw.append((*span, sym, rep, f"compare {sym}→{rep}"))
            elif isinstance(node, ast.Constant) and not in_index:
                a, b = lines.span(node)
                text = lines.text(a, b)
                for opname, value in _constant_mutations(node.value):
                    raw.append((a, b, text, repr(value), opname))
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "abs":
                if len(node.args) == 1 and not node.keywords:
                    a, b = lines.span(node)
                    inner = lines.text(*lines.span(node.args[0]))
                    raw.append((a, b, lines.text(a, b), f"({inner})", "abs removed"))
            elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
                a, _ = lines.span(node)
                if source[a : a + 1] == b"-":
                    raw.append((a, a + 1, "-", "", "unary minus removed"))
        seen: dict[tuple[str, str, str], int] = {}
        for start, end, old, new, opname in sorted(set(raw)):
            key = (opname, old, new)
            k = seen.get(key, 0)
            seen[key] = k + 1
            digest = hashlib.sha1(f"{file}|{qual}|{opname}|{old}|{new}|{k}".encode()).hexdigest()[:10]
            line = source.count(b"\n", 0, start) + 1
            a, b = lines.starts[line - 1], source.find(b"\n", end)
            b = len(source) if b < 0 else b
            before = source[a:b].decode().strip()
            after = (source[a:start] + new.encode() + source[end:b]).decode().strip()
            out.append(
                Mutant(
                    id=f"{Path(file).parent.name}/{Path(file).stem}:{qual}:{digest}",
                    kind="generated",
                    file=file,
                    line=line,
                    start=start,
                    end=end,
                    old=old,
                    new=new,
                    description=f"{opname} in {qual}",
                    tests=tests,
                    function=qual,
                    operator=opname,
                    context=f"{before} → {after}",
                )
            )
    out.sort(key=lambda m: (m.start, m.id))
    return out


def all_generated(root: Path, files) -> list[Mutant]:
    pool: list[Mutant] = []
    for f in files:
        pool.extend(generate_mutants(f, (Path(root) / f).read_bytes(), GENERATED_TARGETS[f]))
    return pool


def sample_mutants(pool: list[Mutant], n: int, seed: int) -> list[Mutant]:
    """``n`` mutants of ``pool`` drawn reproducibly with ``seed`` (the pool's order does not matter)."""
    ordered = sorted(pool, key=lambda m: m.id)
    if n >= len(ordered):
        return ordered
    return random.Random(seed).sample(ordered, n)


def curated_mutants(root: Path, names=None) -> list[Mutant]:
    """The curated mutants located in the tree at ``root``; one that does not apply exactly once there (its code
    changed or was removed since) comes back with its ``problem``, to be recorded as an error, not run."""
    out = []
    for c in CURATED:
        if names is not None and c.name not in names:
            continue
        try:
            out.append(curated_mutant(c, (Path(root) / c.file).read_bytes()))
        except (MutantError, FileNotFoundError) as exc:
            tests = c.tests or TESTS_BY_FILE[c.file]
            out.append(
                Mutant(
                    c.name,
                    "curated",
                    c.file,
                    0,
                    0,
                    0,
                    c.old,
                    c.new,
                    c.description,
                    tests,
                    "",
                    "curated",
                    problem=f"does not apply on this revision: {exc}",
                )
            )
    return out


# ---------------------------------------------------------------------------------------------------------------
# snapshots and test runs


def resolve_rev(rev: str) -> str:
    out = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--verify", f"{rev}^{{commit}}"],
        check=True,
        capture_output=True,
        text=True,
    )
    return out.stdout.strip()


def extract_snapshot(rev: str, dest: Path) -> Path:
    """The tree of ``rev`` (``git archive``) extracted into ``dest``: no working-tree edits, no caches."""
    data = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True, capture_output=True).stdout
    dest.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:") as tar:
        tar.extractall(dest, filter="data")
    return dest


def test_env(snapshot: Path, numba_cache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(snapshot / "src")
    env["NUMBA_CACHE_DIR"] = str(numba_cache)
    # no bytecode cache: a .pyc is keyed on the source's mtime (in seconds) and size, so a same-size mutant written
    # within the second of an earlier import could run the old code
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def sanity_check(snapshot: Path, work: Path, python: str) -> dict:
    """Which scaralab the tests import and where numba caches: the snapshot's package, the fresh cache folder."""
    cache = work / "numba-sanity"
    cache.mkdir()
    code = (
        "import scaralab, numba, numba.core.config as c; "
        "from scaralab.model import kernels, paper_robot, mass_matrix; import numpy as np; "
        "mass_matrix(paper_robot(drives=False), np.zeros(4)); "
        "print(scaralab.__file__); print(c.CACHE_DIR); print(numba.__version__)"
    )
    out = subprocess.run(
        [python, "-c", code], cwd=snapshot, env=test_env(snapshot, cache), capture_output=True, text=True
    )
    if out.returncode != 0:
        raise SystemExit(f"sanity check failed:\n{out.stdout}\n{out.stderr}")
    pkg, cache_dir, numba_version = out.stdout.split()[-3:]
    if not Path(pkg).resolve().is_relative_to(snapshot.resolve()):
        raise SystemExit(f"the tests would import {pkg}, not the snapshot's package under {snapshot}")
    written = sorted(p.name for p in cache.rglob("*.nbi"))
    in_tree = sorted(str(p) for p in (snapshot / "src").rglob("*.nbi"))
    if not written or in_tree or Path(cache_dir).resolve() != cache.resolve():
        raise SystemExit(f"NUMBA_CACHE_DIR not honoured: {cache_dir}, index files there {written}, in tree {in_tree}")
    shutil.rmtree(cache, ignore_errors=True)
    return {"scaralab": pkg, "numba_cache_dir": cache_dir, "numba": numba_version, "cache_files": len(written)}


_FAIL_LINE = re.compile(r"^(FAILED|ERROR) (\S+)(.*)$", re.M)


def first_failure(output: str) -> str:
    """The first failing test of a pytest run (from its short summary), with the start of its message."""
    m = _FAIL_LINE.search(output)
    if not m:
        return ""
    tail = m.group(3).strip()
    if tail.startswith("- "):
        tail = tail[2:]
    return (f"{m.group(2)} — {tail}" if tail else m.group(2))[:240]


def classify(returncode: int, output: str) -> str:
    """killed / survived / error from a pytest exit status: 1 (tests failed), 2 with collection errors (the
    mutant broke an import) and a signal (a crash in compiled code) kill; 0 survives; anything else (usage error,
    no tests collected, internal error) is the harness' error."""
    if returncode == 0:
        return "survived"
    if returncode == 1 or returncode < 0:
        return "killed"
    if returncode == 2 and ("error during collection" in output or "errors during collection" in output):
        return "killed"
    return "error"


class Interrupted(Exception):
    """The run was stopped (SIGINT/SIGTERM) while a mutant's tests ran: that mutant has no result."""


_STOP = threading.Event()
_ACTIVE: set[int] = set()  # process groups of the test runs in flight
_ACTIVE_LOCK = threading.Lock()


def stop_all(signum=None, frame=None) -> None:
    """Stop the run now: no new mutant, the test runs in flight killed and left unrecorded (``--resume`` redoes
    them)."""
    _STOP.set()
    with _ACTIVE_LOCK:
        for pgid in list(_ACTIVE):
            try:
                os.killpg(pgid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def run_tests(snapshot: Path, tests, numba_cache: Path, timeout: float, python: str) -> dict:
    """Run ``tests`` (-x -q, no pytest cache) in ``snapshot``; kill the whole process group at ``timeout``."""
    if _STOP.is_set():
        raise Interrupted()
    cmd = [python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    t0 = time.monotonic()
    proc = subprocess.Popen(
        cmd,
        cwd=snapshot,
        env=test_env(snapshot, numba_cache),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    with _ACTIVE_LOCK:
        _ACTIVE.add(proc.pid)
    try:
        output, _ = proc.communicate(timeout=timeout)
        timed_out = False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        output, _ = proc.communicate()
        timed_out = True
    except BaseException:  # interrupted: the test run is in its own session, end it too
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    finally:
        with _ACTIVE_LOCK:
            _ACTIVE.discard(proc.pid)
    if _STOP.is_set():
        raise Interrupted()
    seconds = time.monotonic() - t0
    outcome = "timeout" if timed_out else classify(proc.returncode, output)
    return {
        "outcome": outcome,
        "returncode": proc.returncode,
        "seconds": round(seconds, 1),
        "first_failure": first_failure(output) if outcome == "killed" else "",
        "tail": output[-1500:] if outcome in ("error", "timeout") else "",
    }


def run_mutant(m: Mutant, snapshot: Path, work: Path, timeout: float, python: str) -> dict:
    """Apply ``m`` to ``snapshot``, run its tests with a fresh numba cache, restore the file."""
    cache = Path(tempfile.mkdtemp(prefix="numba-", dir=work))
    try:
        with applied(snapshot, m):
            res = run_tests(snapshot, m.tests, cache, timeout, python)
    except MutantError as exc:
        res = {"outcome": "error", "returncode": None, "seconds": 0.0, "first_failure": "", "tail": str(exc)}
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    stray = list((snapshot / "src").rglob("*.nbi"))
    if stray:  # numba wrote beside the sources: the next mutant could load it
        for p in (snapshot / "src").rglob("*.nb[ic]"):
            p.unlink()
        res["tail"] = (res.get("tail", "") + f"\nwarning: {len(stray)} numba cache files in the snapshot").strip()
    return res


# ---------------------------------------------------------------------------------------------------------------
# results: JSON (incremental, resumable) and markdown


def mutant_record(m: Mutant, rev: str, res: dict) -> dict:
    return {
        "id": m.id,
        "rev": rev,
        "kind": m.kind,
        "file": m.file,
        "line": m.line,
        "function": m.function,
        "operator": m.operator,
        "change": m.change,
        "old": m.old,
        "new": m.new,
        "description": m.description,
        "tests": list(m.tests),
        "outcome": res["outcome"],
        "seconds": res["seconds"],
        "first_failure": res.get("first_failure", ""),
        "returncode": res.get("returncode"),
        "detail": res.get("tail", ""),
        "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def load_results(path: Path) -> dict:
    if not Path(path).exists():
        return {"format": FORMAT, "tool": "tools/mutate.py", "runs": [], "results": []}
    data = json.loads(Path(path).read_text())
    if data.get("format") != FORMAT:
        raise SystemExit(f"{path}: format {data.get('format')!r}, this tool writes format {FORMAT}")
    return data


def write_atomic(path: Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def done_ids(data: dict, rev: str) -> set[str]:
    return {r["id"] for r in data["results"] if r["rev"] == rev}


def todo_mutants(chosen: list[Mutant], data: dict, rev: str) -> list[Mutant]:
    """``chosen`` less the mutants ``data`` already holds a result of for ``rev`` (what ``--resume`` runs)."""
    done = done_ids(data, rev)
    return [m for m in chosen if m.id not in done]


def score(results: list[dict]) -> dict:
    """Counts and the mutation score (killed + timed out) / (all − errors)."""
    n = {k: sum(r["outcome"] == k for r in results) for k in ("killed", "timeout", "survived", "error")}
    valid = n["killed"] + n["timeout"] + n["survived"]
    n["total"] = len(results)
    n["score"] = (n["killed"] + n["timeout"]) / valid if valid else None
    secs = [r["seconds"] for r in results if r["outcome"] != "error"]
    n["median_seconds"] = statistics.median(secs) if secs else None
    return n


def _cell(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def render_markdown(data: dict) -> str:
    """The table of every revision's mutants and its score (a survivors re-run also scored over its base set)."""
    out = [
        "# Mutation testing",
        "",
        "Written by `tools/mutate.py` (see `docs/testing.md`). Score = (killed + timeout) / (total − error).",
        "",
    ]
    revs = []
    for r in data["results"]:
        if r["rev"] not in revs:
            revs.append(r["rev"])
    runs = {run["rev"]: run for run in data["runs"]}
    for rev in revs:
        rows = [r for r in data["results"] if r["rev"] == rev]
        s = score(rows)
        run = runs.get(rev, {})
        out.append(f"## Revision {rev[:10]}")
        out.append("")
        pct = f"{100 * s['score']:.0f} %" if s["score"] is not None else "n/a"
        med = f"{s['median_seconds']:.0f} s" if s["median_seconds"] is not None else "n/a"
        out.append(
            f"**Score {s['killed'] + s['timeout']}/{s['total'] - s['error']} = {pct}** "
            f"(killed {s['killed']}, timeout {s['timeout']}, survived {s['survived']}, error {s['error']}; "
            f"median {med} a mutant)."
        )
        base = run.get("rerun_of")
        if base:
            killed = base["killed"] + s["killed"] + s["timeout"]
            out.append(
                f"Re-run of the {s['total']} survivors of {base['rev'][:10]} ({base['path']}): on the base set "
                f"{killed}/{base['total']} = {100 * killed / base['total']:.0f} % killed."
            )
        if run.get("selection"):
            out.append(f"Selection: {run['selection']}.")
        out.append("")
        out.append("| id | kind | file:line | change | outcome | s | first failing test / note |")
        out.append("|---|---|---|---|---|---|---|")
        order = {"survived": 0, "error": 1, "timeout": 2, "killed": 3}
        for r in sorted(rows, key=lambda r: (order[r["outcome"]], r["kind"], r["file"], r["line"])):
            note = r["first_failure"] or (r["detail"].strip().splitlines()[-1] if r["detail"].strip() else "")
            out.append(
                f"| {_cell(r['id'])} | {r['kind']} | {r['file'].removeprefix('src/scaralab/')}:{r['line']} | "
                f"`{_cell(r['change'])}` | **{r['outcome']}** | {r['seconds']:.0f} | {_cell(note)} |"
            )
        survivors = [r for r in rows if r["outcome"] == "survived"]
        if survivors:
            out.append("")
            out.append("Survivors (tests run):")
            out.append("")
            for r in survivors:
                out.append(f"- `{r['id']}`: {r['description']} — {', '.join(Path(t).name for t in r['tests'])}")
        out.append("")
    return "\n".join(out)


class Recorder:
    """Appends each finished mutant to the JSON (atomically rewritten) and re-renders the markdown."""

    def __init__(self, json_path: Path, md_path: Path, data: dict):
        self.json_path, self.md_path, self.data = Path(json_path), Path(md_path), data
        self.lock = threading.Lock()

    def save(self) -> None:
        write_atomic(self.json_path, json.dumps(self.data, indent=1, ensure_ascii=False) + "\n")
        write_atomic(self.md_path, render_markdown(self.data) + "\n")

    def add(self, record: dict) -> None:
        with self.lock:
            self.data["results"].append(record)
            self.save()

    def set_run(self, run: dict) -> None:
        with self.lock:
            self.data["runs"] = [r for r in self.data["runs"] if r["rev"] != run["rev"]] + [run]
            self.save()


# ---------------------------------------------------------------------------------------------------------------
# command line


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--rev", default="HEAD", help="git revision to snapshot and mutate (default HEAD)")
    p.add_argument("--only", action="append", metavar="NAME", help="run only this mutant (curated name or id)")
    p.add_argument("--no-curated", action="store_true", help="leave the curated mutants out")
    p.add_argument("--sample", type=int, default=0, metavar="N", help="add N generated mutants (-1: all)")
    p.add_argument("--seed", type=int, default=1, help="seed of --sample (default 1)")
    p.add_argument("--files", nargs="+", metavar="FILE", help="generated mutants only from these target files")
    p.add_argument("--rerun-survivors", type=Path, metavar="FROM.json", help="run only the survivors listed there")
    p.add_argument("--from-rev", metavar="REV", help="with --rerun-survivors: whose survivors (default the latest)")
    p.add_argument("--list", action="store_true", help="list the selected mutants and exit")
    p.add_argument("--workers", type=int, default=1, help="mutants run in parallel (default 1)")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per mutant before it counts as timeout")
    p.add_argument("--resume", action="store_true", help="skip mutants already in the JSON for this revision")
    p.add_argument("--fresh", action="store_true", help="drop this revision's earlier results from the JSON")
    p.add_argument("--no-baseline", action="store_true", help="skip the unmutated run of the selected test files")
    p.add_argument("--stop-after", type=float, metavar="MIN", help="launch no new mutant after MIN minutes")
    p.add_argument("--json", type=Path, default=DEFAULT_JSON, help="results (default benchmarks/results/mutation.json)")
    p.add_argument("--md", type=Path, default=DEFAULT_MD, help="table (default benchmarks/results/mutation.md)")
    p.add_argument("--python", default=sys.executable, help="interpreter that runs the tests (default: this one)")
    p.add_argument("--keep", action="store_true", help="keep the temporary snapshot folder")
    return p.parse_args(argv)


def survivors_base(data: dict, rev: str, from_rev: str | None = None) -> tuple[str, list[dict]]:
    """The revision whose survivors a ``--rerun-survivors`` run takes and its results: ``from_rev`` (a full hash or
    a prefix) or else the latest earlier revision with results in ``data`` other than ``rev``."""
    order = [run["rev"] for run in data["runs"]] + [r["rev"] for r in data["results"]]
    with_results = {r["rev"] for r in data["results"]}
    revs = [r for i, r in enumerate(order) if r != rev and r in with_results and r not in order[:i]]
    if from_rev:
        revs = [r for r in revs if r.startswith(from_rev)]
    if not revs:
        raise SystemExit(f"no results of a revision other than {rev[:10]} to take survivors from")
    base = revs[-1]
    return base, [r for r in data["results"] if r["rev"] == base]


def select(args, snapshot: Path) -> tuple[list[Mutant], str]:
    """The mutants of this run and a one-line description of the selection."""
    files = args.files or list(GENERATED_TARGETS)
    unknown = [f for f in files if f not in GENERATED_TARGETS]
    if unknown:
        raise SystemExit(f"--files: no generated targets for {unknown}; targets: {list(GENERATED_TARGETS)}")
    if args.rerun_survivors:
        base_rev, base_rows = survivors_base(load_results(args.rerun_survivors), args.rev_full, args.from_rev)
        wanted = [r for r in base_rows if r["outcome"] == "survived"]
        by_id = {m.id: m for m in curated_mutants(snapshot)}
        # a file that is no target any more or is gone on this revision (control/kernels.py, split up at e1416a1)
        # has no mutants here: its survivors are recorded as not found below
        gen_files = sorted(
            f
            for f in {r["file"] for r in wanted if r["kind"] == "generated"}
            if f in GENERATED_TARGETS and (snapshot / f).is_file()
        )
        by_id.update({m.id: m for m in all_generated(snapshot, gen_files)})
        chosen = []
        for r in wanted:
            if r["id"] in by_id:
                chosen.append(by_id[r["id"]])
            else:  # recorded as an error: not killed, so the score over the base set stays honest
                print(f"not found on this revision (function renamed or its text changed): {r['id']}")
                chosen.append(
                    Mutant(
                        r["id"],
                        r["kind"],
                        r["file"],
                        r["line"],
                        0,
                        0,
                        r.get("old", ""),
                        r.get("new", ""),
                        r["description"],
                        tuple(r["tests"]),
                        r["function"],
                        r["operator"],
                        context=r["change"],
                        problem="not found on this revision (its function or text changed)",
                    )
                )
        return chosen, f"the {len(wanted)} survivors of {base_rev[:10]} in {args.rerun_survivors}"
    chosen: list[Mutant] = []
    if args.only:
        pool = {m.id: m for m in curated_mutants(snapshot)}
        if any(name not in pool for name in args.only):
            pool.update({m.id: m for m in all_generated(snapshot, files)})
        bad = [n for n in args.only if n not in pool]
        if bad:
            raise SystemExit(f"--only: no mutant {bad}; see --list")
        return [pool[n] for n in args.only], "only " + ", ".join(args.only)
    parts = []
    if not args.no_curated:
        chosen += curated_mutants(snapshot)
        parts.append(f"{len(chosen)} curated")
    if args.sample:
        pool = all_generated(snapshot, files)
        picked = sample_mutants(pool, len(pool) if args.sample < 0 else args.sample, args.seed)
        chosen += picked
        parts.append(f"{len(picked)} of {len(pool)} generated (seed {args.seed}) over " + ", ".join(files))
    return chosen, " + ".join(parts)


def main(argv=None) -> int:
    args = _parse(argv)
    rev = args.rev_full = resolve_rev(args.rev)
    signal.signal(signal.SIGTERM, stop_all)
    signal.signal(signal.SIGINT, stop_all)
    work = Path(tempfile.mkdtemp(prefix="scaralab-mutate-"))
    try:
        base = extract_snapshot(rev, work / "snapshot")
        chosen, selection = select(args, base)
        if args.list:
            print(f"revision {rev[:10]}: {selection}")
            for m in chosen:
                print(f"{m.id:60s} {m.file.removeprefix('src/scaralab/')}:{m.line:<5d} {m.change}")
            if not args.rerun_survivors:
                for f in args.files or GENERATED_TARGETS:
                    n = len(generate_mutants(f, (base / f).read_bytes(), GENERATED_TARGETS[f]))
                    print(f"generated pool: {n:4d} in {f}")
            return 0

        data = load_results(args.json)
        if done_ids(data, rev) and not (args.resume or args.fresh or args.rerun_survivors):
            raise SystemExit(f"{args.json} already holds results for {rev[:10]}: pass --resume or --fresh")
        if args.fresh:
            data["results"] = [r for r in data["results"] if r["rev"] != rev]
        rec = Recorder(args.json, args.md, data)
        todo = todo_mutants(chosen, data, rev)
        print(f"revision {rev[:10]}: {selection}; {len(chosen) - len(todo)} already done, {len(todo)} to run")

        run = next((r for r in data["runs"] if r["rev"] == rev), {"rev": rev})
        run.update(
            {
                "selection": selection,
                "started": run.get("started") or _now(),
                "python": args.python,
                "timeout_s": args.timeout,
                "workers": args.workers,
            }
        )
        run["sanity"] = sanity_check(base, work, args.python)
        print(f"sanity: tests import {run['sanity']['scaralab']}; numba cache in {run['sanity']['numba_cache_dir']}")
        if args.rerun_survivors:
            base_rev, base_rows = survivors_base(load_results(args.rerun_survivors), rev, args.from_rev)
            s = score(base_rows)
            run["rerun_of"] = {
                "path": str(args.rerun_survivors),
                "rev": base_rev,
                "total": s["total"] - s["error"],
                "killed": s["killed"] + s["timeout"],
            }
        tests = sorted({t for m in todo for t in m.tests})
        if todo and not args.no_baseline and "baseline" not in run:
            print(f"baseline: {len(tests)} test files unmutated …", flush=True)
            cache = Path(tempfile.mkdtemp(prefix="numba-", dir=work))
            res = run_tests(base, tests, cache, args.timeout * 2, args.python)
            shutil.rmtree(cache, ignore_errors=True)
            if res["outcome"] != "survived":
                print(res["tail"] or res["first_failure"])
                raise SystemExit(f"the unmutated snapshot fails its tests ({res['outcome']}): fix that first")
            run["baseline"] = {"tests": tests, "seconds": res["seconds"]}
            print(f"baseline passed in {res['seconds']:.0f} s")
        rec.set_run(run)

        t_start = time.monotonic()
        workers = max(1, args.workers)
        snapshots = [base] + [
            Path(shutil.copytree(base, work / f"snapshot{i}", ignore=shutil.ignore_patterns("__pycache__")))
            for i in range(1, workers)
        ]
        free = list(snapshots)
        free_lock = threading.Lock()

        def job(m: Mutant):
            with free_lock:
                snap = free.pop()
            try:
                res = run_mutant(m, snap, work, args.timeout, args.python)
            except Interrupted:
                print(f"stopped: {m.id} left unrecorded")
                return
            finally:
                with free_lock:
                    free.append(snap)
            rec.add(mutant_record(m, rev, res))
            note = res["first_failure"] or ""
            print(f"{res['outcome']:8s} {res['seconds']:6.0f} s  {m.id}  {m.change}  {note[:100]}", flush=True)

        with concurrent.futures.ThreadPoolExecutor(workers) as pool:
            futures = []
            pending = list(todo)
            while pending or futures:
                while pending and len(futures) < workers:
                    if _STOP.is_set():
                        print(f"stopped: {len(pending)} mutant(s) not launched")
                        pending = []
                        break
                    if args.stop_after is not None and time.monotonic() - t_start > 60 * args.stop_after:
                        print(f"--stop-after {args.stop_after} min: {len(pending)} mutant(s) not launched")
                        pending = []
                        break
                    futures.append(pool.submit(job, pending.pop(0)))
                if not futures:
                    break
                finished, _ = concurrent.futures.wait(futures, return_when=concurrent.futures.FIRST_COMPLETED)
                for f in finished:
                    f.result()
                futures = [f for f in futures if not f.done()]
        s = score([r for r in rec.data["results"] if r["rev"] == rev])
        print(
            f"revision {rev[:10]}: killed {s['killed']}, timeout {s['timeout']}, survived {s['survived']}, "
            f"error {s['error']} of {s['total']}; results in {args.json} and {args.md}"
        )
        return 0
    finally:
        if args.keep:
            print(f"kept {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


if __name__ == "__main__":
    sys.exit(main())
