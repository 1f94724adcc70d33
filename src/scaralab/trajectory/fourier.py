"""Periodic excitation trajectories for parameter identification: a finite Fourier series per axis.

After Swevers, Ganseman, Tükel, De Schutter and Van Brussel, "Optimal robot excitation and identification", IEEE
Trans. Robotics and Automation 13(5), 1997. Per axis j, with ω = 2π·f (f = ``base_hz``) and N harmonics::

    q_j(t)  = q0_j + Σ_k [ a_jk/(kω)·sin(kωt) − b_jk/(kω)·cos(kωt) ]
    q̇_j(t)  = Σ_k [ a_jk·cos(kωt) + b_jk·sin(kωt) ]
    q̈_j(t)  = Σ_k kω·[ −a_jk·sin(kωt) + b_jk·cos(kωt) ]
    q⃛_j(t)  = Σ_k (kω)²·[ −a_jk·cos(kωt) − b_jk·sin(kωt) ]

so a_jk and b_jk are velocity amplitudes [rad/s, m/s] and q0_j is the mean position over a period (the centre of
the motion), not the start. The series repeats with period 1/f for an integer number of ``periods``.

Rest at the start (hence at every period boundary and at the end): q̇(0) = Σ_k a_jk = 0 and q̈(0) = ω·Σ_k k·b_jk = 0,
two linear equality constraints per axis that the coefficients must satisfy (checked on construction;
:func:`rest_basis` gives an orthonormal basis of the coefficients that satisfy them, which the excitation design
optimises over). The start is q(0) = q0 − Σ_k b_k/(kω). The jerk is not zero at the start (q⃛(0) = −ω²Σk²a_k).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..field_units import unit_of
from .base import NDOF, Segment, Trajectory

__all__ = ["FourierTrajectory", "rest_basis", "REST_TOLERANCE"]

#: relative tolerance of the rest constraints Σa_k = 0 and Σk·b_k = 0 (relative to Σ|a_k| and Σk·|b_k|)
REST_TOLERANCE = 1e-9


def rest_basis(harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal bases (N, N−1) of the coefficient vectors that start at rest: ``Ba`` spans {a : Σ a_k = 0},
    ``Bb`` spans {b : Σ k·b_k = 0}. Any a = Ba·α, b = Bb·β satisfies the constraints exactly (to rounding)."""
    n = int(harmonics)
    if n < 1:
        raise ParameterError([("harmonics", f"= {harmonics!r}: must be an integer >= 1")])
    k = np.arange(1, n + 1, dtype=float)

    def null(row):
        # the last n−1 right singular vectors of the 1×n constraint row span its null space
        _, _, vt = np.linalg.svd(row[None, :])
        return vt[1:].T.copy()

    return null(np.ones(n)), null(k)


def _matrix(name: str, value, n_rows: int = NDOF) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError([(name, f"= {value!r}: must be {n_rows} lists of numbers (one per axis)")]) from None
    if arr.ndim != 2 or arr.shape[0] != n_rows or arr.shape[1] < 1:
        raise ParameterError(
            [(name, f"has shape {arr.shape}: must be {n_rows} lists (θS, θE, θW, z) of N >= 1 coefficients each")]
        )
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        j, k = bad[0]
        raise ParameterError([(f"{name}.{j}.{k}", f"= {arr[j, k]!r}: must be a finite number")])
    return arr


def _vector(name: str, value) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (NDOF,):
        raise ParameterError([(name, f"= {value!r}: must be 4 numbers (θS, θE, θW, z) [rad, rad, rad, m]")])
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ParameterError([(f"{name}.{bad[0]}", f"= {arr[bad[0]]!r}: must be a finite number")])
    return arr


