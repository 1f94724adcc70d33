"""Offline controller design: gains from specifications. Returns design records; never runs a loop."""

from .bandwidth import cascade_bandwidth, cascade_open_loop, matched_computed_torque, matched_pd, pd_bandwidth

__all__ = ["cascade_bandwidth", "cascade_open_loop", "matched_computed_torque", "matched_pd", "pd_bandwidth"]
