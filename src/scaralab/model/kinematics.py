"""Planar SCARA kinematics: forward, Jacobian (and its derivative), closed-form inverse, workspace.

Conventions (``docs/conventions.md``): θS absolute, θE relative to link 1, θW relative to link 2, counter-clockwise
positive; q = 0 is the arm fully extended along +x.  The tool point lies on the blade line, R3 beyond the wrist axis
(the paper's Table 1 tool frame); the tool pose is (x, y, φ) with φ = θS + θE + θW.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ..errors import UnreachableError
from . import _batch
from ._arrays import as_vectors, broadcast_vectors, fast_call, rows_of, to_rows
from .params import packed
from .records import Robot

__all__ = [
    "Elbow",
    "WorkspaceAnnulus",
    "forward_kinematics",
    "joint_positions",
    "jacobian",
    "jacobian_dot",
    "inverse_kinematics",
    "singularity_measure",
    "workspace_annulus",
    "tool_reach",
    "wrap_angle",
]


class Elbow(enum.Enum):
    """Elbow branch of the inverse kinematics: the sign of θE."""

    POSITIVE = "positive"  # θE in [0, π]
    NEGATIVE = "negative"  # θE in [−π, 0]


@dataclass(frozen=True)
class WorkspaceAnnulus:
    """Annulus of distances from the shoulder axis that a point of the arm can reach [m]."""

    r_min: float
    r_max: float

    def contains(self, r, *, tol: float = 1e-12):
        r = np.asarray(r, dtype=float)
        return (r >= self.r_min - tol) & (r <= self.r_max + tol)


def wrap_angle(a):
    """Angles wrapped into (−π, π]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def _forward_kinematics_rows(p: np.ndarray, q: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    rows = rows_of(q, n)
    out = np.empty((rows.shape[0], n))
    driver = _batch.rows_driver(_batch.forward_kinematics_checked_serial, _batch.forward_kinematics_checked, len(rows))
    bad = driver(p, rows, out)
    return out.reshape(q.shape), bad


def forward_kinematics(robot: Robot, q) -> np.ndarray:
    """Tool pose (x, y, φ) for q (..., 3), or (x, y, φ, z) for q (..., 4)."""
    return fast_call(packed(robot), (q,), ("q",), _batch.forward_kinematics_one, _forward_kinematics_rows)


def joint_positions(robot: Robot, q) -> np.ndarray:
    """(x, y) of shoulder axis, elbow axis, wrist axis and tool point: (..., 4, 2)."""
    q = as_vectors(q, "q")
    r = [link.length for link in robot.links.as_tuple()]
    angles = np.cumsum(q[..., :3], axis=-1)
    steps = np.stack([r[i] * np.stack([np.cos(angles[..., i]), np.sin(angles[..., i])], -1) for i in range(3)], -2)
    pts = np.zeros(q.shape[:-1] + (4, 2))
    pts[..., 1:, :] = np.cumsum(steps, axis=-2)
    return pts


def _jacobian_rows(p: np.ndarray, q: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    rows = rows_of(q, n)
    out = np.empty((rows.shape[0], n, n))
    bad = _batch.rows_driver(_batch.jacobian_checked_serial, _batch.jacobian_checked, len(rows))(p, rows, out)
    return out.reshape(q.shape[:-1] + (n, n)), bad


def jacobian(robot: Robot, q) -> np.ndarray:
    """Jacobian of the tool pose: ∂(x, y, φ)/∂(θS, θE, θW), (..., 3, 3); (..., 4, 4) with z for q (..., 4)."""
    return fast_call(packed(robot), (q,), ("q",), _batch.jacobian_one, _jacobian_rows, square=True)


def jacobian_dot(robot: Robot, q, qd) -> np.ndarray:
    """Time derivative dJ/dt along (q, q̇): (..., n, n), zero z row and column."""
    (q, qd), n = broadcast_vectors([("q", q), ("qd", qd)])
    rows = to_rows(q)
    out = np.zeros((rows.shape[0], 4, 4))
    _batch.rows_driver(_batch.jacobian_dot_rows_serial, _batch.jacobian_dot_rows, rows.shape[0])(
        packed(robot), rows, to_rows(qd), out
    )
    return out[:, :n, :n].reshape(q.shape[:-1] + (n, n))


def workspace_annulus(robot: Robot) -> WorkspaceAnnulus:
    """Annulus the wrist axis can reach: [|R1 − R2|, R1 + R2]."""
    r1, r2 = robot.links.shoulder.length, robot.links.elbow.length
    return WorkspaceAnnulus(abs(r1 - r2), r1 + r2)


def tool_reach(robot: Robot) -> WorkspaceAnnulus:
    """Annulus the tool point can reach when the heading φ is free."""
    w = workspace_annulus(robot)
    r3 = robot.links.wrist.length
    r_min = max(0.0, w.r_min - r3, r3 - w.r_max)
    return WorkspaceAnnulus(r_min, w.r_max + r3)


def singularity_measure(robot: Robot, q) -> np.ndarray:
    """|sin θE| in [0, 1]: zero where the arm is folded (θE = ±π) or stretched (θE = 0), both singular."""
    q = as_vectors(q, "q")
    return np.abs(np.sin(q[..., 1]))


def inverse_kinematics(robot: Robot, pose, *, elbow: Elbow = Elbow.POSITIVE, near=None, z_tol: float = 1e-9):
    """Closed-form inverse of :func:`forward_kinematics`.

    Parameters
    ----------
    pose : (..., 3) tool pose (x, y, φ), or (..., 4) with z.
    elbow : which branch (sign of θE).
    near : optional joint vector(s) (..., 3 or 4); θS and θW are then shifted by whole turns to lie nearest to it
        (continuity along a path). Otherwise θS and θW are wrapped into (−π, π].

    Returns q with the component count of ``pose``.

    Raises
    ------
    UnreachableError
        If a wrist centre falls outside :func:`workspace_annulus` (beyond ``z_tol`` of relative slack).
    """
    if not isinstance(elbow, Elbow):
        raise ValueError(f"elbow = {elbow!r}: must be an Elbow member ({', '.join(e.name for e in Elbow)})")
    pose = as_vectors(pose, "pose")
    r1, r2, r3 = (link.length for link in robot.links.as_tuple())
    x, y, phi = pose[..., 0], pose[..., 1], pose[..., 2]
    wx = x - r3 * np.cos(phi)
    wy = y - r3 * np.sin(phi)
    d2 = wx * wx + wy * wy
    c = (d2 - r1 * r1 - r2 * r2) / (2 * r1 * r2)
    bad = np.abs(c) > 1.0 + z_tol
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(np.atleast_1d(bad))[0]) if bad.ndim else ()
        dist = float(np.sqrt(np.atleast_1d(d2)[idx] if bad.ndim else d2))
        ann = workspace_annulus(robot)
        raise UnreachableError(dist, ann.r_min, ann.r_max, idx)
    c = np.clip(c, -1.0, 1.0)
    te = np.arccos(c)
    if elbow is Elbow.NEGATIVE:
        te = -te
    ts = np.arctan2(wy, wx) - np.arctan2(r2 * np.sin(te), r1 + r2 * np.cos(te))
    tw = phi - ts - te
    if near is None:
        ts = wrap_angle(ts)
        tw = wrap_angle(tw)
    else:
        ref = as_vectors(near, "near")
        ts = ts + 2 * np.pi * np.round((ref[..., 0] - ts) / (2 * np.pi))
        tw = tw + 2 * np.pi * np.round((ref[..., 2] - tw) / (2 * np.pi))
    parts = [ts, te, tw]
    if pose.shape[-1] == 4:
        parts.append(pose[..., 3])
    return np.stack(np.broadcast_arrays(*parts), axis=-1)
