"""The table of field units (``scaralab.field_units``, issue 23's rule "every message names the quantity and its
unit"): it lists every numeric key of every file the loaders read and every numeric field of the records, and the
messages carry the unit it gives (the loader fuzzers, ``tests/test_fuzz_loaders.py``, hold every refusal to it)."""

from __future__ import annotations

import types
import typing

import pytest
from test_fuzz_loaders import LOADERS, _tree

from scaralab.control.laws.dob import DobGains
from scaralab.control.servo import ServoConfig
from scaralab.errors import ConfigFileError, ParameterError
from scaralab.field_units import pattern_of, unit_of, with_units
from scaralab.model.records import Record, Robot
from scaralab.sim.conditions import Conditions, Mismatch
from scaralab.sim.safety import Safety
from scaralab.sim.sequence import InPosition

#: state-space matrices (a design's controller and weights, an outer-loop block): entries of mixed units
_MATRICES = ("controller.", "weights.", ".a", ".b", ".c", ".d")


def _numeric_leaves(tree, prefix=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            key = f'"{k}"' if "." in str(k) else str(k)
            yield from _numeric_leaves(v, f"{prefix}.{key}" if prefix else key)
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _numeric_leaves(v, f"{prefix}.{i}")
    elif isinstance(tree, (int, float)) and not isinstance(tree, bool):
        yield prefix


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_every_numeric_key_of_every_file_kind_has_a_unit(kind):
    missing = [p for p in _numeric_leaves(_tree(kind)) if not p.startswith(_MATRICES[:2]) and pattern_of(p) is None]
    assert not missing, f"{kind}: no unit in scaralab.field_units.FIELD_UNITS for {missing}"


def _record_fields(cls, prefix):
    for name, field in cls.model_fields.items():
        path = f"{prefix}.{name}" if prefix else name
        ann = field.annotation
        args = [a for a in typing.get_args(ann) if a is not type(None)] if typing.get_origin(ann) in (
            typing.Union, types.UnionType) else [ann]  # fmt: skip
        inner = args[0] if len(args) == 1 else None
        if isinstance(inner, type) and issubclass(inner, Record):
            yield from _record_fields(inner, path)
        elif inner in (float, int):
            yield path
        elif typing.get_origin(inner) is tuple and not path.endswith(_MATRICES[2:]):
            elems = typing.get_args(inner)
            if elems and all(e in (float, int) for e in elems if e is not Ellipsis):
                yield f"{path}.0" if len(elems) == 4 else path
                if len(elems) == 4:
                    yield f"{path}.3"


@pytest.mark.parametrize(
    "cls, prefix",
    [(Robot, ""), (Conditions, "conditions"), (Mismatch, "mismatch"), (Safety, "safety"),
     (InPosition, "trajectory.in_position"), (ServoConfig, "servo"), (DobGains, "servo.dob")],
)  # fmt: skip
def test_every_numeric_field_of_the_records_has_a_unit(cls, prefix):
    paths = list(_record_fields(cls, prefix))
    assert len(paths) >= 3, paths
    missing = [p for p in paths if unit_of(p) is None]
    assert not missing, f"no unit in scaralab.field_units.FIELD_UNITS for {missing}"


def test_the_unit_depends_on_the_axis_and_on_the_index_of_q():
    assert unit_of("limits.shoulder.velocity") == "rad/s" and unit_of("limits.z.velocity") == "m/s"
    assert unit_of("robot.record.drives.z.friction.viscous") == "N·s/m"
    assert unit_of("safety.elbow.position_limits") == "rad" and unit_of("safety.z.quick_stop_deceleration") == "m/s²"
    assert unit_of("trajectory.q0.2") == "rad" and unit_of("trajectory.q0.3") == "m"
    assert unit_of("trajectory.a.3.1") == "m/s" and unit_of("conditions.initial_offset.0") == "rad"
    assert unit_of('parameters."robot.links.elbow.mass".low') == "kg"
    assert unit_of('parameters."robot.links.elbow.mass".sigma') == ""
    assert unit_of("mismatch.mass") == "" and unit_of("links.elbow.mass") == "kg"
    assert unit_of("velocity") is None  # a JointLimit on its own: the axis is unknown


def test_messages_get_the_unit_once_after_each_value():
    assert with_units("links.elbow.mass", "= -1.0: must be > 0") == "= -1.0 kg: must be > 0"
    assert with_units("payload.wafer", "= 2000.0 mm: must be") == "= 2000.0 mm: must be"  # already there
    assert with_units("limits.z.position", "= [0.1, 0.0]: lower") == "= [0.1, 0.0] m: lower"
    # a sibling field, a bound that is no field (in the unit of the value before it), a count left bare
    assert with_units("links.wrist.inertia", "= 0 with com = 0 gives") == "= 0 kg·m² with com = 0 m gives"
    text = with_units("servo.computed_torque.z", "integral = 5000.0 must be < Kp·Kd = 3600.0")
    assert text == "integral = 5000.0 1/s³ must be < Kp·Kd = 3600.0 1/s³"
    assert with_units("", "seed = -1: must be an integer >= 0") == "seed = -1: must be an integer >= 0"
    assert with_units("servo.cascade.z.current_i", "= -1: must be") == "= -1 V/(A·s): must be"


def test_the_errors_carry_the_units():
    assert str(ParameterError([("drives.z.motor.resistance", "= 0.0: must be > 0")])) == (
        "drives.z.motor.resistance = 0.0 Ω: must be > 0"
    )
    assert str(ConfigFileError("s.toml", "safety.z.velocity_limit = -1.0: must be > 0")) == (
        "s.toml: safety.z.velocity_limit = -1.0 m/s: must be > 0"
    )