class FourierTrajectory(Trajectory):
    """A periodic excitation: per axis a finite Fourier series (module docstring), at rest at t = 0 and at the end.

    q0 : (4,) mean position of each axis [rad, m]
    a, b : (4, N) velocity amplitudes of the harmonics [rad/s, m/s]; Σ_k a_jk = 0 and Σ_k k·b_jk = 0 on every axis
    base_hz : fundamental frequency f [Hz]; one period lasts 1/f
    periods : how many periods are played (an integer >= 1); duration = periods / base_hz

    One segment per period (``"excitation period i"``, kind ``"excitation"``).
    """

    __slots__ = ("_q0", "_a", "_b", "_base_hz", "_periods", "_omega")

    def __init__(self, q0, a, b, *, base_hz: float, periods: int = 1, label: str = "excitation"):
        if isinstance(base_hz, (bool, np.bool_)) or not isinstance(base_hz, (int, float, np.integer, np.floating)):
            raise ParameterError([("base_hz", f"= {base_hz!r}: must be a finite frequency > 0 Hz")])
        f = float(base_hz)
        if not (math.isfinite(f) and f > 0):
            raise ParameterError([("base_hz", f"= {f!r} Hz: must be a finite frequency > 0")])
        if isinstance(periods, (bool, np.bool_)) or not isinstance(periods, (int, np.integer)) or periods < 1:
            raise ParameterError([("periods", f"= {periods!r}: must be an integer >= 1")])
        periods = int(periods)
        q0 = _vector("q0", q0)
        a = _matrix("a", a)
        b = _matrix("b", b)
        if a.shape != b.shape:
            raise ParameterError(
                [("b", f"has {b.shape[1]} harmonics per axis but a has {a.shape[1]}: give the same number")]
            )
        n = a.shape[1]
        k = np.arange(1, n + 1, dtype=float)
        axes = ("θS", "θE", "θW", "z")
        for j in range(NDOF):
            sa, ref_a = float(a[j].sum()), float(np.abs(a[j]).sum())
            if abs(sa) > REST_TOLERANCE * max(ref_a, 1e-300) and ref_a > 0:
                raise ParameterError(
                    [
                        (
                            f"a.{j}",
                            f"Σ a_k = {sa:.6g} {unit_of(f'trajectory.a.{j}.0')} on {axes[j]} must be 0 (|Σ a_k| <= "
                            f"{REST_TOLERANCE:g}·Σ|a_k|) for the excitation to start at rest (q̇(0) = Σ a_k)",
                        )
                    ]
                )
            sb, ref_b = float(k @ b[j]), float(k @ np.abs(b[j]))
            if abs(sb) > REST_TOLERANCE * max(ref_b, 1e-300) and ref_b > 0:
                raise ParameterError(
                    [
                        (
                            f"b.{j}",
                            f"Σ k·b_k = {sb:.6g} {unit_of(f'trajectory.b.{j}.0')} on {axes[j]} must be 0 (|Σ k·b_k| "
                            f"<= {REST_TOLERANCE:g}·Σ k·|b_k|) for the excitation to start at rest (q̈(0) = ω·Σ k·b_k)",
                        )
                    ]
                )
        period = 1.0 / f
        segments = tuple(
            Segment(f"{label} period {i + 1}", i * period, (i + 1) * period, False, "excitation")
            for i in range(periods)
        )
        super().__init__(periods * period, segments)
        for arr in (q0, a, b):
            arr.flags.writeable = False
        object.__setattr__(self, "_q0", q0)
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_b", b)
        object.__setattr__(self, "_base_hz", f)
        object.__setattr__(self, "_periods", periods)
        object.__setattr__(self, "_omega", 2.0 * math.pi * f)

    # ---- the parameters ---------------------------------------------------------------------------------
    @property
    def q0(self) -> np.ndarray:
        """Mean position per axis (4,) [rad, m]."""
        return self._q0

    @property
    def a(self) -> np.ndarray:
        """Cosine velocity amplitudes (4, N) [rad/s, m/s]."""
        return self._a

    @property
    def b(self) -> np.ndarray:
        """Sine velocity amplitudes (4, N) [rad/s, m/s]."""
        return self._b

    @property
    def base_hz(self) -> float:
        return self._base_hz

    @property
    def periods(self) -> int:
        return self._periods

    @property
    def harmonics(self) -> int:
        return int(self._a.shape[1])

    @property
    def period(self) -> float:
        """One period 1/base_hz [s]."""
        return 1.0 / self._base_hz

    def _evaluate(self, t):
        n = self.harmonics
        kw = self._omega * np.arange(1, n + 1, dtype=float)  # (N,)
        # reduce to one period first: the phase stays small and t = i/f gives exactly the start state
        tp = np.mod(t, self.period)
        tp[t >= self.duration] = 0.0
        ang = tp[:, None] * kw[None, :]  # (T, N)
        c, s = np.cos(ang), np.sin(ang)
        a, b = self._a, self._b  # (4, N)
        q = self._q0 + s @ (a / kw).T - c @ (b / kw).T
        qd = c @ a.T + s @ b.T
        qdd = -s @ (a * kw).T + c @ (b * kw).T
        qddd = -c @ (a * kw**2).T - s @ (b * kw**2).T
        return q, qd, qdd, qddd

    def with_periods(self, periods: int) -> "FourierTrajectory":
        """The same series played ``periods`` times."""
        return FourierTrajectory(self._q0, self._a, self._b, base_hz=self._base_hz, periods=periods)

    def __repr__(self) -> str:
        return (
            f"FourierTrajectory(base_hz={self._base_hz:.6g}, harmonics={self.harmonics}, periods={self._periods}, "
            f"duration={self.duration:.6g} s)"
        )
