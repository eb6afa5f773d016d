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

from .kernel_types import F1, F2, F3, I1, I2, b1, f8, i8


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


@numba.njit((F2, F2, f8, f8, f8), cache=True)
def in_cones(f, normals, friction, max_normal, min_normal) -> bool:
    """Is every pad force f (k, 3) [N] inside the cone ``friction`` (:func:`friction_ratios`), its
    normal force at most ``max_normal`` and (if ``min_normal`` > 0) at least ``min_normal`` [N]?"""
    ratios = friction_ratios(f, normals)
    for i in range(f.shape[0]):
        fn = -(f[i, 0] * normals[i, 0] + f[i, 1] * normals[i, 1] + f[i, 2] * normals[i, 2])
        if not (ratios[i] <= friction and fn <= max_normal and (min_normal <= 0 or fn >= min_normal)):
            return False
    return True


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



@numba.njit((F1, F2, F2, F2, F2, F1, F1, F2, F2, F1, F1, F1, F2, F1, F1, F1, f8, f8, f8, f8, f8, f8, f8, f8, f8),
            cache=True)
def object_wrenches(tip, R, pads, contacts, normals, v_tip, w, ref_pads, v_ref_pads, K, D, p_VTip, R_V0T_R0, weight,
                    paper, told, z_paper, normal_damping, lift_stiffness, task_force_limit, rotation_error_limit,
                    rotation_stiffness, rotation_damping, com_s, squeeze_N):
    """The pad forces ``ObjectImpedanceController.command`` hands ``systems.distribute`` (the
    arithmetic that method had in numpy, in floats): the impedance's wrench on the pen about the
    pads' centre o (``[K e_xy + D edot_xy; normal_damping edot_z]`` and the orientation hold's
    moment across the pen's axis), the balance of its weight and the paper's reaction, the equal
    squeeze, each split over the contacts by the grasp map's pseudo-inverse
    ``G^+ = G^T (G G^T)^-1`` (G (6, 3 k) of full row rank: contacts not on a line).

    Args:
        tip (3,) [m], R (3, 3): the pen estimate (p_WTip, R_WPn; the axis R[:, 2]).
        pads (3, 3) [m]: the pads' centres at the measured q; contacts, normals (3, 3), v_tip (3,)
            [m/s], w (3,) [rad/s]: :func:`rolling_twist` of the estimate there.
        ref_pads, v_ref_pads (3, 3): the pads' centres [m] and velocities [m/s] at q_ref, v_ref.
        K, D (4,): the letter's 2 x 2 gains, row-major [N/m, N s/m].
        p_VTip (3,) [m], R_V0T_R0 (3, 3): the grasp's tip in the virtual frame, R_V0^T R_0.
        weight, paper (3,) [N]: the pen's weight, the paper's reaction at the tip.
        told (6,) [N; N m about o]: a further wrench on the pen the controller is told of (a
            study's ``known_wrench``; zeros: none), balanced with the weight.
        z_paper: the tip's height on the paper [m]; the rest: the robot section's gains
            (``normal_damping`` ... ``squeeze_N``; ``com_s``: the pen's centre of mass up its axis [m]).

    Returns (7, 9) rows [N]: the balance's forces (base), the task force's, the task moment's,
    the internal part of the squeeze (``f_sq - G^+ G f_sq``), then the (9, 3) internal-force basis
    (:func:`internal_force_basis`) transposed; each row a (3, 3) of pad forces, row-major.
    """
    origin, R_Vr = virtual_frame(ref_pads)
    tip_ref = np.empty(3)
    R_ref = np.empty((3, 3))
    for i in range(3):
        tip_ref[i] = origin[i] + (R_Vr[i, 0] * p_VTip[0] + R_Vr[i, 1] * p_VTip[1] + R_Vr[i, 2] * p_VTip[2])
        for j in range(3):
            R_ref[i, j] = R_Vr[i, 0] * R_V0T_R0[0, j] + R_Vr[i, 1] * R_V0T_R0[1, j] + R_Vr[i, 2] * R_V0T_R0[2, j]
    e = np.empty(3)
    edot = np.empty(3)
    for i in range(3):
        e[i] = tip_ref[i] - tip[i]
        edot[i] = (v_ref_pads[0, i] + v_ref_pads[1, i] + v_ref_pads[2, i]) / 3.0 - v_tip[i]
    force = np.empty(3)
    force[0] = (K[0] * e[0] + K[1] * e[1]) + (D[0] * edot[0] + D[1] * edot[1])
    force[1] = (K[2] * e[0] + K[3] * e[1]) + (D[2] * edot[0] + D[3] * edot[1])
    force[2] = normal_damping * edot[2]
    if lift_stiffness > 0 and tip[2] > z_paper:
        # a tip estimated above the paper is pushed back down: without it nothing but the
        # feedforward holds the tip on the paper, and a tip that lifts (moving back along the
        # pen's axis) asks a force forward that unloads the index pad, which lifts it more
        force[2] -= lift_stiffness * (tip[2] - z_paper)
    if task_force_limit > 0:  # the impedance saturates: an estimate's error of a few mm asks no more
        size = math.sqrt(force[0] * force[0] + force[1] * force[1] + force[2] * force[2])
        if size > task_force_limit:
            force *= task_force_limit / size
    E = np.empty((3, 3))  # R_ref R^T
    for i in range(3):
        for j in range(3):
            E[i, j] = R_ref[i, 0] * R[j, 0] + R_ref[i, 1] * R[j, 1] + R_ref[i, 2] * R[j, 2]
    tilt = rotation_vector(E)
    if rotation_error_limit > 0:  # a spring that saturates: the hold asks at most what the cones can give
        size = math.sqrt(tilt[0] * tilt[0] + tilt[1] * tilt[1] + tilt[2] * tilt[2])
        if size > rotation_error_limit:
            tilt = tilt * (rotation_error_limit / size)
    z = np.array([R[0, 2], R[1, 2], R[2, 2]])
    F = np.zeros((6, 4))
    F[0, 0], F[1, 0], F[2, 0] = force[0], force[1], force[2]
    m = rotation_stiffness * tilt - rotation_damping * w
    mz = m[0] * z[0] + m[1] * z[1] + m[2] * z[2]  # (no moment about the pen's axis: the caller's comment says why)
    for i in range(3):
        F[3 + i, 1] = m[i] - mz * z[i]
    o = np.empty(3)
    for i in range(3):
        o[i] = (pads[0, i] + pads[1, i] + pads[2, i]) / 3.0
    a = np.empty(3)  # the weight's lever from o, then the paper's
    c = np.empty(3)
    for i in range(3):
        a[i] = tip[i] + com_s * z[i] - o[i]
        c[i] = tip[i] - o[i]
        F[i, 2] = -(weight[i] + paper[i])
    F[3, 2] = -((a[1] * weight[2] - a[2] * weight[1]) + (c[1] * paper[2] - c[2] * paper[1]))
    F[4, 2] = -((a[2] * weight[0] - a[0] * weight[2]) + (c[2] * paper[0] - c[0] * paper[2]))
    F[5, 2] = -((a[0] * weight[1] - a[1] * weight[0]) + (c[0] * paper[1] - c[1] * paper[0]))
    for r in range(6):
        F[r, 2] -= told[r]
    G = grasp_map(contacts, o)
    k = contacts.shape[0]
    f_sq = np.empty(3 * k)
    for i in range(k):
        for j in range(3):
            f_sq[3 * i + j] = -squeeze_N * normals[i, j]
    for r in range(6):
        s = 0.0
        for j in range(3 * k):
            s += G[r, j] * f_sq[j]
        F[r, 3] = s
    split = pinv_split(G, F)
    B = internal_force_basis(contacts)
    out = np.empty((7, 3 * k))
    for j in range(3 * k):
        out[0, j] = split[j, 2]
        out[1, j] = split[j, 0]
        out[2, j] = split[j, 1]
        out[3, j] = f_sq[j] - split[j, 3]
        out[4, j], out[5, j], out[6, j] = B[j, 0], B[j, 1], B[j, 2]
    return out


