"""Parameter paths → scenarios: a sample is the base scenario file with the sample's values written into it.

A path names a key of the scenario file (``payload.mass``, ``trajectory.move_time``, ``duration``,
``servo.cascade.elbow.speed_p``, ``conditions.disturbance.elbow.step``, ``mismatch.random_spread``) or of the robot
record (``robot.links.elbow.mass``, ``robot.drives.elbow.friction.coulomb``). A sample's scenario is the base file's
table with those keys set, the robot written inline (``[robot] record = {...}``) when a robot key is set, and the
sample's seed; it is built by the same :func:`scaralab.io.scenario_file.scenario_from_dict` that reads scenario
files, so a sample means exactly what the same values written into a scenario file mean (and
``scaralab sweep rerun`` writes that file).
"""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from ..control.laws import LAWS
from ..errors import ParameterError, ScaralabError
from ..io.scenario_file import payload_of, robot_of, scenario_from_dict
from ..sim.simulate import Scenario
from .spec import SweepSpec

__all__ = ["ScenarioFactory", "PATH_ROOTS", "replace_path", "reference_key"]

#: first part of a parameter path → what it addresses
PATH_ROOTS = {
    "robot": "the robot record (links, z_axis, limits, payload, drives)",
    "payload": "the scenario's [payload] table (wafer, offset, mass, inertia)",
    "trajectory": "the scenario's [trajectory] table",
    "servo": "the scenario's [servo] table",
    "conditions": "the scenario's [conditions] table",
    "mismatch": "the scenario's [mismatch] table",
    "duration": "the scenario's duration [s]",
    "safety": "the scenario's [safety] table (stop_all, sto_time, …; <axis>.<key> per axis)",
}
_PAYLOAD_KEYS = ("wafer", "offset", "mass", "inertia")


def _check_path(tree: Any, parts: list[str], where: str, shown: str) -> None:
    """``parts`` must lead through ``tree`` (nested dicts/lists of the resolved section) to a value."""
    node = tree
    for i, part in enumerate(parts):
        here = ".".join([shown, *parts[:i]]) if shown else ".".join(parts[:i])
        if isinstance(node, dict):
            if part not in node:
                raise ParameterError([(where, f"{part!r} is not a key of {here} (known: {', '.join(sorted(node))})")])
            node = node[part]
        elif isinstance(node, (list, tuple)):
            if not part.isdigit() or int(part) >= len(node):
                raise ParameterError([(where, f"{part!r} is not an index of {here} (0 … {len(node) - 1})")])
            node = node[int(part)]
        else:
            raise ParameterError([(where, f"{here} is a value, it has no key {part!r}")])
    if isinstance(node, dict):
        raise ParameterError([(where, f"is a table (keys: {', '.join(sorted(node))}), not a value")])


def _under(name: str, path: str) -> str:
    return name if not path else (path if path == name or path.startswith(name + ".") else f"{name}.{path}")


def replace_path(record: Any, parts: list[str], value: Any, *, where: str = "") -> Any:
    """A copy of the record tree ``record`` with the field at ``parts`` set to ``value``: each record on the path is
    rebuilt through its own validation (its field rules and checks run; the records beside the path are reused as
    they are), so the result equals the record read from a file with that value written in."""
    name = parts[0]
    try:
        if isinstance(record, BaseModel):
            new = value if len(parts) == 1 else replace_path(getattr(record, name), parts[1:], value)
            fields = {f: getattr(record, f) for f in type(record).model_fields}
            fields[name] = new
            return type(record)(**fields)
        items = list(record)
        i = int(name)
        items[i] = value if len(parts) == 1 else replace_path(items[i], parts[1:], value)
        return type(record)(items)
    except ParameterError as exc:
        problems = [(_under(name, p), m) for p, m in exc.problems]
        raise ParameterError([(_under(where, p) if where else p, m) for p, m in problems]) from None


