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
# ``make test`` hands whole files to its workers in collection order (pytest-xdist's --dist loadfile with
# --no-loadscope-reorder): started first, they no longer leave one worker alone with a long file at the end. The
# reproduction (test_experiments.py) and the report's reproduce command (test_report.py) go to the same worker one
# after the other (the first and third unit: each worker takes two to start with), so the second reads the first's
# tunings from the run's tuning cache instead of waiting on them. Every other file keeps its place after these.
LONGEST_FIRST = (
    "test_experiments.py",
    "test_tuning.py",
    "test_report.py",
    "test_sweeps.py",
    "test_excitation.py",
    "contract/test_law_contract.py",
    "test_dynamics_crosscheck.py",
    "test_tuning_hinf.py",
    "test_sim.py",
    "test_hinf.py",
    "test_identification.py",
    "test_frf.py",
    "test_report_facts.py",
)


def pytest_collection_modifyitems(config, items):
    """The files of :data:`LONGEST_FIRST` first, in that order (a stable sort: tests within a file, and the other
    files, keep their order)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}

    def key(item):
        path = item.nodeid.split("::", 1)[0].removeprefix("tests/")
        return rank.get(path, len(rank))

    items.sort(key=key)
