"""Validation of the parameter records: one test per rule, each checking that the message names the field, the value
and the rule (ruckig-style errors), plus frozenness and the wafer payload helper."""

from __future__ import annotations

import copy
import math

import pydantic
import pytest

from scaralab.errors import ParameterError
from scaralab.model import JointLimit, Link, Payload, Robot, paper_robot, replace

BASE = paper_robot().to_dict()


def _errors(edit) -> ParameterError:
    data = copy.deepcopy(BASE)
    edit(data)
    with pytest.raises(ParameterError) as info:
        Robot.from_dict(data)
    return info.value


def test_the_base_is_valid():
    assert Robot.from_dict(copy.deepcopy(BASE)) == paper_robot()


@pytest.mark.parametrize("field", ["mass", "length"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_mass_and_length(field, value):
    err = _errors(lambda d: d["links"]["elbow"].update({field: value}))
    unit = {"mass": "kg", "length": "m"}[field]  # the unit from scaralab.field_units
    assert str(err) == f"links.elbow.{field} = {value!r} {unit}: must be > 0"
    assert err.problems == [(f"links.elbow.{field}", f"= {value!r}: must be > 0")]


def test_negative_inertia():
    err = _errors(lambda d: d["links"]["wrist"].update(inertia=-0.011))
    assert str(err) == "links.wrist.inertia = -0.011 kg·m²: must be >= 0"


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", [("links", "shoulder", "mass"), ("limits", "z", "velocity"), ("gravity",)])
def test_nan_and_inf_rejected(value, where):
    def edit(d):
        t = d
        for k in where[:-1]:
            t = t[k]
        t[where[-1]] = value

    err = _errors(edit)
    unit = {"mass": "kg", "velocity": "m/s", "gravity": "m/s²"}[where[-1]]
    assert str(err) == f"{'.'.join(where)} = {value!r} {unit}: must be a finite number (not NaN or Inf)"


@pytest.mark.parametrize("com", [0.2501, -0.001])
def test_centroid_outside_the_link(com):
    err = _errors(lambda d: d["links"]["elbow"].update(com=com))
    msg = str(err)
    assert msg.startswith(f"links.elbow.com = {com!r} m lies outside the link")  # the dotted path, not the table
    assert "0 <= com <= length = 0.25 m" in msg


def test_centroid_at_either_end_is_allowed():
    for com in (0.0, 0.25):
        Link(length=0.25, com=com, inertia=0.01, mass=1.0)


@pytest.mark.parametrize("position", [[1.0, -1.0], [0.5, 0.5]])
def test_joint_position_limits_out_of_order(position):
    err = _errors(lambda d: d["limits"]["elbow"].update(position=position))
    assert (
        str(err) == f"limits.elbow.position = [{position[0]!r}, {position[1]!r}] rad: lower limit must be < upper limit"
    )


@pytest.mark.parametrize("position", [[-0.01, 0.3], [0.0, 0.36]])
def test_z_limits_outside_the_stroke(position):
    err = _errors(lambda d: d["limits"]["z"].update(position=position))
    assert str(err) == (
        f"limits.z.position = [{position[0]!r}, {position[1]!r}] m: must lie within the stroke [0, 0.35] m"
    )


def test_limits_in_degrees_are_caught():
    err = _errors(lambda d: d["limits"]["wrist"].update(position=[-180.0, 180.0]))
    msg = str(err)
    assert msg.startswith("limits.wrist.position = [-180.0, 180.0] rad spans more than two turns")
    assert "degrees" in msg and "radians" in msg
    # exactly two turns is allowed
    data = copy.deepcopy(BASE)
    data["limits"]["wrist"]["position"] = [-2 * math.pi, 2 * math.pi]
    Robot.from_dict(data)


def test_payload_beyond_the_blade():
    err = _errors(lambda d: d.update(payload={"mass": 0.128, "offset": 0.26, "inertia": 0.0}))
    assert str(err) == (
        "payload.offset = 0.26 m puts the payload centroid beyond the blade: must be <= links.wrist.length = 0.25 m"
    )


def test_payload_above_rated():
    err = _errors(lambda d: d.update(payload={"mass": 1.5, "offset": 0.2, "inertia": 0.0}))
    assert str(err) == "payload.mass = 1.5 kg exceeds rated_payload = 1.0 kg"
    # without a rating any payload mass is accepted
    data = copy.deepcopy(BASE)
    data.pop("rated_payload")
    data["payload"] = {"mass": 1.5, "offset": 0.2, "inertia": 0.0}
    assert Robot.from_dict(data).rated_payload is None


@pytest.mark.parametrize("field", ["mass", "offset", "inertia"])
def test_negative_payload_values(field):
    err = _errors(lambda d: d["payload"].update({field: -0.1}))
    unit = {"mass": "kg", "offset": "m", "inertia": "kg·m²"}[field]
    assert str(err) == f"payload.{field} = -0.1 {unit}: must be >= 0"


def test_z_moving_mass_below_arm_mass():
    err = _errors(lambda d: d["z_axis"].update(moving_mass=13.0))
    msg = str(err)
    assert msg.startswith("z_axis.moving_mass = 13.0 kg is less than the arm it lifts")
    assert "sum to 13.2" in msg
    data = copy.deepcopy(BASE)
    data["z_axis"]["moving_mass"] = 6.32 + 5.51 + 1.37  # exactly the arm: allowed (no carriage)
    Robot.from_dict(data)


def test_unknown_key():
    err = _errors(lambda d: d["links"]["elbow"].update(massx=5.51))
    assert str(err) == "links.elbow.massx: is not a known key"
    err = _errors(lambda d: d.update(colour="blue"))
    assert err.problems == [("colour", "is not a known key")]


def test_missing_key():
    err = _errors(lambda d: d["links"]["wrist"].pop("inertia"))
    assert str(err) == "links.wrist.inertia: is required but missing"
    err = _errors(lambda d: d.pop("limits"))
    assert str(err) == "limits: is required but missing"


def test_wrong_type_names_the_value():
    err = _errors(lambda d: d["links"]["elbow"].update(mass="heavy"))
    assert str(err).startswith("links.elbow.mass = 'heavy': must be a number")


def test_other_scalar_rules():
    assert str(_errors(lambda d: d.update(gravity=-9.8))) == "gravity = -9.8 m/s²: must be >= 0"
    assert str(_errors(lambda d: d.update(rated_payload=0.0))) == "rated_payload = 0.0 kg: must be > 0"
    assert (
        str(_errors(lambda d: d["limits"]["shoulder"].update(effort=0.0)))
        == "limits.shoulder.effort = 0.0 N·m: must be > 0"
    )
    assert str(_errors(lambda d: d["z_axis"].update(stroke=-0.35))) == "z_axis.stroke = -0.35 m: must be > 0"
    assert "must not start or end with white space" in str(_errors(lambda d: d.update(name="paper ")))


def test_several_problems_are_all_listed():
    def edit(d):
        d["links"]["elbow"]["mass"] = -1.0
        d["limits"]["z"]["velocity"] = 0.0
        d["links"]["shoulder"]["colour"] = "red"

    err = _errors(edit)
    assert sorted(p for p, _ in err.problems) == ["limits.z.velocity", "links.elbow.mass", "links.shoulder.colour"]
    assert str(err).startswith("3 problems:\n  ")


def test_direct_construction_of_a_record_raises_parameter_error():
    with pytest.raises(ParameterError, match=r"^mass = -2.0: must be > 0$"):
        Link(length=0.25, com=0.1, inertia=0.01, mass=-2.0)
    with pytest.raises(ParameterError, match=r"position = \[2.0, 1.0\]: lower limit must be < upper limit"):
        JointLimit(position=(2.0, 1.0), velocity=1.0, acceleration=1.0, effort=1.0)
    with pytest.raises(ParameterError, match="Robot needs a table of keys, got list"):
        Robot.from_dict([1, 2])


def test_frozen_records_cannot_be_mutated():
    robot = paper_robot()
    with pytest.raises(pydantic.ValidationError, match="frozen"):
        robot.name = "other"
    with pytest.raises(pydantic.ValidationError, match="frozen"):
        robot.links.elbow.mass = 1.0
    assert robot == paper_robot()
    assert hash(robot.links.elbow) == hash(paper_robot().links.elbow)


def test_replace_and_with_payload_revalidate():
    robot = paper_robot()
    with pytest.raises(ParameterError, match=r"^mass = -1.0: must be > 0$"):
        replace(robot.links.elbow, mass=-1.0)
    assert replace(robot.links.elbow, mass=6.0).mass == 6.0
    with pytest.raises(ParameterError, match="payload.offset = 0.3 m puts the payload centroid beyond the blade"):
        robot.with_payload(Payload(mass=0.1, offset=0.3))
    assert robot.with_payload(Payload.wafer(offset=0.2)).with_payload(None).payload.is_empty


@pytest.mark.parametrize("diameter, mass", [(0.300, 0.128), (0.200, 0.053)])
def test_wafer_payload(diameter, mass):
    w = Payload.wafer(diameter, offset=0.2)
    assert w.mass == mass  # nominal masses (GUIDE §4): 300 mm ≈ 128 g, 200 mm ≈ 53 g
    assert w.offset == 0.2
    assert w.inertia == pytest.approx(0.5 * mass * (diameter / 2) ** 2, rel=1e-15)  # thin disc: ½ m r²
    assert not w.is_empty


def test_wafer_of_other_diameter_and_explicit_mass():
    w = Payload.wafer(0.150, offset=0.1)
    assert w.mass == pytest.approx(2329.0 * 775e-6 * math.pi * 0.075**2, rel=1e-15)
    assert Payload.wafer(0.300, offset=0.1, mass=0.13).inertia == pytest.approx(0.5 * 0.13 * 0.15**2)
    with pytest.raises(ParameterError, match=r"payload.diameter = nan m: must be a finite number > 0 m"):
        Payload.wafer(math.nan, offset=0.1)
    with pytest.raises(ParameterError, match=r"payload.diameter = -0.3"):
        Payload.wafer(-0.3, offset=0.1)
    assert Payload().is_empty
