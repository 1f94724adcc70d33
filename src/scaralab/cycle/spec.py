"""What a throughput study asks of every move: the handoff tolerance, the dwell, the settle window, the wafer, and
how the search runs (:class:`ThroughputSpec`, defined with the handoff rule in :mod:`scaralab.analysis.handoff`)."""

from __future__ import annotations

from ..analysis.handoff import ThroughputSpec

__all__ = ["ThroughputSpec"]
