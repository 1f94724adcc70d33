"""Every file the package reads at run time ships with it: each non-Python file under src/scaralab is matched by a
glob of pyproject.toml's package data (an installed wheel holds only those and the modules)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_data_file_of_the_package_is_package_data():
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["scaralab"]
    package = ROOT / "src" / "scaralab"
    data = [
        p.relative_to(package).as_posix()
        for p in package.rglob("*")
        if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts and p.suffix != ".nbi"
        and p.suffix != ".nbc"
    ]  # fmt: skip
    assert data, "no data files found: the test looks in the wrong place"
    shipped = {p.relative_to(package).as_posix() for g in globs for p in package.glob(g)}  # setuptools' globbing
    missing = [f for f in data if f not in shipped]
    assert missing == [], f"not in [tool.setuptools.package-data]: {missing}"
