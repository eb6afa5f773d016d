"""The tripod grasp of a physical pen: its geometry, its grasp map and its static balance.

The pen (``models/allegro/pen.sdf``) is a 4 mm radius, 140 mm, 15 g cylinder with its writing
point at the origin of its frame Pn and its axis along +z of Pn. At the grasp it leans
:data:`PEN_INCLINATION_DEG` from the paper; the index pad touches its upper side
:data:`CONTACT_S` [1] = 28 mm up the axis from the tip, thumb and middle touch it from below-left
and below-right 42 mm up (the index on top nearer the tip: with all three at one height the pen
pivots about the line through two of them and lifts off the paper, as a trial here measured).

Statics (all in the world frame W, forces the fingers apply ON the pen, N):

* grasp map ``G`` (6, 9) of three point contacts with friction about a reference point o:
  ``[sum f_i; sum (c_i - o) x f_i] = G f`` with ``f = [f_thumb; f_index; f_middle]``;
* :func:`static_forces`: the contact forces that balance the pen's weight and the paper's
  reaction at the tip exactly (``G f = -w_ext``) and are nearest (least squares) to an equal
  squeeze along the inward normals: ``f = G^+ (-w_ext) + (I - G^+ G) f_squeeze``, the grasp-map
  pseudo-inverse plus an internal force in the null space of G;
* :func:`forces_in_cones`: the forces nearest to given ones with the same wrench ``G f`` and every
  pad inside a friction cone (a small second-order cone program in the null space of G, solved by
  Drake's Clarabel): the internal force a grasp needs, chosen rather than fixed.

Monogram notation: p_WC position of contact C in W [m]; R_WPn the pen's orientation in W.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram

PEN_RADIUS = 0.004  # m
PEN_LENGTH = 0.14  # m, tip to back end
PEN_MASS = 0.015  # kg
PEN_COM_S = 0.07  # m up the axis from the tip
PAD_RADIUS = 0.012  # m, the fingertip spheres
PEN_INCLINATION_DEG = 50.0  # axis from the paper's plane
#: Contact heights along the pen's axis from the tip [m], (thumb, index, middle).
CONTACT_S = (0.042, 0.028, 0.042)
#: Angle of each contact around the axis from the pen's upper side [rad] (thumb, index, middle),
#: positive towards the pen's left seen from the back end. Found with the joint angles and the mount
#: (:mod:`.model`) by least squares: each pad centre at PEN_RADIUS + PAD_RADIUS - PAD_PRELOAD
#: from the axis at its contact height, joints away from their limits, the palm above the paper.
CONTACT_PHI = (1.7356804650352329, 0.0, -1.8442891139316264)
#: How far each pad is pressed into the barrel at the grasp [m] (hydroelastic: ~1 N at 1e6 Pa).
PAD_PRELOAD = 0.0005
GRAVITY = 9.81


def pen_axis(inclination_deg: float = PEN_INCLINATION_DEG) -> np.ndarray:
    """(3,) the pen's axis (tip to back end) in W at the grasp: leaning back along -x."""
    a = np.deg2rad(inclination_deg)
    return np.array([-np.cos(a), 0.0, np.sin(a)])


def R_WPn(inclination_deg: float = PEN_INCLINATION_DEG) -> np.ndarray:
    """(3, 3) the pen frame's orientation at the grasp: z along :func:`pen_axis`, x on its upper side."""
    z = pen_axis(inclination_deg)
    up = np.array([0.0, 0.0, 1.0]) - z * z[2]
    x = up / np.linalg.norm(up)
    return np.column_stack([x, cross(z, x), z])


@dataclass(frozen=True)
class TripodGeometry:
    """Where the three pads touch the pen at the grasp, in W (pen tip at ``p_WTip``).

    Attributes:
        p_WTip: (3,) the pen's writing point [m].
        R_WPn: (3, 3) the pen's orientation.
        contacts: (3, 3) contact points on the barrel's surface (thumb, index, middle) [m].
        normals: (3, 3) unit outward normals of the barrel there (from the axis to the pad).
        pad_centres: (3, 3) where the pad sphere centres must be [m].
    """

    p_WTip: np.ndarray
    R_WPn: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray
    pad_centres: np.ndarray

    @property
    def axis(self) -> np.ndarray:
        return self.R_WPn[:, 2]

    @property
    def p_WCom(self) -> np.ndarray:
        return self.p_WTip + PEN_COM_S * self.axis


