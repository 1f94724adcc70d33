"""Recursive Newton–Euler inverse dynamics, written independently of the closed form.

A generic outward/inward recursion (Craig, *Introduction to Robotics*, 3rd ed., §6.5) over the physical chain
base → Z carriage (prismatic) → shoulder → elbow → wrist, in 3-D with rotation matrices.  The payload is a body of
its own on the wrist frame; gravity enters as an upward acceleration of the base.  Nothing here uses
:mod:`scaralab.model.kernels`: it exists to check them.
"""

from __future__ import annotations

import numpy as np

from ._arrays import broadcast_vectors
from .records import Robot

__all__ = ["rnea"]

_Z = np.array([0.0, 0.0, 1.0])


def _rot_z(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    r = np.zeros(theta.shape + (3, 3))
    r[..., 0, 0] = c
    r[..., 0, 1] = -s
    r[..., 1, 0] = s
    r[..., 1, 1] = c
    r[..., 2, 2] = 1.0
    return r


def _mv(r, v):
    return np.einsum("...ij,...j->...i", r, v)


def _mtv(r, v):
    return np.einsum("...ji,...j->...i", r, v)


def _bodies(robot: Robot):
    """Per frame (carriage, link 1, link 2, link 3): list of (mass, centroid in frame, centroidal inertia tensor)."""
    links = robot.links.as_tuple()
    arm = sum(link.mass for link in links)
    carriage = robot.z_axis.moving_mass - arm
    rotors = robot.rotor_inertias()
    frames = [[(carriage + rotors[3], np.zeros(3), np.zeros((3, 3)))]]
    for link, rotor in zip(links, rotors[:3]):
        # Only Izz matters for torques about vertical axes; Ixx, Iyy are set to plausible values so the 3-D
        # recursion is exercised fully (they load the bearings, not the motors).
        tensor = np.diag([0.5 * link.inertia, 0.5 * link.inertia, link.inertia])
        body = [(link.mass, np.array([link.com, 0.0, 0.0]), tensor)]
        if rotor > 0:  # the direct-drive rotor turns with this link, centred on its proximal joint axis
            body.append((0.0, np.zeros(3), np.diag([0.5 * rotor, 0.5 * rotor, rotor])))
        frames.append(body)
    p = robot.payload
    if p.mass > 0 or p.inertia > 0:
        frames[3].append(
            (p.mass, np.array([p.offset, 0.0, 0.0]), np.diag([0.5 * p.inertia, 0.5 * p.inertia, p.inertia]))
        )
    return frames


def rnea(robot: Robot, q, qd, qdd) -> np.ndarray:
    """Joint torques/forces τ (..., n) for q, q̇, q̈ (..., n), n = 3 (planar) or 4 (with z)."""
    (q, qd, qdd), n = broadcast_vectors([("q", q), ("qd", qd), ("qdd", qdd)])
    batch = q.shape[:-1]

    def comp(a, i):
        return a[..., i] if i < n else np.zeros(batch)

    # chain order: z (prismatic), shoulder, elbow, wrist
    kinds = ("P", "R", "R", "R")
    idx = (3, 0, 1, 2)
    links = robot.links.as_tuple()
    offsets = [np.zeros(3), np.zeros(3), np.array([links[0].length, 0, 0]), np.array([links[1].length, 0, 0])]
    frames = _bodies(robot)

    w = np.zeros(batch + (3,))
    wd = np.zeros(batch + (3,))
    vd = np.broadcast_to(np.array([0.0, 0.0, robot.gravity]), batch + (3,)).copy()
    rots, ws, wds, vds = [], [], [], []
    for kind, j, off in zip(kinds, idx, offsets):
        qj, qdj, qddj = comp(q, j), comp(qd, j), comp(qdd, j)
        if kind == "R":
            rot = _rot_z(qj)
            p = np.broadcast_to(off, batch + (3,))
        else:
            rot = _rot_z(np.zeros(batch))
            p = off + qj[..., None] * _Z
        w_in = _mtv(rot, w)
        wd_in = _mtv(rot, wd)
        vd_parent = np.cross(wd, p) + np.cross(w, np.cross(w, p)) + vd
        vd_new = _mtv(rot, vd_parent)
        if kind == "R":
            w_new = w_in + qdj[..., None] * _Z
            wd_new = wd_in + np.cross(w_in, qdj[..., None] * _Z) + qddj[..., None] * _Z
        else:
            w_new = w_in
            wd_new = wd_in
            vd_new = vd_new + 2.0 * np.cross(w_new, qdj[..., None] * _Z) + qddj[..., None] * _Z
        rots.append(rot)
        ws.append(w_new)
        wds.append(wd_new)
        vds.append(vd_new)
        w, wd, vd = w_new, wd_new, vd_new

    tau = np.zeros(batch + (4,))
    f_next = np.zeros(batch + (3,))
    n_next = np.zeros(batch + (3,))
    for k in range(3, -1, -1):
        f = np.zeros(batch + (3,))
        nm = np.zeros(batch + (3,))
        for mass, pc, inertia in frames[k]:
            vdc = np.cross(wds[k], pc) + np.cross(ws[k], np.cross(ws[k], pc)) + vds[k]
            force = mass * vdc
            moment = _mv(inertia, wds[k]) + np.cross(ws[k], _mv(inertia, ws[k]))
            f = f + force
            nm = nm + moment + np.cross(pc, force)
        if k < 3:
            rot_next = rots[k + 1]
            f_child = _mv(rot_next, f_next)
            p_next = offsets[k + 1] if kinds[k + 1] == "R" else offsets[k + 1] + comp(q, idx[k + 1])[..., None] * _Z
            f = f + f_child
            nm = nm + _mv(rot_next, n_next) + np.cross(np.broadcast_to(p_next, batch + (3,)), f_child)
        tau[..., idx[k]] = (f if kinds[k] == "P" else nm)[..., 2]
        f_next, n_next = f, nm
    return tau[..., :n]
