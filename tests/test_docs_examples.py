"""Every example in README.md and docs/*.md, run or checked against the code (issue 23, "Docs that run").

Extracted from the Markdown, one test per example (its id is ``file:line``):

- a fenced ``python`` block is executed, in a fresh namespace, in a temporary folder that holds links to the
  repository's ``examples/`` and ``benchmarks/`` (so a path such as ``examples/robots/paper.toml`` reads as in the
  docs, and whatever the block writes goes to the temporary folder);
- a ``scaralab …`` line in a code block (fenced, or indented by four spaces) is run with typer's CliRunner in such a
  folder and must exit 0 when it is a concrete command; a synopsis (``[--opt X]``, ``A|B``, placeholders such as
  ``ROBOT.toml`` or ``DIR``) is checked instead: the command exists, ``scaralab <cmd> --help`` lists every option it
  uses, and it names every required argument and option;
- a ``scaralab …`` command in running text (an inline code span) is checked the same way; the required arguments
  and options are asked for only when it names all the required arguments (a whole command line, not a mention of
  one option);
- ``python examples/….py`` lines name scripts and files that exist, ``make X`` lines targets of the Makefile, and a
  fenced ``toml`` block is valid TOML.

A block that cannot run in the suite (minutes of simulation, a cluster, a folder only an earlier long run writes) is
marked in the doc by ``<!-- not run in the tests: REASON -->`` on the line before it: a marked python block is still
compiled, its imports executed and every ``module.attribute`` chain it reads resolved; a marked command is checked
as a synopsis. The whole file takes well under a minute on a warm numba cache.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import os
import re
import shlex
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from scaralab.cli.app import app

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
NOT_RUN = re.compile(r"<!--\s*not run in the tests:\s*(?P<why>[^>]*?)\s*-->")
FENCE = re.compile(r"^\s*```(?P<lang>[\w-]*)\s*$")
SHELL_LANGS = ("", "bash", "sh", "shell", "console", "text")
INLINE = re.compile(r"`(scaralab [^`]+)`")
# A Python name in running text: `scaralab.sweeps.rerun`, `scaralab.sweeps.rerun(DIR, ID, out=None)`
API = re.compile(r"`scaralab(?:\.\w+)+(?:\([^`]*\))?`")
# A placeholder in a synopsis: ROBOT.toml, LOG2, DIR, N, S, IDS, SWEEP.toml, NOMINAL.toml …
PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*(\.[a-z]+)?$")
ELLIPSES = ("…", "...")
OPTIONAL = "\0"  # marks a word of a synopsis written inside [...]
PYTHONS = ("python", "python3", ".venv/bin/python")
COMMAND_STARTS = ("scaralab ", "make ", "pip ", *(p + " " for p in PYTHONS))
SYNOPSIS_MARKS = ("[", "]", "|", *ELLIPSES)

runner = CliRunner()


@dataclass(frozen=True)
class Example:
    path: str  # relative to the repository root
    line: int  # 1-based line of the example's first line
    kind: str  # "python", "command", "mention", "toml"
    body: str
    not_run: str | None = None  # the reason given in the doc's marker

    @property
    def id(self) -> str:
        return f"{self.path}:{self.line}"


def _marker(lines: list[str], i: int) -> str | None:
    """The reason of a ``not run`` marker on the nearest non-blank line before line ``i`` (0-based)."""
    j = i - 1
    while j >= 0 and not lines[j].strip():
        j -= 1
    m = NOT_RUN.search(lines[j]) if j >= 0 else None
    return m.group("why") if m else None


def _commands(block_lines: list[str], first: int) -> list[tuple[int, str]]:
    """(line, command) for each command line of a shell block, continuation lines (``\\`` or a deeper indent) joined."""
    out: list[tuple[int, str]] = []
    for k, raw in enumerate(block_lines):
        text = raw.strip()
        if not text or text.startswith("#"):
            continue
        starts = text.startswith(COMMAND_STARTS)
        if starts:
            out.append((first + k, text))
        elif out and (out[-1][1].endswith("\\") or raw[:1].isspace()):
            out[-1] = (out[-1][0], out[-1][1].rstrip("\\").rstrip() + " " + text)
    return [(n, c.rstrip("\\").rstrip()) for n, c in out]


def extract(path: Path) -> list[Example]:
    rel = path.relative_to(ROOT).as_posix()
    lines = path.read_text(encoding="utf-8").split("\n")
    found: list[Example] = []
    i = 0
    prose: list[tuple[int, str]] = []
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m:
            j = i + 1
            while j < len(lines) and not FENCE.match(lines[j]):
                j += 1
            body, lang, why = lines[i + 1 : j], m.group("lang"), _marker(lines, i)
            if lang == "python":
                found.append(Example(rel, i + 2, "python", "\n".join(body), why))
            elif lang == "toml":
                found.append(Example(rel, i + 2, "toml", "\n".join(body), why))
            elif lang in SHELL_LANGS and (cmds := _commands(body, i + 2)):
                found.append(Example(rel, cmds[0][0], "command", "\n".join(c for _, c in cmds), why))
            i = j + 1
            continue
        after_break = i == 0 or not lines[i - 1].strip() or NOT_RUN.search(lines[i - 1])
        if lines[i].startswith("    ") and after_break and lines[i].strip().startswith(COMMAND_STARTS):
            # an indented code block
            j = i
            while j < len(lines) and (lines[j].startswith("    ") or not lines[j].strip()):
                j += 1
            cmds = _commands(lines[i:j], i + 1)
            found.append(Example(rel, cmds[0][0], "command", "\n".join(c for _, c in cmds), _marker(lines, i)))
            i = j
            continue
        prose.append((i + 1, lines[i]))
        i += 1
    # Inline code spans, which may wrap onto the next line of their paragraph: per paragraph, whitespace closed up.
    paragraphs: list[list[tuple[int, str]]] = [[]]
    for n, text in prose:
        if text.strip() and paragraphs[-1] and paragraphs[-1][-1][0] == n - 1:
            paragraphs[-1].append((n, text))
        else:
            paragraphs.append([(n, text)] if text.strip() else [])
    for para in filter(None, paragraphs):
        text = "\n".join(t for _, t in para)
        for pattern, kind in ((INLINE, "mention"), (API, "api")):
            for m in pattern.finditer(text):
                n = para[0][0] + text.count("\n", 0, m.start())
                found.append(Example(rel, n, kind, " ".join(m.group(0).strip("`").split())))
    return found


EXAMPLES = [ex for doc in DOC_FILES for ex in extract(doc)]


def _ids(kind: str) -> list:
    chosen = [ex for ex in EXAMPLES if ex.kind == kind]
    seen: dict[str, int] = {}
    params = []
    for ex in chosen:  # two mentions on one line: file:line, file:line#2
        seen[ex.id] = seen.get(ex.id, 0) + 1
        params.append(pytest.param(ex, id=ex.id if seen[ex.id] == 1 else f"{ex.id}#{seen[ex.id]}"))
    return params


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A temporary folder with the repository's examples/ and benchmarks/ reachable, as the current folder."""
    for name in ("examples", "benchmarks"):
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    return tmp_path


