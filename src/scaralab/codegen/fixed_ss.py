"""A discrete state-space block in 32-bit fixed point (``codegen/fixed_statespace.c``): the outer loop of computed
torque when it is a state-space design (an H∞ controller after Tustin, order 10 on the paper robot),

    x[k+1] = A x[k] + B (e, ė),   v = C x[k] + D (e, ė).

The formats (:meth:`FixedBlock.quantise`): each state x_i in its own Q format, sized for ``margin`` × its peak
(the advisor's recorded range, :func:`~scaralab.codegen.advisor.propose_format`); the inputs (e, ė) and the output
v in the formats the law gives them; each coefficient of A, B, C, D in the finest 32-bit format that holds it
(:func:`~scaralab.codegen.fixed.gain_format`; a row's terms are shifted to the row's result one by one anyway,
since every state has its own format, so a format per coefficient costs nothing over one per row and keeps the
small entries of a row as exact as its large ones).

A row (n states, then e and ė) is summed without 128-bit integers (C99): each term is the int64 product shifted to
the row's result format with rounding half up and clipped to ±2⁶⁰ (the operations of :mod:`.fixed`), the terms
added in chunks of at most :data:`CHUNK` = 7 values of at most 2⁶⁰ in one int64 (7 · 2⁶⁰ < 2⁶³), the running sum
clipped to ±2⁶⁰ between chunks (then one of the next chunk's values), the row's sum saturated to int32 once (an
overflow, counted per state and for the output). So every order up to the law's
:data:`~scaralab.control.laws.computed_torque.OUTER_MAX_ORDER` is summed without an int64 overflow (tests: extreme
values against the C).

The quantised A must keep the block's poles (:meth:`FixedBlock.check_poles`): every eigenvalue of the quantised A
inside the unit circle and, matched one to one with the design's (the assignment of least largest distance), within
:data:`POLE_SHARE` = a tenth of the design's distance to the unit circle, 1 − ρ(A): the rounding moves no pole
noticeably towards instability. A block refused here names the law, the axis and the block.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..control.laws.computed_torque import OUTER_MAX_ORDER
from .errors import ExportError
from .fixed import BIG, _shift1, gain_format

__all__ = ["CHUNK", "POLE_SHARE", "FixedBlock", "PoleCheck", "dot", "block_peaks"]

#: the most values of at most 2⁶⁰ one int64 sum holds (7 · 2⁶⁰ < 2⁶³ − 1)
CHUNK = 7
#: the largest pole shift the quantisation may cause, as a share of the design's distance to the unit circle
POLE_SHARE = 0.1


def dot(z, k, s) -> int:
    """Σ z_i k_i, term i shifted by s_i fraction bits (``sl_fx_mul``), summed in chunks of :data:`CHUNK` values of
    at most 2⁶⁰ with the running sum clipped to ±2⁶⁰ between chunks (``sl_fx_dot``); Python ints."""
    acc, held, big = 0, 0, BIG
    for zi, ki, si in zip(z, k, s):
        if held == CHUNK:
            acc = big if acc > big else (-big if acc < -big else acc)
            held = 1
        if 0 < si <= 62:  # _shift1 inlined for the common case (a right shift): the emulator's inner loop
            t = (zi * ki + (1 << (si - 1))) >> si
            acc += big if t > big else (-big if t < -big else t)
        else:
            acc += _shift1(zi * ki, si)
        held += 1
    return acc


_I32_MAX, _I32_MIN = 2**31 - 1, -(2**31)


def _sat(v: int) -> tuple[int, bool]:
    if v > _I32_MAX:
        return _I32_MAX, True
    if v < _I32_MIN:
        return _I32_MIN, True
    return v, False


@dataclass(frozen=True)
class PoleCheck:
    """The poles of a block and of its quantised A: the design's eigenvalues, the quantised ones matched to them,
    the largest distance of a matched pair, the bound it must stay within and the quantised spectral radius."""

    design: np.ndarray
    quantised: np.ndarray
    distance: float
    bound: float
    radius: float

    @property
    def ok(self) -> bool:
        return self.radius < 1.0 and self.distance <= self.bound


@dataclass(frozen=True)
class FixedBlock:
    """One axis' state-space block in fixed point: the design (``a``, ``b``, ``c``, ``d``; B and D with two
    columns, on e and ė), the fraction bits of the states (``nx``), of the inputs (``n_in``: e, ė) and of the output
    (``nv``); the coefficients as int32 with their fraction bits — ``ka``, ``nka``: the n rows of [A B]; ``kc``,
    ``nkc``: [C D] — and the shifts of every term (``sa``: n rows of n + 2, ``sc``: n + 2)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    nx: np.ndarray
    n_in: np.ndarray
    nv: int
    ka: np.ndarray
    nka: np.ndarray
    kc: np.ndarray
    nkc: np.ndarray
    sa: np.ndarray
    sc: np.ndarray

    @property
    def order(self) -> int:
        return len(self.nx)

    @classmethod
    def quantise(cls, a, b, c, d, *, nx, n_in, nv: int, where: str) -> "FixedBlock":
        """The block of design (A, B, C, D) with states of ``nx`` fraction bits (:func:`block_peaks` and
        :func:`~scaralab.codegen.advisor.propose_format` give them from a run), inputs e, ė of ``n_in`` and output
        of ``nv``; ``where`` names the law, the axis and the block in a refusal (an order beyond
        OUTER_MAX_ORDER, a coefficient no 32-bit format holds)."""
        a = np.atleast_2d(np.asarray(a, float))
        n = a.shape[0]
        if a.shape != (n, n) or not 1 <= n <= OUTER_MAX_ORDER:
            raise ExportError(f"{where}: a state-space block of order {n}: the fixed-point export sums rows of at "
                              f"most {OUTER_MAX_ORDER} states (the law's OUTER_MAX_ORDER)")  # fmt: skip
        b = np.asarray(b, float).reshape(n, -1)
        if b.shape[1] == 1:
            b = np.column_stack([b[:, 0], np.zeros(n)])
        c = np.asarray(c, float).reshape(n)
        d = np.asarray(d, float).reshape(-1)
        if d.size == 1:
            d = np.array([d[0], 0.0])
        nx = np.asarray(nx, np.int64).reshape(n)
        n_in = np.asarray(n_in, np.int64).reshape(2)
        ab = np.column_stack([a, b])
        cd = np.concatenate([c, d])
        try:
            qa = [[gain_format(v) for v in row] for row in ab]
            qc = [gain_format(v) for v in cd]
        except ExportError as exc:
            raise ExportError(f"{where}: {exc}") from None
        ka = np.array([[p[0] for p in row] for row in qa], np.int64)
        nka = np.array([[p[1] for p in row] for row in qa], np.int64)
        kc = np.array([p[0] for p in qc], np.int64)
        nkc = np.array([p[1] for p in qc], np.int64)
        nz = np.concatenate([nx, n_in])  # the formats of the terms' operands: the states, then e and ė
        sa = nz[None, :] + nka - nx[:, None]
        sc = nz + nkc - int(nv)
        return cls(a, b, c, d, nx, n_in, int(nv), ka, nka, kc, nkc, sa, sc)

    # ---------------------------------------------------------------------------------------------- the arithmetic

    def output(self, x, e: int, ed: int) -> tuple[int, bool]:
        """v = C x + D (e, ė) on int32 states and inputs (Python ints), and whether it saturated
        (``sl_fx_ss_output``)."""
        return _sat(dot([*x, e, ed], self._kc, self._sc))

    def advance(self, x, e: int, ed: int) -> tuple[list[int], list[bool]]:
        """x ← A x + B (e, ė): the next states and which of them saturated (``sl_fx_ss_advance``)."""
        z = [*x, e, ed]
        out = [_sat(dot(z, k, s)) for k, s in zip(self._ka, self._sa)]
        return [v for v, _ in out], [o for _, o in out]

    @property
    def _ka(self):
        return _lists(self, "ka")

    @property
    def _sa(self):
        return _lists(self, "sa")

    @property
    def _kc(self):
        return _lists(self, "kc")

    @property
    def _sc(self):
        return _lists(self, "sc")

    # ---------------------------------------------------------------------------------------------- the poles

    def quantised(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) as the integers hold them (exact in double)."""
        ab = np.ldexp(self.ka.astype(float), -self.nka)
        cd = np.ldexp(self.kc.astype(float), -self.nkc)
        n = self.order
        return ab[:, :n], ab[:, n:], cd[:n], cd[n:]

    def poles(self, share: float = POLE_SHARE) -> PoleCheck:
        """The design's poles against the quantised A's (see the module): matched one to one (the assignment that
        minimises the summed distance), the largest distance of a pair against ``share`` × (1 − ρ(A))."""
        lam = np.linalg.eigvals(self.a)
        lam_q = np.linalg.eigvals(self.quantised()[0])
        dist = np.abs(lam[:, None] - lam_q[None, :])
        rows, cols = linear_sum_assignment(dist)
        radius = float(np.max(np.abs(lam_q)))
        bound = float(share) * (1.0 - float(np.max(np.abs(lam))))
        return PoleCheck(lam[rows], lam_q[cols], float(dist[rows, cols].max()), bound, radius)

    def check_poles(self, where: str, share: float = POLE_SHARE) -> PoleCheck:
        """:meth:`poles`, refused (:class:`ExportError` naming ``where``: the law, the axis, the block) where the
        quantised A has a pole on or outside the unit circle or one moved by more than the bound (a design with a
        pole on or outside the unit circle has no bound: refused)."""
        p = self.poles(share)
        if not p.ok:
            rho = float(np.max(np.abs(p.design)))
            raise ExportError(
                f"{where}: the quantised A moves the block's poles by up to {p.distance:.3g} (spectral radius "
                f"{p.radius:.12g}, the design's {rho:.12g}); the fixed-point export needs every pole inside the unit "
                f"circle and within {share:g} x (1 - {rho:.12g}) = {p.bound:.3g} of the design's (export this "
                "design in double or float32)"
            )
        return p


def _lists(block: FixedBlock, name: str):
    """The int arrays as nested Python lists (cached on the frozen block: the emulator reads them every tick)."""
    cache = block.__dict__.setdefault("_cache", {})
    if name not in cache:
        cache[name] = getattr(block, name).tolist()
    return cache[name]


def block_peaks(a, b, c, d, e: np.ndarray, ed: np.ndarray, x0=None) -> tuple[np.ndarray, np.ndarray]:
    """The block in double on the input sequences ``e``, ``ė`` (the law's operations: output, then advance; from
    ``x0``, default 0): the peak |x_i| per state over the run and the output sequence."""
    a = np.atleast_2d(np.asarray(a, float))
    n = a.shape[0]
    b = np.asarray(b, float).reshape(n, -1)
    b = np.column_stack([b[:, 0], b[:, 1] if b.shape[1] > 1 else np.zeros(n)])
    c = np.asarray(c, float).reshape(n)
    d = np.asarray(d, float).reshape(-1)
    d = np.array([d[0], d[1] if d.size > 1 else 0.0])
    x = np.zeros(n) if x0 is None else np.asarray(x0, float).copy()
    peak = np.abs(x)
    v = np.empty(len(e))
    for k, (ek, edk) in enumerate(zip(np.asarray(e, float), np.asarray(ed, float))):
        v[k] = d[0] * ek + d[1] * edk + c @ x
        x = a @ x + b[:, 0] * ek + b[:, 1] * edk
        peak = np.maximum(peak, np.abs(x))
    return peak, v
