"""Compiled kinematics of a tree of revolute and weld joints: frame positions, spatial Jacobians,
gravity torques, in one call (numba).

The Allegro controller's tick asked Drake for 6 point positions, 6 Jacobians and the gravity
torques, one pybind call each (~0.15 ms together, a sixth of the tick). :func:`tree_kinematics`
computes the same from tables read off a finalised plant once at start-up
(:func:`cewrite_drake.robots.allegro.realtime.tree_tables`): per body (parents first) its parent,
its joint's configuration index (-1: a weld), the fixed transform from the parent body to the
joint's frame F (X_PF, a weld's whole X_PC), the axis in F, the transform from the joint's moving
frame M to the child body (X_MC), the mass and the centre of mass in the body.

Conventions as Drake's (tested against ``CalcPointsPositions``, ``CalcJacobianSpatialVelocity``
with ``JacobianWrtVariable.kV`` and ``CalcGravityGeneralizedForces``): a revolute joint's
``X_FM = Rot(axis, q)`` about F's origin; the spatial Jacobian's rows are [w; v] of the frame's
origin in W; v = qdot. Nothing here imports pydrake.
"""

from __future__ import annotations

import numba
import numpy as np

from .kernel_types import B2, F1, F2, F3, I1


@numba.njit(cache=True)
def _rot(a, q):
    """Rot(a, q) (3, 3): the rotation by q [rad] about the unit axis a (Rodrigues)."""
    c, s = np.cos(q), np.sin(q)
    t = 1.0 - c
    x, y, z = a[0], a[1], a[2]
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = c + t * x * x, t * x * y - s * z, t * x * z + s * y
    R[1, 0], R[1, 1], R[1, 2] = t * x * y + s * z, c + t * y * y, t * y * z - s * x
    R[2, 0], R[2, 1], R[2, 2] = t * x * z - s * y, t * y * z + s * x, c + t * z * z
    return R


@numba.njit(cache=True, inline="always")
def _mm(A, B, out):
    """out = A B of 3 x 3 arrays, written out (numba's ``@`` calls BLAS: ~1 us a 3 x 3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@numba.njit(cache=True, inline="always")
def _mv_add(A, x, y, out):
    """out = y + A x (3 x 3, 3-vectors)."""
    for i in range(3):
        out[i] = y[i] + A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@numba.njit(cache=True)
def body_poses(q, parent, joint, R_PF, p_PF, axis_F, R_MC, p_MC):
    """(R_WB (nb, 3, 3), p_WB (nb, 3), w_j (nb, 3) each body's joint axis in W, o_j (nb, 3) the
    joint's origin in W) for the configuration q (n,); body 0 is the world, bodies parents first."""
    nb = parent.shape[0]
    R_WB = np.zeros((nb, 3, 3))
    p_WB = np.zeros((nb, 3))
    w = np.zeros((nb, 3))
    o = np.zeros((nb, 3))
    R_WB[0] = np.eye(3)
    R_WF, R_WM, p_WF = np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
    for b in range(1, nb):
        P = parent[b]
        _mm(R_WB[P], R_PF[b], R_WF)
        _mv_add(R_WB[P], p_PF[b], p_WB[P], p_WF)
        if joint[b] >= 0:
            _mv_add(R_WF, axis_F[b], np.zeros(3), w[b])
            o[b] = p_WF
            _mm(R_WF, _rot(axis_F[b], q[joint[b]]), R_WM)
        else:
            R_WM[:] = R_WF
        _mm(R_WM, R_MC[b], R_WB[b])
        _mv_add(R_WM, p_MC[b], p_WF, p_WB[b])
    return R_WB, p_WB, w, o


@numba.njit((F1, F1, I1, I1, F3, F2, F2, F3, F2, B2, I1, F2, F1, F2, F1), cache=True)  # (compiled at import)
def tree_kinematics(q, v, parent, joint, R_PF, p_PF, axis_F, R_MC, p_MC, ancestors, frame_body, p_BT,
                    mass, p_BCm, gravity):
    """Frames' origins, their spatial Jacobians and velocities, and the gravity torques at (q, v).

    Args:
        q, v: (n,) positions [rad], velocities [rad/s].
        parent, joint, R_PF, p_PF, axis_F, R_MC, p_MC: the tree's tables (module doc), (nb, ...).
        ancestors: (nb, nb) bool, ancestors[b, a]: body a's joint is on the path from the world to b (a = b included).
        frame_body: (k,) the body of each frame; p_BT: (k, 3) each frame's origin in its body [m].
        mass: (nb,) [kg]; p_BCm: (nb, 3) centres of mass in the bodies [m]; gravity: (3,) [m/s^2].

    Returns:
        p (k, 3) [m]; J (k, 6, n) spatial Jacobians [w; v] (kV); V (k, 6) = J v [rad/s; m/s];
        tau_g (n,) [N m], Drake's ``CalcGravityGeneralizedForces`` (the generalized force of gravity).
    """
    R_WB, p_WB, w, o = body_poses(q, parent, joint, R_PF, p_PF, axis_F, R_MC, p_MC)
    n = q.shape[0]
    nb = parent.shape[0]
    k = frame_body.shape[0]
    p = np.empty((k, 3))
    J = np.zeros((k, 6, n))
    V = np.zeros((k, 6))
    for i in range(k):
        b = frame_body[i]
        _mv_add(R_WB[b], p_BT[i], p_WB[b], p[i])
        for a in range(1, nb):
            j = joint[a]
            if j >= 0 and ancestors[b, a]:
                r0, r1, r2 = p[i, 0] - o[a, 0], p[i, 1] - o[a, 1], p[i, 2] - o[a, 2]
                w0, w1, w2 = w[a, 0], w[a, 1], w[a, 2]
                J[i, 0, j], J[i, 1, j], J[i, 2, j] = w0, w1, w2
                J[i, 3, j], J[i, 4, j], J[i, 5, j] = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0
        for r in range(6):
            s = 0.0
            for j in range(n):
                s += J[i, r, j] * v[j]
            V[i, r] = s
    tau = np.zeros(n)
    cm = np.empty(3)
    for c in range(1, nb):
        if mass[c] == 0.0:
            continue
        _mv_add(R_WB[c], p_BCm[c], p_WB[c], cm)
        f0, f1, f2 = mass[c] * gravity[0], mass[c] * gravity[1], mass[c] * gravity[2]
        for a in range(1, nb):
            j = joint[a]
            if j >= 0 and ancestors[c, a]:
                r0, r1, r2 = cm[0] - o[a, 0], cm[1] - o[a, 1], cm[2] - o[a, 2]
                w0, w1, w2 = w[a, 0], w[a, 1], w[a, 2]
                tau[j] += (w1 * r2 - w2 * r1) * f0 + (w2 * r0 - w0 * r2) * f1 + (w0 * r1 - w1 * r0) * f2
    return p, J, V, tau
