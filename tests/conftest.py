"""Shared fixtures: a deterministic hypothesis profile, one symbolic Lagrange derivation per session, one tuning
cache per test run, and the test files' order (the longest first, for the workers of ``make test``)."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest
from hypothesis import HealthCheck, settings

from scaralab.model import lagrange, paper_robot

# Deterministic property tests: the same examples on every run and machine, no example database, no deadline
# (the first call of a numba kernel loads it from the cache).
settings.register_profile(
    "scaralab",
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=40,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("scaralab")


@pytest.fixture(scope="session")
def lagrange_model() -> lagrange.LagrangeModel:
    """The symbolic Lagrange model, derived once (about 2 s)."""
    return lagrange.derive()


@pytest.fixture(scope="session")
def quick_reproduction():
    """``reproduce(paper_robot(), quick=True)`` on the run's tuning cache, made once per worker and shared by the
    files of the ``reproduction`` group (:data:`SHARED_GROUPS`): test_experiments.py checks it, test_report.py writes
    it through the CLI, test_report_facts.py reads its report. Tests treat it as read-only."""
    from scaralab.experiments import reproduce

    return reproduce(paper_robot(), quick=True, tuning_cache=True)


@pytest.fixture(scope="session")
def robot():
    """The paper's Table 3 rigid-body robot (no drives, so no rotor inertias: the values Table 3 gives)."""
    return paper_robot(drives=False)


def pytest_configure(config):
    """One tuning cache per test run (scaralab.tuning.cache), set by the controller before its xdist workers start
    (they inherit the environment): a tuning that two test files make with the same inputs (the quick reproduction in
    test_experiments.py and in test_report.py) is computed by the first and read back by the second, which waits on
    the entry's lock while it is computed. Removed when the run ends."""
    if "SCARALAB_CACHE_DIR" not in os.environ:
        os.environ["SCARALAB_CACHE_DIR"] = tempfile.mkdtemp(prefix="scaralab-test-tunings-")
        config._scaralab_owns_cache = True


def pytest_unconfigure(config):
    if getattr(config, "_scaralab_owns_cache", False):
        shutil.rmtree(os.environ.pop("SCARALAB_CACHE_DIR"), ignore_errors=True)


# The test files that take longest (warm numba cache, 2 workers on 2 cores: tens of seconds each), longest first.
# ``make test`` hands whole units (a file, or the files of a group) to its workers in collection order
# (--no-loadscope-reorder): started first, they no longer leave one worker alone with a long file at the end. Every
# other file keeps its place after these.
LONGEST_FIRST = (
    "test_experiments.py",
    "test_report.py",
    "test_report_facts.py",
    "test_studies.py",
    "test_tuning.py",
    "test_tuning_hinf.py",
    "test_codegen.py",
    "test_codegen_fixed.py",
    "test_studio_browser.py",
    "test_sweeps.py",
    "test_excitation.py",
    "contract/test_law_contract.py",
    "test_dynamics_crosscheck.py",
    "test_sim.py",
    "test_hinf.py",
    "test_identification.py",
    "test_frf.py",
)


# Files that share a session fixture too costly to build twice go to one worker together: ``make test`` runs
# pytest-xdist's --dist loadgroup, and every test is marked with its group, its file's path unless named here (so
# every other file is one unit, as with --dist loadfile). The quick reproduction takes a minute or more to build.
SHARED_GROUPS = {
    "test_experiments.py": "reproduction",
    "test_report.py": "reproduction",
    "test_report_facts.py": "reproduction",
}


def _file(item) -> str:
    return item.nodeid.split("::", 1)[0].removeprefix("tests/")


def pytest_collection_modifyitems(config, items):
    """The files of :data:`LONGEST_FIRST` first, in that order (a stable sort: tests within a file, and the other
    files, keep their order); every test marked with its worker group (:data:`SHARED_GROUPS`)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(_file(item), len(rank)))
    for item in items:
        item.add_marker(pytest.mark.xdist_group(SHARED_GROUPS.get(_file(item), _file(item))))
