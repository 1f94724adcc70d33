"""Fast single calls: one state gives the batch's bits, the packed parameters are cached per record, errors unchanged.

The wrappers take a one-state path (1-D float64 arrays), serial row drivers for small batches, parallel ones from
``_batch.SERIAL_ROWS`` rows, and a general path (lists, broadcasting, other dtypes); all must agree to the last bit
with each other and with the scalar kernels themselves.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from robots import random_robots

from scaralab.model import (
    Payload,
    _batch,
    forward_dynamics,
    forward_kinematics,
    inverse_dynamics,
    jacobian,
    mass_matrix,
    paper_robot,
    replace,
)
from scaralab.model import kernels as k
from scaralab.model.params import P_G, P_MZ, pack, packed

ROBOTS = [paper_robot(), paper_robot(drives=False), *random_robots(seed=5, n=2)]
ROWS = [1, _batch.SERIAL_ROWS - 1, _batch.SERIAL_ROWS, _batch.SERIAL_ROWS + 1, 1000]
FUNCTIONS = ["inverse_dynamics", "mass_matrix", "forward_dynamics", "jacobian", "forward_kinematics"]


def _states(rng, rows, n):
    q = rng.uniform(-4.0, 4.0, (rows, n))
    if n == 4:
        q[:, 3] = rng.uniform(0.0, 0.35, rows)
    return q, rng.uniform(-6.0, 6.0, (rows, n)), rng.uniform(-40.0, 40.0, (rows, n))


def _call(name, robot, q, qd, x):
    if name == "inverse_dynamics":
        return inverse_dynamics(robot, q, qd, x)
    if name == "forward_dynamics":
        return forward_dynamics(robot, q, qd, x)
    return {"mass_matrix": mass_matrix, "jacobian": jacobian, "forward_kinematics": forward_kinematics}[name](robot, q)


def _pad(x):
    out = np.zeros(4)
    out[: x.shape[0]] = x
    return out


def _kernel_reference(name, robot, q, qd, x):
    """One state straight through the scalar kernel of kernels.py (zero-padded to 4 components)."""
    p = pack(robot)
    p.flags.writeable = False  # as the library passes them (packed): the kernels' signature it compiles anyway
    n = q.shape[0]
    q4, qd4, x4 = _pad(q), _pad(qd), _pad(x)
    if name == "inverse_dynamics":
        out = np.empty(4)
        k.inverse_dynamics_into(p, q4, qd4, x4, out)
        return out[:n]
    if name == "forward_dynamics":
        if n == 3:
            x4[3] = p[P_MZ] * p[P_G]
        out = np.empty(4)
        k.forward_dynamics_into(p, q4, qd4, x4, out)
        return out[:n]
    if name == "mass_matrix":
        out = np.empty((4, 4))
        k.mass_matrix_into(p, q4, out)
        return out[:n, :n]
    if name == "jacobian":
        out = np.zeros((4, 4))
        k.jacobian_into(p, q4, out)
        out[3, 3] = 1.0
        return out[:n, :n]
    out = np.empty(4)
    k.forward_kinematics_into(p, q4, out)
    out[3] = q4[3]
    return out[:n]


@pytest.mark.parametrize("n", [3, 4])
@pytest.mark.parametrize("rows", ROWS)
@pytest.mark.parametrize("name", FUNCTIONS)
def test_single_state_equals_batch_bit_for_bit(name, rows, n):
    rng = np.random.default_rng(1000 * rows + n)
    for robot in ROBOTS[:2] if rows == 1000 else ROBOTS:
        q, qd, x = _states(rng, rows, n)
        batch = _call(name, robot, q, qd, x)
        assert batch.shape[0] == rows and batch.shape[1:] == ((n, n) if name in ("mass_matrix", "jacobian") else (n,))
        for i in range(rows):
            single = _call(name, robot, q[i], qd[i], x[i])
            assert single.shape == batch.shape[1:]
            assert np.array_equal(single, batch[i]), (name, rows, n, i)
            if i < 70 or i % 97 == 0:
                assert np.array_equal(single, _kernel_reference(name, robot, q[i], qd[i], x[i])), (name, i)


@pytest.mark.parametrize("n", [3, 4])
@pytest.mark.parametrize("name", FUNCTIONS)
def test_general_path_and_leading_axes_give_the_same_bits(name, n):
    """Lists, other dtypes, non-contiguous arrays, broadcasting and nested batch axes: the same numbers."""
    robot = ROBOTS[0]
    rng = np.random.default_rng(7 + n)
    q, qd, x = _states(rng, 2 * 3 * 70, n)
    flat = _call(name, robot, q, qd, x)
    tail = flat.shape[1:]
    # nested leading axes, on both sides of the serial/parallel threshold
    for shape in [(2, 3, 70), (2, 3), (1, 1), (5, 13)]:
        m = int(np.prod(shape))
        got = _call(name, robot, *(a[:m].reshape(shape + (n,)) for a in (q, qd, x)))
        assert got.shape == shape + tail
        assert np.array_equal(got, flat[:m].reshape(shape + tail))
    # lists and float32-free conversions go through the general path
    assert np.array_equal(_call(name, robot, q[3].tolist(), qd[3].tolist(), x[3].tolist()), flat[3])
    # non-contiguous rows and columns
    qt, qdt, xt = (np.asfortranarray(a[:100]) for a in (q, qd, x))
    assert np.array_equal(_call(name, robot, qt, qdt, xt), flat[:100])
    assert np.array_equal(_call(name, robot, q[::2][:40], qd[::2][:40], x[::2][:40]), flat[::2][:40])
    # broadcasting one shared state against a batch (general path)
    if name in ("inverse_dynamics", "forward_dynamics"):
        got = _call(name, robot, q[:80], qd[0], x[:80])
        want = np.stack([_call(name, robot, q[i], qd[0], x[i]) for i in range(80)])
        assert np.array_equal(got, want)
    # an empty batch keeps its rank
    assert _call(name, robot, q[:0], qd[:0], x[:0]).shape == (0,) + tail


def test_packed_parameters_are_cached_and_equal_pack():
    robot = paper_robot()
    p = packed(robot)
    assert np.array_equal(p, pack(robot))
    assert packed(robot) is p  # computed once
    assert not p.flags.writeable
    with pytest.raises(ValueError):
        p[0] = 1.0
    # caching leaves equality, hashing and serialisation of the record alone
    fresh = paper_robot()
    assert robot == fresh and hash(robot) == hash(fresh)
    assert robot.model_dump() == fresh.model_dump() and robot.to_dict() == fresh.to_dict()


def _derived(robot):
    return {
        "with_payload": robot.with_payload(Payload.wafer(0.300, offset=0.2)),
        "replace": replace(robot, gravity=3.7),
        "replace_links": replace(
            robot, links={**robot.links.model_dump(), "elbow": {**robot.links.elbow.model_dump(), "mass": 9.0}}
        ),
        "model_copy_drives": robot.model_copy(update={"drives": None}),
        "model_copy_payload": robot.model_copy(update={"payload": Payload(mass=1.0, offset=0.1, inertia=0.01)}),
        "model_copy_deep": robot.model_copy(update={"gravity": 1.0}, deep=True),
    }


@pytest.mark.parametrize("kind", list(_derived(paper_robot())))
def test_derived_robot_gets_its_own_packed_parameters(kind):
    robot = paper_robot()
    before = packed(robot).copy()  # cache filled before deriving
    other = _derived(robot)[kind]
    assert np.array_equal(packed(other), pack(other))
    assert not np.array_equal(packed(other), before)
    assert np.array_equal(packed(robot), before)  # the original keeps its own
    # and the wrappers use it: same as a robot built from scratch with the same fields
    rebuilt = type(other)(**other.model_dump())
    q, qd, x = _states(np.random.default_rng(3), 1, 4)
    for name in FUNCTIONS:
        assert np.array_equal(_call(name, other, q[0], qd[0], x[0]), _call(name, rebuilt, q[0], qd[0], x[0]))
        assert np.array_equal(_call(name, other, q, qd, x), _call(name, rebuilt, q, qd, x))


def test_copies_and_pickles_keep_valid_packed_parameters():
    robot = paper_robot()
    p = packed(robot)
    for other in (copy.copy(robot), copy.deepcopy(robot), robot.model_copy(), pickle.loads(pickle.dumps(robot))):
        assert other == robot
        assert np.array_equal(packed(other), p)
        assert not packed(other).flags.writeable


# ---- errors: the same messages on every path ------------------------------------------------------------------------
@pytest.mark.parametrize("rows", [None, 1, 63, 64, 65])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize(
    "name, position",
    [(f, i) for f in FUNCTIONS for i in range(3 if f in ("inverse_dynamics", "forward_dynamics") else 1)],
)
def test_non_finite_input_raises_the_same_message(name, position, bad, rows):
    arg = ["q", "qd", "qdd" if name == "inverse_dynamics" else "tau"][position]
    robot = ROBOTS[0]
    shape = (4,) if rows is None else (rows, 4)
    args = [np.full(shape, 0.25) for _ in range(3)]
    where = (2,) if rows is None else (rows - 1, 2)
    args[position][where] = bad
    with pytest.raises(ValueError) as fast:
        _call(name, robot, *args)
    with pytest.raises(ValueError) as general:  # lists take the general path
        _call(name, robot, *(a.tolist() for a in args))
    assert str(fast.value) == str(general.value)
    assert str(fast.value) == f"{arg}{list(where)} = {float(bad)!r}: must be finite (not NaN or Inf)"


@pytest.mark.parametrize("name", FUNCTIONS)
def test_bad_shapes_raise_the_same_messages(name):
    robot = ROBOTS[0]
    two = name in ("inverse_dynamics", "forward_dynamics")
    with pytest.raises(ValueError, match=r"^q has shape \(5,\): its last axis must hold 3 or 4 components$"):
        _call(name, robot, np.zeros(5), np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match=r"^q has shape \(\): its last axis must hold 3 or 4 components$"):
        _call(name, robot, np.float64(1.0), 1.0, 1.0)
    with pytest.raises(ValueError, match=r"^q has shape \(2, 2\): its last axis must hold 3 or 4 components$"):
        _call(name, robot, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="^q must be an array of numbers"):
        _call(name, robot, ["a", "b", "c"], np.zeros(3), np.zeros(3))
    if two:
        with pytest.raises(ValueError, match="^qd has 3 components but q has 4: they must match$"):
            _call(name, robot, np.zeros(4), np.zeros(3), np.zeros(4))
        with pytest.raises(ValueError, match=r"^batch shapes do not broadcast: q\(2, 4\), qd\(3, 4\)"):
            _call(name, robot, np.zeros((2, 4)), np.zeros((3, 4)), np.zeros(4))
        # a wrong shape outranks a NaN elsewhere, as before
        with pytest.raises(ValueError, match=r"^qd has shape \(5,\)"):
            _call(name, robot, np.zeros(4), np.zeros(5), np.full(4, np.nan))


def test_integer_and_float32_inputs_give_the_float64_results():
    robot = ROBOTS[0]
    q = np.array([1, -2, 3, 0])
    assert np.array_equal(mass_matrix(robot, q), mass_matrix(robot, q.astype(np.float64)))
    q32 = np.array([0.5, -1.25, 2.0], dtype=np.float32)
    assert np.array_equal(forward_kinematics(robot, q32), forward_kinematics(robot, q32.astype(np.float64)))
    big_endian = np.array([0.5, -1.25, 2.0, 0.1], dtype=">f8")
    assert np.array_equal(jacobian(robot, big_endian), jacobian(robot, big_endian.astype(np.float64)))
