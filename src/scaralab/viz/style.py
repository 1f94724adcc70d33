"""One look for every scaralab figure: rcParams applied locally, a fixed colour per controller."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator

import matplotlib as mpl

__all__ = ["CONTROLLER_COLOURS", "CYCLE", "REFERENCE_COLOUR", "plot_style", "colour_for", "colours"]

#: Fixed colour of each known controller (the keys are the controller kinds' lower-case names).
CONTROLLER_COLOURS: dict[str, str] = {
    "independent": "#d62728",  # red
    "decoupled_feedforward": "#1f77b4",  # blue
    "computed_torque": "#2ca02c",  # green
    "hinf": "#9467bd",  # purple
    "computed_torque_hinf": "#9467bd",  # purple: computed torque with the H∞ outer loop
}
#: Colours for labels that name no known controller, in order (none of them a controller's colour).
CYCLE: tuple[str, ...] = ("#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f", "#393b79", "#637939")
#: Colour of reference curves and reference bands.
REFERENCE_COLOUR = "#333333"

_RC = {
    "figure.dpi": 100,
    "savefig.dpi": 120,
    # no "savefig.bbox": "tight": the figures use constrained layout, and a tight bbox would draw each one twice
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
    "svg.hashsalt": "scaralab",  # reproducible SVG ids
    "axes.prop_cycle": mpl.cycler(color=list(CYCLE)),
}


@contextlib.contextmanager
def plot_style() -> Iterator[None]:
    """Apply scaralab's rcParams inside a ``with`` block; the previous settings come back on exit."""
    with mpl.rc_context(_RC):
        yield


def _key(label: str) -> str:
    return label.strip().lower().replace("-", "_").replace(" ", "_")


def _known(label: str) -> str | None:
    key = _key(label)
    if key in CONTROLLER_COLOURS:
        return CONTROLLER_COLOURS[key]
    for name in sorted(CONTROLLER_COLOURS, key=len, reverse=True):  # "shoulder-180-decoupled_feedforward"
        if name in key:
            return CONTROLLER_COLOURS[name]
    return None


def colour_for(label: str, index: int = 0) -> str:
    """The controller's fixed colour when ``label`` names one (exactly or inside a longer name, case, "-" and " "
    ignored), else entry ``index`` of the cycle."""
    return _known(label) or CYCLE[index % len(CYCLE)]


def colours(labels: Iterable[str], hints: Iterable[str | None] | None = None) -> dict[str, str]:
    """A colour for each label: the known controller's colour where the label (or its hint, e.g. the run's
    controller name) names one, the next cycle colour otherwise."""
    labels = list(labels)
    hints = list(hints) if hints is not None else [None] * len(labels)
    out: dict[str, str] = {}
    k = 0
    for label, hint in zip(labels, hints):
        c = _known(label) or (_known(hint) if hint else None)
        if c is None:
            c = CYCLE[k % len(CYCLE)]
            k += 1
        out[label] = c
    return out