@numba.njit((f8, f8, f8), cache=True)
def exp_so3(x, y, z):
    """exp([w]x) (3, 3) of w = (x, y, z) [rad], Rodrigues: ``I + sin(a)/a [w]x + (1 - cos(a))/a^2
    (w w^T - a^2 I)``, a = |w| (``I + [w]x`` below 1e-12 rad)."""
    aa = x * x + y * y + z * z
    angle = math.sqrt(aa)
    out = np.empty((3, 3))
    if angle < 1e-12:
        out[0, 0], out[0, 1], out[0, 2] = 1.0, -z, y
        out[1, 0], out[1, 1], out[1, 2] = z, 1.0, -x
        out[2, 0], out[2, 1], out[2, 2] = -y, x, 1.0
        return out
    s = math.sin(angle) / angle
    c = (1.0 - math.cos(angle)) / aa
    out[0, 0], out[0, 1], out[0, 2] = 1.0 + c * (x * x - aa), c * x * y - s * z, c * x * z + s * y
    out[1, 0], out[1, 1], out[1, 2] = c * x * y + s * z, 1.0 + c * (y * y - aa), c * y * z - s * x
    out[2, 0], out[2, 1], out[2, 2] = c * x * z - s * y, c * y * z + s * x, 1.0 + c * (z * z - aa)
    return out


