"""Batched forward kinematics of the Allegro fingertips and the pen tip kappa(q) (Fig. 10).

Two implementations of the same function, which agree to rounding:

* :class:`BatchedTipKinematics`: pure numpy, evaluates fingertip points for an array of
  configurations (..., n_q) in one call. Its tables (each joint's fixed frames and axis) are
  read from a finalised :class:`~pydrake.multibody.plant.MultibodyPlant` once, at start-up, so
  the model file stays the single source of the kinematics; evaluation never touches pydrake.
* :class:`PlantPenKinematics`: the same pen tip from Drake's ``CalcPointsPositions``, one
  configuration at a time (the oracle of the tests and the baseline of the benchmark).

Kinematic chain of a point on a tip frame, from the base frame B (the world, by default):
``X_BT(q) = F_0 Rz(q_a) F_1 Rz(q_b) ... F_k``, where every revolute joint of axis ``a`` is
written as ``U Rz(q) U^T`` with a fixed rotation U taking z to ``a`` and the U's are folded
into the fixed transforms F (parent frame pose, child frame pose, welds). The point is pushed
from the tip towards the base, so only 3-vectors are transformed; components that stay
constant (zero rotation entries, translations in the plane of parallel axes) are folded away.

Monogram notation: ``p_WT`` is the position of point T measured and expressed in frame W (m);
``R_WV`` the orientation of frame V in W.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Fingertip frames of the tripod grip, in the order (thumb, index, middle).
TRIPOD_TIPS = ("link_15_tip", "link_3_tip", "link_7_tip")
_EXACT = 1e-15


# ----------------------------------------------------------------------------- trig


def cos_sin(q) -> tuple[np.ndarray, np.ndarray]:
    """(cos q, sin q) of an array of angles (rad).

    numpy's libm calls, which dominate the cost of a batch (a table-plus-polynomial version
    measured slower here, so it was not kept).
    """
    q = np.asarray(q, dtype=float)
    return np.cos(q), np.sin(q)


# ----------------------------------------------------------------------- tables


@dataclass(frozen=True)
class _Fixed:
    """A fixed transform: v -> R v + p (R (3, 3), p (3,))."""

    R: np.ndarray
    p: np.ndarray


@dataclass(frozen=True)
class _Chain:
    """``F_0 Rz(q[joints[0]]) F_1 ... Rz(q[joints[-1]]) F_k`` applied to the origin."""

    tip: str
    joints: tuple[int, ...]  # indices into the configuration vector, base to tip
    fixed: tuple[_Fixed, ...]  # len(joints) + 1


def _rotation_z_to(axis) -> np.ndarray:
    """A rotation U with U e_z = axis (unit): columns (u1, u2, axis)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    u1 = np.cross(helper, a)
    u1 /= np.linalg.norm(u1)
    u2 = np.cross(a, u1)
    U = np.column_stack([u1, u2, a])
    U[np.abs(U) < _EXACT] = 0.0
    return U


def _clean(M):
    M = np.array(M, dtype=float)
    M[np.abs(M) < _EXACT] = 0.0
    M[np.abs(M - 1.0) < _EXACT] = 1.0
    M[np.abs(M + 1.0) < _EXACT] = -1.0
    return M


