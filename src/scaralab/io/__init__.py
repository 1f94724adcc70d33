"""Configuration files ↔ records: the only layer that knows file formats."""

from .robot_file import load_robot, read_table, save_robot

__all__ = ["load_robot", "save_robot", "read_table"]