# ---------------------------------------------------------------------------------------------------------- commands


@lru_cache(maxsize=None)
def _root():
    return typer.main.get_command(app)


@lru_cache(maxsize=None)
def _help(path: tuple[str, ...]) -> str:
    res = runner.invoke(app, [*path, "--help"])
    assert res.exit_code == 0, f"`scaralab {' '.join(path)} --help` exits {res.exit_code}: {res.output}"
    return res.output


def _tokens(command: str) -> list[str]:
    """The words of ``command``, brackets dropped; a word written inside ``[…]`` (optional) is prefixed by OPTIONAL."""
    text = re.sub(r"(?<=\S)\[([^\[\]\s]*)\]", r"\1", command)  # q1,q2,q3[,z] → q1,q2,q3,z
    words: list[str] = []
    depth = 0
    for word in shlex.split(text.replace("[", " [ ").replace("]", " ] "), comments=True):
        if word in ("[", "]"):
            depth += 1 if word == "[" else -1
        else:
            words.append(OPTIONAL + word if depth > 0 else word)
    return words


def _plain(word: str) -> str:
    return word.removeprefix(OPTIONAL)


def _resolve(tokens: list[str]) -> list[tuple[tuple[str, ...], object, list[str]]]:
    """Every (command path, command, the remaining tokens) that ``scaralab TOKENS`` names; ``a|b`` in a subcommand's
    place names both."""
    assert tokens[0] == "scaralab"
    out = []

    def walk(path: tuple[str, ...], cmd, rest: list[str]) -> None:
        while hasattr(cmd, "commands"):  # a group (typer vendors its own click: no isinstance here)
            if rest and _plain(rest[0]).startswith("-"):  # an option of the group itself (scaralab --debug …)
                name = _plain(rest.pop(0))
                assert any(name in p.opts + p.secondary_opts for p in cmd.params), (
                    f"`{name}` is not an option of `scaralab {' '.join(path)}`"
                )
                continue
            if not rest:
                break
            word = _plain(rest[0])
            if PLACEHOLDER.match(word) or word in ELLIPSES:  # scaralab --debug COMMAND …: any command
                return
            alts = word.split("|")
            if all(a in cmd.commands for a in alts):
                for a in alts:
                    walk((*path, a), cmd.commands[a], rest[1:])
                return
            assert "run" in cmd.commands, f"`{word}` is not a subcommand of `scaralab {' '.join(path)}`"
            path, cmd = (*path, "run"), cmd.commands["run"]  # scaralab sweep FILE … = scaralab sweep run FILE …
        out.append((path, cmd, list(rest)))

    walk((), _root(), list(tokens[1:]))
    return out


