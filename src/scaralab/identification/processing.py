"""From a drive log to (q, q̇, q̈, τ) samples fit for least squares: zero-phase filtering, differentiation, decimation.

Both the positions and the torques pass through the same zero-phase low-pass filter ("parallel filtering"), so the
filter distorts the two sides of τ = Y(q, q̇, q̈)·β alike, and neither lags the other.

- **Periodic** logs (``period`` given, an excitation repeated a whole number of times): the whole periods after
  ``skip`` are averaged sample by sample (noise falls as 1/√periods), and everything is done on the period's
  Fourier series: harmonics above the cut-off are dropped (an ideal zero-phase filter), the derivatives are iω
  and −ω² times each harmonic (exact for a band-limited periodic signal), and the signals are evaluated at 2K + 1
  instants per period, K the number of harmonics kept — so noise that is white before the filter is independent
  from sample to sample after it, and the least-squares standard deviations mean what they say.
- **Other** logs: a 4th-order Butterworth low-pass run forwards and backwards (scipy ``sosfiltfilt``), derivatives
  by central differences of the filtered positions, odd-extension padding of 4 settling times (1/cut-off), 2
  settling times dropped at each end, and
  decimation to about twice the cut-off.

The cut-off defaults to 10 × the highest frequency that carries the motion, estimated from the positions'
spectrum (the frequency below which 99.99 % of the detrended positions' energy lies): the excitation's band, with
room for the nonlinear terms' harmonics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..errors import ParameterError
from .log import DriveLog, num

__all__ = ["Processed", "process_log", "motion_band"]


@dataclass(frozen=True)
class Processed:
    """The log ready for the fit: q, q̇, q̈ (N, 4) from the filtered positions and the torques τ (N, 4), all at the
    log's rate (one averaged period when periodic); :meth:`reduce` is the filter-and-decimate operator applied
    alike to τ and to every column of the regressor (exact "parallel filtering": a linear filter F gives
    F(τ) = F(Y)·β for constant β, however nonlinear Y is in the state — the Coulomb term's sign included).
    ``cutoff_hz``: the cut-off [Hz]; ``periods``: the periods averaged (0: not periodic)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    cutoff_hz: float
    periods: int
    dt: float
    harmonics: int = 0  # periodic: the harmonics kept
    edge: int = 0  # not periodic: samples dropped at each end
    step: int = 1  # not periodic: decimation step
    pad: int = 0  # not periodic: the filter's padding (odd extension) at each end

    def reduce(self, x: np.ndarray) -> np.ndarray:
        """``x`` (N, ...) at the log's rate, low-passed at the cut-off (zero phase) and decimated: (S, ...)."""
        x = np.asarray(x, float)
        if self.periods:
            n = x.shape[0]
            c = np.fft.rfft(x, axis=0)[: self.harmonics + 1]
            return _evaluate(c, n, self.harmonics, np.ones(self.harmonics + 1))
        sos = signal.butter(4, self.cutoff_hz, fs=1.0 / self.dt, output="sos")
        xf = signal.sosfiltfilt(sos, x, axis=0, padlen=self.pad)
        return xf[self.edge : x.shape[0] - self.edge : self.step]


def _evaluate(c: np.ndarray, n: int, k_max: int, factor: np.ndarray) -> np.ndarray:
    """The real Fourier series of rfft coefficients ``c`` (K+1, ...) of an n-sample period, each harmonic times
    ``factor``, at 2K + 1 instants spread evenly over the period."""
    m = 2 * k_max + 1
    k = np.arange(k_max + 1)
    basis = np.exp(2j * np.pi * np.outer(np.arange(m) / m, k))  # (m, K+1)
    w = factor * np.where(k == 0, 1.0, 2.0) / n
    shape = (k_max + 1,) + (1,) * (c.ndim - 1)
    return np.real(np.tensordot(basis, c * w.reshape(shape), axes=(1, 0)))


def motion_band(q: np.ndarray, dt: float) -> float:
    """The frequency [Hz] below which 99.99 % of the detrended positions' energy lies (summed over the axes)."""
    x = signal.detrend(q, axis=0)
    power = np.sum(np.abs(np.fft.rfft(x * np.hanning(len(x))[:, None], axis=0)) ** 2, axis=1)
    freqs = np.fft.rfftfreq(len(x), dt)
    cum = np.cumsum(power[1:])
    if cum[-1] <= 0:
        raise ParameterError([("q", "does not move: an identification needs a log of the robot in motion")])
    k = int(np.searchsorted(cum, 0.9999 * cum[-1]))
    return float(freqs[1 + k])


def _check_cutoff(cutoff_hz: float, dt: float) -> float:
    nyquist = 0.5 / dt
    if not (np.isfinite(cutoff_hz) and 0 < cutoff_hz < nyquist):
        raise ParameterError(
            [("cutoff_hz", f"= {num(cutoff_hz)} Hz: must lie in (0, {num(nyquist)}) Hz (the Nyquist rate)")]
        )
    return float(cutoff_hz)


def process_log(log: DriveLog, *, period: float | None = None, skip: float = 0.0, cutoff_hz: float | None = None):
    """:class:`Processed` samples of ``log`` (see the module)."""
    dt = log.dt
    if not (np.isfinite(skip) and 0 <= skip < log.duration):
        raise ParameterError([("skip", f"= {num(skip)} s: must lie in [0, {num(log.duration)}) s, the log's duration")])
    start = int(round(skip / dt))
    q, tau = log.q[start:], log.tau[start:]
    if period is not None:
        return _periodic(q, tau, dt, period, cutoff_hz)
    if cutoff_hz is None:
        cutoff_hz = min(10.0 * motion_band(q, dt), 0.4 / dt)
    cutoff_hz = _check_cutoff(cutoff_hz, dt)
    sos = signal.butter(4, cutoff_hz, fs=1.0 / dt, output="sos")
    # the filter settles in about 1/cutoff: pad (odd extension) by 4 settling times, drop 2 at each end
    settle = int(np.ceil(1.0 / (cutoff_hz * dt)))
    edge = 2 * settle
    if len(q) <= 2 * edge + 16:
        raise ParameterError(
            [(log.name, f"{len(q)} samples after skip: too short for a {num(cutoff_hz)} Hz filter's settling")]
        )
    qf = signal.sosfiltfilt(sos, q, axis=0, padlen=min(4 * settle, len(q) - 1))
    qd = np.gradient(qf, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    step = max(1, int(np.floor(0.5 / (cutoff_hz * dt))))
    return Processed(qf, qd, qdd, tau, cutoff_hz, 0, dt, edge=edge, step=step, pad=min(4 * settle, len(q) - 1))


def _periodic(q, tau, dt, period, cutoff_hz):
    if not (np.isfinite(period) and period > 0):
        raise ParameterError([("period", f"= {num(period)} s: must be a finite time > 0")])
    n = period / dt
    if abs(n - round(n)) > 1e-6 * n:
        raise ParameterError(
            [
                (
                    "period",
                    f"= {num(period)} s is not a whole number of samples ({num(n)} × {num(dt)} s): cannot average "
                    "periods",
                )
            ]
        )
    n = int(round(n))
    periods = len(q) // n
    if periods < 1:
        raise ParameterError(
            [("period", f"= {num(period)} s is longer than the log after skip ({num(len(q) * dt)} s)")]
        )
    qa = q[: periods * n].reshape(periods, n, 4).mean(axis=0)
    ta = tau[: periods * n].reshape(periods, n, 4).mean(axis=0)
    f0 = 1.0 / period
    if cutoff_hz is None:  # the period's own spectrum: 10 × the harmonic below which 99.99 % of the energy lies
        power = np.sum(np.abs(np.fft.rfft(qa - qa.mean(axis=0), axis=0)) ** 2, axis=1)
        cum = np.cumsum(power[1:])
        if cum[-1] <= 0:
            raise ParameterError([("q", "does not move: an identification needs a log of the robot in motion")])
        band = (1 + int(np.searchsorted(cum, 0.9999 * cum[-1]))) * f0
        cutoff_hz = min(10.0 * band, 0.4 / dt)
    cutoff_hz = _check_cutoff(cutoff_hz, dt)
    k_max = int(np.floor(cutoff_hz / f0 + 1e-9))
    if k_max < 1:
        raise ParameterError(
            [("cutoff_hz", f"= {num(cutoff_hz)} Hz is below the period's first harmonic {num(f0)} Hz")]
        )
    k_max = min(k_max, (n - 1) // 2)
    # q, q̇, q̈ from the band-limited series of the averaged period, at every sample of it
    qc = np.fft.rfft(qa, axis=0)[: k_max + 1]
    k = np.arange(k_max + 1)
    w = 2 * np.pi * f0 * k
    basis = np.exp(2j * np.pi * np.outer(np.arange(n) / n, k))  # (n, K+1)
    scale = np.where(k == 0, 1.0, 2.0) / n

    def series(factor):
        return np.real(basis @ (qc * (factor * scale)[:, None]))

    return Processed(
        series(np.ones_like(w)), series(1j * w), series(-(w**2)), ta, float(cutoff_hz), periods, dt, harmonics=k_max
    )
