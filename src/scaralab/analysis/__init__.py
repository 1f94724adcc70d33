"""Pure metric functions on simulation results, and comparisons of runs."""

from .compare import Comparison, compare_runs
from .frf import FrfError, FrfMeasurement, analytic_plant, measure_frf, model_difference
from .loops import AxisLoop, LoopAnalysis, Margins, MimoLoops, PoseSweep, loop_analysis, pose_sweep, stability_margins
from .metrics import (
    AXIS_METRIC_FIELDS,
    AxisMetrics,
    RunMetrics,
    TrackingMetrics,
    axis_metric_name,
    ratios,
    run_metrics,
    tracking_metrics,
)
from .segments import SegmentMetrics, SequenceMetrics, segment_metrics

__all__ = [
    "TrackingMetrics",
    "tracking_metrics",
    "AxisMetrics",
    "RunMetrics",
    "AXIS_METRIC_FIELDS",
    "axis_metric_name",
    "run_metrics",
    "ratios",
    "Comparison",
    "compare_runs",
    "loop_analysis",
    "measure_frf",
    "analytic_plant",
    "model_difference",
    "FrfMeasurement",
    "FrfError",
    "pose_sweep",
    "stability_margins",
    "LoopAnalysis",
    "AxisLoop",
    "MimoLoops",
    "Margins",
    "PoseSweep",
    "segment_metrics",
    "SegmentMetrics",
    "SequenceMetrics",
]
