"""Tangent/normal frames along sampled 2-D trajectories."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def tangent_normal(x, *, rel_tol: float = 1e-9):
    """Unit tangents and normals of trajectories ``x`` (..., T, 2), by central differences.

    The normal is the tangent turned by +90 degrees, so ``R_t = [tangent_t, normal_t]`` is a
    rotation. Where the trajectory stands still (speed below ``rel_tol`` times its largest
    speed, e.g. a start or end at rest) the tangent is undefined; the nearest defined tangent
    is used instead (the earlier one on ties). A trajectory that never moves gets the x axis.

    Returns:
        (tangent, normal), each (..., T, 2).
    """
    x = np.asarray(x, dtype=float)
    if x.shape[-1] != 2 or x.ndim < 2 or x.shape[-2] < 2:
        raise ValueError(f"expected trajectories of shape (..., T>=2, 2), got {x.shape}")
    v = np.gradient(x, axis=-2)
    speed = np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2)
    T = x.shape[-2]
    defined = speed > rel_tol * np.max(speed, axis=-1, keepdims=True)
    if not defined.all():
        idx = np.arange(T)
        # Index of the nearest defined sample before and after each t (forward / backward fill).
        before = np.maximum.accumulate(np.where(defined, idx, -1), axis=-1)
        after = np.flip(
            np.minimum.accumulate(np.flip(np.where(defined, idx, T), axis=-1), axis=-1), axis=-1
        )
        use_before = (before >= 0) & ((after >= T) | (idx - before <= after - idx))
        nearest = np.where(use_before, before, np.where(after < T, after, 0))
        v = np.take_along_axis(v, nearest[..., None], axis=-2)
        speed = np.take_along_axis(speed, nearest, axis=-1)
    ok = speed > 0
    tangent = np.where(ok[..., None], v / np.where(ok, speed, 1.0)[..., None], [1.0, 0.0])
    normal = np.stack([-tangent[..., 1], tangent[..., 0]], axis=-1)
    return tangent, normal


def principal_axes(tangent, normal, phi=None):
    """The local frame turned by ``phi`` (..., T) rad, counter-clockwise from the tangent.

    ``u1 = cos(phi) tangent + sin(phi) normal`` and ``u2 = -sin(phi) tangent + cos(phi) normal``
    (so ``[u1, u2]`` is again a rotation): the principal axes of a precision whose eigenvectors
    make the angle ``phi`` with the tangent. ``phi=None`` returns (tangent, normal) unchanged.

    Returns:
        (u1, u2), each (..., T, 2).
    """
    if phi is None:
        return tangent, normal
    phi = np.asarray(phi, dtype=float)[..., None]
    c, s = np.cos(phi), np.sin(phi)
    return c * tangent + s * normal, c * normal - s * tangent


def local_to_global(q_local, tangent, normal) -> np.ndarray:
    """Weight matrices ``Q_t = R_t diag(q_1, q_2) R_t^T`` (..., T, 2, 2).

    ``q_local`` (..., T, 2) holds the weights along the frame's two unit axes ``tangent`` and
    ``normal`` (..., T, 2): the (tangent, normal) of x_ref, or the principal axes of
    :func:`principal_axes` for a precision that turns.
    """
    q_local = np.asarray(q_local, dtype=float)
    return (
        q_local[..., 0, None, None] * tangent[..., :, None] * tangent[..., None, :]
        + q_local[..., 1, None, None] * normal[..., :, None] * normal[..., None, :]
    )


def weights_along(Q, tangent, normal) -> np.ndarray:
    """(..., T, 2) the cost of a unit deviation along the tangent and along the normal,
    ``(t^T Q_t t, n^T Q_t n)``, of weights ``Q`` (..., T, 2, 2).

    The frame-free reading of "q_tan, q_nor" for either precision model: for the paper's
    local-diagonal Q_t these are exactly its q_local.
    """
    Q = np.asarray(Q, dtype=float)
    return np.stack([np.einsum("...i,...ij,...j->...", u, Q, u) for u in (tangent, normal)], axis=-1)


def normal_variance(demos, x_ref) -> np.ndarray:
    """(T,) variance of the demos (D, T, 2) about their mean, along the normal of ``x_ref`` (T, 2).

    Units of ``demos`` squared; ``1 / (2 var)`` is the maximum-likelihood normal weight when the
    reference is the demos' mean.
    """
    demos = np.asarray(demos, dtype=float)
    _, normal = tangent_normal(x_ref)
    return np.mean(np.sum((demos - demos.mean(axis=0)) * normal, axis=-1) ** 2, axis=0)


@dataclass(frozen=True)
class WritingPlane:
    """Where the letter is written, in the frame W of kappa's output (m).

    Attributes:
        origin: (3,) a point of the plane; the letter starts here (the pen tip of the grasp).
        axes: (3, 2) orthonormal in-plane directions of the letter's x and y axes.
    """

    origin: np.ndarray
    axes: np.ndarray

    def __post_init__(self):
        origin = np.asarray(self.origin, dtype=float).reshape(3)
        axes = np.asarray(self.axes, dtype=float).reshape(3, 2)
        if not np.allclose(axes.T @ axes, np.eye(2), atol=1e-9):
            raise ValueError("the writing plane's axes must be orthonormal")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "axes", axes)

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit normal ``axes[:, 0] x axes[:, 1]``."""
        return np.cross(self.axes[:, 0], self.axes[:, 1])
