"""Figures: one style (``plot_style``), fixed controller colours, and plot functions returning matplotlib Figures."""

from .loop_plots import (
    plot_loop_bode,
    plot_margins_vs_pose,
    plot_nichols,
    plot_sensitivities,
    plot_singular_values,
)
from .plots import (
    ANGLE_UNITS,
    figure_png_bytes,
    figure_png_svg_bytes,
    plot_curves,
    plot_drive_signals,
    plot_errors,
    plot_metric_bars,
    plot_response,
    save_figure,
)
from .style import CONTROLLER_COLOURS, colour_for, colours, plot_style

__all__ = [
    "ANGLE_UNITS",
    "CONTROLLER_COLOURS",
    "colour_for",
    "colours",
    "plot_style",
    "plot_errors",
    "plot_drive_signals",
    "plot_response",
    "plot_metric_bars",
    "plot_curves",
    "save_figure",
    "figure_png_bytes",
    "figure_png_svg_bytes",
    "plot_loop_bode",
    "plot_sensitivities",
    "plot_nichols",
    "plot_singular_values",
    "plot_margins_vs_pose",
]