def _is_option(param) -> bool:
    return param.param_type_name == "option"


def _is_argument(param) -> bool:
    return param.param_type_name == "argument"


def _check_synopsis(command: str, *, whole: bool | None) -> None:
    """Every option ``command`` uses is one its command lists in ``--help``; with ``whole`` (None: when it names all
    the required arguments) it names every required argument and option too. A synopsis that writes its optional
    parts in [brackets] writes no option with a default outside them (as if it were required)."""
    tokens = _tokens(command)
    bracketed = any(w.startswith(OPTIONAL) for w in tokens)  # the line writes its optional parts in [brackets]
    for path, cmd, rest in _resolve(tokens):
        where = f"`scaralab {' '.join(path)}`"
        if not path:  # `scaralab --version` and the like
            continue
        text = _help(path)
        options = {o: p for p in cmd.params if _is_option(p) for o in (*p.opts, *p.secondary_opts)}
        used: set[str] = set()
        positional: list[str] = []
        k = 0
        while k < len(rest):
            optional, tok = rest[k].startswith(OPTIONAL), _plain(rest[k])
            k += 1
            if tok.startswith("-") and tok not in ("-", "--"):
                names = tok.split("=", 1)[0].split("/")
                for name in names:
                    assert name in options, f"{where} has no option {name} (doc: `{command}`)"
                    assert re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", text), (
                        f"{where} --help does not list {name}"
                    )
                    used.add(options[name].name)
                param = options[names[0]]
                assert optional or not bracketed or param.required or param.is_flag, (
                    f"`{command}` writes {names[0]} outside [brackets], as if required; {where} has a default for it"
                )
                if not param.is_flag and "=" not in tok and k < len(rest) and not _plain(rest[k]).startswith("--"):
                    k += 1  # its value
            elif tok not in ELLIPSES:
                positional.append(tok)
        arguments = [p for p in cmd.params if _is_argument(p)]
        required_args = [p for p in arguments if p.required]
        if whole is None:  # a whole command line, or a mention of some of its options ("…" elides the rest)
            whole = (
                bool(required_args)
                and len(positional) >= len(required_args)
                and not {_plain(w) for w in rest} & set(ELLIPSES)
            )
        if not whole:
            continue
        assert len(positional) >= len(required_args), (
            f"`{command}` names {len(positional)} of the {len(required_args)} required arguments of {where} "
            f"({', '.join(p.human_readable_name for p in required_args)})"
        )
        max_args = sum(10**6 if p.nargs == -1 else p.nargs for p in arguments)
        assert len(positional) <= max_args, f"`{command}`: {where} takes {max_args} arguments, not {positional}"
        missing = [p.opts[0] for p in cmd.params if _is_option(p) and p.required and p.name not in used]
        assert not missing, f"`{command}` leaves out the required {', '.join(missing)} of {where}"


