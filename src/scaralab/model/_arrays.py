"""Input checking and broadcasting shared by the vectorised model wrappers."""

from __future__ import annotations

import numpy as np

__all__ = ["as_vectors", "broadcast_vectors", "to_rows", "plain_shape", "rows_of", "fast_call"]

_F64 = np.dtype(np.float64)
_ND = np.ndarray


def plain_shape(q, *others) -> tuple[int, ...] | None:
    """The shape all inputs share when each is a float64 ``ndarray`` of that one shape (..., 3 or 4), else None.

    The cheap gate of the wrappers' fast path: such inputs need no conversion or broadcasting, only the finiteness
    check the compiled drivers do as they go (on a failure the wrapper reruns :func:`as_vectors` for the message).
    Anything else (lists, other dtypes, broadcasting shapes, wrong shapes) takes the general path.
    """
    if type(q) is not _ND or not (q.dtype is _F64 or q.dtype == _F64):
        return None
    shape = q.shape
    if not shape or shape[-1] not in (3, 4):
        return None
    for a in others:
        if type(a) is not _ND or a.shape != shape or not (a.dtype is _F64 or a.dtype == _F64):
            return None
    return shape


def as_vectors(value, name: str, sizes: tuple[int, ...] = (3, 4)) -> np.ndarray:
    """``value`` as a float64 array whose last axis has one of ``sizes``; finite, else a clear ValueError."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers: {exc}") from None
    if arr.ndim == 0 or arr.shape[-1] not in sizes:
        want = " or ".join(str(s) for s in sizes)
        raise ValueError(f"{name} has shape {arr.shape}: its last axis must hold {want} components")
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"{name}{list(bad)} = {float(arr[bad])!r}: must be finite (not NaN or Inf)")
    return arr


def broadcast_vectors(names_values: list[tuple[str, object]], sizes: tuple[int, ...] = (3, 4)):
    """Check each input, require the same component count, broadcast the batch axes together.

    Returns (list of arrays with a common shape (..., n), n).
    """
    arrays = [as_vectors(v, name, sizes) for name, v in names_values]
    n = arrays[0].shape[-1]
    for (name, _), arr in zip(names_values, arrays):
        if arr.shape[-1] != n:
            raise ValueError(f"{name} has {arr.shape[-1]} components but {names_values[0][0]} has {n}: they must match")
    try:
        batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrays))
    except ValueError:
        shapes = ", ".join(f"{name}{a.shape}" for (name, _), a in zip(names_values, arrays))
        raise ValueError(f"batch shapes do not broadcast: {shapes}") from None
    return [np.broadcast_to(a, batch + (n,)) for a in arrays], n


def to_rows(arr: np.ndarray) -> np.ndarray:
    """(..., n) → contiguous (N, 4) rows, zero-padding a missing z component."""
    n = arr.shape[-1]
    flat = arr.reshape(-1, n)
    if n == 4:
        return np.ascontiguousarray(flat)
    out = np.zeros((flat.shape[0], 4))
    out[:, :n] = flat
    return out


def rows_of(arr: np.ndarray, n: int) -> np.ndarray:
    """(..., n) → C-contiguous (N, n) rows (a view when it can be)."""
    return np.ascontiguousarray(arr.reshape(-1, n))


def fast_call(p, args: tuple, names: tuple[str, ...], one, rows, *, square: bool = False):
    """The three paths of a public model function, in one place.

    One state (float64 arrays of one shape (n,)): ``one(p, *args, out)`` — a serial kernel that also checks
    finiteness and returns False on a non-finite input; a batch of such arrays: ``rows(p, *args, n) -> (out, bad)``;
    anything else, or a non-finite input on either fast path: the general checks (:func:`as_vectors`,
    :func:`broadcast_vectors`, whose messages name the argument), then ``rows``. ``square``: the one-state output is
    (n, n) rather than (n,).
    """
    shape = plain_shape(*args)
    if shape is not None:
        n = shape[-1]
        if len(shape) == 1:
            out = np.empty((n, n) if square else shape)
            if one(p, *args, out):
                return out
        else:
            out, bad = rows(p, *args, n)
            if not bad:
                return out
    if len(args) == 1:
        q = as_vectors(args[0], names[0])
        return rows(p, q, q.shape[-1])[0]
    checked, n = broadcast_vectors(list(zip(names, args)))
    return rows(p, *checked, n)[0]