def tripod_geometry(p_WTip=(0.0, 0.0, 0.0), *, inclination_deg: float = PEN_INCLINATION_DEG,
                    radius: float = PEN_RADIUS, preload: float = PAD_PRELOAD, contact_s=CONTACT_S,
                    contact_phi=CONTACT_PHI) -> TripodGeometry:
    """The grasp's contact geometry for a pen of ``radius`` [m] with its tip at ``p_WTip``; the
    contacts ``contact_s`` [m] up the axis and ``contact_phi`` [rad] round it (k each, as
    :data:`CONTACT_S`, :data:`CONTACT_PHI`: the shipped grasp; others for candidate grasps)."""
    if len(contact_s) != len(contact_phi):
        raise ValueError(f"expected as many contact heights as angles, got {len(contact_s)} and {len(contact_phi)}")
    R = R_WPn(inclination_deg)
    tip = np.asarray(p_WTip, dtype=float)
    normals = np.array([np.cos(phi) * R[:, 0] + np.sin(phi) * R[:, 1] for phi in contact_phi])
    on_axis = tip + np.outer(contact_s, R[:, 2])
    return TripodGeometry(p_WTip=tip, R_WPn=R, contacts=on_axis + radius * normals, normals=normals,
                          pad_centres=on_axis + (radius + PAD_RADIUS - preload) * normals)