@numba.njit((F2,), cache=True)
def orthonormal(M):
    """``systems._orthonormal``: (3, 3) the rotation nearest a near-rotation M (3, 3) by Gram-Schmidt
    from its third column (the pen's axis): z = M[:, 2] / |M[:, 2]|, x = M[:, 0] less its z part,
    normalised, y = z x x."""
    a0, a2 = M[0, 0], M[0, 2]  # (the rows' first and third entries)
    b0, b2 = M[1, 0], M[1, 2]
    c0, c2 = M[2, 0], M[2, 2]
    zn = math.sqrt(a2 * a2 + b2 * b2 + c2 * c2)
    z0, z1, z2 = a2 / zn, b2 / zn, c2 / zn
    k = a0 * z0 + b0 * z1 + c0 * z2
    x0, x1, x2 = a0 - k * z0, b0 - k * z1, c0 - k * z2
    xn = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / xn, x1 / xn, x2 / xn
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = x0, z1 * x2 - z2 * x1, z0
    out[1, 0], out[1, 1], out[1, 2] = x1, z2 * x0 - z0 * x2, z1
    out[2, 0], out[2, 1], out[2, 2] = x2, z0 * x1 - z1 * x0, z2
    return out


@numba.njit((F1, F1, F1, f8), cache=True)
def estimate_step(x, v_tip, w, period):
    """``ObjectImpedanceController.estimate_step``'s arithmetic: the pen estimate x (12,) [p_WTip (3)
    [m]; R_WPn (9) row-major] moved by the twist (v_tip (3,) [m/s], w (3,) [rad/s]) over ``period``
    [s]: ``[tip + v_tip h; orthonormal(exp([w h]x) R)]``."""
    h = period
    E = exp_so3(w[0] * h, w[1] * h, w[2] * h)
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = E[i, 0] * x[3 + j] + E[i, 1] * x[6 + j] + E[i, 2] * x[9 + j]
    R = orthonormal(M)
    out = np.empty(12)
    for i in range(3):
        out[i] = x[i] + v_tip[i] * h
    for i in range(3):
        for j in range(3):
            out[3 + 3 * i + j] = R[i, j]
    return out


@numba.njit((F3, F2, I2, F1, F1, F1, F1, F1, f8, f8, f8, f8, I1, f8, f8), cache=True)
def command_torques(J, f, columns, tau_g, q, v, q_ref, v_ref, kp, kd, friction_ff, friction_speed, ring, k_ring,
                    d_ring):
    """``ObjectImpedanceController.command``'s torques (n,) [N m]: ``-tau_g`` (gravity's generalized
    force, (n,)) plus :func:`pad_torques` of the pad forces f (k, 3) [N] through the spatial
    Jacobians J (k, 6, n) with the posture ``kp (q_ref - q) + kd (v_ref - v)`` in the fingers'
    null spaces, plus ``friction_ff tanh(v_ref / friction_speed)`` if ``friction_ff`` > 0, plus the
    PD ``k_ring (q_ref - q) - d_ring v`` on the joints ``ring``."""
    n = q.shape[0]
    posture = np.empty(n)
    for j in range(n):
        posture[j] = kp * (q_ref[j] - q[j]) + kd * (v_ref[j] - v[j])
    tau = pad_torques(J, f, columns, posture)
    for j in range(n):
        tau[j] = -tau_g[j] + tau[j]
    if friction_ff > 0:
        for j in range(n):
            tau[j] += friction_ff * math.tanh(v_ref[j] / friction_speed)
    for r in ring:
        tau[r] += k_ring * (q_ref[r] - q[r]) - d_ring * v[r]
    return tau


