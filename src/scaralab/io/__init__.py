"""Configuration files ↔ records: the only layer that knows file formats."""

from .robot_export import save_mjcf, save_urdf, to_mjcf, to_urdf
from .robot_file import load_robot, read_table, save_robot, write_table
from .scenario_file import load_safety, load_scenario, safety_of, scenario_from_dict

__all__ = [
    "load_robot",
    "save_robot",
    "read_table",
    "write_table",
    "load_scenario",
    "scenario_from_dict",
    "load_safety",
    "safety_of",
    "to_urdf",
    "to_mjcf",
    "save_urdf",
    "save_mjcf",
]
from .design_file import load_design, save_design

__all__ += ["load_design", "save_design"]
