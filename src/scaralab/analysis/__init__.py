"""Pure metric functions on simulation results."""

from .metrics import TrackingMetrics, tracking_metrics

__all__ = ["TrackingMetrics", "tracking_metrics"]
