"""Figures of a loop analysis (:mod:`scaralab.analysis.loops`): Bode, sensitivities, Nichols, singular values,
margins against the elbow angle. Each function returns a :class:`matplotlib.figure.Figure` (never shown)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from ..analysis.loops import LoopAnalysis, PoseSweep
from ..model.records import JOINT_NAMES
from .plots import _finish
from .style import plot_style

__all__ = ["plot_loop_bode", "plot_sensitivities", "plot_nichols", "plot_singular_values", "plot_margins_vs_pose"]


def _db(x) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(x))


def _axes(analysis: LoopAnalysis, axes: Sequence[str] | None) -> list[str]:
    names = list(JOINT_NAMES if axes is None else ([axes] if isinstance(axes, str) else axes))
    for a in names:
        if a not in analysis.axes:
            raise ValueError(f"axes entry {a!r}: must be one of {', '.join(JOINT_NAMES)}")
    return names


def _phase(loop: np.ndarray) -> np.ndarray:
    """Unwrapped phase [deg], shifted by whole turns so that it lies in −360…0° where |L| is nearest 1."""
    phase = np.degrees(np.unwrap(np.angle(loop)))
    k = int(np.argmin(np.abs(np.log(np.abs(loop) + 1e-300))))
    return phase - 360.0 * np.round((phase[k] + 180.0) / 360.0)


def _hz(w) -> np.ndarray:
    return np.asarray(w) / (2 * math.pi)


def plot_loop_bode(analysis: LoopAnalysis, axes: Sequence[str] | None = None, *, title: str = "") -> Figure:
    """Bode plot of each axis' loop-at-a-time open loop L (magnitude dB, unwrapped phase deg), with the gain
    crossover (phase margin) and phase crossover (gain margin) marked."""
    names = _axes(analysis, axes)
    with plot_style():
        fig = Figure(figsize=(8, 6), layout="constrained")
        mag, ph = fig.subplots(2, 1, sharex=True)
        for a in names:
            ax = analysis.axes[a]
            f = _hz(ax.frequencies)
            (line,) = mag.semilogx(f, _db(ax.open_loop), label=a)
            ph.semilogx(f, _phase(ax.open_loop), color=line.get_color())
            m = ax.margins
            if math.isfinite(m.crossover_frequency):
                mag.plot([m.crossover_frequency / (2 * math.pi)], [0.0], "o", color=line.get_color())
            if math.isfinite(m.phase_crossover_frequency):
                fp = m.phase_crossover_frequency / (2 * math.pi)
                mag.plot([fp, fp], [0.0, -m.gain_margin_db], "-", color=line.get_color(), lw=2.5, alpha=0.6)
        mag.axhline(0.0, color="0.5", lw=0.8)
        for k in (-180, -540):
            ph.axhline(k, color="0.5", lw=0.8, ls=":")
        mag.set_ylabel("|L| [dB]")
        ph.set_ylabel("∠L [deg]")
        ph.set_xlabel("frequency [Hz]")
        mag.legend()
        rows = ", ".join(
            f"{a}: GM {analysis.axes[a].gain_margin_db:.1f} dB, PM {analysis.axes[a].phase_margin_deg:.0f}°"
            for a in names
        )
        return _finish(fig, title or f"open loop at the {analysis.break_at} (others closed) — {rows}")


def plot_sensitivities(analysis: LoopAnalysis, axes: Sequence[str] | None = None, *, title: str = "") -> Figure:
    """|S| and |T| [dB] of each axis' loop, and the reference → position response, against frequency [Hz]."""
    names = _axes(analysis, axes)
    with plot_style():
        fig = Figure(figsize=(8, 6), layout="constrained")
        s_ax, t_ax = fig.subplots(2, 1, sharex=True)
        for a in names:
            ax = analysis.axes[a]
            f = _hz(ax.frequencies)
            (line,) = s_ax.semilogx(f, _db(ax.sensitivity), label=f"{a} (M_s {ax.peak_sensitivity:.2f})")
            t_ax.semilogx(f, _db(ax.complementary), color=line.get_color(), label=f"{a} T")
            t_ax.semilogx(f, _db(ax.reference_response), color=line.get_color(), ls="--", label=f"{a} q/q_ref")
        s_ax.axhline(20 * math.log10(2.0), color="0.5", lw=0.8, ls=":")
        t_ax.axhline(-3.0, color="0.5", lw=0.8, ls=":")
        s_ax.set_ylabel("|S| [dB]")
        t_ax.set_ylabel("|T|, |q/q_ref| [dB]")
        t_ax.set_xlabel("frequency [Hz]")
        s_ax.legend(fontsize="small")
        t_ax.legend(fontsize="small", ncol=2)
        return _finish(fig, title or "sensitivity S and complementary sensitivity T (dashed: reference response)")


