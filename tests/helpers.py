"""Comparison helpers for the tests."""

from __future__ import annotations

import numpy as np


def max_rel_error(actual, expected) -> float:
    """Largest error of any component, relative to that component's largest magnitude over the batch.

    Components whose magnitude stays tiny (e.g. entries that vanish identically) are measured against 1e-4 of the
    largest magnitude of the whole array, so a planar torque is not judged against a far larger Z force.
    """
    actual = np.asarray(actual, float)
    expected = np.asarray(expected, float)
    assert actual.shape == expected.shape, (actual.shape, expected.shape)
    comp = (
        expected.reshape(-1, *expected.shape[-2:]) if expected.ndim >= 3 else expected.reshape(-1, expected.shape[-1])
    )
    act = actual.reshape(comp.shape)
    scale = np.max(np.abs(comp), axis=0)
    floor = max(float(np.max(scale)) * 1e-4, 1e-300)
    return float(np.max(np.abs(act - comp) / np.maximum(scale, floor)))
