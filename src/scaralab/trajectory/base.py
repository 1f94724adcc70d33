"""The trajectory value: an immutable object sampled at any time.

Every trajectory in :mod:`scaralab.trajectory` offers the same small vocabulary:

``duration``
    length of the move [s]; the move starts at t = 0.
``sample(t)``
    position, velocity, acceleration (and jerk) at a scalar or an array of times. Times outside
    [0, duration] clamp: the start or end state is held with zero velocity, acceleration and jerk.
``sample_grid(dt)``
    the same on the integer-indexed grid t_k = k·dt, k = 0 … ceil(duration/dt) (no accumulated sums).
``extrema()``
    per-axis peaks of |q̇|, |q̈|, |q⃛| and the range of q.
``segments``
    labelled time intervals (a transfer sequence has one per approach, extend, lift, retract, ...).

The simulator consumes ``duration`` and ``sample(t).q / .qd / .qdd`` directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "TrajectorySample",
    "Segment",
    "Extrema",
    "Trajectory",
    "Hold",
    "Concatenation",
    "TimeScaled",
    "concatenate",
    "time_scaled",
    "grid_times",
]

NDOF = 4


@dataclass(frozen=True)
class TrajectorySample:
    """Sampled state: ``t`` (T,), ``q``, ``qd``, ``qdd``, ``qddd`` (T, 4); a scalar time gives t () and (4,)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray | None = None

    def __len__(self) -> int:
        return int(np.size(self.t))


@dataclass(frozen=True)
class Segment:
    """A labelled time interval of a trajectory.

    label : e.g. ``"pick foup1:5 / extend"``
    t_start, t_end : [s] within the owning trajectory
    carrying : True while a wafer sits on the blade (the wafer-slip limit applies)
    kind : a short word for what the segment does (``"joint"``, ``"radial"``, ``"lift"``, ``"hold"``, ...)
    """

    label: str
    t_start: float
    t_end: float
    carrying: bool = False
    kind: str = "move"

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    def shifted(self, dt: float, *, prefix: str = "") -> "Segment":
        label = f"{prefix}{self.label}" if prefix else self.label
        return Segment(label, self.t_start + dt, self.t_end + dt, self.carrying, self.kind)

    def scaled(self, k: float) -> "Segment":
        return Segment(self.label, self.t_start * k, self.t_end * k, self.carrying, self.kind)