class BatchedTipKinematics:
    """Positions of tip frames' origins for batches of configurations, in pure numpy.

    Args (of :meth:`from_plant`):
        plant: a finalised MultibodyPlant whose revolute joints form serial chains from the
            base frame to each tip frame (welds allowed anywhere).
        tips: names of the tip frames.
        base_frame: the frame points are expressed in (default: the world frame).

    Attributes:
        joint_names: (n_q,) names of the plant's one-dof joints in position order.
        lower, upper: (n_q,) position limits (rad).
    """

    def __init__(self, chains, joint_names, lower, upper):
        self._chains = tuple(chains)
        self.joint_names = tuple(joint_names)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.tips = tuple(c.tip for c in self._chains)

    @property
    def n_q(self) -> int:
        return len(self.joint_names)

    def chain_joints(self, tip: str) -> tuple[int, ...]:
        """Configuration indices of the joints between the base and ``tip`` (base first)."""
        return next(c.joints for c in self._chains if c.tip == tip)

    @classmethod
    def from_plant(cls, plant, tips=TRIPOD_TIPS, base_frame=None) -> "BatchedTipKinematics":
        from pydrake.multibody.tree import JointIndex  # start-up only

        if plant.num_positions() != plant.num_velocities():
            raise ValueError("the plant must have no quaternion floating joints")
        base = plant.world_frame() if base_frame is None else base_frame
        base_body = base.body()
        joint_of_child = {}
        names = [None] * plant.num_positions()
        lower = np.full(plant.num_positions(), -np.inf)
        upper = np.full(plant.num_positions(), np.inf)
        for i in range(plant.num_joints()):
            joint = plant.get_joint(JointIndex(i))
            joint_of_child[joint.child_body().index()] = joint
            if joint.num_positions() == 1:
                k = joint.position_start()
                names[k] = joint.name()
                lower[k] = joint.position_lower_limits()[0]
                upper[k] = joint.position_upper_limits()[0]
            elif joint.num_positions() > 1:
                raise ValueError(f"joint {joint.name()} has {joint.num_positions()} positions; only 1-dof joints are supported")
        chains = []
        for tip in tips:
            frame = plant.GetFrameByName(tip)
            # Walk from the tip body to the base body, collecting (X_PF, joint, X_MC) per joint.
            steps = []  # tip to base
            body = frame.body()
            while body.index() != base_body.index():
                joint = joint_of_child.get(body.index())
                if joint is None:
                    raise ValueError(f"no joint chain from {base.name()} to {tip}")
                steps.append(joint)
                body = joint.parent_body()
            steps.reverse()
            # Base frame to base body, then each joint, then the tip frame in its body.
            X = _affine(base.GetFixedPoseInBodyFrame().inverse())
            fixed, joints = [], []
            for joint in steps:
                X_PF = _affine(joint.frame_on_parent().GetFixedPoseInBodyFrame())
                X_CM = _affine(joint.frame_on_child().GetFixedPoseInBodyFrame())
                X_MC = np.linalg.inv(X_CM)
                if joint.num_positions() == 0:
                    X_FM = _affine(joint.X_FM()) if hasattr(joint, "X_FM") else np.eye(4)
                    X = X @ X_PF @ X_FM @ X_MC
                    continue
                if joint.type_name() != "revolute":
                    raise ValueError(f"joint {joint.name()} is {joint.type_name()}; only revolute and weld are supported")
                U = np.eye(4)
                U[:3, :3] = _rotation_z_to(joint.revolute_axis())
                fixed.append(X @ X_PF @ U)
                joints.append(joint.position_start())
                X = U.T @ X_MC
            X = X @ _affine(frame.GetFixedPoseInBodyFrame())
            fixed.append(X)
            chains.append(_Chain(tip, tuple(joints), tuple(_Fixed(_clean(F[:3, :3]), _clean(F[:3, 3])) for F in fixed)))
        return cls(chains, names, lower, upper)

    def tip_positions(self, q) -> np.ndarray:
        """(..., K, 3) positions of the K tip points (m) for configurations ``q`` (..., n_q)."""
        q = np.asarray(q, dtype=float)
        comps = self.tip_components(q)  # (K, 3, n)
        return np.moveaxis(comps, -1, 0).reshape(q.shape[:-1] + (len(self._chains), 3))

    def tip_components(self, q) -> np.ndarray:
        """(K, 3, n) tip positions (m) of the n = prod(lead) configurations ``q`` (..., n_q).

        The layout of the inner loop (one contiguous row per coordinate), for callers that go
        on computing with the coordinates, such as :class:`PenKappa`.
        """
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != self.n_q:
            raise ValueError(f"expected configurations (..., {self.n_q}), got {q.shape}")
        flat = q.reshape(-1, self.n_q)
        used = sorted({j for c in self._chains for j in c.joints})
        c_all, s_all = cos_sin(np.ascontiguousarray(flat[:, used].T))  # (n_used, n)
        row = {j: i for i, j in enumerate(used)}
        out = np.empty((len(self._chains), 3, flat.shape[0]))
        for k, chain in enumerate(self._chains):
            v = [float(x) for x in chain.fixed[-1].p]  # floats or arrays, tip to base
            for j, F in zip(reversed(chain.joints), reversed(chain.fixed[:-1])):
                c, s = c_all[row[j]], s_all[row[j]]
                x, y = v[0], v[1]
                v = [_sub(_mul(c, x), _mul(s, y)), _add(_mul(s, x), _mul(c, y)), v[2]]
                v = _affine_apply(F, v)
            for i in range(3):
                out[k, i] = v[i]
        return out


