"""Compiled (numba) kernels of the Allegro controller's tick: the same arithmetic as the numpy and
float code of :mod:`cewrite_drake.robots.allegro.grasp` and ``.systems`` (tested against them and
against their definitions), as one call each instead of tens of small numpy calls.

Three point contacts with friction; forces ``f`` (3, 3) are the pads' ON the pen [N], ``normals``
(3, 3) the barrel's outward unit normals (inward force = positive normal force). No pydrake here.

The kernels called from Python are compiled for one signature each, given (arrays of any
layout), when this module is imported (or loaded from numba's on-disk cache, ``cache=True``:
~20 s once on a machine, ~0.5 s after): a view of another array does not make the first tick
compile a variant of its own.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .kernel_types import F1, F2, F3, I2, b1, f8, i8


@numba.njit((F2, F2), cache=True)
def friction_ratios(f, normals):
    """(k,) |tangential| / normal of each force (k, 3) (``grasp.friction_ratio`` of one set); inf where it pulls."""
    k = f.shape[0]
    out = np.empty(k)
    for i in range(k):
        x, y, z = f[i, 0], f[i, 1], f[i, 2]
        a, b, c = normals[i, 0], normals[i, 1], normals[i, 2]
        fn = -(x * a + y * b + z * c)
        tx, ty, tz = x + fn * a, y + fn * b, z + fn * c
        out[i] = math.sqrt(tx * tx + ty * ty + tz * tz) / fn if fn > 0 else math.inf
    return out


@numba.njit((F2, F2), cache=True)
def worst_ratio(f, normals) -> float:
    """max over the pads of :func:`friction_ratios`."""
    return np.max(friction_ratios(f, normals))


@numba.njit((F2, F2, F2, f8, f8, i8), cache=True)
def squeeze_scale(external, internal, normals, friction, largest, steps):
    """``systems.squeeze_scale`` (the smallest s in [1, largest] with every pad of
    ``external + s internal`` inside the cone ``friction``, by bisection; see there)."""
    e0 = worst_ratio(external + 1.0 * internal, normals)
    e1 = worst_ratio(external + largest * internal, normals)
    if e0 <= friction:
        return 1.0
    if e1 > friction:
        return largest if e1 <= e0 else 1.0
    lo, hi = 1.0, largest
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if worst_ratio(external + mid * internal, normals) <= friction:
            hi = mid
        else:
            lo = mid
    return hi


@numba.njit(cache=True)
def _task_inside(base, task, internal, normals, friction, largest, a):
    f = base + a * task
    return (worst_ratio(f + internal, normals) <= friction) or (worst_ratio(f + largest * internal, normals) <= friction)


@numba.njit((F2, F2, F2, F2, f8, f8, i8), cache=True)
def task_scale(base, task, internal, normals, friction, largest, steps):
    """``systems.task_scale`` (the largest a in [0, 1] with ``base + a task + s internal`` inside
    the cone ``friction`` at s = 1 or s = ``largest``, by bisection; see there)."""
    if _task_inside(base, task, internal, normals, friction, largest, 1.0):
        return 1.0
    if not _task_inside(base, task, internal, normals, friction, largest, 0.0):
        return 0.0
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if _task_inside(base, task, internal, normals, friction, largest, mid):
            lo = mid
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def _solve_spd(M, R):
    """M^-1 R for a symmetric positive definite M (n, n) and R (n, m), by Cholesky (small n)."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    X = R.copy()
    m = R.shape[1]
    for c in range(m):
        for i in range(n):
            s = X[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]
    return X


@numba.njit((F2, F2), cache=True)
def pinv_split(G, F):
    """``G^T (G G^T)^-1 F`` (3 k, m): the least-norm forces of the wrenches F (6, m) through the
    grasp map G (6, 3 k) of full row rank (its pseudo-inverse, columnwise)."""
    n6, nf = G.shape
    GG = np.zeros((n6, n6))
    for i in range(n6):
        for j in range(n6):
            s = 0.0
            for c in range(nf):
                s += G[i, c] * G[j, c]
            GG[i, j] = s
    Y = _solve_spd(GG, F)
    out = np.zeros((nf, F.shape[1]))
    for c in range(nf):
        for m in range(F.shape[1]):
            s = 0.0
            for i in range(n6):
                s += G[i, c] * Y[i, m]
            out[c, m] = s
    return out