@dataclass(frozen=True)
class Extrema:
    """Per-axis extremes (each (4,)): ``q_min``, ``q_max``, and peaks of |q̇|, |q̈|, |q⃛|."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    qddd_max: np.ndarray


def grid_times(duration: float, dt: float) -> np.ndarray:
    """t_k = k·dt for k = 0 … ceil(duration/dt) (the last point may lie past the end and then clamps)."""
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt = {dt!r} s: must be a finite number > 0")
    n = int(math.ceil(duration / dt - 1e-9)) if duration > 0 else 0
    return np.arange(n + 1, dtype=float) * dt


class Trajectory:
    """Base of every trajectory. Subclasses set ``_duration`` (and ``_segments``) and implement ``_evaluate``.

    ``_evaluate(t)`` receives a 1-D array of times inside [0, duration] and returns (q, qd, qdd, qddd), each (T, 4).
    Instances are immutable: attributes are set once in ``__init__`` through ``object.__setattr__``.
    """

    __slots__ = ("_duration", "_segments", "_cache")

    def __init__(
        self,
        duration: float,
        segments: tuple[Segment, ...] | None = None,
        *,
        label: str = "move",
        kind: str = "move",
        carrying: bool = False,
    ):
        duration = float(duration)
        if not (duration >= 0 and math.isfinite(duration)):
            raise ValueError(f"duration = {duration!r} s: must be a finite number >= 0")
        object.__setattr__(self, "_duration", duration)
        if segments is None:
            segments = (Segment(label, 0.0, duration, carrying, kind),)
        object.__setattr__(self, "_segments", tuple(segments))
        object.__setattr__(self, "_cache", {})

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __setstate__(self, state):
        """Unpickling (a copy sent to another process): the slots as pickled, set past the immutability guard."""
        mapping, slots = state if isinstance(state, tuple) else (state, None)
        for part in (mapping, slots):
            for name, value in (part or {}).items():
                object.__setattr__(self, name, value)

    # ---- the public vocabulary --------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        return self._duration

    @property
    def segments(self) -> tuple[Segment, ...]:
        return self._segments

    def sample(self, t) -> TrajectorySample:
        """State at time(s) ``t`` [s]; outside [0, duration] the end state is held at rest."""
        t_in = np.asarray(t, dtype=float)
        flat = np.atleast_1d(t_in).ravel()
        tc = np.clip(flat, 0.0, self._duration)
        q, qd, qdd, qddd = self._evaluate(tc)
        outside = (flat < 0.0) | (flat > self._duration)
        if np.any(outside):
            qd = qd.copy()
            qdd = qdd.copy()
            qddd = qddd.copy()
            qd[outside] = 0.0
            qdd[outside] = 0.0
            qddd[outside] = 0.0
        shape = t_in.shape + (NDOF,)
        return TrajectorySample(
            t_in.copy() if t_in.ndim else t_in[()],
            q.reshape(shape),
            qd.reshape(shape),
            qdd.reshape(shape),
            qddd.reshape(shape),
        )

    def sample_grid(self, dt: float) -> TrajectorySample:
        """Sample on t_k = k·dt, k = 0 … ceil(duration/dt)."""
        return self.sample(grid_times(self._duration, dt))

    def extrema(self, *, dt: float | None = None) -> Extrema:
        """Per-axis extremes from a dense sampling (default 1 ms or 4000 points, whichever is finer)."""
        key = ("extrema", dt)
        if key not in self._cache:
            s = self.sample(self._dense_times(dt))
            self._cache[key] = Extrema(
                s.q.min(0), s.q.max(0), np.abs(s.qd).max(0), np.abs(s.qdd).max(0), np.abs(s.qddd).max(0)
            )
        return self._cache[key]

    @property
    def start(self) -> np.ndarray:
        return self.sample(0.0).q

    @property
    def end(self) -> np.ndarray:
        return self.sample(self._duration).q

    def _dense_times(self, dt: float | None = None) -> np.ndarray:
        if dt is None:
            dt = min(1e-3, self._duration / 4000) if self._duration > 0 else 1e-3
        t = grid_times(self._duration, dt)
        bounds = [s.t_start for s in self._segments] + [s.t_end for s in self._segments]
        return np.unique(np.clip(np.concatenate([t, bounds]), 0.0, self._duration))

    def _evaluate(self, t: np.ndarray):  # pragma: no cover - every concrete trajectory overrides it
        raise TypeError(
            f"{type(self).__name__} is a Trajectory without an _evaluate(t) method: subclass it and "
            "return (q, qd, qdd, qddd) arrays of shape (T, 4)"
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}(duration={self._duration:.6g} s, segments={len(self._segments)})"


class Hold(Trajectory):
    """Stand still at ``q`` for ``duration`` seconds."""

    __slots__ = ("_q",)

    def __init__(self, q, duration: float = 0.0, *, label: str = "hold", carrying: bool = False):
        super().__init__(duration, label=label, kind="hold", carrying=carrying)
        q = np.array(q, dtype=float).reshape(NDOF)
        q.flags.writeable = False
        object.__setattr__(self, "_q", q)

    def _evaluate(self, t):
        n = t.shape[0]
        z = np.zeros((n, NDOF))
        return np.broadcast_to(self._q, (n, NDOF)).copy(), z, z.copy(), z.copy()


class Concatenation(Trajectory):
    """Pieces played one after the other; segments of each piece are shifted into the common time line."""

    __slots__ = ("_pieces", "_offsets")

    def __init__(self, pieces):
        pieces = tuple(pieces)
        if not pieces:
            raise ValueError("concatenate needs at least one trajectory")
        offsets = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
        segs = tuple(s.shifted(float(off)) for p, off in zip(pieces, offsets) for s in p.segments)
        super().__init__(float(offsets[-1]), segs)
        offsets.flags.writeable = False
        object.__setattr__(self, "_pieces", pieces)
        object.__setattr__(self, "_offsets", offsets)

    @property
    def pieces(self) -> tuple[Trajectory, ...]:
        return self._pieces

    def _evaluate(self, t):
        n = t.shape[0]
        out = [np.empty((n, NDOF)) for _ in range(4)]
        # piece index: the last piece whose start is <= t (a boundary time belongs to the later piece)
        idx = np.searchsorted(self._offsets[1:-1], t, side="right")
        for i, piece in enumerate(self._pieces):
            m = idx == i
            if not np.any(m):
                continue
            vals = piece._evaluate(np.clip(t[m] - self._offsets[i], 0.0, piece.duration))
            for o, v in zip(out, vals):
                o[m] = v
        return tuple(out)


class TimeScaled(Trajectory):
    """``inner`` played ``factor`` times slower: q(t) = q_in(t/k), q̇ /k, q̈ /k², q⃛ /k³."""

    __slots__ = ("_inner", "_k")

    def __init__(self, inner: Trajectory, factor: float):
        k = float(factor)
        if not (k > 0 and math.isfinite(k)):
            raise ValueError(f"factor = {factor!r}: must be a finite number > 0")
        super().__init__(inner.duration * k, tuple(s.scaled(k) for s in inner.segments))
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_k", k)

    @property
    def factor(self) -> float:
        return self._k

    def _evaluate(self, t):
        k = self._k
        q, qd, qdd, qddd = self._inner._evaluate(np.clip(t / k, 0.0, self._inner.duration))
        return q, qd / k, qdd / k**2, qddd / k**3


def concatenate(*pieces: Trajectory) -> Trajectory:
    """One trajectory playing ``pieces`` in order (nested concatenations are flattened)."""
    flat = []
    for p in pieces:
        flat.extend(p.pieces if isinstance(p, Concatenation) else (p,))
    return Concatenation(flat)


def time_scaled(traj: Trajectory, factor: float) -> Trajectory:
    """``traj`` slowed down by ``factor`` (> 1 slower, < 1 faster)."""
    if isinstance(traj, TimeScaled):
        return TimeScaled(traj._inner, traj._k * factor)
    return TimeScaled(traj, factor)