def plot_nichols(analysis: LoopAnalysis, axes: Sequence[str] | None = None, *, title: str = "") -> Figure:
    """Nichols chart of each axis' open loop: |L| [dB] against its phase [deg] (unwrapped, shifted so that the
    gain crossover lies in −360…0°), with the critical point (−180°, 0 dB) and the |T| = 6 dB contour."""
    names = _axes(analysis, axes)
    with plot_style():
        fig = Figure(figsize=(7, 6), layout="constrained")
        ax0 = fig.subplots()
        # contour |T| = 2 (6 dB closed-loop peak) around (−180°, 0 dB)
        ph = np.linspace(-359.5, -0.5, 719)
        for a in names:
            ax = analysis.axes[a]
            ax0.plot(_phase(ax.open_loop), _db(ax.open_loop), label=a)
        g = np.exp(1j * np.radians(ph))
        for level in (2.0,):
            # |L/(1+L)| = level on L = r·g: solve r for each phase
            rr = []
            for gg in g:
                c = np.roots([abs(gg) ** 2 * (1 - level**2), -2 * level**2 * gg.real, -(level**2)])
                c = c[np.isreal(c) & (c.real > 0)].real
                rr.append(c.min() if c.size else np.nan)
            ax0.plot(ph, _db(np.array(rr)), color="0.6", lw=0.8, ls=":", label="|T| = 6 dB")
        ax0.plot([-180.0], [0.0], "k+", ms=12)
        ax0.set_xlim(-360.0, 0.0)
        ax0.set_ylim(-40.0, 40.0)
        ax0.set_xlabel("∠L [deg]")
        ax0.set_ylabel("|L| [dB]")
        ax0.legend()
        return _finish(fig, title or "Nichols chart of the open loops (critical point at −180°, 0 dB)")


def plot_singular_values(analysis: LoopAnalysis, *, title: str = "") -> Figure:
    """σ_max and σ_min of the sensitivity (I + L)⁻¹ and of the closed loop q/q_ref [dB], and the largest
    off-diagonal coupling |q_j/q_ref,i|, against frequency [Hz]."""
    m = analysis.mimo
    f = _hz(m.frequencies)
    with plot_style():
        fig = Figure(figsize=(8, 6), layout="constrained")
        a1, a2 = fig.subplots(2, 1, sharex=True)
        a1.semilogx(f, _db(m.sensitivity_sv[:, 0]), label="σ_max(S)")
        a1.semilogx(f, _db(m.sensitivity_sv[:, -1]), label="σ_min(S)")
        a1.semilogx(f, _db(m.sigma_max), label="σ_max(q/q_ref)")
        a1.semilogx(f, _db(m.sigma_min), label="σ_min(q/q_ref)")
        a1.set_ylabel("singular value [dB]")
        a1.legend(fontsize="small")
        off = m.coupling.copy()
        idx = np.arange(4)
        off[:, idx, idx] = 0.0
        for i in range(4):
            for j in range(4):
                if i != j and off[:, i, j].max() > 1e-6:
                    a2.loglog(f, off[:, i, j], label=f"{JOINT_NAMES[i]} → {JOINT_NAMES[j]}")
        a2.set_ylabel("|q_j / q_ref,i| [-]")
        a2.set_xlabel("frequency [Hz]")
        a2.legend(fontsize="small", ncol=2)
        return _finish(fig, title or "coupled loops: singular values and the coupling between axes")


def plot_margins_vs_pose(sweep: PoseSweep, *, title: str = "") -> Figure:
    """Gain margin [dB], phase margin [deg], delay margin [ms] and bandwidth [Hz] per axis against the elbow angle
    [deg] (folded 170° → extended 0°, wrist = −elbow)."""
    with plot_style():
        fig = Figure(figsize=(8, 7), layout="constrained")
        axs = fig.subplots(2, 2, sharex=True).ravel()
        items = (
            ("gain_margin_db", "gain margin [dB]"),
            ("phase_margin_deg", "phase margin [deg]"),
            ("delay_margin_ms", "delay margin [ms]"),
            ("bandwidth_hz", "−3 dB bandwidth [Hz]"),
        )
        for ax, (key, label) in zip(axs, items):
            for a in JOINT_NAMES:
                ax.plot(sweep.elbow_deg, getattr(sweep, key)[a], marker=".", label=a)
            ax.set_ylabel(label)
        for ax in axs[2:]:
            ax.set_xlabel("elbow angle [deg] (wrist = −elbow): folded → extended")
        if sweep.elbow_deg.size > 1 and sweep.elbow_deg[0] > sweep.elbow_deg[-1]:
            axs[0].invert_xaxis()  # shared by all four: folded on the left, extended on the right, as the title says
        axs[0].legend(fontsize="small")
        return _finish(fig, title or "margins and bandwidth from folded to extended")