@numba.njit((F3, I2, F1), cache=True)
def posture_in_null(Jt, columns, posture):
    """Per finger, the posture torque ``p`` (its 4 joints, ``columns`` (k, 4)) minus its part that moves the
    pad: ``p - J^T (J J^T)^-1 J p`` with J (3, 4) the pad's translational Jacobian ``Jt`` (k, 3, n) on
    those columns (full row rank in the grasp). Returns (k, 4), to be added at ``columns``."""
    k, c = columns.shape
    out = np.empty((k, c))
    Jc = np.empty((3, c))
    for i in range(k):
        for d in range(3):
            for j in range(c):
                Jc[d, j] = Jt[i, d, columns[i, j]]
        JJ = np.zeros((3, 3))
        r = np.zeros((3, 1))
        for a in range(3):
            for b in range(3):
                s = 0.0
                for j in range(c):
                    s += Jc[a, j] * Jc[b, j]
                JJ[a, b] = s
            s = 0.0
            for j in range(c):
                s += Jc[a, j] * posture[columns[i, j]]
            r[a, 0] = s
        y = _solve_spd(JJ, r)
        for j in range(c):
            out[i, j] = posture[columns[i, j]] - (Jc[0, j] * y[0, 0] + Jc[1, j] * y[1, 0] + Jc[2, j] * y[2, 0])
    return out


@numba.njit((F2,), cache=True)
def tangent_bases(normals):
    """``grasp.tangent_bases``: (k, 2, 3) two unit vectors orthogonal to each unit normal and to each
    other (Duff et al. 2017, branch-free)."""
    k = normals.shape[0]
    out = np.empty((k, 2, 3))
    for i in range(k):
        x, y, z = normals[i, 0], normals[i, 1], normals[i, 2]
        sign = math.copysign(1.0, z)
        a = -1.0 / (sign + z)
        b = x * y * a
        out[i, 0, 0], out[i, 0, 1], out[i, 0, 2] = 1.0 + sign * x * x * a, sign * b, -sign * x
        out[i, 1, 0], out[i, 1, 1], out[i, 1, 2] = b, sign + y * y * a, -y
    return out


@numba.njit(cache=True)
def _csc(M):
    """(data, indices, indptr) of the dense M (m, n) in compressed columns, exact zeros dropped."""
    m, n = M.shape
    nnz = 0
    for j in range(n):
        for i in range(m):
            if M[i, j] != 0.0:
                nnz += 1
    data = np.empty(nnz)
    indices = np.empty(nnz, dtype=np.int64)
    indptr = np.zeros(n + 1, dtype=np.int64)
    t = 0
    for j in range(n):
        for i in range(m):
            if M[i, j] != 0.0:
                data[t] = M[i, j]
                indices[t] = i
                t += 1
        indptr[j + 1] = t
    return data, indices, indptr


@numba.njit((F2, F2, F2, F1, b1, f8, f8, f8, f8), cache=True)
def cone_program_data(f, normals, B, task, has_task, friction, max_normal, min_normal, share_weight):
    """The data of ``grasp.ConeProgram``'s program as Drake's ClarabelSolver hands it to Clarabel
    (see ``robots.allegro.realtime.DirectConeProgram`` for the rows' order), for the variables
    (z (d,), a): ``min |B z|^2 - share_weight a`` (+ 1e-9 a^2 / 2) with each pad ``f + B z + a task``
    inside the cone ``friction``, its normal force in [min_normal (if > 0), max_normal], a in [0, 1]
    (a = 0 without a task).

    Returns (Bt (3 k, d + 1) [B, task], P's upper triangle as CSC (data, indices, indptr), q (d + 1),
    A as CSC, b, the number of cap rows).
    """
    k = f.shape[0]
    d = B.shape[1]
    nv = d + 1
    Bt = np.empty((3 * k, nv))
    Bt[:, :d] = B
    for r in range(3 * k):
        Bt[r, d] = task[r] if has_task else 0.0
    T = tangent_bases(normals)
    n_caps = 2 * k if min_normal > 0 else k
    n_share = 2 if has_task else 1
    m = n_share + n_caps + 3 * k
    A = np.zeros((m, nv))
    b = np.zeros(m)
    A[0, d] = 1.0
    b[0] = 1.0 if has_task else 0.0
    if has_task:
        A[1, d] = -1.0
    row = n_share
    for i in range(k):
        # each pad's rows: (n, t1, t2) . (f + Bt x)
        NT = np.empty((3, 3))
        NT[0] = normals[i]
        NT[1] = T[i, 0]
        NT[2] = T[i, 1]
        An = np.zeros((3, nv))
        bn = np.zeros(3)
        for r in range(3):
            for c in range(nv):
                s = 0.0
                for e in range(3):
                    s += NT[r, e] * Bt[3 * i + e, c]
                An[r, c] = s
            bn[r] = NT[r, 0] * f[i, 0] + NT[r, 1] * f[i, 1] + NT[r, 2] * f[i, 2]
        # caps: min_normal <= -(n . (f + Bt x)) <= max_normal; the lower row first (Drake's order)
        if min_normal > 0:
            A[row] = An[0]
            b[row] = -(min_normal + bn[0])
            row += 1
        A[row] = -An[0]
        b[row] = max_normal + bn[0]
        row += 1
        # the cone: -friction n . (f + Bt x) >= |T (f + Bt x)|, as -A x + s = b, s in the Lorentz cone
        s0 = n_share + n_caps + 3 * i
        for c in range(nv):
            A[s0, c] = -(An[0, c] * -friction)
            A[s0 + 1, c] = -An[1, c]
            A[s0 + 2, c] = -An[2, c]
        b[s0] = bn[0] * -friction
        b[s0 + 1] = bn[1]
        b[s0 + 2] = bn[2]
    P = np.zeros((nv, nv))
    for i in range(d):
        for j in range(i, d):
            s = 0.0
            for r in range(3 * k):
                s += B[r, i] * B[r, j]
            P[i, j] = 2.0 * s
    P[d, d] = 1e-9
    q = np.zeros(nv)
    if has_task:
        q[d] = -share_weight
    Pd, Pi, Pp = _csc(P)
    Ad, Ai, Ap = _csc(A)
    return Bt, Pd, Pi, Pp, q, Ad, Ai, Ap, b, n_caps


