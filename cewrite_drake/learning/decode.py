"""Algorithm 2: decode a learned cost into joint trajectories through a black-box kappa.

The joint trajectories of the active joints are RBF expansions ``q_j(t) = Phi(t) beta_j``
(eq. 6); the cross-entropy method of :mod:`cewrite_drake.numerics.cem` searches the weights beta
with nullspace sampling (eqs. 7-8) that pins ``q(0)`` to the initial grasp for every sample.
The optimiser only sees costs: ``kappa`` is any callable that maps configurations
(N, T, n_q) to pen-tip positions (N, T, 3), optionally also returning contact points
(N, T, K, 3) (the fingertips) for the grasp term. Nothing here imports pydrake.

Cost of one trajectory (all terms are sums over time, which gives each RBF weight its local
credit: the part of the cost near its own centre):

* **letter**: ``sum_t C_t(x_t)`` with C the learned cost (eq. 3) of the cost model, where
  ``x_t`` is the pen tip mapped back into the letter's own units: the reference ``x_ref`` is
  scaled by ``s = letter_height / height(x_ref)`` (m per demo unit) and placed in the writing
  plane, starting where the pen tip of the initial grasp is. Q scales by 1 / s^2, so the letter
  cost is the same number in either unit system.
* **plane**: ``w_plane * (distance of the pen tip to the writing plane, mm)^2`` (the pen stays
  on the sheet);
* **grasp**: ``w_grasp * sum_pairs (change of the contact-point distance, mm)^2`` (a rigid
  grasp keeps its fingertip distances);
* **joint limits**: every q is clipped into ``[lower + margin, upper - margin]`` before kappa
  (so the decoded trajectory never leaves the limits), and the clipped amount is penalised by
  ``w_limit * (excess, rad)^2`` so that the search moves back inside.

The paper's initial trajectory is a straight line in joint space; with q(0) pinned and no
goal configuration known, that line is the constant grasp (all weights beta_j = q0_j).

Sampling directions (our addition, see :meth:`DecodingProblem.sampling_basis` and
:func:`_search`): with every joint sampled independently, nearly every perturbation of a
12-joint grasp breaks the fingertip distances or lifts the pen, and the CEM with N = 15
stalls at several mm of error. The proposal is therefore shaped per RBF centre from
central-difference probes of kappa (black-box evaluations only) at the current mean
trajectory, and re-shaped every ``stage_iterations`` iterations. ``constraint_std_ratio =
redundant_std_ratio = 1`` gives back the plain, independent sampling.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
from tqdm import tqdm

from .. import __version__
from ..artifacts import JOINT_TRAJECTORY_KIND, CostModel, JointTrajectory
from ..numerics.cem import minimize
from ..numerics.fields import check_fields, integer, non_negative, one_of, positive, real
from ..numerics.frames import WritingPlane
from ..numerics.nullspace import LinearConstraints
from ..numerics.threads import one_blas_thread
from ..numerics.rbf import RBFBasis
from ..errors import UserError



@dataclass(frozen=True)
class DecodeSettings:
    """Settings of :func:`decode` (defaults are the project's defaults).

    Attributes:
        samples: CEM samples per iteration (paper: N = 15).
        iterations: CEM iterations (paper: 1000).
        n_basis: RBF features per active joint.
        rbf_width: Gaussian width in units of the centre spacing.
        initial_std: initial CEM standard deviation of every weight (rad).
        sigma_floor: smallest standard deviation (rad) the proposal keeps.
        temperature: h of the soft weights (best/worst weight ratio e^h).
        smoothing: update smoothing factor in (0, 1].
        letter_height: height of the written letter (m); x_ref is scaled to it.
        plane_weight: cost per mm^2 of pen-tip distance to the writing plane, per time step.
        grasp_weight: cost per mm^2 of change of each contact-point distance, per time step.
        limit_weight: cost per rad^2 of a joint beyond its margin, per time step.
        limit_margin: distance (rad) kept from every joint limit.
        local_credit: score each weight by the cost near its RBF centre (else one scalar).
        stage_iterations: iterations between re-shapings of the sampling directions along
            the current mean trajectory (0: shape once, at the grasp).
        constraint_std_ratio: sampling shape (see :meth:`DecodingProblem.sampling_basis`): the
            standard deviation along joint directions that change the grasp distances or the
            pen's height, relative to those that move the pen in the plane.
        redundant_std_ratio: the same for directions that change neither (the hand's
            redundancy). Both 1: every joint sampled independently (the plain Algorithm 2).
        seed: seed of the CEM draws (a non-negative integer, as numpy's generators need).
    """

    samples: int = 15
    iterations: int = 1000
    n_basis: int = 15
    rbf_width: float = 1.0
    initial_std: float = 0.05
    sigma_floor: float = 1e-3
    temperature: float = 10.0
    smoothing: float = 0.5
    letter_height: float = 0.02
    plane_weight: float = 10.0
    grasp_weight: float = 3.0
    limit_weight: float = 100.0
    limit_margin: float = 0.02
    local_credit: bool = True
    stage_iterations: int = 10
    constraint_std_ratio: float = 0.1
    redundant_std_ratio: float = 0.1
    seed: int = 0

    def __post_init__(self):
        check_fields(self, _DECODE_RULES)


#: The rule of every field of :class:`DecodeSettings`.
_DECODE_RULES = {
    "samples": integer(2),
    "iterations": integer(1),
    "n_basis": integer(2),
    "rbf_width": positive(),
    "initial_std": positive(),
    "sigma_floor": non_negative(),
    "temperature": non_negative(),
    "smoothing": real(0, 1, low_open=True),
    "letter_height": real(0, 1.0, low_open=True),  # [m]: no hand here writes a letter a metre tall
    "plane_weight": non_negative(),
    "grasp_weight": non_negative(),
    "limit_weight": non_negative(),
    "limit_margin": non_negative(),
    "local_credit": one_of(True, False),
    "stage_iterations": integer(0),
    "constraint_std_ratio": positive(),
    "redundant_std_ratio": positive(),
    "seed": integer(0),  # numpy's generators take non-negative integers only
}


class DecodingProblem:
    """The decoding cost as a vectorised function of the RBF weights (N, P).

    Parameter layout: ``beta = [beta_j0 (M), beta_j1 (M), ...]`` for the active joints in the
    order of ``active``; ``q_j(t) = Phi(t) beta_j``.

    Evaluation writes into buffers kept per batch size N (a few sizes), so a call allocates
    little more than what it returns; everything the public methods return is a new array of
    the caller's. Not for concurrent use from several threads.

    Args:
        cost: the learned cost model (x_ref, q_local in demo units).
        kappa: ``kappa(q (N, T, n_q)) -> pen (N, T, 3)`` or ``(pen, contacts (N, T, K, 3))``.
        q0: (n_q,) the initial grasp; inactive joints stay there.
        active: indices of the decoded joints.
        lower, upper: (n_q,) joint limits (rad).
        plane: the writing plane (its origin must be kappa(q0)'s pen tip for a pinned start).
        settings: decode settings.
    """

    def __init__(self, cost: CostModel, kappa: Callable, *, q0, active, lower, upper,
                 plane: WritingPlane, settings: DecodeSettings):
        self.settings = settings
        self.kappa = kappa
        self.q0 = np.asarray(q0, dtype=float).reshape(-1)
        self.active = np.asarray(active, dtype=int).reshape(-1)
        self.lower = np.asarray(lower, dtype=float).reshape(-1)
        self.upper = np.asarray(upper, dtype=float).reshape(-1)
        n_q = self.q0.size
        if self.lower.size != n_q or self.upper.size != n_q:
            raise ValueError("q0, lower and upper must have the same length")
        if self.active.size == 0 or len(set(self.active.tolist())) != self.active.size:
            raise ValueError("active must name distinct joints")
        if np.any(self.active < 0) or np.any(self.active >= n_q):
            raise ValueError(f"active joint indices must lie in [0, {n_q})")
        m = settings.limit_margin
        self.q_lo = self.lower + m
        self.q_hi = self.upper - m
        if np.any(self.q0 < self.q_lo - 1e-12) or np.any(self.q0 > self.q_hi + 1e-12):
            raise UserError("the initial grasp q0 lies outside the joint limits minus their margin")
        self.plane = plane
        self.t = np.asarray(cost.t, dtype=float)
        self.x_ref = np.asarray(cost.x_ref, dtype=float)
        self.q_local = np.asarray(cost.q_local, dtype=float)
        self.frames = cost.principal_frames()  # the axes of q_local (tangent, normal for local-diagonal)
        height = float(np.ptp(self.x_ref[:, 1]))
        if not height > 0:
            raise UserError("the cost model's x_ref has no height to scale")
        self.scale = settings.letter_height / height  # m per demo unit
        self.reference = plane.origin + self.scale * (self.x_ref - self.x_ref[0]) @ plane.axes.T  # (T, 3)
        pen0, contacts0 = self._kappa(np.broadcast_to(self.q0, (1, 1, n_q)))
        self.pen0 = pen0[0, 0]
        gap = float(np.linalg.norm(self.pen0 - plane.origin))
        if gap > 1e-6:
            raise ValueError(f"the pen tip of q0 is {gap * 1e3:.3f} mm from the plane origin; the letter must start there")
        self.pairs = []
        self.distances0 = np.zeros(0)
        if contacts0 is not None:
            K = contacts0.shape[-2]
            self.pairs = [(a, b) for a in range(K) for b in range(a + 1, K)]
            self.distances0 = np.array([np.linalg.norm(contacts0[0, 0, a] - contacts0[0, 0, b]) for a, b in self.pairs])
        M = settings.n_basis
        self.basis = RBFBasis(M, settings.rbf_width)
        self.phi = self.basis.features(self.t)  # (T, M)
        J = self.active.size
        self.n_params = J * M
        C = np.zeros((J, self.n_params))
        phi0 = self.phi[0]
        for k in range(J):
            C[k, k * M:(k + 1) * M] = phi0
        self.constraints = LinearConstraints(C, self.q0[self.active])
        self.credit = np.tile(self.phi, (1, J))  # (T, P): weight (j, m) sees basis m's window
        self._phi_T = self.phi.T  # (M, T)
        self._lo_active = self.q_lo[self.active][:, None]  # (J, 1) rad
        self._hi_active = self.q_hi[self.active][:, None]
        # Weights inside [q_lo + eps, q_hi - eps] give paths inside [q_lo, q_hi]: the rows of
        # Phi are non-negative and sum to 1 +- delta, so |Phi beta - clip(Phi beta)| can only come
        # from delta and the rounding of the M-term sums (gamma_M max|beta| at most); eps is
        # 1e-9 rad per rad of the limits' size, many orders above those. _inner: the bounds
        # (J, 1) of the weights (J, M) of every sample, or None when Phi does not qualify.
        delta = float(np.max(np.abs(self.phi.sum(axis=1) - 1.0)))
        gamma = 2.0 * M * np.finfo(float).eps
        self._inner = None
        if np.all(self.phi >= 0.0) and delta + gamma < 1e-12:
            eps = 1e-9 * np.maximum(1.0, np.maximum(np.abs(self.q_lo), np.abs(self.q_hi)))[self.active]
            self._inner = (self._lo_active + eps[:, None], self._hi_active - eps[:, None])
        # Runs of consecutive configuration indices in ``active``: (columns of q, rows of beta's joints).
        self._runs = []
        k = 0
        while k < J:
            e = k + 1
            while e < J and self.active[e] == self.active[e - 1] + 1:
                e += 1
            self._runs.append((slice(int(self.active[k]), int(self.active[e - 1]) + 1), slice(k, e)))
            k = e
        # The cost's constants as contiguous rows (see _evaluate).
        self._origin_rows = plane.origin[:, None, None]  # (3, 1, 1) m
        self._axes_rows = np.ascontiguousarray(plane.axes.T)  # (2, 3)
        self._x_ref0 = self.x_ref[0].copy()  # (2,) demo units
        self._x_ref_rows = np.ascontiguousarray(self.x_ref.T)  # (2, T)
        self._frame_rows = tuple(np.ascontiguousarray(f.T) for f in self.frames)  # tangent, normal (2, T)
        self._q_local_rows = np.ascontiguousarray(self.q_local.T)  # (2, T)
        self._workspaces = {}  # N -> _Workspace, most recently used last (a few sizes kept)

    # -------------------------------------------------------------- parameterisation

    def initial_beta(self) -> np.ndarray:
        """(P,) the constant trajectory at the grasp (rows of Phi sum to one)."""
        return np.repeat(self.q0[self.active], self.settings.n_basis)

    def joint_paths(self, beta):
        """Joint trajectories of the weights ``beta`` (N, P) (or (P,): N = 1).

        Returns:
            (q (N, T, n_q) rad, clipped into the limits' margin, the inactive joints at q0;
            excess (N, T) rad^2, the sum over joints of the squared clipped amount), both new
            arrays of the caller's.
        """
        q, excess, _ = self._joint_paths(beta)
        return q.copy(), excess.copy()

    def _workspace(self, N: int) -> "_Workspace":
        """The buffers of batch size N (made at the first call with that N, a few sizes kept)."""
        work = self._workspaces.pop(N, None)
        if work is None:
            work = _Workspace(N, self.t.size, self.active.size, self.q0)
        self._workspaces[N] = work
        while len(self._workspaces) > 4:
            self._workspaces.pop(next(iter(self._workspaces)))
        return work

    def _joint_paths(self, beta):
        """:meth:`joint_paths` into the workspace of N: ``(q, excess, workspace)``, where q and
        excess are the workspace's buffers, overwritten by the next call with the same N."""
        beta = np.atleast_2d(np.asarray(beta, dtype=float))
        N = beta.shape[0]
        J, M = self.active.size, self.settings.n_basis
        w = self._workspace(N)
        weights = beta.reshape(N, J, M)
        # (N J, M) @ (M, T): one BLAS product for the population, rows (n, j) of (N, J, T).
        np.matmul(weights.reshape(N * J, M), self._phi_T, out=w.raw.reshape(N * J, -1))
        if self._inner is not None and np.all(weights >= self._inner[0]) and np.all(weights <= self._inner[1]):
            # Every weight lies inside its joint's margin by more than the rounding of Phi beta
            # (see __init__), so no q needs clipping: clipped = raw and excess = 0, exactly.
            clipped = w.raw
            w.excess.fill(0.0)
        else:
            clipped = np.maximum(w.raw, self._lo_active, out=w.clipped)
            np.minimum(clipped, self._hi_active, out=clipped)
            d = np.subtract(w.raw, clipped, out=w.raw)  # the clipped amount (the raw paths are done)
            np.einsum("njt,njt->nt", d, d, out=w.excess)
        # Active joints into their columns of q (the others hold q0 since the buffer was made).
        for columns, rows in self._runs:
            np.copyto(w.q[:, :, columns], clipped[:, rows, :].transpose(0, 2, 1))
        return w.q, w.excess, w

    def _kappa(self, q):
        out = self.kappa(q)
        if isinstance(out, tuple):
            pen, contacts = out
            return np.asarray(pen, dtype=float), np.asarray(contacts, dtype=float)
        return np.asarray(out, dtype=float), None

    def sampling_basis(self, q=None, step: float = 1e-6) -> np.ndarray:
        """(C, J, J) joint-space directions A_c in which weights are sampled near configurations q (C, n_q).

        ``q`` defaults to the grasp (C = 1). Probes kappa by central differences at each
        configuration (2 J black-box evaluations each; nothing of kappa's inside is used) for
        two Jacobians: G of the quantities the task keeps constant (the pen tip's height over
        the plane, the contact-point distances) and H of the pen tip's position in the plane.
        A's columns are unit joint-space directions in three groups: G's row space, scaled by
        ``constraint_std_ratio``; the directions in G's nullspace that move the pen in the
        plane (H restricted to that nullspace), unscaled; the rest (motions that change
        nothing to first order), scaled by ``redundant_std_ratio``. This shapes the sampling
        covariance Sigma_beta of Algorithm 2 the way nullspace sampling (eqs. 7-8) does, but
        softly, because these constraints are only linear near q; the penalties hold them.
        """
        J = self.active.size
        s = self.settings
        q = self.q0[None, :] if q is None else np.atleast_2d(np.asarray(q, dtype=float))
        Cn = q.shape[0]
        if s.constraint_std_ratio == 1.0 and s.redundant_std_ratio == 1.0:
            return np.repeat(np.eye(J)[None], Cn, axis=0)
        probes = np.repeat(q[:, None, :], 2 * J, axis=1)  # (C, 2J, n_q)
        for k, j in enumerate(self.active):
            probes[:, 2 * k, j] += step
            probes[:, 2 * k + 1, j] -= step
        pen, contacts = self._kappa(probes)
        d = pen - self.plane.origin  # (C, 2J, 3)
        values = [d @ self.plane.normal]
        if contacts is not None:
            for a, b in self.pairs:
                values.append(np.linalg.norm(contacts[:, :, a] - contacts[:, :, b], axis=-1))
        values = np.stack(values, axis=-1)  # (C, 2J, c)
        xy = d @ self.plane.axes  # (C, 2J, 2)
        out = np.empty((Cn, J, J))
        for c in range(Cn):
            G = ((values[c, 0::2] - values[c, 1::2]) / (2 * step)).T  # (c, J)
            H = ((xy[c, 0::2] - xy[c, 1::2]) / (2 * step)).T  # (2, J)
            _, sg, vt = np.linalg.svd(G, full_matrices=True)
            rank = int(np.sum(sg > 1e-8 * max(sg[0], 1e-300))) if sg.size else 0
            rows, null = vt[:rank].T, vt[rank:].T
            _, sh, wt = np.linalg.svd(H @ null, full_matrices=True)
            k = int(np.sum(sh > 1e-8 * max(sh[0], 1e-300))) if sh.size else 0
            out[c] = np.hstack([rows * s.constraint_std_ratio, null @ wt[:k].T, null @ wt[k:].T * s.redundant_std_ratio])
        return out

    # ------------------------------------------------------------------------ cost

    def terms(self, beta) -> dict[str, np.ndarray]:
        """Per-time cost terms of the weights ``beta`` (N, P) (or (P,): N = 1), in new arrays.

        Returns:
            ``letter``, ``plane``, ``grasp``, ``limit``: (N, T) cost per time step;
            ``pen``: (N, T, 3) pen tips (m); ``contacts``: (N, T, K, 3) contact points (m) or
            None; ``q``: (N, T, n_q) joint paths (rad), as :meth:`joint_paths`.
        """
        w, q, pen, contacts = self._evaluate(beta, fresh_q=True)
        return {"letter": w.letter.copy(), "plane": w.plane.copy(), "grasp": w.grasp.copy(),
                "limit": w.limit.copy(), "pen": pen, "contacts": contacts, "q": q}

    def local_cost(self, beta) -> np.ndarray:
        """(N, T) total cost per time step (a new array)."""
        return self._evaluate(beta)[0].local.copy()

    def __call__(self, beta):
        """``(J (N,), per-weight local cost (N, P))`` (or J alone without local credit), new arrays."""
        local = self._evaluate(beta)[0].local
        total = local.sum(axis=1)
        if not self.settings.local_credit:
            return total
        return total, local @ self.credit

    def _evaluate(self, beta, fresh_q: bool = False):
        """The cost terms of ``beta`` into the workspace of N: ``(workspace, q, pen, contacts)``.

        The workspace's ``letter``, ``plane``, ``grasp``, ``limit`` and their sum ``local``
        (N, T) are overwritten by the next call with the same N. ``q`` is the workspace's
        buffer too, unless ``fresh_q`` (then a copy, and so is anything kappa returns that
        views its input). The terms are the module doc's formulas, computed on one contiguous
        row per coordinate and operation for operation as written there (the same roundings;
        the pen's plane coordinates are one 3-term product per row, exact for planes whose
        axes are coordinate axes).
        """
        q, excess, w = self._joint_paths(beta)
        if fresh_q:
            q = q.copy()
        pen, contacts = self._kappa(q)
        s = self.settings
        # Pen tip from the plane origin, one row per coordinate (3, N, T), m; then its in-plane
        # coordinates u, v (rows of axes^T d) and its height h (d . normal).
        d = np.subtract(pen.transpose(2, 0, 1), self._origin_rows, out=w.d)
        np.matmul(self._axes_rows, d.reshape(3, -1), out=w.uvh[:2].reshape(2, -1))
        u, v, h = w.uvh
        np.matmul(d.transpose(1, 2, 0), self.plane.normal, out=h)
        A, B = w.tmp
        # letter, eq. (3) as numerics.cost.local_costs computes it: the pen tip in demo units,
        # x = x_ref[0] + (u, v) / s, e = x - x_ref, a = e . u1, b = e . u2 (principal_frames),
        # C = q_tan a a + q_nor b b.
        for c, row in enumerate((u, v)):
            np.divide(row, self.scale, out=row)
            np.add(row, self._x_ref0[c], out=row)
            np.subtract(row, self._x_ref_rows[c], out=row)
        tangent, normal = self._frame_rows
        np.multiply(u, tangent[0], out=A)
        np.multiply(v, tangent[1], out=B)
        np.add(A, B, out=A)  # a
        np.multiply(u, normal[0], out=B)
        np.multiply(v, normal[1], out=u)
        np.add(B, u, out=B)  # b
        np.multiply(self._q_local_rows[0], A, out=w.letter)
        np.multiply(w.letter, A, out=w.letter)
        np.multiply(self._q_local_rows[1], B, out=u)
        np.multiply(u, B, out=u)
        np.add(w.letter, u, out=w.letter)
        # plane: w_plane (h in mm)^2.
        np.multiply(h, 1e3, out=h)
        np.multiply(h, h, out=w.plane)
        np.multiply(w.plane, s.plane_weight, out=w.plane)
        # grasp: w_grasp sum_pairs ((|c_a - c_b| - d0) in mm)^2.
        w.grasp.fill(0.0)
        if contacts is not None and self.pairs:
            for (a, b), d0 in zip(self.pairs, self.distances0):
                for k in range(3):
                    np.subtract(contacts[..., a, k], contacts[..., b, k], out=A)
                    if k == 0:
                        np.multiply(A, A, out=B)
                    else:
                        np.multiply(A, A, out=A)
                        np.add(B, A, out=B)
                np.sqrt(B, out=B)
                np.subtract(B, d0, out=B)
                np.multiply(B, 1e3, out=B)
                np.multiply(B, B, out=B)
                np.add(w.grasp, B, out=w.grasp)
            np.multiply(w.grasp, s.grasp_weight, out=w.grasp)
        # limit: w_limit (excess, rad)^2.
        np.multiply(excess, s.limit_weight, out=w.limit)
        np.add(w.letter, w.plane, out=w.local)
        np.add(w.local, w.grasp, out=w.local)
        np.add(w.local, w.limit, out=w.local)
        return w, q, pen, contacts


class _Workspace:
    """Buffers of :class:`DecodingProblem` for one batch size N (T time steps, J active joints).

    ``raw``, ``clipped`` (N, J, T): the active joints' paths (rad) before and after clipping
    (when a weight came near a limit; ``raw`` then holds the clipped amount); ``excess``
    (N, T) rad^2; ``q`` (N, T, n_q) rad, made holding q0 everywhere: only the active joints'
    columns are written afterwards;
    ``d``, ``uvh`` (3, N, T): the pen tip from the plane origin (m) and its plane coordinates,
    one row per coordinate; ``tmp`` (2, N, T) scratch; the cost terms ``letter``, ``plane``,
    ``grasp``, ``limit`` and their sum ``local`` (N, T).
    """

    def __init__(self, N: int, T: int, J: int, q0: np.ndarray):
        self.raw = np.empty((N, J, T))
        self.clipped = np.empty((N, J, T))
        self.excess = np.empty((N, T))
        self.q = np.empty((N, T, q0.size))
        self.q[...] = q0
        self.d = np.empty((3, N, T))
        self.uvh = np.empty((3, N, T))
        self.tmp = np.empty((2, N, T))
        self.letter, self.plane, self.grasp, self.limit, self.local = np.empty((5, N, T))


def decode(
    cost: CostModel,
    kappa: Callable,
    *,
    q0,
    active,
    lower,
    upper,
    plane: WritingPlane,
    joint_names,
    settings: DecodeSettings = DecodeSettings(),
    duration: float | None = None,
    progress: bool = False,
    meta: dict | None = None,
) -> JointTrajectory:
    """Run Algorithm 2 (``settings.iterations`` CEM iterations) and return the decoded motion.

    Args:
        cost: the learned cost of the letter (finite: a CostModel validates itself when made or loaded).
        kappa: the black box, see :class:`DecodingProblem`.
        q0, active, lower, upper, plane: see :class:`DecodingProblem`.
        joint_names: (n_q,) names stored with q.
        settings: decode settings (seeded by ``settings.seed``).
        duration: writing time (s) of the letter; default: the demos' duration from the cost
            model's ``meta['dt']`` (T - 1) dt, else 5 s.
        progress: show a tqdm progress bar.
        meta: extra JSON-able entries for the artifact's meta (robot, scene, ...).
    """
    start = time.perf_counter()
    problem = DecodingProblem(cost, kappa, q0=q0, active=active, lower=lower, upper=upper, plane=plane, settings=settings)
    rng = np.random.default_rng(settings.seed)
    # One BLAS thread: the products here are small, and threads only contend on a shared machine.
    with one_blas_thread():
        beta, history, mean_history, evaluations = _search(problem, rng, progress)
    terms = problem.terms(beta[None])
    q = terms["q"][0]
    pen = terms["pen"][0]
    contacts = terms["contacts"][0] if terms["contacts"] is not None else np.zeros((len(q), 0, 3))
    elapsed = time.perf_counter() - start
    if duration is None:
        dt = cost.meta.get("dt") if isinstance(cost.meta, dict) else None
        duration = (len(problem.t) - 1) * float(dt) if isinstance(dt, (int, float)) and dt > 0 else 5.0
    t = problem.t * float(duration)
    metrics = trajectory_metrics(pen, problem.reference, contacts, q, problem.lower, problem.upper, problem.plane,
                                 letter_height=settings.letter_height, pairs=problem.pairs, distances0=problem.distances0)
    info = {
        "kind": JOINT_TRAJECTORY_KIND,
        "settings": asdict(settings),
        "package_version": __version__,
        "elapsed_seconds": elapsed,
        "evaluations": evaluations,
        "final_cost": float(mean_history[-1]),
        "initial_cost": float(problem.local_cost(problem.initial_beta()[None]).sum()),
        "final_cost_terms": {k: float(terms[k][0].sum()) for k in ("letter", "plane", "grasp", "limit")},
        "letter_height_m": settings.letter_height,
        "scale_m_per_unit": problem.scale,
        "letter_width_m": float(np.ptp(cost.x_ref[:, 0]) * problem.scale),
        "active_joints": problem.active.tolist(),
        "q0": problem.q0.tolist(),
        "lower": problem.lower.tolist(),
        "upper": problem.upper.tolist(),
        "plane_origin": problem.plane.origin.tolist(),
        "plane_axes": problem.plane.axes.tolist(),
        "contact_distances0_m": problem.distances0.tolist(),
        "cost_source": cost.meta.get("source") if isinstance(cost.meta, dict) else None,
        "metrics": metrics,
    }
    info.update(meta or {})
    return JointTrajectory(
        t=t, q=q, joint_names=np.asarray(joint_names, dtype=str), pen_tip=pen, reference=problem.reference,
        contacts=contacts, cost_history=history, mean_cost_history=mean_history, meta=info,
    )


def _search(problem: DecodingProblem, rng: np.random.Generator, progress: bool):
    """The CEM over beta, in stages of ``settings.stage_iterations`` iterations.

    Each stage samples z with ``beta_m = base_m + A_m z_m`` per RBF centre m, where A_m is
    :meth:`DecodingProblem.sampling_basis` at the current mean trajectory's configuration at
    that centre's time; q(0) = q0 stays exact because z is confined to the nullspace of
    ``sum_m Phi_m(0) A_m z_m = 0`` (eqs. 7-8). Between stages the mean is kept and the
    diagonal proposal is carried over into the new directions (the diagonal of
    ``A_new^-1 A_old diag(sigma^2) A_old^T A_new^-T``). One stage of all iterations with the
    basis at the grasp is the plain shaped-covariance CEM.

    Returns:
        (beta (P,), cost_history (iterations, N), mean_cost_history (iterations,), evaluations).
    """
    s = problem.settings
    J, M = problem.active.size, s.n_basis
    beta = problem.constraints.project(problem.initial_beta())
    centres = np.clip(np.searchsorted(problem.t, problem.basis.centers), 0, problem.t.size - 1)
    history = np.empty((s.iterations, s.samples))
    mean_history = np.empty(s.iterations)
    cov_beta = None  # (M, J, J): the previous stage's proposal per centre, in joint space
    done, evaluations = 0, 0
    bar = None
    if progress:
        bar = tqdm(total=s.iterations, desc="decode (CEM)", leave=False, dynamic_ncols=True)
    try:
        while done < s.iterations:
            n_it = min(s.stage_iterations or s.iterations, s.iterations - done)
            q_mean, _ = problem.joint_paths(beta[None])
            A = problem.sampling_basis(q_mean[0, centres])  # (M, J, J)
            A_inv = np.linalg.inv(A)
            if cov_beta is None:
                sigma = np.full((J, M), s.initial_std)
            else:
                # cov_z,m = A_m^-1 cov_beta,m A_m^-T; keep its diagonal.
                sigma = np.sqrt(np.maximum(_cov_in(A_inv, cov_beta), 0.0))
            C = np.zeros((J, J * M))
            phi0 = problem.phi[0]
            for m in range(M):
                C[:, m::M] = phi0[m] * A[m]
            zero_start = LinearConstraints(C, np.zeros(J))
            base = beta.copy()

            def to_beta(z, base=base, A=A):
                z = np.atleast_2d(z).reshape(-1, J, M)
                return base + np.einsum("mjk,nkm->njm", A, z).reshape(len(z), J * M)

            def objective(z, to_beta=to_beta):
                return problem(to_beta(z))

            def record(i, samples, costs, opt, offset=done):
                history[offset + i] = costs
                if bar is not None:
                    bar.update(1)

            result = minimize(
                objective, np.zeros(problem.n_params), np.maximum(sigma.reshape(-1), s.sigma_floor),
                iterations=n_it, rng=rng, n_samples=s.samples, temperature=s.temperature,
                smoothing=s.smoothing, covariance="diagonal", sigma_floor=s.sigma_floor,
                projector=zero_start.projector(), callback=record,
            )
            mean_history[done:done + n_it] = result.history
            evaluations += result.evaluations
            beta = to_beta(result.x)[0]
            var_z = (result.std.reshape(J, M)) ** 2  # (k, m)
            cov_beta = np.einsum("mjk,km,mlk->mjl", A, var_z, A)  # (M, J, J)
            done += n_it
            if bar is not None and math.isfinite(result.fun):
                bar.set_postfix(cost=f"{result.fun:.4g}")
    finally:
        if bar is not None:
            bar.close()
    return beta, history, mean_history, evaluations


def _cov_in(A_inv, cov_beta):
    """(J, M) diagonal of ``A_m^-1 cov_m A_m^-T`` for every centre m."""
    return np.einsum("mkj,mjl,mkl->km", A_inv, cov_beta, A_inv)


def trajectory_metrics(pen, reference, contacts, q, lower, upper, plane: WritingPlane, *, letter_height,
                       pairs=(), distances0=()) -> dict:
    """Errors of a pen path (T, 3) against the reference (T, 3), in mm and counts.

    ``pen_rmse_mm``: RMS of the in-plane distance to the reference at equal times;
    ``pen_rmse_fraction``: that over the letter height; ``plane_error_max_mm``: the largest
    distance to the writing plane; ``grasp_distance_error_mm``: the largest change of a
    contact-point distance; ``joint_limit_violations``: samples x joints outside the limits.
    """
    pen = np.asarray(pen, dtype=float)
    reference = np.asarray(reference, dtype=float)
    d = pen - reference
    in_plane = d @ plane.axes
    rmse = float(np.sqrt(np.mean(np.sum(in_plane**2, axis=-1))))
    height = (pen - plane.origin) @ plane.normal
    grasp = 0.0
    contacts = np.asarray(contacts, dtype=float)
    for (a, b), d0 in zip(pairs, distances0):
        dist = np.linalg.norm(contacts[:, a] - contacts[:, b], axis=-1)
        grasp = max(grasp, float(np.max(np.abs(dist - d0))))
    q = np.asarray(q, dtype=float)
    violations = int(np.sum((q < np.asarray(lower) - 1e-9) | (q > np.asarray(upper) + 1e-9)))
    return {
        "pen_rmse_mm": rmse * 1e3,
        "pen_rmse_fraction": rmse / letter_height,
        "pen_max_error_mm": float(np.max(np.linalg.norm(in_plane, axis=-1))) * 1e3,
        "plane_error_max_mm": float(np.max(np.abs(height))) * 1e3,
        "grasp_distance_error_mm": grasp * 1e3,
        "joint_limit_violations": violations,
    }