def _is_synopsis(command: str) -> bool:
    if any(mark in command for mark in SYNOPSIS_MARKS):
        return True
    return any(PLACEHOLDER.match(part) for tok in shlex.split(command, comments=True) for part in tok.split("="))


def _run_line(command: str, where: str, not_run: str | None, cwd: Path) -> None:
    words = shlex.split(command, comments=True)
    concrete = not_run is None and not _is_synopsis(command)
    if words[0] == "pip":
        assert words[1] == "install", f"{where}: `{command}`"
    elif words[0] == "make" and "-C" not in words:  # the repository's Makefile: its targets exist (never run here)
        makefile = (ROOT / "Makefile").read_text()
        for target in words[1:]:
            assert re.search(rf"^{re.escape(target)}\s*:", makefile, re.M), f"{where}: Makefile has no target {target}"
    elif words[0] == "make":  # a Makefile an earlier line of the block wrote
        if concrete:
            done = subprocess.run(words, cwd=cwd, capture_output=True, text=True, timeout=120)
            assert done.returncode == 0, f"{where}: `{command}` exits {done.returncode}:\n{done.stdout[-3000:]}"
    elif words[0] in PYTHONS:
        script = ROOT / words[1]
        assert script.is_file(), f"{where}: {words[1]} does not exist"
        for arg in words[2:]:
            if "/" in arg and not _is_synopsis(arg) and not arg.startswith("-"):
                assert (ROOT / arg).exists(), f"{where}: {arg} does not exist"
        options = {w.split("=", 1)[0] for w in words[2:] if w.startswith("--")}
        if options and not concrete:  # a script with options: its --help lists them
            shown = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=60)
            assert shown.returncode == 0, f"{where}: `{words[1]} --help` exits {shown.returncode}"
            for name in options:
                assert re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", shown.stdout), (
                    f"{where}: {words[1]} --help does not list {name}"
                )
        if concrete:
            done = subprocess.run(
                [sys.executable, str(script), *words[2:]], cwd=cwd, capture_output=True, text=True, timeout=120
            )
            assert done.returncode == 0, f"{where}: `{command}` exits {done.returncode}:\n{done.stderr[-3000:]}"
    elif not concrete:
        _check_synopsis(command, whole=True)
    else:
        res = runner.invoke(app, words[1:])
        assert res.exit_code == 0, f"{where}: `{command}` exits {res.exit_code}:\n{res.output[-3000:]}"


@pytest.mark.parametrize("ex", _ids("command"))
def test_a_command_block_runs_or_parses(ex: Example, workdir):
    """The block's lines in order, in one folder (a line may read what an earlier one wrote)."""
    for command in ex.body.split("\n"):
        _run_line(command, ex.id, ex.not_run, workdir)


@pytest.mark.parametrize("ex", _ids("mention"))
def test_a_command_in_the_text_names_options_that_exist(ex: Example):
    _check_synopsis(ex.body, whole=None)


# ------------------------------------------------------------------------------------------------------------ python


def _module_chains(tree: ast.AST, namespace: dict) -> list[str]:
    """Dotted names ``mod.a.b`` the code reads whose root is a module it imported."""
    chains = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Load):
            parts = []
            cur: ast.AST = node
            while isinstance(cur, ast.Attribute):
                parts.append(cur.attr)
                cur = cur.value
            if isinstance(cur, ast.Name) and type(namespace.get(cur.id)).__name__ == "module":
                chains.append(".".join([cur.id, *reversed(parts)]))
    return chains


@pytest.mark.parametrize("ex", _ids("python"))
def test_a_python_block_runs(ex: Example, workdir):
    code = compile(ex.body, ex.id, "exec")
    namespace: dict = {"__name__": "__doc_example__"}
    if ex.not_run is None:
        exec(code, namespace)
        return
    tree = ast.parse(ex.body, ex.id)
    imports = ast.Module([n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))], type_ignores=[])
    exec(compile(imports, ex.id, "exec"), namespace)
    for chain in _module_chains(tree, namespace):
        root, *attrs = chain.split(".")
        obj = namespace[root]
        for k, attr in enumerate(attrs):
            if not hasattr(obj, attr) and type(obj).__name__ == "module":  # a submodule not imported yet
                __import__(f"{obj.__name__}.{attr}")
            if type(obj).__name__ != "module":
                break  # an attribute of a class or function: beyond what a static check should read
            assert hasattr(obj, attr), f"{ex.id}: {'.'.join([root, *attrs[: k + 1]])} does not exist"
            obj = getattr(obj, attr)