@numba.njit((F2, F2, F2, F1, F1, f8), cache=True)
def rolling_twist(pads, w_pads, v_pads, p_WTip, axis, pad_radius):
    """``systems.rolling_pen_twist`` with ``normal_weight`` 1 (the same float steps: the least
    squares in closed form about the contacts' centroid, Cramer's rule; see there).
    Returns (v_Tip (3,), w (3,), contacts (3, 3), normals (3, 3))."""
    tx, ty, tz = p_WTip[0], p_WTip[1], p_WTip[2]
    ax, ay, az = axis[0], axis[1], axis[2]
    contacts = np.empty((3, 3))
    normals = np.empty((3, 3))
    vcs = np.empty((3, 3))
    for i in range(3):
        px, py, pz = pads[i, 0], pads[i, 1], pads[i, 2]
        wx, wy, wz = w_pads[i, 0], w_pads[i, 1], w_pads[i, 2]
        vx, vy, vz = v_pads[i, 0], v_pads[i, 1], v_pads[i, 2]
        rx, ry, rz = px - tx, py - ty, pz - tz
        k = rx * ax + ry * ay + rz * az
        nx, ny, nz = rx - k * ax, ry - k * ay, rz - k * az
        m = math.sqrt(nx * nx + ny * ny + nz * nz)
        nx, ny, nz = nx / m, ny / m, nz / m
        normals[i, 0], normals[i, 1], normals[i, 2] = nx, ny, nz
        contacts[i, 0], contacts[i, 1], contacts[i, 2] = px - pad_radius * nx, py - pad_radius * ny, pz - pad_radius * nz
        ex, ey, ez = -pad_radius * nx, -pad_radius * ny, -pad_radius * nz
        vcs[i, 0], vcs[i, 1], vcs[i, 2] = vx + wy * ez - wz * ey, vy + wz * ex - wx * ez, vz + wx * ey - wy * ex
    cx = (contacts[0, 0] + contacts[1, 0] + contacts[2, 0]) / 3.0
    cy = (contacts[0, 1] + contacts[1, 1] + contacts[2, 1]) / 3.0
    cz = (contacts[0, 2] + contacts[1, 2] + contacts[2, 2]) / 3.0
    mx = (vcs[0, 0] + vcs[1, 0] + vcs[2, 0]) / 3.0
    my = (vcs[0, 1] + vcs[1, 1] + vcs[2, 1]) / 3.0
    mz = (vcs[0, 2] + vcs[1, 2] + vcs[2, 2]) / 3.0
    sxx = syy = szz = sxy = sxz = syz = bx = by = bz = 0.0
    for i in range(3):
        dx, dy, dz = contacts[i, 0] - cx, contacts[i, 1] - cy, contacts[i, 2] - cz
        ux, uy, uz = vcs[i, 0], vcs[i, 1], vcs[i, 2]
        sxx, syy, szz = sxx + dx * dx, syy + dy * dy, szz + dz * dz
        sxy, sxz, syz = sxy + dx * dy, sxz + dx * dz, syz + dy * dz
        bx, by, bz = bx + dy * uz - dz * uy, by + dz * ux - dx * uz, bz + dx * uy - dy * ux
    a11, a22, a33 = syy + szz, sxx + szz, sxx + syy
    a12, a13, a23 = -sxy, -sxz, -syz
    c11, c12, c13 = a22 * a33 - a23 * a23, a13 * a23 - a12 * a33, a12 * a23 - a13 * a22
    c22, c23, c33 = a11 * a33 - a13 * a13, a12 * a13 - a11 * a23, a11 * a22 - a12 * a12
    det = a11 * c11 + a12 * c12 + a13 * c13
    wx, wy, wz = ((c11 * bx + c12 * by + c13 * bz) / det, (c12 * bx + c22 * by + c23 * bz) / det,
                  (c13 * bx + c23 * by + c33 * bz) / det)
    ox, oy, oz = cx - tx, cy - ty, cz - tz
    v_tip = np.array([mx - (wy * oz - wz * oy), my - (wz * ox - wx * oz), mz - (wx * oy - wy * ox)])
    return v_tip, np.array([wx, wy, wz]), contacts, normals