def _set(tree: dict, parts: list[str], value: Any) -> None:
    """Set ``tree[parts...] = value`` creating tables on the way (lists are indexed by number)."""
    node = tree
    for part in parts[:-1]:
        if isinstance(node, list):
            node = node[int(part)]
            continue
        nxt = node.get(part)
        if not isinstance(nxt, (dict, list)):
            nxt = node[part] = {}
        node = nxt
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


class ScenarioFactory:
    """Builds the scenario of each sample of ``spec`` (paths checked once, at construction)."""

    def __init__(self, spec: SweepSpec):
        self.spec = spec
        self.base_data = spec.scenario_data
        self.base_dir = Path(spec.scenario_dir)
        try:
            base = scenario_from_dict(self.base_data, base=self.base_dir)
        except ScaralabError as exc:
            raise ParameterError([("scenario", f"{spec.scenario_path}: {exc}")]) from None
        self.base_scenario = base
        self._robot = robot_of(self.base_data, base=self.base_dir)
        self._robot_dict = self._robot.to_dict()
        robot_tree = self._robot.model_dump(mode="json")
        trees = {
            "robot": robot_tree,
            "servo": _servo_tree(base.servo),
            "conditions": base.conditions.model_dump(mode="json"),
            "mismatch": base.mismatch.model_dump(mode="json"),
            "payload": {k: 0.0 for k in _PAYLOAD_KEYS},
        }
        paths = [(f'parameters."{p.path}"', p.path) for p in spec.parameters]
        paths += [(f'baseline."{k}"', k) for k in spec.baseline]
        for where, path in paths:
            self._check(where, path, trees)
        self._servo_on_robot = _robot_dependent_servo(self.base_data)
        self._fast: dict[frozenset, bool] = {}
        self._base_key = reference_key(self.base_data, base)
        # one trial scenario with a representative value of every parameter: a path the scenario rejects for
        # every value (a wrong kind of value, a missing table) is an error of the file, not of its samples
        trial = {p.path: p.representative for p in spec.parameters}
        for label, extra in (("parameters", {}), ("baseline", spec.baseline)):
            if label == "baseline" and not extra:
                continue
            try:
                self.scenario({**trial, **extra}, seed=0)
            except ScaralabError as exc:
                names = ", ".join(f'"{k}"' for k in {**trial, **extra})
                raise ParameterError(
                    [(label, f"the scenario with typical values of {names} is invalid: {exc}")]
                ) from None

    @staticmethod
    def _check(where: str, path: str, trees: dict) -> None:
        if not isinstance(path, str) or not path:
            raise ParameterError([(where, "must be a dotted path such as robot.links.elbow.mass")])
        parts = path.split(".")
        root = parts[0]
        if root not in PATH_ROOTS:
            known = "; ".join(f"{k}: {v}" for k, v in PATH_ROOTS.items())
            raise ParameterError([(where, f"{root!r} is not a known root of a path ({known})")])
        if root == "duration":
            if len(parts) != 1:
                raise ParameterError([(where, "duration is a value, it has no keys")])
            return
        if len(parts) == 1:
            raise ParameterError([(where, f"{root} is a table: name a key in it (e.g. {root}.<key>)")])
        if root in ("trajectory", "safety") or (root == "servo" and parts[1] == "outer"):
            return  # checked by building the trial scenario (the keys depend on the table's kind or are optional)
        _check_path(trees[root], parts[1:], where, root)

    def data(self, values: dict[str, Any], *, seed: int) -> dict:
        """The scenario table of a sample (the base file's table with ``values`` written in)."""
        data = copy.deepcopy(self.base_data)
        robot = None
        for path, value in values.items():
            parts = path.split(".")
            if parts[0] == "robot":
                if robot is None:
                    robot = copy.deepcopy(self._robot_dict)
                _set(robot, parts[1:], value)
            elif parts[0] == "duration":
                data["duration"] = value
            else:
                _set(data, parts, value)
        if robot is not None:
            data["robot"] = {"record": robot}
        data["seed"] = int(seed)
        return data

    def scenario(self, values: dict[str, Any], *, seed: int) -> Scenario:
        """The sample's scenario (raises :class:`ParameterError` and friends for invalid values)."""
        return self.build(values, seed=seed)[0]

    def build(self, values: dict[str, Any], *, seed: int) -> tuple[Scenario, str]:
        """The sample's scenario and the key of its sampled reference (:func:`reference_key`).

        When every path is a robot, payload, conditions or mismatch value that neither the trajectory nor the
        servo configuration depends on (not a link length or a limit; no H∞ outer loop designed on the robot), the
        scenario is the base scenario with those records rebuilt along the changed paths (:func:`replace_path`) —
        the same records, trajectory and servo that :func:`scenario_from_dict` builds from :meth:`data`, without
        reading the whole file again (``tests/test_sweeps.py`` checks they are equal).
        """
        if not self.fast(values):
            data = self.data(values, seed=seed)
            scenario = scenario_from_dict(data, base=self.base_dir)
            return scenario, reference_key(data, scenario)
        base = self.base_scenario
        robot, conditions, mismatch = self._robot, base.conditions, base.mismatch
        payload = self.base_data.get("payload")
        for path, value in values.items():
            parts = path.split(".")
            if parts[0] == "robot":
                robot = replace_path(robot, parts[1:], value)
            elif parts[0] == "payload":
                payload = dict(payload or {})
                payload[parts[1]] = value
            elif parts[0] == "conditions":
                conditions = replace_path(conditions, parts[1:], value, where="conditions")
            else:
                mismatch = replace_path(mismatch, parts[1:], value, where="mismatch")
        if payload is not None:
            robot = replace_path(robot, ["payload"], payload_of(payload))
        scenario = dataclasses.replace(
            base, robot=robot, conditions=conditions, mismatch=mismatch, seed=int(seed), spec={}
        )
        return scenario, self._base_key

    def fast(self, values: dict[str, Any]) -> bool:
        """Whether :meth:`build` takes the fast path for this set of paths."""
        key = frozenset(values)
        if key not in self._fast:
            self._fast[key] = not self._servo_on_robot and all(_fast_path(p) for p in key)
        return self._fast[key]


