"""The mutation-testing driver's own logic (tools/mutate.py): locating and applying mutants, restoring files,
generated mutants by exact source span, results files and resuming. Fast: no mutant is run."""

from __future__ import annotations

import ast
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_tool():
    spec = importlib.util.spec_from_file_location("scaralab_mutate_tool", ROOT / "tools" / "mutate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


mt = _load_tool()

SOURCE = '''"""Module doc."""


def f(p, q, out):
    """Doc 1.5 < 2."""
    # θ̇ in a comment: a multi-byte character before the code on later lines
    out[0] = p[1] * q + 2.5  # x ² + y
    for j in range(4):
        out[j] = -abs(q - p[j]) / 3.0
    if q < 0.0 and p[0] >= 1:
        return 0
    return 1


def g(x, safe):
    if safe:
        x = x + 1.0
    else:
        x = x * 2.0
    def inner(y):
        return y - 1
    return inner(x)


class K:
    def m(self, a):
        return a > 0
'''


def _gen(source=SOURCE, functions=(), skip=()):
    return mt.generate_mutants("pkg/mod.py", source.encode(), mt.Target(functions, skip), tests=("tests/t.py",))


MEASURED_REV = "b5a6d4c"  # the revision the curated list was written for (the "before" score)


def _at_rev(rev: str, path: str) -> bytes:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip(f"git or revision {rev} not available")
    return out.stdout


#: curated mutants whose code a later revision removed (recorded as errors when run, never silently skipped)
REMOVED = {"gravity-into-scaled"}  # gravity_into, a dead kernel, removed at e50e0b5


def test_every_curated_mutant_applies_exactly_once_in_the_working_tree():
    # the curated list follows the code: the mutants of the control laws point at their modules since the laws
    # became plug-ins (control/laws/), the rest are unchanged since the measured revision
    for c in mt.CURATED:
        if c.name in REMOVED:
            assert c.old.encode() not in (ROOT / c.file).read_bytes(), c.name
            continue
        source = (ROOT / c.file).read_bytes()
        m = mt.curated_mutant(c, source)
        assert m.tests, c.name
        for t in m.tests:
            assert (ROOT / t).is_file(), (c.name, t)
        mutated = mt.apply_mutant(source, m)
        ast.parse(mutated)
        assert mutated.count(c.new.encode()) == 1


def test_the_curated_mutants_of_unmoved_code_apply_at_the_measured_revision():
    # the laws' code moved to control/laws/, the loop's body one level in (into its variant factory)
    moved = {"src/scaralab/control/laws/base.py", "src/scaralab/control/laws/cascade.py"}
    for c in mt.CURATED:
        if c.file in moved or c.name in REMOVED or c.name == "delay-one-extra-sample":
            continue
        source = _at_rev(MEASURED_REV, c.file)
        assert source.count(c.old.encode()) == 1, c.name


def test_no_curated_mutant_is_ambiguous_in_the_working_tree():
    # edits since the measured revision may remove a mutant's code (it is then recorded as an error), never make
    # it match twice
    for c in mt.CURATED:
        path = ROOT / c.file
        if path.exists():
            assert path.read_bytes().count(c.old.encode()) <= 1, c.name


def test_a_curated_mutant_whose_code_is_gone_is_recorded_as_an_error(tmp_path):
    (tmp_path / "src" / "scaralab" / "control" / "laws").mkdir(parents=True)
    (tmp_path / "src" / "scaralab" / "control" / "laws" / "base.py").write_text("x = 1\n")
    [m] = mt.curated_mutants(tmp_path, names={"velocity-filter-base-period"})
    assert "does not apply on this revision" in m.problem and "occurs 0 times" in m.problem
    res = mt.run_mutant(m, tmp_path, tmp_path, timeout=1.0, python=sys.executable)
    assert res["outcome"] == "error" and "occurs 0 times" in res["tail"]
    assert (tmp_path / "src" / "scaralab" / "control" / "laws" / "base.py").read_text() == "x = 1\n"


def test_a_curated_mutant_found_twice_or_never_is_refused():
    twice = mt.Curated("x", "pkg/mod.py", "a + b", "a - b", "d", ("t",))
    with pytest.raises(mt.MutantError, match="occurs 2 times"):
        mt.curated_mutant(twice, b"y = a + b\nz = a + b\n")
    with pytest.raises(mt.MutantError, match="occurs 0 times"):
        mt.curated_mutant(twice, b"y = a * b\n")


def test_applied_changes_the_file_and_restores_it_even_on_failure(tmp_path):
    f = tmp_path / "pkg" / "mod.py"
    f.parent.mkdir()
    f.write_text(SOURCE, encoding="utf-8")
    original = f.read_bytes()
    m = mt.curated_mutant(mt.Curated("n", "pkg/mod.py", "/ 3.0", "/ 4.0", "d", ("t",)), original)
    with mt.applied(tmp_path, m):
        assert b"/ 4.0" in f.read_bytes() and b"/ 3.0" not in f.read_bytes()
    assert f.read_bytes() == original
    with pytest.raises(RuntimeError):
        with mt.applied(tmp_path, m):
            raise RuntimeError("a test run that blew up")
    assert f.read_bytes() == original


def test_a_mutant_whose_text_moved_or_that_does_not_parse_is_refused(tmp_path):
    f = tmp_path / "mod.py"
    f.write_bytes(b"x = 1 + 2\n")
    bad = mt.Mutant("b", "curated", "mod.py", 1, 4, 5, "-", "+", "d", ("t",))
    with pytest.raises(mt.MutantError, match="expected"):
        mt.apply_mutant(f.read_bytes(), bad)
    broken = mt.Mutant("c", "curated", "mod.py", 1, 6, 7, "+", "+ )", "d", ("t",))
    with pytest.raises(mt.MutantError, match="does not parse"):
        with mt.applied(tmp_path, broken):
            pass
    assert f.read_bytes() == b"x = 1 + 2\n"


def test_generated_mutants_replace_exactly_their_span_after_multibyte_text():
    src = SOURCE.encode()
    mutants = _gen()
    assert mutants
    for m in mutants:
        assert src[m.start : m.end] == m.old.encode()
        mutated = mt.apply_mutant(src, m)
        ast.parse(mutated)  # every mutant still parses
        # only the span changed
        assert mutated[: m.start] == src[: m.start]
        assert mutated[m.start + len(m.new.encode()) :] == src[m.end :]
    # the '+' of line 7, after the θ̇ comment line and on a line with '²' in its comment
    plus = [m for m in mutants if m.operator == "binop +→-" and m.line == 7]
    assert len(plus) == 1
    tree = ast.parse(mt.apply_mutant(src, plus[0]))
    assign = tree.body[1].body[1]
    assert isinstance(assign.value, ast.BinOp) and isinstance(assign.value.op, ast.Sub)
    assert plus[0].change == "out[0] = p[1] * q + 2.5  # x ² + y → out[0] = p[1] * q - 2.5  # x ² + y"


def test_generated_operators_and_what_is_left_alone():
    mutants = _gen(functions=("f",))
    ops = {m.operator for m in mutants}
    assert {
        "binop +→-",
        "binop *→/",
        "binop /→*",
        "binop -→+",
        "compare <→<=",
        "compare >=→>",
        "const c→1.01c",
        "const 0→1",
        "const 1→0",
        "const 1→2",
        "abs removed",
        "unary minus removed",
    } <= ops
    olds = {(m.operator, m.old, m.new) for m in mutants}
    assert ("const c→1.01c", "3.0", "3.03") in olds
    assert ("abs removed", "abs(q - p[j])", "(q - p[j])") in olds
    # no docstring, no subscript index (p[1], out[j]), no range() bound
    assert all(m.line != 5 for m in mutants)
    assert not any(m.old in ("4",) for m in mutants)
    assert not any(m.operator.startswith("const") and m.line == 7 and m.old == "1" for m in mutants)


def test_nested_functions_methods_and_skipped_if_bodies():
    g = _gen(functions=("g",), skip=("safe",))
    # the `if safe:` body is skipped, its else branch kept, the nested def left to its own name
    assert {m.line for m in g} == {19}
    inner = _gen(functions=("g.inner",))
    assert {m.old for m in inner} == {"-", "1"}
    method = _gen(functions=("K.m",))
    assert {m.operator for m in method} == {"compare >→>=", "const 0→1"}
    with pytest.raises(mt.MutantError, match="no function"):
        _gen(functions=("nope",))


def test_generated_ids_survive_edits_elsewhere_in_the_file():
    before = _gen()
    edited = SOURCE.replace('"""Module doc."""', '"""Module doc."""\n\nimport math\nZ = 1 + 2\n')
    after = _gen(edited)
    assert [m.id for m in before] == [m.id for m in after]
    assert all(b.line + 4 == a.line for b, a in zip(before, after))
    assert len({m.id for m in before}) == len(before)


def test_sampling_is_reproducible_and_independent_of_the_pool_order():
    pool = _gen()
    a = mt.sample_mutants(pool, 5, seed=1)
    b = mt.sample_mutants(list(reversed(pool)), 5, seed=1)
    assert [m.id for m in a] == [m.id for m in b]
    assert [m.id for m in mt.sample_mutants(pool, 5, seed=2)] != [m.id for m in a]
    assert len(mt.sample_mutants(pool, 10_000, seed=1)) == len(pool)


def test_the_generated_targets_exist_and_every_mutant_of_them_applies():
    for file, target in mt.GENERATED_TARGETS.items():
        assert file in mt.TESTS_BY_FILE
        src = (ROOT / file).read_bytes()
        mutants = mt.generate_mutants(file, src, target)
        assert mutants, file
        for m in mutants[::7]:
            ast.parse(mt.apply_mutant(src, m))


def test_outcome_from_the_pytest_exit_status_and_the_first_failure():
    out = (
        "..F\n=========================== short test summary info ============================\n"
        "FAILED tests/test_sim.py::test_delay[2] - AssertionError: shift 3 != 2\n"
        "!!!!!!!!!!!!!!!!!!!!!!!!!! stopping after 1 failures !!!!!!!!!!!!!!!!!!!!!!!!!!!\n"
    )
    assert mt.classify(1, out) == "killed"
    assert mt.first_failure(out) == "tests/test_sim.py::test_delay[2] — AssertionError: shift 3 != 2"
    assert mt.classify(0, "") == "survived"
    assert mt.classify(-11, "") == "killed"  # a crash in compiled code
    assert mt.classify(2, "Interrupted: 1 error during collection") == "killed"
    assert mt.classify(4, "usage") == "error"
    assert mt.classify(5, "no tests ran") == "error"


def _record(m, rev, outcome, seconds=10.0):
    return mt.mutant_record(
        m, rev, {"outcome": outcome, "seconds": seconds, "first_failure": "tests/t.py::x — boom", "returncode": 1}
    )


def test_results_are_written_incrementally_as_json_and_markdown(tmp_path):
    js, md = tmp_path / "r" / "mutation.json", tmp_path / "r" / "mutation.md"
    rec = mt.Recorder(js, md, mt.load_results(js))
    rec.set_run({"rev": "a" * 40, "selection": "test"})
    pool = _gen()
    rec.add(_record(pool[0], "a" * 40, "killed"))
    data = json.loads(js.read_text())
    assert [r["id"] for r in data["results"]] == [pool[0].id]  # on disk after the first mutant
    rec.add(_record(pool[1], "a" * 40, "survived", 30.0))
    rec.add(_record(pool[2], "a" * 40, "timeout", 50.0))
    data = json.loads(js.read_text())
    r = data["results"][1]
    for key in ("id", "file", "line", "change", "tests", "outcome", "seconds", "first_failure", "rev"):
        assert key in r
    assert r["outcome"] == "survived" and r["tests"] == ["tests/t.py"]
    text = md.read_text()
    assert "## Revision aaaaaaaaaa" in text
    assert "**Score 2/3 = 67 %**" in text
    assert "survived 1" in text and "median 30 s" in text
    assert pool[1].id in text.split("Survivors")[1]
    assert not list(js.parent.glob(".*tmp"))  # atomic writes leave no temporary file


def test_resume_skips_what_the_json_holds_for_the_same_revision(tmp_path):
    js = tmp_path / "mutation.json"
    rec = mt.Recorder(js, tmp_path / "mutation.md", mt.load_results(js))
    pool = _gen()
    rec.add(_record(pool[0], "a" * 40, "killed"))
    rec.add(_record(pool[1], "b" * 40, "killed"))
    data = mt.load_results(js)
    todo = mt.todo_mutants(pool[:3], data, "a" * 40)
    assert [m.id for m in todo] == [pool[1].id, pool[2].id]
    assert len(mt.todo_mutants(pool[:3], data, "c" * 40)) == 3


def test_survivors_of_an_earlier_revision_and_the_after_score(tmp_path):
    js = tmp_path / "mutation.json"
    rec = mt.Recorder(js, tmp_path / "mutation.md", mt.load_results(js))
    pool = _gen()
    before, after = "a" * 40, "b" * 40
    rec.set_run({"rev": before})
    for m, outcome in zip(pool[:4], ("killed", "survived", "survived", "killed")):
        rec.add(_record(m, before, outcome))
    base, rows = mt.survivors_base(mt.load_results(js), after)
    assert base == before and len(rows) == 4
    assert [r["id"] for r in rows if r["outcome"] == "survived"] == [pool[1].id, pool[2].id]
    with pytest.raises(SystemExit):
        mt.survivors_base(mt.load_results(js), before)
    s = mt.score(rows)
    rec.set_run({"rev": after, "rerun_of": {"path": "x", "rev": before, "total": s["total"], "killed": s["killed"]}})
    rec.add(_record(pool[1], after, "killed"))
    rec.add(_record(pool[2], after, "survived"))
    text = (tmp_path / "mutation.md").read_text()
    assert "on the base set 3/4 = 75 % killed" in text


def _fake_snapshot(tmp_path, body: str) -> Path:
    (tmp_path / "src").mkdir()
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_x.py").write_text(body)
    return tmp_path


def test_a_failing_test_run_kills_and_names_the_test(tmp_path):
    snap = _fake_snapshot(tmp_path, "def test_ok():\n    pass\n\n\ndef test_bad():\n    assert 1 == 2, 'off'\n")
    cache = tmp_path / "cache"
    res = mt.run_tests(snap, ["tests/test_x.py"], cache, timeout=120, python=sys.executable)
    assert res["outcome"] == "killed" and res["returncode"] == 1
    assert res["first_failure"].startswith("tests/test_x.py::test_bad — AssertionError: off")


def test_a_test_run_past_the_timeout_is_stopped_and_reported_apart(tmp_path):
    snap = _fake_snapshot(tmp_path, "import time\n\n\ndef test_slow():\n    time.sleep(60)\n")
    res = mt.run_tests(snap, ["tests/test_x.py"], tmp_path / "cache", timeout=3, python=sys.executable)
    assert res["outcome"] == "timeout" and res["seconds"] < 30