@numba.njit((F2,), cache=True)
def rotation_vector(R):
    """``systems._rotation_vector``: the axis-angle vector (3,) of a rotation (3, 3) near the identity
    (the log map, angle < pi)."""
    c = min(max(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
    angle = math.acos(c)
    w = np.array([0.5 * (R[2, 1] - R[1, 2]), 0.5 * (R[0, 2] - R[2, 0]), 0.5 * (R[1, 0] - R[0, 1])])
    s = math.sin(angle)
    return w * (angle / s) if s > 1e-9 else w


@numba.njit((F2,), cache=True)
def virtual_frame(tips):
    """``kinematics.virtual_frame`` of one grasp, tips (3, 3) (thumb, index, middle) [m]: (p_WV (3,), R_WV (3, 3))."""
    t, i, m = tips[0], tips[1], tips[2]
    ax, ay, az = i[0] - t[0], i[1] - t[1], i[2] - t[2]
    bx, by, bz = m[0] - t[0], m[1] - t[1], m[2] - t[2]
    a = math.sqrt(ax * ax + ay * ay + az * az)
    xx, xy, xz = ax / a, ay / a, az / a
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    n = math.sqrt(nx * nx + ny * ny + nz * nz)
    zx, zy, zz = nx / n, ny / n, nz / n
    yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    origin = np.array([(t[0] + i[0] + m[0]) / 3.0, (t[1] + i[1] + m[1]) / 3.0, (t[2] + i[2] + m[2]) / 3.0])
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = xx, yx, zx
    R[1, 0], R[1, 1], R[1, 2] = xy, yy, zy
    R[2, 0], R[2, 1], R[2, 2] = xz, yz, zz
    return origin, R


@numba.njit((F2, F1), cache=True)
def grasp_map(contacts, origin):
    """``grasp.grasp_map``: (6, 3 k) of k point contacts (k, 3) about ``origin`` (3,): force rows, then moment rows."""
    k = contacts.shape[0]
    G = np.zeros((6, 3 * k))
    for i in range(k):
        x, y, z = contacts[i, 0] - origin[0], contacts[i, 1] - origin[1], contacts[i, 2] - origin[2]
        G[0, 3 * i], G[1, 3 * i + 1], G[2, 3 * i + 2] = 1.0, 1.0, 1.0
        G[3, 3 * i + 1], G[3, 3 * i + 2] = -z, y
        G[4, 3 * i], G[4, 3 * i + 2] = z, -x
        G[5, 3 * i], G[5, 3 * i + 1] = -y, x
    return G


@numba.njit((F2,), cache=True)
def internal_force_basis(contacts):
    """``grasp.internal_force_basis``: (9, 3) the pairs of opposite unit forces along the contact
    triangle's edges (thumb-index, thumb-middle, index-middle)."""
    B = np.zeros((9, 3))
    pairs = ((0, 1), (0, 2), (1, 2))
    for k in range(3):
        i, j = pairs[k]
        ux, uy, uz = contacts[j, 0] - contacts[i, 0], contacts[j, 1] - contacts[i, 1], contacts[j, 2] - contacts[i, 2]
        m = math.sqrt(ux * ux + uy * uy + uz * uz)
        B[3 * i, k], B[3 * i + 1, k], B[3 * i + 2, k] = ux / m, uy / m, uz / m
        B[3 * j, k], B[3 * j + 1, k], B[3 * j + 2, k] = -ux / m, -uy / m, -uz / m
    return B


@numba.njit((F3, F2, I2, F1), cache=True)
def pad_torques(J, f, columns, posture):
    """(n,) ``sum_i J_i^T f_i`` over the pads (J (k, 6, n) spatial Jacobians, their translational rows;
    f (k, 3) [N]) plus, at each finger's ``columns``, :func:`posture_in_null` of ``posture`` (n,)."""
    k, _, n = J.shape
    tau = np.zeros(n)
    for i in range(k):
        for j in range(n):
            tau[j] += J[i, 3, j] * f[i, 0] + J[i, 4, j] * f[i, 1] + J[i, 5, j] * f[i, 2]
    Jt = np.ascontiguousarray(J[:, 3:, :])
    extra = posture_in_null(Jt, columns, posture)
    for i in range(k):
        for j in range(columns.shape[1]):
            tau[columns[i, j]] += extra[i, j]
    return tau

