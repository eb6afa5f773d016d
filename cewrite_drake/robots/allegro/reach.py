"""Where the hand's links can touch the pen's barrel (issue 20, item 3: a fourth contact).

The tripod holds the pen only while the paper pushes its tip (:mod:`.grasp`,
``reports/allegro_real.md``); a fourth contact on the barrel's upper side high up would hold it
off the paper. These are the geometry questions that decide whether the hand has one: where a
point lies in the pen's barrel coordinates, how close a fingertip can come to the barrel with its
joints within their limits, and how the decoded pen moves relative to the hand over a letter.

Barrel coordinates of a point p (all in W): ``s`` [m] along the pen's axis from its tip, ``d``
[m] its distance from the axis, ``phi`` [rad] round the axis from the pen's upper side (its
frame's +x), positive towards its left (+y), as :data:`.grasp.CONTACT_PHI`. A pad sphere of
radius r touches the barrel (radius R) where ``d = R + r`` (less the pads' preload).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from .kinematics import virtual_frame


def barrel_coordinates(points, p_WTip, R_WPn) -> np.ndarray:
    """(k, 3) ``[s, d, phi]`` of the points (k, 3) [m] in W for a pen with its tip at ``p_WTip``
    (3,) [m] and its frame ``R_WPn`` (3, 3) (z the axis tip to back end, x its upper side)."""
    R = np.asarray(R_WPn, dtype=float)
    r = np.atleast_2d(np.asarray(points, dtype=float)) - np.asarray(p_WTip, dtype=float)
    local = r @ R  # the points in the pen's frame
    return np.column_stack([local[:, 2], np.hypot(local[:, 0], local[:, 1]), np.arctan2(local[:, 1], local[:, 0])])


def decoded_pen_poses(tips, tips0, p_WTip0, R_WPn0) -> tuple[np.ndarray, np.ndarray]:
    """The pen a joint trajectory means: rigid in the virtual frame of its three pads
    (:func:`.kinematics.virtual_frame`), as the decoding's kappa and the controller's reference
    (``R_ref = R_V R_V0^T R_0``) take it.

    Args:
        tips: (T, 3, 3) the pads' centres (thumb, index, middle) along the trajectory [m].
        tips0: (3, 3) the pads' centres at the grasp [m].
        p_WTip0, R_WPn0: the pen's tip (3,) [m] and frame (3, 3) at the grasp.

    Returns:
        (p_WTip (T, 3) [m], R_WPn (T, 3, 3)).
    """
    tips = np.asarray(tips, dtype=float)
    p_V0, R_V0 = virtual_frame(*np.asarray(tips0, dtype=float))
    p_VTip = R_V0.T @ (np.asarray(p_WTip0, dtype=float) - p_V0)
    p_V, R_V = virtual_frame(tips[:, 0], tips[:, 1], tips[:, 2])
    R_V0T_R0 = R_V0.T @ np.asarray(R_WPn0, dtype=float)
    return p_V + R_V @ p_VTip, R_V @ R_V0T_R0


def closest_reach(position, lower, upper, p_WTip, R_WPn, s_target: float, starts) -> tuple[np.ndarray, np.ndarray]:
    """How close a point moved by some joints comes to the pen's axis near ``s_target`` [m] up it,
    with the joints within ``[lower, upper]`` (n,) [rad]: least squares (scipy's bounded
    trust-region) of ``(d, 10 (s - s_target))`` from each of ``starts`` (m, n), the best (least d)
    kept: the point's nearest approach to the axis at about that height.

    Args:
        position: a function of the joints (n,) returning the point (3,) [m] in W.
        p_WTip, R_WPn: the pen (see :func:`barrel_coordinates`).

    Returns:
        (``[s, d, phi]`` (3,) of the point at the best joints, those joints (n,)).
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)

    def residual(x):
        s, d, _ = barrel_coordinates(position(x), p_WTip, R_WPn)[0]
        return np.array([d, 10.0 * (s - s_target)])

    best = None
    for x0 in np.atleast_2d(np.asarray(starts, dtype=float)):
        # (a start on a bound is moved inside: the solver needs a strictly feasible start)
        x0 = np.clip(x0, lower + 1e-6 * (upper - lower), upper - 1e-6 * (upper - lower))
        x = least_squares(residual, x0, bounds=(lower, upper), xtol=1e-12, ftol=1e-12).x
        sdp = barrel_coordinates(position(x), p_WTip, R_WPn)[0]
        if best is None or sdp[1] < best[0][1]:
            best = (sdp, x)
    return best