def skew(v) -> np.ndarray:
    """(3, 3) the cross-product matrix: ``skew(a) @ b = a x b``."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross(a, b) -> np.ndarray:
    """a x b of 3-vectors (3,) or stacks of them (..., 3), broadcast: ``np.cross`` without its
    axis handling, which cost ~70 us a call and a quarter of the 1 kHz controller (profiled)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:
        return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    if a.shape != b.shape:
        a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def skews(v) -> np.ndarray:
    """(k, 3, 3) the cross-product matrices of k vectors (k, 3): ``skews(a)[i] @ b = a[i] x b``."""
    v = np.asarray(v, dtype=float)
    S = np.zeros((len(v), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return S


def grasp_map(contacts, origin) -> np.ndarray:
    """(6, 3 k) the grasp map of k point contacts (k, 3) [m] about ``origin`` (3,): force rows, then moment rows."""
    ox, oy, oz = (float(a) for a in origin)
    c = [(x - ox, y - oy, z - oz) for x, y, z in np.asarray(contacts, dtype=float).tolist()]
    k = len(c)
    # (rows written out in floats: the controller builds one every tick)
    return np.array([[1.0, 0.0, 0.0] * k, [0.0, 1.0, 0.0] * k, [0.0, 0.0, 1.0] * k,
                     [v for x, y, z in c for v in (0.0, -z, y)],
                     [v for x, y, z in c for v in (z, 0.0, -x)],
                     [v for x, y, z in c for v in (-y, x, 0.0)]])


def squeeze_forces(normals, squeeze_N) -> np.ndarray:
    """(k, 3) equal inward forces of ``squeeze_N`` [N] along the outward normals (k, 3)."""
    return -float(squeeze_N) * np.asarray(normals, dtype=float)


def static_forces(contacts, normals, origin, w_ext, squeeze_N: float) -> np.ndarray:
    """(k, 3) contact forces [N] with ``G f = -w_ext`` exactly, nearest to an equal squeeze.

    Args:
        contacts, normals: (k, 3) contact points [m] and outward unit normals of the object.
        origin: (3,) the point moments are taken about [m].
        w_ext: (6,) the other wrench on the object about ``origin`` [N; N m] (weight, paper).
        squeeze_N: the internal squeeze [N] along each inward normal.
    """
    G = grasp_map(contacts, origin)
    f_sq = squeeze_forces(normals, squeeze_N).reshape(-1)
    G_pinv = np.linalg.pinv(G)
    f = G_pinv @ (-np.asarray(w_ext, dtype=float)) + (np.eye(G.shape[1]) - G_pinv @ G) @ f_sq
    return f.reshape(-1, 3)


def pen_wrench(geometry: TripodGeometry, origin, *, paper_force_N: float, mass: float = PEN_MASS) -> np.ndarray:
    """(6,) the pen's weight plus the paper's normal reaction ``paper_force_N`` [N] at the tip,
    about ``origin`` (the wrench the fingers must balance)."""
    weight = np.array([0.0, 0.0, -mass * GRAVITY])
    paper = np.array([0.0, 0.0, float(paper_force_N)])
    o = np.asarray(origin, dtype=float)
    return np.concatenate([weight + paper, cross(geometry.p_WCom - o, weight) + cross(geometry.p_WTip - o, paper)])


def tip_push_wrench(geometry: TripodGeometry, origin, push) -> np.ndarray:
    """(6,) the wrench of a force ``push`` (3,) [N] on the pen's tip, about ``origin`` (3,) [m]."""
    push = np.asarray(push, dtype=float)
    return np.concatenate([push, cross(geometry.p_WTip - np.asarray(origin, dtype=float), push)])


def friction_ratio(forces, normals) -> np.ndarray:
    """(..., k) |tangential| / normal of each force (..., k, 3) the fingers apply (inward = positive
    normal; the normals (k, 3) broadcast over a stack of force sets); inf where the force pulls."""
    f = np.asarray(forces, dtype=float)
    n = np.asarray(normals, dtype=float)
    if f.ndim == 2 and f.shape == n.shape and f.shape[1] == 3:  # one set (the controller's tick): in floats
        out = []
        for (x, y, z), (a, b, c) in zip(f.tolist(), n.tolist()):
            fn = -(x * a + y * b + z * c)
            tx, ty, tz = x + fn * a, y + fn * b, z + fn * c
            out.append(math.sqrt(tx * tx + ty * ty + tz * tz) / fn if fn > 0 else math.inf)
        return np.array(out)
    fn = -(f * n).sum(axis=-1)
    t = f + fn[..., None] * n
    ft = np.sqrt((t * t).sum(axis=-1))
    return np.where(fn > 0, ft / np.maximum(fn, 1e-300), np.inf)


def null_space(G) -> np.ndarray:
    """(n, n - rank) an orthonormal basis of the null space of ``G`` (m, n) (from its SVD)."""
    G = np.asarray(G, dtype=float)
    _, s, Vt = np.linalg.svd(G)
    rank = int(np.sum(s > s[0] * 1e-10)) if s.size else 0
    return Vt[rank:].T


def internal_force_basis(contacts) -> np.ndarray:
    """(9, 3) a basis of the internal forces of three point contacts (3, 3) [m] not on a line, in
    closed form: the pairs of opposite unit forces along the triangle's edges (thumb-index,
    thumb-middle, index-middle), which span the null space of :func:`grasp_map` (any origin).
    Not orthonormal (:func:`null_space` is); the nearest forces of :func:`forces_in_cones` do not
    depend on the basis chosen for the same space."""
    c = np.asarray(contacts, dtype=float).tolist()
    B = np.zeros((9, 3))
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        ux, uy, uz = c[j][0] - c[i][0], c[j][1] - c[i][1], c[j][2] - c[i][2]
        m = math.sqrt(ux * ux + uy * uy + uz * uz)
        B[3 * i:3 * i + 3, k] = ux / m, uy / m, uz / m
        B[3 * j:3 * j + 3, k] = -ux / m, -uy / m, -uz / m
    return B


def tangent_bases(normals) -> np.ndarray:
    """(k, 2, 3) two unit vectors orthogonal to each unit normal (k, 3) and to each other, in
    closed form without a branch (Duff et al., "Building an orthonormal basis, revisited", 2017)."""
    rows = []
    for x, y, z in np.asarray(normals, dtype=float).tolist():  # (in floats: one call a tick)
        sign = math.copysign(1.0, z)
        a = -1.0 / (sign + z)
        b = x * y * a
        rows.append(((1.0 + sign * x * x * a, sign * b, -sign * x), (b, sign + y * y * a, -y)))
    return np.array(rows).reshape(-1, 2, 3)


class ConeProgram:
    """The program of :func:`forces_in_cones`, built once for ``k`` pads and a ``d``-dimensional
    internal-force basis and re-used: each call writes the new coefficients into its bindings
    (``UpdateCoefficients``, computed for all pads at once) and solves it with Drake's Clarabel
    (no program is built in the controller's loop). A workspace, not state: the result depends
    only on the call's arguments.
    """

    def __init__(self, k: int = 3, d: int = 3):
        self.k, self.d = int(k), int(d)
        prog = MathematicalProgram()
        self._z = prog.NewContinuousVariables(self.d + 1, "z")  # z, then the task's share
        zero = np.zeros((3, self.d + 1))
        self._cones = [prog.AddLorentzConeConstraint(zero, np.array([1.0, 0.0, 0.0]), self._z) for _ in range(self.k)]
        self._caps = prog.AddLinearConstraint(np.zeros((self.k, self.d + 1)), np.full(self.k, -np.inf),
                                              np.ones(self.k), self._z)
        self._share = prog.AddBoundingBoxConstraint(0.0, 0.0, self._z[self.d])
        self._cost = prog.AddQuadraticCost(np.eye(self.d + 1), np.zeros(self.d + 1), self._z, is_convex=True)
        self._prog = prog
        self._solver = ClarabelSolver()
        self._lower = np.full(self.k, -np.inf)

    def solve(self, forces, normals, basis, friction: float, max_normal: float, *, task=None,
              share_weight: float = 1e3, min_normal: float = 0.0) -> tuple[np.ndarray, float] | None:
        """:func:`forces_in_cones` on this program (same arguments, same result)."""
        f = np.asarray(forces, dtype=float)
        n = np.asarray(normals, dtype=float)
        B = np.asarray(basis, dtype=float)
        d, k = self.d, self.k
        if B.shape != (3 * k, d) or f.shape != (k, 3):
            raise ValueError(f"expected forces ({k}, 3) and a basis ({3 * k}, {d}), got {f.shape}, {B.shape}")
        Bt = np.empty((3 * k, d + 1))
        Bt[:, :d] = B
        Bt[:, d] = 0.0 if task is None else np.asarray(task, dtype=float).reshape(-1)
        NT = np.concatenate([n[:, None, :], tangent_bases(n)], axis=1)  # (k, 3, 3): each pad's normal, tangents
        A = NT @ Bt.reshape(k, 3, d + 1)  # (k, 3, d + 1): the normal row, then the tangential rows
        b = (NT @ f[:, :, None])[:, :, 0]  # (k, 3)
        nB, nf = A[:, 0].copy(), b[:, 0].copy()
        A[:, 0] *= -friction  # the cone: -friction (n . f) >= |T f|
        b[:, 0] *= -friction
        for i in range(k):
            self._cones[i].evaluator().UpdateCoefficients(A[i], b[i])
        if min_normal > 0:
            self._caps.evaluator().UpdateCoefficients(-nB, min_normal + nf, max_normal + nf)
        else:
            self._caps.evaluator().UpdateCoefficients(-nB, self._lower, max_normal + nf)
        Q = np.zeros((d + 1, d + 1))
        Q[:d, :d] = 2.0 * B.T @ B
        Q[d, d] = 1e-9  # (strictly convex in the share too; it is bounded)
        c = np.zeros(d + 1)
        if task is not None:
            c[d] = -share_weight
        self._share.evaluator().set_bounds([0.0], [1.0 if task is not None else 0.0])
        self._cost.evaluator().UpdateCoefficients(Q, c)
        result = self._solver.Solve(self._prog)
        if not result.is_success():
            return None
        x = result.get_x_val()
        return f + (Bt @ x).reshape(f.shape), (float(x[d]) if task is not None else 1.0)


def forces_in_cones(forces, normals, basis, friction: float, max_normal: float, *, task=None,
                    share_weight: float = 1e3, min_normal: float = 0.0) -> tuple[np.ndarray, float] | None:
    """The pad forces (k, 3) [N] nearest (Euclidean) to ``forces`` (k, 3) among ``forces + basis z``
    with every pad inside the cone ``friction`` (``|f_t| <= friction f_n``, f_n the inward normal
    force) and no normal force above ``max_normal`` [N] (nor below ``min_normal`` [N], if > 0: no pad
    let go); None if no such z exists.

    ``basis`` (3 k, d) spans the internal forces (the null space of the grasp map, :func:`null_space`),
    so the result transmits the same wrench as ``forces``. With ``task`` (k, 3) the forces are
    ``forces + a task + basis z`` with the share a in [0, 1] as large as the cones allow first (the
    cost ``-share_weight a + |basis z|^2``, the weight >> the forces squared): how much of a wrench
    the grasp can transmit.
    The set is an intersection of second-order cones with an affine space, so this is one convex
    program (Drake's Clarabel; this builds one :class:`ConeProgram`, the controller re-uses its own); the nearest point moves continuously with
    ``forces``, unlike a squeeze scaled in steps.

    Returns ``(forces (k, 3), a)`` (a = 1 without a task), or None.
    """
    f = np.asarray(forces, dtype=float)
    return ConeProgram(len(f), np.asarray(basis).shape[1]).solve(f, normals, basis, friction, max_normal, task=task,
                                                                 share_weight=share_weight, min_normal=min_normal)


def wrench_capacity(forces, normals, basis, task, friction: float, max_normal: float, *,
                    min_normal: float = 0.0, largest: float = 1e3) -> float | None:
    """The largest share a in [0, ``largest``] of the pad forces ``task`` (k, 3) [N] that can be
    added to ``forces`` (k, 3) [N] with some internal force ``basis z`` (``basis`` (3 k, d): the
    grasp map's null space) and every pad inside the cone ``friction`` pressing at least
    ``min_normal`` and at most ``max_normal`` [N]; None if not even a = 0 can.

    The share itself is maximised (a linear objective over the cones: one second-order cone
    program, Drake's Clarabel), unlike :class:`ConeProgram`, which trades it against the
    internal force's size (``share_weight``) and so reports a smaller share where holding the
    whole of a large task needs a large internal force. With ``task = G^+ w`` for a wrench w,
    a times w is what the grasp can carry on top of ``forces`` (:func:`grasp_capacity`).
    """
    f = np.asarray(forces, dtype=float)
    t = np.asarray(task, dtype=float)
    n = np.asarray(normals, dtype=float)
    B = np.asarray(basis, dtype=float)
    k, d = len(f), B.shape[1]
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(d + 1, "x")  # z, then the share
    A = np.concatenate([B, t.reshape(-1, 1)], axis=1)  # (3 k, d + 1): the pad forces' change
    NT = np.concatenate([n[:, None, :], tangent_bases(n)], axis=1)  # (k, 3, 3)
    for i in range(k):
        Ai, bi = NT[i] @ A[3 * i:3 * i + 3], NT[i] @ f[i]
        # -friction (n . f) >= |T f| (n outward: the pad presses along -n)
        prog.AddLorentzConeConstraint(np.vstack([-friction * Ai[0], Ai[1:]]), np.concatenate([[-friction * bi[0]], bi[1:]]), x)
        prog.AddLinearConstraint(-Ai[0:1], [min_normal + bi[0]], [max_normal + bi[0]], x)
    prog.AddBoundingBoxConstraint(0.0, float(largest), x[d])
    prog.AddLinearCost(-1.0 * np.eye(d + 1)[d], 0.0, x)
    result = ClarabelSolver().Solve(prog)
    if not result.is_success():
        return None
    return float(result.get_x_val()[d])


def grasp_capacity(geometry: TripodGeometry, wrench, *, friction: float, max_normal: float, paper_force_N: float,
                   squeeze_N: float = 0.0, min_normal: float = 0.0, mass: float = PEN_MASS) -> float | None:
    """How many times the wrench ``wrench`` (6,) [N; N m, about the contacts' centroid, in W] the
    contacts of ``geometry`` (any k >= 3 not on a line) can carry on top of the balance of the
    pen's weight (``mass`` [kg]) and the paper's reaction ``paper_force_N`` [N] at the tip (and the
    internal part of an equal ``squeeze_N`` [N]), every pad inside the cone ``friction`` and
    pressing at most ``max_normal`` [N]: :func:`wrench_capacity` of ``G^+ wrench`` (None: not even
    the balance can be held)."""
    o = geometry.contacts.mean(axis=0)
    G = grasp_map(geometry.contacts, o)
    k = len(geometry.contacts)
    balance = static_forces(geometry.contacts, geometry.normals, o,
                            pen_wrench(geometry, o, paper_force_N=paper_force_N, mass=mass), squeeze_N)
    task = (np.linalg.pinv(G) @ np.asarray(wrench, dtype=float)).reshape(k, 3)
    return wrench_capacity(balance, geometry.normals, null_space(G), task, friction, max_normal,
                           min_normal=min_normal)