def _affine(X) -> np.ndarray:
    return np.asarray(X.GetAsMatrix4(), dtype=float)


def _is0(a):
    return isinstance(a, float) and a == 0.0


def _mul(a, b):
    if _is0(a) or _is0(b):
        return 0.0
    if isinstance(a, float) and a == 1.0:
        return b
    if isinstance(b, float) and b == 1.0:
        return a
    return a * b


def _add(a, b):
    if _is0(a):
        return b
    if _is0(b):
        return a
    return a + b


def _sub(a, b):
    if _is0(b):
        return a
    if _is0(a):
        return -b
    return a - b


def _affine_apply(F: _Fixed, v):
    """``R v + p`` on components that are floats (constants) or arrays."""
    out = []
    for i in range(3):
        acc = float(F.p[i])
        consts = 0.0
        terms = []
        for k in range(3):
            r = float(F.R[i, k])
            if r == 0.0:
                continue
            if isinstance(v[k], float):
                consts += r * v[k]
            else:
                terms.append(v[k] if r == 1.0 else (-v[k] if r == -1.0 else r * v[k]))
        acc += consts
        if not terms:
            out.append(acc)
            continue
        total = terms[0]
        for term in terms[1:]:
            total = total + term
        out.append(total + acc if acc != 0.0 else total)
    return out


# ------------------------------------------------------------------ virtual frame


