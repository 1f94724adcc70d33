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


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session):
    """On a machine whose numba cache lacks them (a fresh clone), compile the simulator's loop variants the suite
    uses before the test workers start, one process per core (``scaralab.sim.batch.warm_up``, what ``scaralab
    reproduce`` does): each variant is then compiled once, with every core busy, instead of inside whichever tests
    first need it while another worker waits on its compile lock. The controlling process only (not an xdist
    worker); nothing is started where the cache holds them all."""
    if hasattr(session.config, "workerinput"):
        return
    import dataclasses

    import scaralab
    from scaralab.control import ServoConfig
    from scaralab.sim import Safety, Scenario
    from scaralab.sim.batch import warm_up
    from scaralab.sim.conditions import Conditions
    from scaralab.trajectory import TimeLaw, joint_move

    robot = scaralab.paper_robot()
    move = joint_move(robot, [0, 0, 0, 0.1], [0.5, 0.3, -0.2, 0.12], law=TimeLaw.QUINTIC, duration=0.1)
    base = Scenario(robot, move, servo=ServoConfig(), conditions=Conditions(friction=True), duration=0.01)
    variants = [("independent", None), ("computed_torque", None), ("dob", None), ("independent", Safety()),
                ("computed_torque", Safety())]  # fmt: skip
    warm_up([dataclasses.replace(base, servo=ServoConfig(law=law), safety=s) for law, s in variants])
