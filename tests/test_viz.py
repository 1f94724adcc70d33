"""Figures (``scaralab.viz``): structure, units in the labels, files that decode, no global state left behind."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET

import matplotlib as mpl
import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.figure import Figure

import scaralab
from scaralab.sim.result import SimulationResult
from scaralab.viz import (
    CONTROLLER_COLOURS,
    colour_for,
    colours,
    figure_png_bytes,
    plot_curves,
    plot_errors,
    plot_metric_bars,
    plot_response,
    plot_style,
    save_figure,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def synthetic(scale: float, controller: str) -> SimulationResult:
    t = np.arange(401) * 2.5e-3
    q_ref = np.zeros((t.size, 4))
    q_ref[:, 0] = np.pi * np.clip(t, 0, 0.5) / 0.5
    q_ref[:, 3] = 0.1
    e = scale * np.stack([np.sin(7 * t), np.cos(5 * t), 0.5 * np.sin(3 * t), 1e-3 * t], -1)
    z = np.zeros((t.size, 4))
    return SimulationResult(
        t=t,
        q_ref=q_ref,
        qd_ref=z,
        qdd_ref=z,
        q=q_ref - e,
        qd=z,
        q_meas=q_ref - e,
        qd_est=z,
        current_cmd=z,
        torque_cmd=z,
        current=z,
        voltage=z,
        torque_ff=z,
        disturbance=z,
        metadata={"controller": controller, "robot_record": scaralab.paper_robot().to_dict()},
    )


@pytest.fixture(scope="module")
def runs() -> dict[str, SimulationResult]:
    return {"independent": synthetic(1e-3, "INDEPENDENT"), "decoupled": synthetic(1e-5, "DECOUPLED_FEEDFORWARD")}


def decodes(path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 0 and img.shape[1] > 0


def test_plot_errors_one_subplot_per_axis_with_units(runs):
    fig = plot_errors(runs, title="errors")
    assert isinstance(fig, Figure)
    axs = fig.get_axes()
    assert len(axs) == 3
    for ax, name in zip(axs, ("shoulder", "elbow", "wrist")):
        assert ax.get_ylabel() == f"{name} error [mrad]"
        assert len(ax.get_lines()) == 3  # two runs and the zero line
        assert ax.yaxis.get_gridlines()[0].get_visible()  # grid on
    assert axs[-1].get_xlabel() == "time [s]"
    legend = axs[0].get_legend()
    assert legend is not None and [t.get_text() for t in legend.get_texts()] == ["independent", "decoupled"]
    assert fig._suptitle.get_text() == "errors"
    # the data are in mrad
    y = axs[0].get_lines()[0].get_ydata()
    assert np.max(np.abs(y)) == pytest.approx(np.max(np.abs(runs["independent"].error[:, 0])) * 1e3)


def test_plot_errors_log_scale_units_and_z(runs):
    fig = plot_errors(runs, axes=("shoulder", "z"), unit="µrad", log=True)
    a, z = fig.get_axes()
    assert a.get_yscale() == "log" and z.get_yscale() == "log"
    assert a.get_ylabel() == "|shoulder error| [µrad]"
    assert z.get_ylabel() == "|z error| [µm]"
    assert np.all(np.asarray(a.get_lines()[0].get_ydata()) >= 0)


def test_plot_errors_refuses_bad_arguments(runs):
    with pytest.raises(ValueError, match="unit = 'furlong'"):
        plot_errors(runs, unit="furlong")
    with pytest.raises(ValueError, match="axes entry 'knee'"):
        plot_errors(runs, axes=("knee",))
    with pytest.raises(ValueError, match="non-empty mapping"):
        plot_errors({})


def test_known_controllers_keep_their_colours(runs):
    fig = plot_errors(runs)
    lines = fig.get_axes()[0].get_lines()
    assert mpl.colors.to_hex(lines[0].get_color()) == CONTROLLER_COLOURS["independent"]
    # "decoupled" is not a controller name, but the run's metadata says DECOUPLED_FEEDFORWARD
    assert mpl.colors.to_hex(lines[1].get_color()) == CONTROLLER_COLOURS["decoupled_feedforward"]
    assert colour_for("shoulder-180-computed_torque") == CONTROLLER_COLOURS["computed_torque"]
    assert colour_for("Decoupled Feedforward") == CONTROLLER_COLOURS["decoupled_feedforward"]
    assert colour_for("HINF") == CONTROLLER_COLOURS["hinf"]
    c = colours(["a", "independent", "b"])
    assert c["independent"] == CONTROLLER_COLOURS["independent"]
    assert c["a"] != c["b"] and {c["a"], c["b"]}.isdisjoint(CONTROLLER_COLOURS.values())


def test_plot_response_two_rows_per_axis(runs):
    fig = plot_response(runs, axes=("shoulder", "elbow", "z"), title="response")
    axs = fig.get_axes()
    assert len(axs) == 6
    tops, bottoms = axs[:3], axs[3:]
    for ax in tops:
        assert ax.get_ylabel().endswith(("[deg]", "[mm]"))
    for ax in bottoms:
        assert ax.get_ylabel().endswith(("[mrad]", "[µm]"))
        assert ax.get_xlabel() == "time [s]"
    assert tops[0].get_ylabel() == "shoulder position [deg]" and tops[2].get_ylabel() == "z position [mm]"
    ref = tops[0].get_lines()[0]
    assert ref.get_linestyle() == "--" and ref.get_label() == "reference"
    assert np.max(ref.get_ydata()) == pytest.approx(180.0)
    assert tops[0].get_legend() is not None


def test_plot_metric_bars_groups_by_axis():
    table = {
        "independent": {"shoulder": 10.0, "elbow": 1.0, "wrist": 0.5},
        "decoupled_feedforward": {"shoulder": 0.5, "elbow": 0.1, "wrist": float("nan")},
    }
    fig = plot_metric_bars(table, ylabel="peak error [mrad]", title="peak")
    (ax,) = fig.get_axes()
    assert ax.get_yscale() == "log"
    assert ax.get_ylabel() == "peak error [mrad]"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["shoulder", "elbow", "wrist"]
    assert len(ax.patches) == 6
    # the bars are drawn on the log scale: the rendered image holds both controllers' colours
    img = mpimg.imread(io.BytesIO(figure_png_bytes(fig)), format="png")[..., :3]
    for label in table:
        rgb = np.array(mpl.colors.to_rgb(CONTROLLER_COLOURS[label]))
        assert np.sum(np.all(np.abs(img - rgb) < 0.02, axis=-1)) > 500, label
    low, high = ax.get_ylim()
    assert low <= 0.1 and high >= 10.0
    assert [t.get_text() for t in ax.get_legend().get_texts()] == list(table)
    lin = plot_metric_bars(table, ylabel="peak error [mrad]", log=False).get_axes()[0]
    assert lin.get_yscale() == "linear"
    with pytest.raises(ValueError, match="table"):
        plot_metric_bars({}, ylabel="x [1]")


def test_plot_curves_with_bands_and_reference_band():
    x = np.array([0.5, 1.0, 2.0, 4.0])
    curves = {"peak ratio": np.array([2.0, 5.0, 9.0, 12.0]), "rms ratio": np.array([1.5, 4.0, 7.0, 10.0])}
    bands = {"peak ratio": (curves["peak ratio"] * 0.8, curves["peak ratio"] * 1.2)}
    fig = plot_curves(
        x,
        curves,
        xlabel="payload [kg]",
        ylabel="error ratio [-]",
        title="ratios",
        logy=True,
        bands=bands,
        reference_band=(4.0, 20.0, "paper: 4–20×"),
    )
    (ax,) = fig.get_axes()
    assert ax.get_xlabel() == "payload [kg]" and ax.get_ylabel() == "error ratio [-]"
    assert ax.get_yscale() == "log"
    assert len(ax.get_lines()) == 2
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "paper: 4–20×" in texts and "peak ratio" in texts and "rms ratio" in texts
    assert len(ax.collections) == 1  # the min–max band
    fig = plot_curves(x, curves, xlabel="x [m]", ylabel="y [m]", reference_band=(1.0, 2.0))
    assert "reference" in [t.get_text() for t in fig.get_axes()[0].get_legend().get_texts()]
    with pytest.raises(ValueError, match=r"curves\['bad'\] has shape \(3,\)"):
        plot_curves(x, {"bad": [1, 2, 3]}, xlabel="x [m]", ylabel="y [m]")
    with pytest.raises(ValueError, match="reference_band"):
        plot_curves(x, curves, xlabel="x [m]", ylabel="y [m]", reference_band=(1.0,))


def test_plot_curves_ranges_stand_side_by_side_and_log_ticks_read_as_plain_numbers():
    """The study figures' fixes (issue 21, item 6): min–max ranges as error bars shifted apart along x (no shaded
    bands over each other), one "dotted: no filter" legend entry for the reference lines, plain tick labels on log
    axes (no '6×10⁰')."""
    x = np.array([5.0, 20.0, 100.0])
    curves = {"shoulder": np.array([3.0, 5.0, 6.0]), "elbow": np.array([3.2, 5.1, 6.5])}
    ranges = {k: (v * 0.9, v * 1.1) for k, v in curves.items()}
    fig = plot_curves(x, curves, xlabel="cut-off [Hz]", ylabel="ratio [-]", logx=True, logy=True, ranges=ranges,
                      reference_lines={"shoulder": 7.0, "elbow": 8.0}, reference_lines_label="no filter")  # fmt: skip
    ax = fig.get_axes()[0]
    from matplotlib.collections import LineCollection, PolyCollection

    assert not any(isinstance(c, PolyCollection) for c in ax.collections)  # no shaded bands
    assert sum(isinstance(c, LineCollection) for c in ax.collections) >= 2  # an error bar set per curve
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    xs = {k: lines[k].get_xdata() for k in curves}
    assert np.all(xs["shoulder"] < x) and np.all(xs["elbow"] > x)  # dodged apart, each within 10 % of its x
    assert np.all(np.abs(np.log10(xs["elbow"] / x)) < 0.1)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend.count("dotted: no filter") == 1 and "shoulder range" not in legend
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    labels = [t.get_text() for t in ax.yaxis.get_ticklabels(which="both") if t.get_text()]
    labels += [t.get_text() for t in ax.xaxis.get_ticklabels(which="both") if t.get_text()]
    assert labels and not any("10^" in t or "×" in t or "times" in t or "$" in t for t in labels), labels
    assert "100" in labels and "5" in labels  # a major tick, and a minor one where a decade or less shows
    with pytest.raises(ValueError, match=r"ranges\['wrist'\]: no curve of that label"):
        plot_curves(x, curves, xlabel="x", ylabel="y", ranges={"wrist": (1, 2)})
    with pytest.raises(ValueError, match="log x axis needs every x > 0"):
        plot_curves(np.array([0.0, 1.0, 2.0]), curves, xlabel="x", ylabel="y", logx=True)


def test_save_figure_writes_png_and_svg(runs, tmp_path):
    fig = plot_errors(runs)
    png, svg = save_figure(fig, tmp_path / "sub" / "errors")
    assert png == tmp_path / "sub" / "errors.png" and svg == tmp_path / "sub" / "errors.svg"
    decodes(png)
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    # a stem given with .png is the same stem; the figure stays usable after saving
    png2, svg2 = save_figure(fig, tmp_path / "errors.png")
    assert png2.name == "errors.png" and svg2.name == "errors.svg"
    decodes(png2)
    data = figure_png_bytes(fig)
    assert data[:8] == PNG_SIGNATURE
    img = mpimg.imread(io.BytesIO(data), format="png")
    assert img.shape[0] > 0 and img.shape[1] > 0


def test_style_is_local(tmp_path):
    before = dict(mpl.rcParams)
    with plot_style():
        assert mpl.rcParams["axes.grid"] is True
    runs = {"a": synthetic(1e-4, "INDEPENDENT")}
    save_figure(plot_response(runs), tmp_path / "r")
    after = dict(mpl.rcParams)
    assert {k: v for k, v in after.items() if before.get(k) != v} == {}


def test_long_runs_are_drawn_as_their_min_max_envelope():
    """A 100 000-sample line is drawn with about MAX_LINE_POINTS points: each bucket's minimum and maximum in time
    order, so the drawn extremes are the data's, bucket by bucket (a spike of one sample survives)."""
    from scaralab.viz.plots import MAX_LINE_POINTS, envelope

    rng = np.random.default_rng(4)
    t = np.arange(100_000) / 4000.0
    y = rng.normal(size=t.size)
    y[31_337] = 50.0  # one spike
    y[77] = np.nan
    te, ye = envelope(t, y)
    size = -(-t.size // (MAX_LINE_POINTS // 2))
    buckets = -(-t.size // size)
    assert te.size == ye.size == 2 * buckets and MAX_LINE_POINTS - 20 < te.size <= MAX_LINE_POINTS
    assert np.all(np.diff(te) >= 0)
    assert np.nanmax(ye) == 50.0 and np.nanmin(ye) == np.nanmin(y)
    for b in (0, 417, buckets - 1):
        chunk = y[b * size : (b + 1) * size]
        assert set(ye[2 * b : 2 * b + 2]) == {np.nanmin(chunk), np.nanmax(chunk)}
    short_t, short_y = envelope(t[:500], y[:500])
    assert short_t is not None and short_y.size == 500 and np.array_equal(short_y, y[:500], equal_nan=True)


def test_log_error_axis_stops_at_the_floor_asked_for(runs):
    """With a floor (the report's tenth of an encoder count) the log axis ends there instead of six decades below
    its top; a floor above the data's top is ignored."""
    top = float(np.max(np.abs(runs["independent"].error[:, 0]))) * 1e3
    free = plot_errors(runs, axes=("shoulder",), log=True).get_axes()[0].get_ylim()
    floor_rad = top * 1e-3 * 1e-2  # two decades below the top, in rad
    cut = plot_errors(runs, axes=("shoulder",), log=True, floor={"shoulder": floor_rad}).get_axes()[0].get_ylim()
    assert free[0] < cut[0] == pytest.approx(floor_rad * 1e3) and cut[1] == free[1]
    high = plot_errors(runs, axes=("shoulder",), log=True, floor={"shoulder": 10.0}).get_axes()[0].get_ylim()
    assert high == free