def virtual_frame(p_thumb, p_index, p_middle):
    """The virtual frame V of a three-finger grasp (Fig. 10), batched over leading axes.

    Origin: the mean of the three fingertips. Axes: ``x = (p_index - p_thumb) / |.|``,
    ``z = (p_index - p_thumb) x (p_middle - p_thumb) / |.|`` (normal of the fingertip
    triangle), ``y = z x x``.

    Args:
        p_thumb, p_index, p_middle: (..., 3) fingertip positions (m), any common frame W.

    Returns:
        (p_WV (..., 3), R_WV (..., 3, 3)) with the axes as columns of R_WV.
    """
    p_thumb, p_index, p_middle = (np.asarray(p, dtype=float) for p in (p_thumb, p_index, p_middle))
    origin = (p_thumb + p_index + p_middle) / 3.0
    a = p_index - p_thumb
    b = p_middle - p_thumb
    x = a / np.linalg.norm(a, axis=-1, keepdims=True)
    n = np.cross(a, b)
    z = n / np.linalg.norm(n, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return origin, np.stack([x, y, z], axis=-1)


def pen_from_tips(tips, p_VP) -> np.ndarray:
    """Pen tip P (..., 3) rigidly attached to the virtual frame: ``p_WV + R_WV p_VP``.

    ``tips`` is (..., 3, 3): the (thumb, index, middle) fingertips; ``p_VP`` (3,) in V (m).
    """
    tips = np.asarray(tips, dtype=float)
    comps = np.moveaxis(tips.reshape(-1, 3, 3), 0, -1)  # (3 tips, 3 coords, n)
    return pen_from_components(comps, p_VP).T.reshape(tips.shape[:-2] + (3,))


def pen_from_components(comps, p_VP) -> np.ndarray:
    """(3, n) pen tips from fingertip components (3 tips, 3 coords, n): :func:`pen_from_tips`
    written out per coordinate, on contiguous rows, because it runs on every sample."""
    (tx, ty, tz), (ix, iy, iz), (mx, my, mz) = comps
    ax, ay, az = ix - tx, iy - ty, iz - tz
    bx, by, bz = mx - tx, my - ty, mz - tz
    nx = ay * bz - az * by
    ny = az * bx - ax * bz
    nz = ax * by - ay * bx
    inv_a = 1.0 / np.sqrt(ax * ax + ay * ay + az * az)
    inv_n = 1.0 / np.sqrt(nx * nx + ny * ny + nz * nz)
    xx, xy, xz = ax * inv_a, ay * inv_a, az * inv_a
    zx, zy, zz = nx * inv_n, ny * inv_n, nz * inv_n
    u, v, w = (float(c) for c in p_VP)
    # y = z x x, folded into the sums.
    out = np.empty((3,) + np.shape(tx))
    out[0] = (tx + ix + mx) * (1.0 / 3.0) + u * xx + v * (zy * xz - zz * xy) + w * zx
    out[1] = (ty + iy + my) * (1.0 / 3.0) + u * xy + v * (zz * xx - zx * xz) + w * zy
    out[2] = (tz + iz + mz) * (1.0 / 3.0) + u * xz + v * (zx * xy - zy * xx) + w * zz
    return out


def pen_offset(tips0, p_WP0) -> np.ndarray:
    """The fixed offset p_VP (3,) that puts the pen tip at ``p_WP0`` (3,) for the grasp ``tips0`` (3, 3)."""
    origin, R = virtual_frame(*np.asarray(tips0, dtype=float))
    return R.T @ (np.asarray(p_WP0, dtype=float) - origin)


class PenKappa:
    """kappa(q): the pen tip (..., 3) for configurations (..., n_q), batched numpy.

    Calling it returns ``(pen (..., 3), tips (..., 3, 3))`` so that the decoder can also score
    the grasp (the fingertip distances) without a second pass; :meth:`pen` returns the pen only.
    """

    def __init__(self, fk: BatchedTipKinematics, p_VP):
        if fk.tips != TRIPOD_TIPS:
            raise ValueError(f"kappa needs the tips {TRIPOD_TIPS}, got {fk.tips}")
        self.fk = fk
        self.p_VP = np.asarray(p_VP, dtype=float).reshape(3)

    def __call__(self, q):
        q = np.asarray(q, dtype=float)
        lead = q.shape[:-1]
        comps = self.fk.tip_components(q)
        pen = pen_from_components(comps, self.p_VP)
        tips = np.moveaxis(comps, -1, 0).reshape(lead + (3, 3))
        return pen.T.reshape(lead + (3,)), tips

    def pen(self, q) -> np.ndarray:
        return self.__call__(q)[0]


class PlantPenKinematics:
    """The same pen tip from a MultibodyPlant, one configuration at a time (oracle/baseline)."""

    def __init__(self, plant, p_VP, tips=TRIPOD_TIPS, context=None):
        self.plant = plant
        self.context = plant.CreateDefaultContext() if context is None else context
        self.frames = [plant.GetFrameByName(t) for t in tips]
        self.world = plant.world_frame()
        self.p_VP = np.asarray(p_VP, dtype=float).reshape(3)
        self._p_VP = tuple(float(c) for c in self.p_VP)

    def tip_positions(self, q) -> np.ndarray:
        """(3, 3) fingertips (thumb, index, middle) in the world (m) for one configuration (n_q,)."""
        self.plant.SetPositions(self.context, q)
        zero = np.zeros(3)
        return np.array([self.plant.CalcPointsPositions(self.context, f, zero, self.world)[:, 0] for f in self.frames])

    def pen(self, q) -> np.ndarray:
        """(3,) pen tip in the world (m): the virtual frame of Fig. 10 on plain floats.

        Scalar Python arithmetic (not numpy on 3-vectors, which costs more per call than
        Drake's kinematics itself), so the baseline is not slowed down by its own glue.
        """
        (tx, ty, tz), (ix, iy, iz), (mx, my, mz) = self.tip_positions(q).tolist()
        ax, ay, az = ix - tx, iy - ty, iz - tz
        bx, by, bz = mx - tx, my - ty, mz - tz
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        la = math.sqrt(ax * ax + ay * ay + az * az)
        ln = math.sqrt(nx * nx + ny * ny + nz * nz)
        xx, xy, xz = ax / la, ay / la, az / la
        zx, zy, zz = nx / ln, ny / ln, nz / ln
        yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
        u, v, w = self._p_VP
        return np.array([
            (tx + ix + mx) / 3.0 + u * xx + v * yx + w * zx,
            (ty + iy + my) / 3.0 + u * xy + v * yy + w * zy,
            (tz + iz + mz) / 3.0 + u * xz + v * yz + w * zz,
        ])

    def pen_batch(self, q) -> np.ndarray:
        """(..., 3) by a Python loop over configurations (..., n_q)."""
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, q.shape[-1])
        return np.array([self.pen(x) for x in flat]).reshape(q.shape[:-1] + (3,))