def _servo_tree(servo) -> dict:
    """The keys a sweep path may name under ``servo``: the config's fields, with the parameter tables of every law
    that has its own (``servo.dob.<axis>.<key>``, …) in place of ``params``."""
    tree = servo.model_dump(mode="json")
    tree.pop("params", None)
    for law in LAWS.values():
        if law.params_key:
            own = servo.params if servo.law == law.name and servo.params is not None else law.params_type()
            tree[law.params_key] = own.model_dump(mode="json")
    return tree


def _fast_path(path: str) -> bool:
    """Paths that neither the trajectory nor the servo configuration depends on (and whose record validation is
    the file's: robot, payload, conditions and mismatch values)."""
    parts = path.split(".")
    if parts[0] in ("payload", "conditions", "mismatch"):
        return len(parts) >= 2
    if parts[0] != "robot" or len(parts) < 2:
        return False
    return parts[1] != "limits" and not (parts[1] == "links" and parts[-1] == "length")


def _robot_dependent_servo(data: dict) -> bool:
    outer = (data.get("servo") or {}).get("outer") or {}
    return any(isinstance(t, dict) and t.get("kind") == "hinf" for t in outer.values())


def reference_key(data: dict, scenario: Scenario) -> str:
    """What the sampled reference depends on: the trajectory table, the robot's link lengths and limits, the
    servo rate and the run length. Samples with equal keys share one sampled reference."""
    robot = scenario.robot
    key = {
        "trajectory": data.get("trajectory"),
        "lengths": [link.length for link in robot.links.as_tuple()],
        "limits": robot.limits.model_dump(mode="json"),
        "rate": scenario.servo.servo_rate_hz,
        "duration": scenario.run_duration(),
    }
    return json.dumps(key, sort_keys=True, default=str)
