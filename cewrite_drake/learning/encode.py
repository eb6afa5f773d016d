"""Algorithm 1: learn the reference trajectory and the local-frame weights Q_t from demos.

theta = (RBF weights of x_ref, RBF weights of log q_1 and log q_2 and, for the ``local-full``
precision, of the angle phi of the principal axes from x_ref's tangent):
``Q_t = R(theta_t + phi_t) diag(q_1, q_2) R(theta_t + phi_t)^T``. The paper's ``local-diagonal``
model is phi = 0 (q_1, q_2 = q_tan, q_nor); an angle lets the precision follow demos that
spread obliquely to the tangent at a fixed phase, instead of bending x_ref until its frame lines
up with the spread. The start and end of
x_ref are pinned to the demos' mean start and end by nullspace sampling; the log-weights are
clipped per time step into a band (the demos' spread goes to zero where they all meet: the
LASA demos all end at one point). The negative log-likelihood (eq. 9) of the demos under the
Boltzmann distribution ``exp(-J) / Z`` is minimised by the cross-entropy method of
:mod:`cewrite_drake.numerics.cem`, with local credit: the NLL is a sum over time, and each RBF
weight is scored by the part of it near its own centre.

Everything is computed in normalised coordinates (demos centred and divided by one scale s,
so that the paper's initial variance 0.05 has a meaning); results are returned in the demos'
units (Q scales by 1 / s^2).
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from dataclasses import asdict, dataclass

import numpy as np
from tqdm import tqdm

from .. import __version__
from ..artifacts import CostModel
from ..numerics.cem import minimize
from ..numerics.cost import PRECISION_MODELS, log_partition_closed_form
from ..numerics.fields import check_fields, integer, non_negative, one_of, positive, real
from ..numerics.covariance import demo_covariance, regularised_covariance, select_diagonal_shrinkage
from ..numerics.frames import local_to_global, principal_axes, tangent_normal
from ..numerics.nullspace import LinearConstraints
from ..numerics.threads import one_blas_thread
from ..numerics.rbf import RBFBasis
from .data import Demos
from ..errors import UserError

PARTITIONS = ("closed-form", "sampled")
#: ``diagonal_shrinkage`` chosen per letter by leave-one-demo-out on the training demos
#: (:func:`~cewrite_drake.numerics.covariance.select_diagonal_shrinkage`) among these candidates.
#: 0 (a full covariance with no pull toward the frame) is not one: where six demos barely spread
#: along one axis, the angle of their covariance is noise, and a precision turned by that angle
#: puts the huge weight of the unsampled axis on directions a few degrees off it (the synthetic
#: particle's noisy window; docs/method.md).
SELECTED = "leave-one-out"
DIAGONAL_SHRINKAGE_CANDIDATES = (0.25, 0.5, 0.75, 1.0)
#: With fewer than three demos there is nothing to hold out: this value instead.
DIAGONAL_SHRINKAGE_FEW_DEMOS = 0.5
#: What ``None`` in the covariance settings means for each precision model: the paper's model
#: sees the demos' own per-step covariance; local-full's window and inflation were chosen by
#: held-out likelihood on the LASA leave-one-out benchmark, its diagonal shrinkage is chosen per
#: letter from the training demos alone (reports/loo_results.md, docs/method.md).
PRECISION_DEFAULTS = {
    "local-diagonal": {"covariance_window": 1, "shrinkage": 0.0, "diagonal_shrinkage": 0.0, "variance_inflation": 1.0},
    "local-full": {"covariance_window": 51, "shrinkage": 0.0, "diagonal_shrinkage": SELECTED, "variance_inflation": 1.4},
}
OPTIMIZERS = ("cem", "cma")
STARTS = ("line", "closed-form")
START_DEFAULTS = {"local-diagonal": "line", "local-full": "closed-form"}
INITIAL_VARIANCE = {"line": 0.05, "closed-form": 5e-4}


@dataclass(frozen=True)
class EncodeSettings:
    """Settings of :func:`encode` (defaults are the project's defaults).

    Attributes:
        n_basis_ref: RBF features per coordinate of x_ref.
        precision: ``"local-diagonal"`` (the paper: Q_t diagonal in x_ref's tangent/normal
            frame) or ``"local-full"`` (principal axes at a learned angle phi_t from the tangent).
        n_basis_weight: RBF features for each of log q_1, log q_2 (and phi for local-full).
        rbf_width: Gaussian width in units of the centre spacing (both bases).
        iterations: CEM iterations.
        samples: CEM samples per iteration (N).
        temperature: h of the soft weights (best/worst weight ratio e^h).
        smoothing: update smoothing factor in (0, 1].
        start: the CEM's start: ``"line"`` (the paper's: x_ref a straight line from the mean start
            to the mean end, constant weights) or ``"closed-form"`` (x_ref the demos' mean and the
            weights and angle of the regularised covariance, fitted by the RBF bases: the
            likelihood's optimum for x_ref = mean, which the CEM then refines). ``None``: the
            precision model's (``START_DEFAULTS``: local-diagonal "line", local-full "closed-form").
        initial_variance: initial CEM variance of the x_ref weights, normalised units (paper: 0.05
            from the line). ``None``: 0.05 from the line, 5e-4 from the closed form (the CEM refines
            x_ref around the demos' mean; from the line with 0.05 it settles on a worse NLL and an
            x_ref further from a held-out demo than the mean is; docs/method.md).
        initial_log_weight_std: initial CEM standard deviation of the log-weight RBF weights.
        initial_angle_std: initial CEM standard deviation of the angle's RBF weights (rad).
        covariance_window: odd number of time steps whose demo deviations are pooled into the
            covariance the likelihood sees at each step (1: the step alone, the paper). Six demos
            give a noisy per-step covariance; neighbouring steps share most of their spread.
        shrinkage: alpha in [0, 1]: that covariance is shrunk toward its isotropic part,
            ``(1 - alpha) S_t + alpha tr(S_t) / 2 I`` (Ledoit-Wolf style; 0: none, the paper).
            The smallest eigenvalue of a covariance from a few demos is biased low; a held-out
            demo off the training demos' line then pays for it.
            ``None`` (these three): the precision model's value in ``PRECISION_DEFAULTS``.
        diagonal_shrinkage: beta in [0, 1]: the likelihood's covariance is further shrunk toward
            its diagonal in the (tangent, normal) frame of the demos' mean, i.e. toward the paper's
            model family: ``(1 - beta) S_t + beta D_t``. A fixed target (not x_ref's frame, which
            moves with each sample): x_ref gains nothing by bending. ``"leave-one-out"`` (the
            local-full default): chosen per letter among ``DIAGONAL_SHRINKAGE_CANDIDATES`` by the
            median held-out log-likelihood of each training demo under the closed-form local-full
            estimate of the others (the window, shrinkage and inflation above, the variance floor
            below); recorded in the artifact's ``meta["covariance_selection"]``.
        variance_inflation: c > 0 multiplying that covariance (1: the paper's ML of the
            training demos; (D + 1) / (D - 1) = 1.4 for six demos is the variance of a new demo
            about the sample mean, with the unbiased covariance estimate).
        min_std_fraction: smallest standard deviation a weight may express, as a fraction of
            the letter's scale (bounds log q from above: q <= 1 / (2 (fraction s)^2)).
        max_std_fraction: largest one (bounds log q from below).
        partition: ``"closed-form"`` (exact log Z, footnote 1) or ``"sampled"`` (eq. 9, K
            trajectories from a proposal around the demos, demos included in the sample set).
        partition_samples: K of the sampled partition.
        proposal_scale: the sampled proposal's standard deviation over the demos' one.
        local_credit: score each parameter by the local NLL (else one scalar for all).
        optimizer: ``"cem"`` (ours) or ``"cma"`` (pycma's separable CMA-ES, same budget).
        seed: seed of every random draw (CEM samples, partition samples), a non-negative integer.
    """

    precision: str = "local-full"
    n_basis_ref: int = 30
    n_basis_weight: int = 20
    rbf_width: float = 1.0
    iterations: int = 200
    samples: int = 32
    temperature: float = 10.0
    smoothing: float = 0.5
    start: str | None = None
    initial_variance: float | None = None
    initial_log_weight_std: float = 1.0
    initial_angle_std: float = 0.5
    covariance_window: int | None = None
    shrinkage: float | None = None
    diagonal_shrinkage: float | str | None = None
    variance_inflation: float | None = None
    min_std_fraction: float = 1e-3
    max_std_fraction: float = 1.0
    partition: str = "closed-form"
    partition_samples: int = 64
    proposal_scale: float = 2.0
    local_credit: bool = True
    optimizer: str = "cem"
    seed: int = 0

    def __post_init__(self):
        check_fields(self, {"precision": one_of(*PRECISION_MODELS)})
        # The covariance settings are kept as None (not resolved in place) so that
        # replace(settings, precision=...) takes the other model's defaults; checked as resolved.
        c = self.covariance
        beta = c["diagonal_shrinkage"]
        check_fields(self, _ENCODE_RULES, values={
            "initial_variance": self.x_ref_initial_variance, "covariance_window": c["window"],
            "shrinkage": c["shrinkage"], "variance_inflation": c["inflation"],
            "diagonal_shrinkage": 0.0 if beta == SELECTED else beta,
        })
        if not self.min_std_fraction < self.max_std_fraction:
            raise UserError("need 0 < min_std_fraction < max_std_fraction")
        if beta == SELECTED and self.precision == "local-diagonal":
            raise UserError(f"diagonal_shrinkage {SELECTED!r} selects among local-full estimates; the paper's model takes a number")

    @property
    def cem_start(self) -> str:
        """The start in effect (``start``, or the precision model's in ``START_DEFAULTS``)."""
        return START_DEFAULTS[self.precision] if self.start is None else self.start

    @property
    def x_ref_initial_variance(self) -> float:
        """The initial CEM variance of x_ref's weights in effect (``initial_variance``, or the
        start's in ``INITIAL_VARIANCE``)."""
        return INITIAL_VARIANCE[self.cem_start] if self.initial_variance is None else self.initial_variance

    @property
    def covariance(self) -> dict:
        """The covariance settings in effect: ``window``, ``shrinkage``, ``diagonal_shrinkage``,
        ``inflation`` (None -> the precision model's ``PRECISION_DEFAULTS``)."""
        d = PRECISION_DEFAULTS[self.precision]
        pick = lambda name: d[name] if getattr(self, name) is None else getattr(self, name)  # noqa: E731
        return {"window": pick("covariance_window"), "shrinkage": pick("shrinkage"),
                "diagonal_shrinkage": pick("diagonal_shrinkage"), "inflation": pick("variance_inflation")}



#: The rule of every field of :class:`EncodeSettings` (``precision`` first, on its own: the
#: others' defaults depend on it). ``diagonal_shrinkage`` takes ``SELECTED`` too.
_ENCODE_RULES = {
    "n_basis_ref": integer(3),
    "n_basis_weight": integer(2),
    "rbf_width": positive(),
    "iterations": integer(0),
    "samples": integer(2),
    "temperature": non_negative(),
    "smoothing": real(0, 1, low_open=True),
    "start": one_of(*STARTS, optional=True),
    "initial_variance": positive(),
    "initial_log_weight_std": positive(),
    "initial_angle_std": positive(),
    "covariance_window": integer(1, odd=True),
    "shrinkage": real(0, 1),
    "diagonal_shrinkage": real(0, 1),
    "variance_inflation": positive(),
    "min_std_fraction": positive(),
    "max_std_fraction": positive(),
    "partition": one_of(*PARTITIONS),
    "partition_samples": integer(1),
    "proposal_scale": positive(),
    "local_credit": one_of(True, False),
    "optimizer": one_of(*OPTIMIZERS),
    "seed": integer(0),  # numpy's generators take non-negative integers only
}


def chosen_diagonal_shrinkage(demos, covariance: dict, floor: float) -> tuple[float, np.ndarray | None]:
    """``(beta, scores)``: the ``diagonal_shrinkage`` in effect for demos (D, T, 2) under the
    covariance settings ``covariance`` (:attr:`EncodeSettings.covariance`) and a variance
    ``floor`` in the demos' units squared.

    A number is returned as it is (scores None). ``SELECTED``: the leave-one-demo-out choice
    among ``DIAGONAL_SHRINKAGE_CANDIDATES`` with its scores (nats per step in the demos' units),
    or ``DIAGONAL_SHRINKAGE_FEW_DEMOS`` (scores None) when fewer than three demos leave nothing
    to hold out. The encoder and the closed-form estimator both take beta from here.
    """
    beta = covariance["diagonal_shrinkage"]
    if beta != SELECTED:
        return beta, None
    if len(demos) < 3:
        return DIAGONAL_SHRINKAGE_FEW_DEMOS, None
    return select_diagonal_shrinkage(demos, DIAGONAL_SHRINKAGE_CANDIDATES, window=covariance["window"],
                                     shrinkage=covariance["shrinkage"], inflation=covariance["inflation"],
                                     floor=floor)


class EncodingProblem:
    """The NLL of eq. (9) as a vectorised function of theta, in normalised coordinates.

    Parameter layout (P = 2 M_ref + 2 M_w, + M_w for local-full):
    ``[w_x (M_ref), w_y (M_ref), w_tan (M_w), w_nor (M_w), w_phi (M_w)]`` with
    ``x_ref(t) = Phi_ref(t) [w_x, w_y]``, ``log q(t) = clip(Phi_w(t) [w_tan, w_nor])`` and
    ``phi(t) = Phi_w(t) w_phi`` (rad; 0 for local-diagonal). "tan" and "nor" name q_1, q_2:
    the weights along the tangent and the normal turned by phi.

    Args:
        demos: (D, T, 2) demonstrations in their own units.
        settings: the encoding settings.
        rng: draws the partition samples (``partition="sampled"``) once, so that the objective
            is a deterministic function (common random numbers across all CEM iterations).
    """

    def __init__(self, demos: np.ndarray, settings: EncodeSettings, rng: np.random.Generator):
        demos = np.asarray(demos, dtype=float)
        self.settings = settings
        D, T, _ = demos.shape
        self.n_demos, self.n_steps = D, T
        self.t = np.linspace(0.0, 1.0, T)
        # One centre and one isotropic scale: Q keeps its shape under the change of units.
        lo, hi = demos.reshape(-1, 2).min(axis=0), demos.reshape(-1, 2).max(axis=0)
        self.center = 0.5 * (lo + hi)
        self.scale = float(0.5 * np.max(hi - lo)) or 1.0
        self.demos = (demos - self.center) / self.scale
        self.mean, self.demo_cov = demo_covariance(self.demos)  # (T, 2), (T, 2, 2) normalised units
        # The covariance the likelihood sees (the demos' own one on the paper's settings).
        c = dict(settings.covariance)
        # The variance floor of log q's upper bound, in normalised units (scale 1).
        c["diagonal_shrinkage"], scores = chosen_diagonal_shrinkage(self.demos, c, settings.min_std_fraction**2)
        self.covariance_selection = None if scores is None else {
            "method": "leave-one-demo-out, median held-out log-likelihood per step",
            "candidates": list(DIAGONAL_SHRINKAGE_CANDIDATES),
            # nats per step in the demos' units: the density of x = s x_normalised + centre.
            "scores": (scores - 2.0 * math.log(self.scale)).tolist(),
            "chosen": c["diagonal_shrinkage"],
        }
        self.covariance = c
        frame = tangent_normal(self.mean) if c["diagonal_shrinkage"] > 0 else None
        self.cov = regularised_covariance(self.demo_cov, window=c["window"], shrinkage=c["shrinkage"],
                                          diagonal_shrinkage=c["diagonal_shrinkage"], frame=frame,
                                          inflation=c["inflation"])
        self._cxx, self._cxy, self._cyy = self.cov[:, 0, 0], self.cov[:, 0, 1], self.cov[:, 1, 1]
        self._trace = self._cxx + self._cyy
        self.basis_ref = RBFBasis(settings.n_basis_ref, settings.rbf_width)
        self.basis_w = RBFBasis(settings.n_basis_weight, settings.rbf_width)
        self.phi_ref = self.basis_ref.features(self.t)
        self.phi_w = self.basis_w.features(self.t)
        M, Mw = settings.n_basis_ref, settings.n_basis_weight
        self.turns = settings.precision == "local-full"
        self.n_params = 2 * M + (3 if self.turns else 2) * Mw
        self.slices = {
            "x": slice(0, M), "y": slice(M, 2 * M),
            "tan": slice(2 * M, 2 * M + Mw), "nor": slice(2 * M + Mw, 2 * M + 2 * Mw),
        }
        if self.turns:
            self.slices["phi"] = slice(2 * M + 2 * Mw, 2 * M + 3 * Mw)
        # log q bounds in normalised units: std between min_std_fraction and max_std_fraction.
        self.log_q_max = -math.log(2.0 * settings.min_std_fraction**2)
        self.log_q_min = -math.log(2.0 * settings.max_std_fraction**2)
        self.constraints = self._endpoint_constraints()
        # Local credit: each parameter sees the NLL weighted by its own basis function.
        credit = np.zeros((T, self.n_params))
        for key in ("x", "y"):
            credit[:, self.slices[key]] = self.phi_ref
        for key in ("tan", "nor", "phi")[: 3 if self.turns else 2]:
            credit[:, self.slices[key]] = self.phi_w
        self.credit = credit
        if settings.partition == "sampled":
            self._draw_partition_samples(rng)

    # ----------------------------------------------------------------- parameterisation

    def _endpoint_constraints(self) -> LinearConstraints:
        M = self.settings.n_basis_ref
        ends = self.basis_ref.features([0.0, 1.0])  # (2, M)
        C = np.zeros((4, self.n_params))
        C[0:2, 0:M] = ends
        C[2:4, M : 2 * M] = ends
        b = np.array([self.mean[0, 0], self.mean[-1, 0], self.mean[0, 1], self.mean[-1, 1]])
        return LinearConstraints(C, b)

    def initial_theta(self) -> np.ndarray:
        """(P,) the CEM's start, projected onto the endpoint constraints.

        ``"line"`` (the paper's start): a straight line from the mean start to the mean end,
        and constant weights that are the best constant fit to the demos around that line.
        ``"closed-form"``: the optimum for x_ref = the demos' mean (with a covariance that does
        not move with x_ref, the ML reference), fitted by the RBF bases: x_ref the mean, log q_1,
        log q_2 the weights of the covariance's principal axes and phi their angle from the
        mean's tangent (local-diagonal: the weights along the tangent and the normal). From the
        line, x_ref converges slowly where the demos spread widely (the pull toward the mean
        scales with q), and a smooth phi cannot follow a frame that has not yet settled.
        """
        if self.settings.cem_start == "closed-form":
            return self.constraints.project(self._closed_form_theta())
        line = self.mean[0] + self.t[:, None] * (self.mean[-1] - self.mean[0])
        theta = np.zeros(self.n_params)
        w_line = self.basis_ref.fit(self.t, line)
        theta[self.slices["x"]] = w_line[:, 0]
        theta[self.slices["y"]] = w_line[:, 1]
        # ML constant weight for a fixed reference: q = 1 / (2 mean squared deviation).
        # Demos that all lie on the line (msd = 0) have an infinite ML weight: the upper bound.
        msd = np.mean(np.sum((self.demos - line) ** 2, axis=-1)) / 2.0
        log_q = float(np.clip(-math.log(2.0 * msd), self.log_q_min, self.log_q_max)) if msd > 0 else self.log_q_max
        theta[self.slices["tan"]] = log_q
        theta[self.slices["nor"]] = log_q
        return self.constraints.project(theta)

    def _closed_form_theta(self) -> np.ndarray:
        """(P,) RBF fits of the mean, and of q_i = 1 / (2 lambda_i), phi of the likelihood's
        covariance in the mean's (tangent, normal) frame (lambda_1 >= lambda_2, u_1 the major axis)."""
        theta = np.zeros(self.n_params)
        w = self.basis_ref.fit(self.t, self.mean)
        theta[self.slices["x"]], theta[self.slices["y"]] = w[:, 0], w[:, 1]
        tangent, normal = tangent_normal(self.mean)
        s_tt, s_nn = self._along(tangent), self._along(normal)
        s_tn = (self._cxx * tangent[:, 0] * normal[:, 0] + self._cyy * tangent[:, 1] * normal[:, 1]
                + self._cxy * (tangent[:, 0] * normal[:, 1] + tangent[:, 1] * normal[:, 0]))
        # The major axis at angle phi from the tangent: 2 phi = atan2(2 s_tn, s_tt - s_nn), unwrapped
        # over time so that the fitted angle is continuous (phi is defined modulo pi).
        if self.turns:
            phi = 0.5 * np.unwrap(np.arctan2(2.0 * s_tn, s_tt - s_nn))
            theta[self.slices["phi"]] = self.basis_w.fit(self.t, phi)
            half = np.sqrt(0.25 * (s_tt - s_nn) ** 2 + s_tn**2)
            lam = 0.5 * (s_tt + s_nn)[:, None] + np.stack([half, -half], axis=1)
        else:
            lam = np.stack([s_tt, s_nn], axis=1)
        log_q = -np.log(2.0 * np.maximum(lam, np.exp(-self.log_q_max) / 2.0))
        log_q = np.clip(log_q, self.log_q_min, self.log_q_max)
        theta[self.slices["tan"]], theta[self.slices["nor"]] = self.basis_w.fit(self.t, log_q).T
        return theta

    def initial_sigma(self) -> np.ndarray:
        """(P,) initial CEM standard deviations."""
        s = self.settings
        sigma = np.full(self.n_params, s.initial_log_weight_std)
        sigma[: 2 * s.n_basis_ref] = math.sqrt(s.x_ref_initial_variance)
        if self.turns:
            sigma[self.slices["phi"]] = s.initial_angle_std
        return sigma

    def unpack(self, theta):
        """x_ref (N, T, 2) and log q (N, T, 2) (normalised units) of parameters (N, P)."""
        theta = np.atleast_2d(theta)
        sl = self.slices
        x_ref = np.stack([theta[:, sl["x"]] @ self.phi_ref.T, theta[:, sl["y"]] @ self.phi_ref.T], axis=-1)
        log_q = np.stack([theta[:, sl["tan"]] @ self.phi_w.T, theta[:, sl["nor"]] @ self.phi_w.T], axis=-1)
        return x_ref, np.clip(log_q, self.log_q_min, self.log_q_max)

    def angle(self, theta):
        """phi (N, T) (rad) of parameters (N, P), or None for local-diagonal (phi = 0)."""
        if not self.turns:
            return None
        return np.atleast_2d(theta)[:, self.slices["phi"]] @ self.phi_w.T

    def axes(self, theta, x_ref):
        """(u1, u2) (N, T, 2): the axes of q_1, q_2 (the tangent, normal of x_ref turned by phi)."""
        return principal_axes(*tangent_normal(x_ref), self.angle(theta))

    # ---------------------------------------------------------------------- likelihood

    def _along(self, u):
        """u^T Sigma_t u (N, T) of unit vectors u (N, T, 2), Sigma the likelihood's covariance."""
        ux, uy = u[..., 0], u[..., 1]
        return self._cxx * ux * ux + 2.0 * self._cxy * ux * uy + self._cyy * uy * uy

    def _demo_costs(self, x_ref, q, frames):
        """(N, T) sum over demos of C_t(x*_d), via the demos' mean and covariance; ``frames`` are
        the axes (u1, u2) of q (N, T, 2 each)."""
        tangent, normal = frames
        delta = self.mean - x_ref
        a = delta[..., 0] * tangent[..., 0] + delta[..., 1] * tangent[..., 1]
        b = delta[..., 0] * normal[..., 0] + delta[..., 1] * normal[..., 1]
        # u1^T Sigma u1, and u2^T Sigma u2 = trace(Sigma) - u1^T Sigma u1 since (u1, u2) is orthonormal.
        tct = self._along(tangent)
        ncn = self._trace - tct
        return self.n_demos * (q[..., 0] * (tct + a * a) + q[..., 1] * (ncn + b * b))

    def local_nll(self, theta) -> np.ndarray:
        """(N, T) per-time NLL terms (normalised units); their sum over t is eq. (9)."""
        x_ref, log_q = self.unpack(theta)
        q = np.exp(log_q)
        frames = self.axes(theta, x_ref)
        data = self._demo_costs(x_ref, q, frames)
        if self.settings.partition == "closed-form":
            log_z = log_partition_closed_form(log_q)
        else:
            log_z = self._log_partition_sampled(x_ref, q, frames)
        return data + self.n_demos * log_z

    def __call__(self, theta):
        """``(nll (N,), per-parameter local NLL (N, P))`` for a population theta (N, P)."""
        local = self.local_nll(theta)
        total = local.sum(axis=1)
        if not self.settings.local_credit:
            return total
        return total, local @ self.credit

    def nll(self, theta) -> np.ndarray:
        """(N,) the NLL in normalised units."""
        return self.local_nll(theta).sum(axis=1)

    def to_units(self, nll_normalised):
        """NLL in the demos' units: log Z gains 2 log s per demo and time step (Q -> Q / s^2)."""
        return np.asarray(nll_normalised) + 2.0 * self.n_demos * self.n_steps * math.log(self.scale)

    # ------------------------------------------------------------- sampled partition

    def _draw_partition_samples(self, rng: np.random.Generator) -> None:
        """K smooth trajectories from the proposal gamma around the demos, plus the demos.

        gamma: x_t = m_t + L_t z_t, with m the demos' mean, L_t L_t^T = c^2 (Sigma_t + floor I)
        the demos' covariance inflated by ``proposal_scale`` c, and z_t = Phi(t) eta / |Phi(t)|
        for eta ~ N(0, I) per coordinate in the x_ref RBF space: smooth in t, and N(0, I) at
        every t, so the marginal density gamma_t is a known 2-D Gaussian.
        """
        s = self.settings
        K = s.partition_samples
        floor = (s.min_std_fraction * 10.0) ** 2
        cov = s.proposal_scale**2 * (self.demo_cov + floor * np.eye(2))
        L = np.linalg.cholesky(cov)  # (T, 2, 2)
        phi = self.phi_ref / np.linalg.norm(self.phi_ref, axis=1, keepdims=True)
        eta = rng.standard_normal((K, s.n_basis_ref, 2))
        z = np.einsum("tm,kmc->ktc", phi, eta)
        samples = self.mean + np.einsum("tij,ktj->kti", L, z)
        points = np.concatenate([samples, self.demos], axis=0)  # (K + D, T, 2)
        # log gamma_t at every point, from the marginal Gaussian.
        inv = np.linalg.inv(cov)
        dev = points - self.mean
        maha = np.einsum("kti,tij,ktj->kt", dev, inv, dev)
        logdet = np.linalg.slogdet(cov)[1]
        self._partition_x = np.ascontiguousarray(points[..., 0].T)  # (T, K + D)
        self._partition_y = np.ascontiguousarray(points[..., 1].T)
        self._partition_log_density = np.ascontiguousarray(
            (-math.log(2 * math.pi) - 0.5 * logdet - 0.5 * maha).T
        )

    def _log_partition_sampled(self, x_ref, q, frames) -> np.ndarray:
        """(N, T) importance-sampling estimate of log Z_t (eq. 9's denominator).

        ``log Z_t ~ logsumexp_j(-C_t(x_j) - log gamma_t(x_j)) - log(K + D)`` over the K proposal
        samples and the D demos. The cost has no coupling across time, so Z is the product of
        the Z_t and each factor is estimated from the marginals; with the demos in the set the
        estimate is bounded below and the NLL cannot run to minus infinity.
        """
        tangent, normal = frames
        # (N, T, K + D) layout: the log-sum-exp runs over the contiguous last axis.
        px, py = self._partition_x, self._partition_y  # (T, K + D) each
        a = px * tangent[..., 0, None] + py * tangent[..., 1, None]
        a -= np.sum(x_ref * tangent, axis=-1)[..., None]
        b = px * normal[..., 0, None] + py * normal[..., 1, None]
        b -= np.sum(x_ref * normal, axis=-1)[..., None]
        a *= a
        a *= -q[..., 0, None]
        b *= b
        b *= q[..., 1, None]
        a -= b
        a -= self._partition_log_density  # a = -C_t(x_j) - log gamma_t(x_j)
        peak = a.max(axis=-1, keepdims=True)
        a -= peak
        np.exp(a, out=a)
        return np.log(a.sum(axis=-1)) + peak[..., 0] - math.log(px.shape[1])

    # ------------------------------------------------------------------- outputs

    def weights(self, theta):
        """x_ref (T, 2), q_local (T, 2), Q (T, 2, 2), phi_local (T,) in the demos' units, for
        one theta (P,)."""
        x_ref, log_q = self.unpack(theta)
        u1, u2 = self.axes(theta, x_ref)
        q_local = np.exp(log_q[0]) / self.scale**2
        Q = local_to_global(q_local, u1[0], u2[0])
        phi = self.angle(theta)
        phi_local = np.zeros(self.n_steps) if phi is None else phi[0]
        return x_ref[0] * self.scale + self.center, q_local, Q, phi_local


def heldout_nll(x_ref, Q, demo) -> float:
    """Exact NLL of one demonstration (T, 2) under ``exp(-J) / Z`` with the closed-form Z.

    In the demos' units: ``sum_t [(x_t - x_ref_t)^T Q_t (x_t - x_ref_t) + log pi - log det Q_t / 2]``.
    """
    e = np.asarray(demo) - x_ref
    data = np.einsum("ti,tij,tj->", e, Q, e)
    return float(data + np.sum(np.log(np.pi) - 0.5 * np.linalg.slogdet(Q)[1]))


def encode(
    demos: Demos,
    settings: EncodeSettings = EncodeSettings(),
    *,
    progress: bool = False,
    snapshot_iterations=(),
    snapshot_samples: int = 8,
) -> CostModel:
    """Run Algorithm 1 on ``demos``.

    Args:
        demos: the training demonstrations.
        settings: encoding settings (seeded by ``settings.seed``).
        progress: show a tqdm progress bar.
        snapshot_iterations: iterations (1-based) whose x_ref samples are kept (Fig. 7).
        snapshot_samples: how many samples per kept iteration.

    Returns:
        the learned :class:`~cewrite_drake.artifacts.CostModel`, in the demos' units.
    """
    # The population's matrix products are small: BLAS threads only add synchronisation.
    with one_blas_thread():
        return _encode(demos, settings, progress, snapshot_iterations, snapshot_samples)


def _encode(demos, settings, progress, snapshot_iterations, snapshot_samples) -> CostModel:
    start = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    partition_rng, cem_rng = rng.spawn(2)
    problem = EncodingProblem(demos.positions, settings, partition_rng)
    theta0 = problem.initial_theta()
    sigma0 = problem.initial_sigma()
    wanted = sorted(set(int(i) for i in snapshot_iterations))
    snaps, snap_means, snap_its = [], [], []

    def keep(i, samples, costs, opt):
        if i + 1 in wanted:
            x_ref, _ = problem.unpack(np.vstack([opt.mean[None], samples[:snapshot_samples]]))
            x_ref = x_ref * problem.scale + problem.center
            snap_means.append(x_ref[0])
            snaps.append(x_ref[1:])
            snap_its.append(i + 1)

    if settings.optimizer == "cem":
        result = minimize(
            problem, theta0, sigma0, iterations=settings.iterations, rng=cem_rng,
            n_samples=settings.samples, temperature=settings.temperature,
            smoothing=settings.smoothing, covariance="diagonal",
            projector=problem.constraints.projector(), callback=keep if wanted else None,
            progress=progress, progress_label="encode (CEM, normalised NLL)",
        )
        theta, history, evaluations = result.x, result.history, result.evaluations
    else:
        theta, history, evaluations = _minimize_cma(problem, theta0, sigma0, settings, cem_rng, progress, keep if wanted else None)
    x_ref, q_local, Q, phi_local = problem.weights(theta)
    nll_history = problem.to_units(history)
    final_nll = float(problem.to_units(problem.nll(theta[None])[0]))
    elapsed = time.perf_counter() - start
    meta = {
        "kind": "cost_model",
        "source": demos.source,
        "demo_indices": list(demos.indices),
        "dt": None if math.isnan(demos.dt) else demos.dt,
        "seed": settings.seed,
        "precision_model": settings.precision,
        "settings": asdict(settings),
        "start": settings.cem_start,
        "x_ref_initial_variance": settings.x_ref_initial_variance,
        "covariance": problem.covariance,
        "covariance_selection": problem.covariance_selection,
        "package_version": __version__,
        "elapsed_seconds": elapsed,
        "evaluations": evaluations,
        "initial_nll": float(problem.to_units(problem.nll(theta0[None])[0])),
        "final_nll": final_nll,
        "normalisation": {"center": problem.center.tolist(), "scale": problem.scale},
        "log_q_bounds_normalised": [problem.log_q_min, problem.log_q_max],
    }
    return CostModel(
        t=problem.t, x_ref=x_ref, Q=Q, q_local=q_local, demos=demos.positions.copy(),
        nll_history=np.asarray(nll_history, dtype=float), meta=meta,
        snapshot_iterations=np.asarray(snap_its, dtype=int),
        snapshots=np.asarray(snaps) if snaps else None,
        snapshot_means=np.asarray(snap_means) if snap_means else None, phi_local=phi_local,
    )


def _minimize_cma(problem, theta0, sigma0, settings, rng, progress, callback, diagonal=True):
    """pycma's CMA-ES (separable by default) on the same NLL, in the nullspace coordinates of
    the endpoint constraints, with the CEM's budget: N + 1 evaluations per iteration."""
    try:
        import cma
    except ImportError:
        raise UserError("--optimizer cma needs pycma: pip install 'cewrite-drake[bench]'") from None
    R = problem.constraints.basis()
    nll = lambda Y: problem.nll(theta0 + np.asarray(Y) @ R.T)  # noqa: E731
    # The CEM's initial standard deviations, seen in the nullspace coordinates.
    std = np.sqrt(np.einsum("pk,p->k", R**2, sigma0**2))
    opts = {
        "seed": int(rng.integers(1, 2**31 - 1)), "popsize": settings.samples + 1,
        "CMA_diagonal": diagonal, "CMA_stds": std, "verbose": -9,
        "maxfevals": (settings.samples + 1) * settings.iterations,
    }
    es = cma.CMAEvolutionStrategy(np.zeros(R.shape[1]), 1.0, opts)
    history, evaluations = [], 0
    bar = None
    if progress:
        bar = tqdm(total=settings.iterations, desc="encode (CMA-ES)", leave=False)
    for i in range(settings.iterations):
        Y = np.asarray(es.ask())
        f = nll(Y)
        es.tell(list(Y), f.tolist())
        evaluations += len(Y)
        mean = theta0 + es.mean @ R.T
        history.append(float(problem.nll(mean[None])[0]))
        if callback is not None:
            callback(i, theta0 + Y @ R.T, f, SimpleNamespace(mean=mean))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return theta0 + es.mean @ R.T, np.asarray(history), evaluations
