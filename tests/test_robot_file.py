"""Robot files: exact TOML/YAML round trips, the shipped examples, and clear errors for broken files."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robots import random_robots, robots

from scaralab.errors import ConfigFileError
from scaralab.io import load_robot, read_table, save_robot
from scaralab.io.robot_file import write_table
from scaralab.model import Payload, paper_robot

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "robots"
LOADED = paper_robot().with_payload(Payload.wafer(0.300, offset=0.21))


@pytest.mark.parametrize("suffix", [".toml", ".yaml", ".yml"])
@pytest.mark.parametrize(
    "rob",
    [paper_robot(), LOADED, *random_robots(seed=9, n=3)],
    ids=["paper", "paper+wafer", "random0", "random1", "random2"],
)
def test_round_trip_is_exact(tmp_path, suffix, rob):
    path = save_robot(rob, tmp_path / f"robot{suffix}")
    assert path == tmp_path / f"robot{suffix}"
    back = load_robot(path)
    assert back == rob
    assert back.to_dict() == rob.to_dict()


@settings(max_examples=25)
@given(rob=robots(), suffix=st.sampled_from([".toml", ".yaml"]))
def test_round_trip_of_arbitrary_floats(tmp_path_factory, rob, suffix):
    path = save_robot(rob, tmp_path_factory.mktemp("rt") / f"r{suffix}")
    assert load_robot(path) == rob


def test_round_trip_without_rated_payload(tmp_path):
    from scaralab.model import replace

    rob = replace(paper_robot(), rated_payload=None)
    for suffix in (".toml", ".yaml"):
        assert load_robot(save_robot(rob, tmp_path / f"r{suffix}")) == rob
    assert "rated_payload" not in (tmp_path / "r.toml").read_text()


@pytest.mark.parametrize("name", ["paper.toml", "paper.yaml"])
def test_examples_equal_the_preset(name):
    assert load_robot(EXAMPLES / name) == paper_robot()


def _write(tmp_path, name, text) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_unknown_key_names_file_and_key_path(tmp_path):
    text = (EXAMPLES / "paper.toml").read_text().replace("mass = 5.51", "massx = 5.51")
    path = _write(tmp_path, "typo.toml", text)
    with pytest.raises(ConfigFileError) as info:
        load_robot(path)
    msg = str(info.value)
    assert info.value.path == str(path)
    assert msg.startswith(f"{path}: ")
    assert "links.elbow.massx: is not a known key" in msg
    assert "links.elbow.mass: is required but missing" in msg


def test_invalid_value_in_yaml_names_the_field(tmp_path):
    text = (EXAMPLES / "paper.yaml").read_text()
    assert "stroke: 0.35" in text
    path = _write(tmp_path, "bad.yaml", text.replace("stroke: 0.35", "stroke: -0.35"))
    with pytest.raises(ConfigFileError, match=r"bad.yaml: z_axis.stroke = -0.35 m: must be > 0"):
        load_robot(path)


def test_bad_toml_syntax(tmp_path):
    path = _write(tmp_path, "broken.toml", 'name = "x"\n[links.shoulder\nlength = 0.25\n')
    with pytest.raises(ConfigFileError, match=r"broken.toml: invalid TOML: .*line 2"):
        load_robot(path)


def test_bad_yaml_syntax_and_wrong_top_level(tmp_path):
    with pytest.raises(ConfigFileError, match=r"broken.yaml: invalid YAML"):
        load_robot(_write(tmp_path, "broken.yaml", "name: [unclosed\n"))
    with pytest.raises(ConfigFileError, match=r"list.yml: must hold a table of keys at the top, not list"):
        load_robot(_write(tmp_path, "list.yml", "- 1\n- 2\n"))
    with pytest.raises(ConfigFileError, match=r"(?s)empty.yaml: 4 problems:.*name: is required but missing"):
        load_robot(_write(tmp_path, "empty.yaml", ""))


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ConfigFileError) as info:
        load_robot(path)
    assert str(info.value) == f"{path}: no such file"


def test_unreadable_path(tmp_path):
    path = tmp_path / "dir.toml"
    path.mkdir()
    with pytest.raises(ConfigFileError, match=r"dir.toml: cannot be read"):
        read_table(path)


@pytest.mark.parametrize("name", ["robot.json", "robot", "robot.TOML.bak"])
def test_wrong_extension(tmp_path, name):
    with pytest.raises(ConfigFileError, match=r"unknown file type .*use .toml, .yaml or .yml"):
        load_robot(tmp_path / name)
    with pytest.raises(ConfigFileError, match=r"unknown file type"):
        save_robot(paper_robot(), tmp_path / name)
    assert not (tmp_path / name).exists()


def test_extension_is_case_insensitive(tmp_path):
    assert load_robot(save_robot(LOADED, tmp_path / "R.TOML")) == LOADED


def test_failed_save_leaves_the_existing_file_intact(tmp_path, monkeypatch):
    path = save_robot(paper_robot(), tmp_path / "robot.toml")
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="No space left"):
        save_robot(LOADED, path)
    assert path.read_bytes() == before
    assert load_robot(path) == paper_robot()
    assert not (tmp_path / "robot.toml.part").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.toml"]


def test_failed_serialisation_leaves_the_existing_file_intact(tmp_path):
    path = save_robot(paper_robot(), tmp_path / "robot.toml")
    before = path.read_bytes()
    with pytest.raises(TypeError):
        write_table(path, {"bad": object()})  # tomli_w cannot encode it: nothing is written
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.toml"]


def test_saved_toml_is_plain_si_numbers(tmp_path):
    text = save_robot(LOADED, tmp_path / "r.toml").read_text()
    data = read_table(tmp_path / "r.toml")
    assert data["payload"] == {"mass": 0.128, "offset": 0.21, "inertia": pytest.approx(0.5 * 0.128 * 0.15**2)}
    assert data["limits"]["z"]["position"] == [0.0, 0.35]
    assert "[links.shoulder]" in text
    assert np.isclose(data["gravity"], 9.80665)