# --------------------------------------------------------------------------------------------------- names in text


@pytest.mark.parametrize("ex", _ids("api"))
def test_a_python_name_in_the_text_exists_and_takes_the_arguments_shown(ex: Example):
    """``scaralab.a.b`` resolves (module or attribute); ``scaralab.a.f(x, y, key=…)`` binds to f's signature
    (``*`` and ``/`` of a signature written out are dropped, ``(...)`` elides the arguments)."""
    name, _, args = ex.body.partition("(")
    parts = name.split(".")
    obj = importlib.import_module("scaralab")
    for k, attr in enumerate(parts[1:], 1):
        if not hasattr(obj, attr):
            try:
                obj = importlib.import_module(".".join(parts[: k + 1]))
                continue
            except ImportError:
                pytest.fail(f"{ex.id}: {'.'.join(parts[: k + 1])} does not exist (doc: `{ex.body}`)")
        obj = getattr(obj, attr)
    if not args or args.strip(" )") in ELLIPSES:
        return
    text = ("(" + args).replace("…", "None").replace("...", "None")
    text = re.sub(r",\s*/\s*(?=[,)])", "", text)  # a signature's "/": the names before it are positional anyway
    head, star, tail = text.partition("*,")  # a signature's "*": the names after it are keywords
    if star:
        text = head + re.sub(r"(?<=[,\s])(\w+)(?=\s*[,)])", r"\1=None", " " + tail)
    call = ast.parse("f" + text, mode="eval").body
    signature = inspect.signature(obj)
    try:
        signature.bind(*[None] * len(call.args), **{kw.arg: None for kw in call.keywords if kw.arg})
    except TypeError as exc:
        pytest.fail(f"{ex.id}: `{ex.body}` does not fit {name}{signature}: {exc}")


# -------------------------------------------------------------------------------------------------------------- toml


@pytest.mark.parametrize("ex", _ids("toml"))
def test_a_toml_block_is_valid_toml(ex: Example):
    """Valid TOML; a block marked not run is a schema whose ``...`` stand for values, and is TOML with them as 0."""
    tomllib.loads(ex.body if ex.not_run is None else re.sub(r"\.\.\.|…", "0", ex.body))


# ------------------------------------------------------------------------------------------------------- the checker


def test_the_extraction_finds_the_examples_and_the_checks_catch_drift():
    """The extractor sees every kind of example, and the synopsis check refuses what the issue found in the docs."""
    kinds = {ex.kind for ex in EXAMPLES}
    assert kinds == {"python", "command", "mention", "toml", "api"}
    assert sum(ex.kind == "python" for ex in EXAMPLES) >= 8
    with pytest.raises(AssertionError, match="leaves out the required --out"):
        _check_synopsis("scaralab excite paper --periods 3", whole=None)
    with pytest.raises(AssertionError, match="has no option --no-such"):
        _check_synopsis("scaralab compare a.npz b.npz --no-such", whole=None)
    with pytest.raises(AssertionError, match="not a subcommand"):
        _check_synopsis("scaralab export pdf ROBOT.toml --out x", whole=None)
    with pytest.raises(AssertionError, match="writes --out outside .brackets., as if required"):
        _check_synopsis("scaralab design hinf ROBOT|paper [--bandwidth 30] --out design.toml", whole=None)
    with pytest.raises(AssertionError, match="writes --pose outside"):
        _check_synopsis("scaralab analyze SCENARIO.toml --pose folded|extended [--out DIR]", whole=None)
    _check_synopsis("scaralab tune --schedule", whole=None)  # a mention of one option, not a whole command
    _check_synopsis("scaralab export urdf|mjcf ROBOT.toml|paper --out FILE", whole=True)
    assert os.path.isdir(ROOT / "examples")
