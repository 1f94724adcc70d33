"""Shared fixtures: a deterministic hypothesis profile and one symbolic Lagrange derivation per session."""

from __future__ import annotations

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