# ------------------------------------------------------------------ the writing hand


@dataclass(frozen=True)
class WritingHand:
    """Everything the decoder and the diagram need to know about the hand holding the pen.

    Attributes:
        fk: batched fingertip kinematics (world frame).
        kappa: the pen-tip function (batched).
        q0: (16,) the initial grasp (rad).
        active: indices of the 12 writing joints (index, middle, thumb).
        joint_names, lower, upper: from the plant.
        p_VP: (3,) pen tip in the virtual frame (m).
        pen_tip0: (3,) pen tip at the grasp (m), on the writing plane.
        plane_axes: (3, 2) the letter's x and y axes in the world (the table's x and y).
    """

    fk: BatchedTipKinematics
    kappa: PenKappa
    q0: np.ndarray
    active: tuple
    joint_names: tuple
    lower: np.ndarray
    upper: np.ndarray
    p_VP: np.ndarray
    pen_tip0: np.ndarray
    plane_axes: np.ndarray

    @property
    def table_height(self) -> float:
        return float(self.pen_tip0[2])


def writing_hand(*, grasp=None, pen_length=None) -> WritingHand:
    """Build the hand's kinematics from the model file (start-up; uses pydrake once).

    ``grasp`` (16,) defaults to :data:`~.diagram.DEFAULT_GRASP`, ``pen_length`` (m) to
    :data:`~.diagram.PEN_LENGTH`: the pen tip sits that far straight below the virtual frame's
    origin at the grasp, which fixes p_VP and the height of the writing plane.
    """
    from pydrake.multibody.plant import MultibodyPlant

    from . import diagram

    plant = MultibodyPlant(0.0)
    diagram.add_hand(plant)
    plant.Finalize()
    fk = BatchedTipKinematics.from_plant(plant, TRIPOD_TIPS)
    q0 = np.asarray(diagram.DEFAULT_GRASP if grasp is None else grasp, dtype=float).reshape(-1)
    if q0.shape != (fk.n_q,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"the grasp must hold {fk.n_q} finite joint angles")
    L = diagram.PEN_LENGTH if pen_length is None else float(pen_length)
    if not L > 0:
        raise ValueError("pen_length must be positive")
    tips0 = fk.tip_positions(q0)
    origin, _ = virtual_frame(*tips0)
    pen_tip0 = origin - np.array([0.0, 0.0, L])
    p_VP = pen_offset(tips0, pen_tip0)
    kappa = PenKappa(fk, p_VP)
    return WritingHand(
        fk=fk, kappa=kappa, q0=q0, active=tuple(diagram.WRITING_JOINTS), joint_names=fk.joint_names,
        lower=fk.lower, upper=fk.upper, p_VP=p_VP, pen_tip0=kappa.pen(q0), plane_axes=np.eye(3)[:, :2],
    )
