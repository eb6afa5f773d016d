"""Batched forward kinematics of the Allegro fingertips and the pen tip kappa(q) (Fig. 10).

Two implementations of the same function, which agree to rounding:

* :class:`BatchedTipKinematics`: pure numpy, evaluates fingertip points for an array of
  configurations (..., n_q) in one call. Its tables (each joint's fixed frames and axis) are
  read from a finalised :class:`~pydrake.multibody.plant.MultibodyPlant` once, at start-up, so
  the model file stays the single source of the kinematics; evaluation never touches pydrake.
* (:class:`cewrite_drake.studies.PlantPenKinematics`: the same pen tip from Drake's ``CalcPointsPositions``, one
  configuration at a time (the oracle of the tests and the baseline of the benchmark).

Kinematic chain of a point on a tip frame, from the base frame B (the world, by default):
``X_BT(q) = F_0 Rz(q_a) F_1 Rz(q_b) ... F_k``, where every revolute joint of axis ``a`` is
written as ``U Rz(q) U^T`` with a fixed rotation U taking z to ``a`` and the U's are folded
into the fixed transforms F (parent frame pose, child frame pose, welds). The point is pushed
from the tip towards the base, so only 3-vectors are transformed. Where the F between two
joints is a pure translation (parallel axes, as the finger's three flexion joints), the run
is planar and ``Rz(a) [p + Rz(b) v] = Rz(a) p + Rz(a + b) v``: only the cos/sin of the
cumulative angles are needed, which one BLAS product of q with a 0/0.5 matrix gives as half
angles. cos/sin come from numpy's vectorised ``tan`` (see :func:`cos_sin`).

How the batch is evaluated (why it is fast in pure numpy): at the first call the whole
function, for symbolic rows of length n, is recorded once as a straight-line list of numpy
calls (:class:`_Recorder`); linear steps (fixed transforms, sums, the frames' constants) stay
symbolic expressions and are emitted as one small BLAS product per group of outputs, so only
the products with cos/sin and the virtual frame's arithmetic touch every configuration
elementwise. Replaying the list into preallocated buffers (per batch size) costs one
Python-level call per step and allocates nothing but the returned array.

Monogram notation: ``p_WT`` is the position of point T measured and expressed in frame W (m);
``R_WV`` the orientation of frame V in W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import JointIndex

from ...numerics import grasp_kernels
from ...numerics.frames import WritingPlane
from . import model
from .grasp import cross, tripod_geometry

# Fingertip frames of the tripod grip, in the order (thumb, index, middle).
TRIPOD_TIPS = ("link_15_tip", "link_3_tip", "link_7_tip")
_EXACT = 1e-15


# ----------------------------------------------------------------------------- trig


def cos_sin(q) -> tuple[np.ndarray, np.ndarray]:
    """(cos q, sin q) of an array of angles (rad), accurate to a few ulp for any finite q.

    numpy's float64 ``sin``/``cos`` call scalar libm here (~10 ns per element), while its
    float64 ``tan`` is vectorised (~2.5 ns), so both come from one ``tan`` of the half angle
    (the Weierstrass substitution, exact in real arithmetic for every q, including q near
    +-pi where t is large): ``t = tan(q / 2)``, ``r = 2 / (1 + t^2)``, ``cos q = r - 1``,
    ``sin q = t r``. Largest difference to ``np.cos``/``np.sin`` measured on [-5, 5]: 3.3e-16.
    The batched kinematics records the same steps (:meth:`_Recorder.trig`).
    """
    t = np.tan(np.multiply(np.asarray(q, dtype=float), 0.5))
    r = 2.0 / (1.0 + t * t)
    return r - 1.0, t * r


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

    Evaluation replays a recorded program into buffers kept per batch size (see the module
    doc); not for concurrent use from several threads.
    """

    def __init__(self, chains, joint_names, lower, upper):
        self._chains = tuple(chains)
        self.joint_names = tuple(joint_names)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.tips = tuple(c.tip for c in self._chains)
        self._programs = {}  # pen offset (or None: the tips alone) -> recorded _Program
        # Planar sub-chains: consecutive joints whose fixed transform in between is a pure
        # translation (parallel axes, no twist) rotate by the sum of their angles, so
        # Rz(a) [p + Rz(b) v] = Rz(a) p + Rz(a + b) v: each group needs the cos/sin of the
        # cumulative angles only, and no rotation is composed between its joints.
        angles = {}  # tuple of joint indices -> row of the half-angle matrix
        self._groups = []  # per chain: [(first position, [angle rows of the cumulative sums])]
        for chain in self._chains:
            groups, k = [], 0
            while k < len(chain.joints):
                start, rows, acc = k, [], ()
                while True:
                    acc = acc + (chain.joints[k],)
                    rows.append(angles.setdefault(acc, len(angles)))
                    k += 1
                    if k == len(chain.joints) or not np.array_equal(chain.fixed[k].R, np.eye(3)):
                        break
                groups.append((start, rows))
            self._groups.append(groups)
        # One BLAS product gives every (cumulative) half angle from q: H = S q^T, (n_angles, n).
        self._half = np.zeros((len(angles), len(self.joint_names)))
        for joints, row in angles.items():
            self._half[row, list(joints)] = 0.5

    @property
    def n_q(self) -> int:
        return len(self.joint_names)

    def chain_joints(self, tip: str) -> tuple[int, ...]:
        """Configuration indices of the joints between the base and ``tip`` (base first)."""
        return next(c.joints for c in self._chains if c.tip == tip)

    def planar_groups(self, tip: str) -> tuple[tuple[int, ...], ...]:
        """The chain to ``tip`` cut into runs of joints with parallel axes (base first), as
        detected from the plant's frames: within a run the angles add up."""
        k = self.tips.index(tip)
        joints = self._chains[k].joints
        bounds = [start for start, _ in self._groups[k]] + [len(joints)]
        return tuple(joints[a:b] for a, b in zip(bounds[:-1], bounds[1:]))

    @classmethod
    def from_plant(cls, plant, tips=TRIPOD_TIPS, base_frame=None) -> "BatchedTipKinematics":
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
        flat = self._flat(q)
        return self._run(flat, None).reshape(len(self._chains), 3, flat.shape[0])

    def _flat(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != self.n_q:
            raise ValueError(f"expected configurations (..., {self.n_q}), got {q.shape}")
        return q.reshape(-1, self.n_q)

    def _run(self, flat, pen_offset) -> np.ndarray:
        """(3 K [+ 3], n): the tips' coordinates [and the pen's, for ``pen_offset`` = p_VP]."""
        key = None if pen_offset is None else tuple(float(c) for c in pen_offset)
        program = self._programs.get(key)
        if program is None:
            program = self._programs[key] = _Program.record(self, key)
        return program.run(self._half, flat)

    def _record(self, rec: "_Recorder"):
        """Record the fingertip coordinates: per tip, 3 lazy linear expressions."""
        result = []
        for chain, groups in zip(self._chains, self._groups):
            v = [_Lin({}, float(x)) for x in chain.fixed[-1].p]  # tip to base
            for start, rows in reversed(groups):
                # sum_k Rz(phi_k) p_k over the group's inner translations, + Rz(phi_m) v:
                # linear in cos/sin of the cumulative angles, products only with v.
                v = rec.narrow(v)
                acc = [_Lin({}, 0.0), _Lin({}, 0.0), _Lin({}, 0.0)]
                for i, row in enumerate(rows):
                    w = v if i == len(rows) - 1 else [_Lin({}, float(x)) for x in chain.fixed[start + i + 1].p]
                    c, s = rec.trig(row)
                    acc[0] = acc[0] + rec.mul(c, w[0]) - rec.mul(s, w[1])
                    acc[1] = acc[1] + rec.mul(s, w[0]) + rec.mul(c, w[1])
                    acc[2] = acc[2] + w[2]
                F = chain.fixed[start]
                v = [sum((acc[k] * float(F.R[i, k]) for k in range(3) if F.R[i, k] != 0.0), _Lin({}, float(F.p[i])))
                     for i in range(3)]
            result.append(v)
        return result


class _Lin:
    """A lazy linear expression ``sum_r coef_r * row_r + const`` over rows of the row store.

    Fixed transforms, sums and constant factors only rewrite coefficients at start-up; rows
    are computed only for products (elementwise) and for outputs, the latter by one BLAS
    product per group of expressions (:meth:`_Recorder.materialize`).
    """

    __slots__ = ("terms", "const")

    def __init__(self, terms, const=0.0):
        self.terms = {r: k for r, k in terms.items() if k != 0.0}
        self.const = float(const)

    def __add__(self, other):
        terms = dict(self.terms)
        for r, k in other.terms.items():
            terms[r] = terms.get(r, 0.0) + k
        return _Lin(terms, self.const + other.const)

    def __sub__(self, other):
        return self + other * -1.0

    def __mul__(self, k: float):
        return _Lin({r: c * k for r, c in self.terms.items()}, self.const * k)


class _Recorder:
    """Records a straight-line numpy program on (n,) rows, to be replayed for any n.

    Handles in the steps: ``("H", a)`` the half angle a; ``("r", i)``/``("R", lo, hi)`` a row
    or rows of the row store (trigonometry, products, materialised expressions);
    ``("o", j)``/``("O", lo, hi)`` rows of the returned block; ``("v", i)`` a temporary of the
    pen (assigned to reusable buffers by liveness). Floats and arrays are constants. Each step
    is ``(function, args, out)``; ``out`` may be an input (in place). Recording once keeps the
    per-call Python work to one call per step, and replaying into preallocated buffers avoids
    allocating (and page-faulting) temporaries on every call.
    """

    def __init__(self):
        self.steps = []
        self.n_rows = 0
        self.n_values = 0
        self._trig = {}
        self._products = {}

    def _row(self, count=1):
        self.n_rows += count
        return self.n_rows - count

    def trig(self, angle):
        """(cos, sin) of the angle whose half is ``("H", angle)``, as expressions.

        ``t = tan(h)``, ``r = 2 / (1 + t^2)``: ``sin = t r`` and ``cos = r - 1``, the ``- 1``
        kept in the expression's constant (no pass over the data).
        """
        if angle not in self._trig:
            c = self._row(2)
            r, t = ("r", c), ("r", c + 1)
            self.steps += [(np.tan, (("H", angle),), t), (np.multiply, (t, t), r), (np.add, (r, 1.0), r),
                           (np.divide, (2.0, r), r), (np.multiply, (t, r), t)]
            self._trig[angle] = (_Lin({c: 1.0}, -1.0), _Lin({c + 1: 1.0}))
        return self._trig[angle]

    def mul(self, a: _Lin, b: _Lin) -> _Lin:
        """The product of two expressions, one elementwise product per pair of rows."""
        out = _Lin({}, a.const * b.const)
        for r, k in a.terms.items():
            out.terms[r] = out.terms.get(r, 0.0) + k * b.const
        for r, k in b.terms.items():
            out.terms[r] = out.terms.get(r, 0.0) + k * a.const
        for ra, ka in a.terms.items():
            for rb, kb in b.terms.items():
                key = (min(ra, rb), max(ra, rb))
                if key not in self._products:
                    self._products[key] = p = self._row()
                    self.steps.append((np.multiply, (("r", ra), ("r", rb)), ("r", p)))
                p = self._products[key]
                out.terms[p] = out.terms.get(p, 0.0) + ka * kb
        return _Lin(out.terms, out.const)

    def narrow(self, v):
        """Materialise the expressions of v that span more than one row (before products)."""
        wide = [i for i, e in enumerate(v) if len(e.terms) > 1]
        if not wide:
            return v
        rows = self.materialize([v[i] for i in wide])
        v = list(v)
        for i, e in zip(wide, rows):
            v[i] = e
        return v

    def materialize(self, exprs, out=None):
        """Rows holding ``exprs``: ``W @ R[lo:hi] (+ bias)``, one BLAS product over the window
        of rows they use. ``out``: first row of the returned block to write to (else new
        rows of the store). Returns the expressions of the new rows."""
        used = sorted({r for e in exprs for r in e.terms})
        m = len(exprs)
        if out is None:
            o = self._row(m)
            target = ("R", o, o + m)
        else:
            o = out
            target = ("O", o, o + m)
        if used:
            lo, hi = used[0], used[-1] + 1
            W = np.zeros((m, hi - lo))
            for i, e in enumerate(exprs):
                for r, k in e.terms.items():
                    W[i, r - lo] = k
            self.steps.append((np.matmul, (W, ("R", lo, hi)), target))
            bias = np.array([[e.const] for e in exprs])
            if np.any(bias != 0.0):
                self.steps.append((np.add, (target, bias), target))
        else:
            self.steps.append((_fill_rows, (np.array([e.const for e in exprs]),), target))
        if out is not None:
            return [("o", o + i) for i in range(m)]
        return [_Lin({o + i: 1.0}) for i in range(m)]

    # Elementwise ops on temporaries (the pen).
    def new(self):
        self.n_values += 1
        return ("v", self.n_values - 1)

    def op(self, f, *args, out=None):
        out = self.new() if out is None else out
        self.steps.append((f, args, out))
        return out


def _fill_rows(values, out):
    out[...] = np.asarray(values)[:, None]
    return out


class _Program:
    """A recorded kappa program, bound to buffers per batch size n (a few sizes kept)."""

    def __init__(self, steps, n_rows, n_out, n_angles):
        # Temporaries of the pen: one buffer per value lifetime, reused after its last use.
        last = {}
        for i, (_, args, out) in enumerate(steps):
            for h in args + (out,):
                if isinstance(h, tuple) and h[0] == "v":
                    last[h] = i
        slot, free, n_slots = {}, [], 0
        for i, (_, args, out) in enumerate(steps):
            if isinstance(out, tuple) and out[0] == "v" and out not in slot:
                slot[out] = free.pop() if free else n_slots
                n_slots += slot[out] == n_slots
            for h in {h for h in args + (out,) if isinstance(h, tuple) and h[0] == "v"}:
                if last[h] == i:
                    free.append(slot[h])
        self.steps, self.slot = steps, slot
        self.n_rows, self.n_slots, self.n_out, self.n_angles = n_rows, n_slots, n_out, n_angles
        self._bound = {}

    @classmethod
    def record(cls, fk: "BatchedTipKinematics", p_VP):
        rec = _Recorder()
        tips = fk._record(rec)
        # One BLAS product per tip (over the rows that tip uses, a narrow window).
        comps = [rec.materialize(tip, out=3 * k) for k, tip in enumerate(tips)]
        n_out = 3 * len(tips)
        if p_VP is not None:
            pen = _pen_program(rec, comps, p_VP)
            # The pen's last values are written straight into the returned block.
            rename = {h: ("o", n_out + i) for i, h in enumerate(pen)}
            rec.steps = [(f, tuple(rename.get(a, a) if isinstance(a, tuple) else a for a in args),
                          rename.get(o, o)) for f, args, o in rec.steps]
            n_out += 3
        return cls(rec.steps, rec.n_rows, n_out, fk._half.shape[0])

    def _bind(self, n):
        H = np.empty((self.n_angles, n))
        R = np.empty((max(self.n_rows, 1), n))
        V = np.empty((max(self.n_slots, 1), n))

        def resolve(h):
            if not isinstance(h, tuple):
                return h
            kind = h[0]
            if kind == "H":
                return H[h[1]]
            if kind == "r":
                return R[h[1]]
            if kind == "R":
                return R[h[1]:h[2]]
            if kind == "v":
                return V[self.slot[h]]
            return None  # the returned block, patched per call

        steps, patches = [], []
        for i, (f, args, o) in enumerate(self.steps):
            args = list(args)
            for j, a in enumerate(args):
                if isinstance(a, tuple) and a[0] in "oO":
                    patches.append((i, j, a))
                args[j] = resolve(a)
            if isinstance(o, tuple) and o[0] in "oO":
                patches.append((i, -1, o))
            steps.append([f, args, resolve(o)])
        return H, steps, patches

    def run(self, half, flat):
        n = flat.shape[0]
        bound = self._bound.pop(n, None) or self._bind(n)
        self._bound[n] = bound  # most recently used last; keep a few sizes
        while len(self._bound) > 3:
            self._bound.pop(next(iter(self._bound)))
        H, steps, patches = bound
        out = np.empty((self.n_out, n))  # returned: a fresh array per call
        for i, j, h in patches:
            view = out[h[1]] if h[0] == "o" else out[h[1]:h[2]]
            if j < 0:
                steps[i][2] = view
            else:
                steps[i][1][j] = view
        np.matmul(half, flat.T, out=H)  # every (cumulative) half angle, (n_angles, n)
        for f, args, o in steps:
            f(*args, out=o)
        return out


def _affine(X) -> np.ndarray:
    return np.asarray(X.GetAsMatrix4(), dtype=float)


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
    if p_thumb.shape == p_index.shape == p_middle.shape == (3,):
        return grasp_kernels.virtual_frame(np.stack([p_thumb, p_index, p_middle]))  # (one grasp: compiled)
    origin = (p_thumb + p_index + p_middle) / 3.0
    a = p_index - p_thumb
    b = p_middle - p_thumb
    x = a / np.linalg.norm(a, axis=-1, keepdims=True)
    n = cross(a, b)
    z = n / np.linalg.norm(n, axis=-1, keepdims=True)
    y = cross(z, x)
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
    written out per coordinate, on contiguous rows (see :func:`_pen_program`)."""
    comps = np.asarray(comps, dtype=float)
    return np.array(_pen_program(_Eager(comps.shape[-1:]), comps, p_VP))


class _Eager:
    """The :class:`_Recorder` interface executed at once on numpy arrays."""

    def __init__(self, shape):
        self.shape = shape

    def op(self, f, *args, out=None):
        return f(*args, out=np.empty(self.shape) if out is None else out)


def _pen_program(ops, comps, p_VP):
    """The pen tip's 3 coordinates from the fingertips (thumb, index, middle) x (x, y, z).

    With ``a = p_index - p_thumb``, ``b = p_middle - p_thumb``, ``n = a x b``: ``x = a / |a|``,
    ``z = n / |n|``, ``y = z x x = (b (a.a) - a (a.b)) / (|n| |a|)``, and the origin is
    ``p_thumb + (a + b) / 3``, so ``p_WP = p_thumb + alpha a + beta b + gamma n`` with
    ``alpha = 1/3 + (u - v (a.b) / |n|) / |a|``, ``beta = 1/3 + v |a| / |n|``,
    ``gamma = w / |n|`` for ``p_VP = (u, v, w)``: three scalars per configuration.
    ``ops`` records (:class:`_Recorder`) or executes (:class:`_Eager`) the steps.
    """
    (tx, ty, tz), (ix, iy, iz), (mx, my, mz) = comps
    u, v, w = (float(c) for c in p_VP)
    op = ops.op
    ax, ay, az, bx, by, bz = (op(np.subtract, p, t) for p, t in ((ix, tx), (iy, ty), (iz, tz), (mx, tx), (my, ty), (mz, tz)))

    def dot(pairs):
        acc = op(np.multiply, *pairs[0])
        for p, q in pairs[1:]:
            op(np.add, acc, op(np.multiply, p, q), out=acc)
        return acc

    nx, ny, nz = (op(np.subtract, op(np.multiply, p, q), op(np.multiply, r, t), out=None)
                  for p, q, r, t in ((ay, bz, az, by), (az, bx, ax, bz), (ax, by, ay, bx)))
    ab = dot(((ax, bx), (ay, by), (az, bz)))
    ra = op(np.sqrt, dot(((ax, ax), (ay, ay), (az, az))))  # |a|
    inv_n = op(np.divide, 1.0, op(np.sqrt, dot(((nx, nx), (ny, ny), (nz, nz)))))  # 1 / |n|
    alpha = op(np.multiply, ab, inv_n)
    op(np.multiply, alpha, -v, out=alpha)
    op(np.add, alpha, u, out=alpha)
    op(np.divide, alpha, ra, out=alpha)
    op(np.add, alpha, 1.0 / 3.0, out=alpha)
    beta = op(np.multiply, ra, inv_n)
    op(np.multiply, beta, v, out=beta)
    op(np.add, beta, 1.0 / 3.0, out=beta)
    gamma = op(np.multiply, inv_n, w)
    pen = []
    for t, a_, b_, n_ in ((tx, ax, bx, nx), (ty, ay, by, ny), (tz, az, bz, nz)):
        acc = op(np.multiply, alpha, a_)
        op(np.add, acc, t, out=acc)
        op(np.add, acc, op(np.multiply, beta, b_), out=acc)
        op(np.add, acc, op(np.multiply, gamma, n_), out=acc)
        pen.append(acc)
    return pen


def pen_offset(tips0, p_WP0) -> np.ndarray:
    """The fixed offset p_VP (3,) that puts the pen tip at ``p_WP0`` (3,) for the grasp ``tips0`` (3, 3)."""
    origin, R = virtual_frame(*np.asarray(tips0, dtype=float))
    return R.T @ (np.asarray(p_WP0, dtype=float) - origin)


class PenKappa:
    """kappa(q): the pen tip (..., 3) for configurations (..., n_q), batched numpy.

    Calling it returns ``(pen (..., 3), tips (..., 3, 3))`` so that the decoder can also score
    the grasp (the fingertip distances) without a second pass; :meth:`pen` returns the pen only.
    Both are views of one fresh (12, n) array (one coordinate per contiguous row), new on every
    call. The evaluation reuses buffers bound to the object: do not call one instance from
    several threads at once.
    """

    def __init__(self, fk: BatchedTipKinematics, p_VP):
        if fk.tips != TRIPOD_TIPS:
            raise ValueError(f"kappa needs the tips {TRIPOD_TIPS}, got {fk.tips}")
        self.fk = fk
        self.p_VP = np.asarray(p_VP, dtype=float).reshape(3)

    def __call__(self, q):
        q = np.asarray(q, dtype=float)
        lead = q.shape[:-1]
        flat = self.fk._flat(q)
        out = self.fk._run(flat, self.p_VP)  # (9 + 3, n): tips, then the pen; returned as views
        pen = out[9:].T.reshape(lead + (3,))
        tips = np.moveaxis(out[:9].reshape(3, 3, -1), -1, 0).reshape(lead + (3, 3))
        return pen, tips

    def pen(self, q) -> np.ndarray:
        """(..., 3) the pen tips alone (m)."""
        return self(q)[0]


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
        """z of the writing plane in the world (m)."""
        return float(self.pen_tip0[2])

    @property
    def pen_length(self) -> float:
        """Distance from the virtual frame's origin to the pen tip, ``|p_VP|`` (m)."""
        return float(np.linalg.norm(self.p_VP))

    @property
    def plane(self) -> WritingPlane:
        """The writing plane through ``pen_tip0`` along ``plane_axes``."""
        return WritingPlane(self.pen_tip0, self.plane_axes)


def writing_hand(*, grasp=None, pen_tip=None) -> WritingHand:
    """Build the hand's kinematics from the model file (start-up; uses pydrake once).

    ``grasp`` (16,) defaults to :data:`~.model.DEFAULT_GRASP`; ``pen_tip`` (3,) [m], the pen's
    writing point at that grasp, to the physical pen's (:func:`~.grasp.tripod_geometry`, the world
    origin, on the paper). It fixes p_VP, the tip in the virtual frame, and the writing plane's height.
    """
    fk = BatchedTipKinematics.from_plant(model.hand_plant(), TRIPOD_TIPS)
    q0 = np.asarray(model.DEFAULT_GRASP if grasp is None else grasp, dtype=float).reshape(-1)
    if q0.shape != (fk.n_q,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"the grasp must hold {fk.n_q} finite joint angles")
    pen_tip0 = tripod_geometry().p_WTip if pen_tip is None else np.asarray(pen_tip, dtype=float).reshape(3)
    if not np.all(np.isfinite(pen_tip0)):
        raise ValueError("pen_tip must be finite")
    p_VP = pen_offset(fk.tip_positions(q0), pen_tip0)
    kappa = PenKappa(fk, p_VP)
    return WritingHand(
        fk=fk, kappa=kappa, q0=q0, active=tuple(model.WRITING_JOINTS), joint_names=fk.joint_names,
        lower=fk.lower, upper=fk.upper, p_VP=p_VP, pen_tip0=kappa.pen(q0), plane_axes=np.eye(3)[:, :2],
    )