@numba.njit((F1, F1, F1, F1, F1, b1, f8, f8, f8), cache=True)
def blend_update(x, v_tip, w, history, frame, has_frame, t_next, period, blend):
    """``ObjectImpedanceController.UpdateEstimate``'s arithmetic with ``pen_fusion: blend``: the pen
    estimate x (12,) one step on (:func:`estimate_step` with the twist v_tip [m/s], w [rad/s]),
    pushed onto the front of its ``history`` (1 + 6 L: the last fused frame's capture time, then L
    entries [tip (3) [m], axis (3)], newest first), then with the tracker's ``frame`` (7,: capture
    time [s], tip [m], axis) fused if ``has_frame`` and it is new (``ObjectImpedanceController.fused``:
    the share ``blend`` of the way from the history's estimate at the capture time to the frame,
    applied to the estimate and to the whole history; a frame older than the history dropped).
    ``t_next``: the time the newest entry is for [s]. Returns [x (12); history (1 + 6 L)]."""
    L = (history.shape[0] - 1) // 6
    out = np.empty(12 + history.shape[0])
    xs = estimate_step(x, v_tip, w, period)
    out[:12] = xs
    h = out[12:]
    h[0] = history[0]
    for i in range(6 * (L - 1) - 1, -1, -1):  # entries one back (newest first)
        h[7 + i] = history[1 + i]
    h[1], h[2], h[3] = xs[0], xs[1], xs[2]
    h[4], h[5], h[6] = xs[5], xs[8], xs[11]  # the axis: R[:, 2]
    if not has_frame:
        return out
    s = frame[0]
    if s <= h[0]:
        return out
    h[0] = s
    j = int(round((t_next - s) / period))
    if j >= L:
        return out
    p = 1 + 6 * j
    a = blend
    d0, d1, d2 = a * (frame[1] - h[p]), a * (frame[2] - h[p + 1]), a * (frame[3] - h[p + 2])
    m = math.sqrt(frame[4] * frame[4] + frame[5] * frame[5] + frame[6] * frame[6])
    z0, z1, z2 = frame[4] / m, frame[5] / m, frame[6] / m
    u0, u1, u2 = h[p + 3], h[p + 4], h[p + 5]
    Rc = exp_so3(a * (u1 * z2 - u2 * z1), a * (u2 * z0 - u0 * z2), a * (u0 * z1 - u1 * z0))
    R = xs[3:].reshape(3, 3)
    out[0], out[1], out[2] = xs[0] + d0, xs[1] + d1, xs[2] + d2
    for i in range(3):
        for c in range(3):
            out[3 + 3 * i + c] = Rc[i, 0] * R[0, c] + Rc[i, 1] * R[1, c] + Rc[i, 2] * R[2, c]
    for e in range(L):
        q = 1 + 6 * e
        h[q] += d0
        h[q + 1] += d1
        h[q + 2] += d2
        v0, v1, v2 = h[q + 3], h[q + 4], h[q + 5]  # entries[:, 3:] @ R_c^T
        h[q + 3] = v0 * Rc[0, 0] + v1 * Rc[0, 1] + v2 * Rc[0, 2]
        h[q + 4] = v0 * Rc[1, 0] + v1 * Rc[1, 1] + v2 * Rc[1, 2]
        h[q + 5] = v0 * Rc[2, 0] + v1 * Rc[2, 1] + v2 * Rc[2, 2]
    return out
