"""The metrics of a writing run: one schema for both robots (``metrics.json``).

Every key is listed in :data:`SCHEMA` with its unit and definition; a quantity both robots have
has one key. Robot-only quantities are added by the robot package (its ``metrics`` function)
and listed here too. A metric that cannot be computed for a finished run (no log sample in the
writing time) is an error (:class:`MetricError`), never a ``null``; ``null`` marks only what is
undefined by definition (a push of zero force has no direction; a run stopped with ``--end-s``
before the writing began has no writing-time metrics).
"""

from __future__ import annotations

import numpy as np

from ..numerics.signals import (  # noqa: F401 - the shared metric functions, re-exported for both robots
    CHATTER_CUTOFF_HZ,
    CONTACT_FORCE_SHARE,
    high_frequency_rms,
    pen_force_metrics,
    realised_cost,
)
from ..errors import UserError
from ..robots.base import LetterPlan

#: Seconds after a push window in which its deviation still counts (the recovery).
RECOVERY_S = 0.3
#: Seconds before a push whose median deviation is the push's baseline.
BASELINE_S = 0.3

#: key -> "unit: definition". "Writing time": log samples with t in [t_start, t_end] of the letter.
SCHEMA = {
    "robot": "-: the robot section's type (kuka, allegro)",
    "source": "-: the letter (and the weights) written",
    "letter_height_m": "m: the letter's height on the paper",
    "tracking_rmse_mm": "mm: RMS over the writing time of the in-plane distance from the pen tip to the reference at the same time",
    "tracking_rmse_unperturbed_mm": "mm: the same without the push windows and their recovery (0.3 s)",
    "tracking_max_error_mm": "mm: the largest of those distances",
    "contour_rmse_mm": "mm: two-sided contour error (the shape, whatever the timing): sqrt((a^2 + b^2) / 2) of a = contour_ink_to_reference_rmse_mm and b = contour_reference_to_ink_rmse_mm; a pen that writes a small part of the letter well has a small a and a large b",
    "contour_ink_to_reference_rmse_mm": "mm: RMS over the writing-time log samples of the in-plane distance from the pen tip to the nearest point of the reference curve (the part of the reference up to the time the run reached); never more than tracking_rmse_mm",
    "contour_reference_to_ink_rmse_mm": "mm: RMS over the reference curve (the part up to the time the run reached), uniformly in arc length, of the in-plane distance from the reference to the nearest point of the ink (the pen tip's polyline over the writing-time log samples)",
    "coverage": "-: fraction of the reference curve's arc length (the part up to the time the run reached) within coverage_tolerance_mm of the ink, in the plane; a run that ends below checks.min_coverage stops with the check 'coverage'",
    "coverage_tolerance_mm": "mm: the in-plane distance within which a point of the reference counts as written (checks.coverage_tolerance_m)",
    "plane_error_max_mm": "mm: largest distance of the pen tip from the paper's plane over the writing time (either side)",
    "joint_limit_violations": "count: logged samples x joints outside the model's position limits",
    "perturbations": "list: per push, window [s], direction, magnitude_N, profile, max_deviation_mm (largest tracking error from t0 to t1 + 0.3 s), push_deviation_mm (that minus the median error in the 0.3 s before t0), push_vector (the mean unit direction of the push force over the window, in W), deviation_along_push_mm (largest displacement of the pen along push_vector from t0 to t1 + 0.3 s, relative to the median error vector of the 0.3 s before t0), the robot's local stiffness where it has one (KUKA and the Allegro's physical pen: stiffness_normal, stiffness_tangent and stiffness_along_push [N/m], u^T K u at the window's middle), and in a sweep with paired_control paired_deviation_along_push_mm (the largest displacement of the pen along the push at its peak, from t0 to t1 + 0.3 s, from the same run without its pushes: paired_push_deviations)",
    "paired_control_error": "str: in a sweep with paired_control, why the control run (the task without its pushes) did not finish; empty when it did",
    "pen_force_min_N": "N: smallest normal contact force of the paper on the pen over the writing time",
    "realised_cost_per_s": "1/s: time mean over the writing of the LQR's running cost xbar^T Qbar_t xbar + u^T R u, with xbar the true pen tip's in-plane position and velocity error [m, m/s] at the controller's rate and u the commanded impedance force [N] (per second of writing; the LQR sums the same cost per step)",
    "realised_cost_state_per_s": "1/s: its state part xbar^T Qbar_t xbar",
    "realised_cost_input_per_s": "1/s: its input part u^T R u",
    "force_chatter_N": "N: RMS over the writing time of the commanded in-plane impedance force's content above 50 Hz (FFT of the controller-rate log, Euclidean over the axes)",
    "sim_seconds": "s: simulated time reached",
    "wall_seconds": "s: wall-clock time of the simulation loop (no planning, no files)",
    "cpu_seconds": "s: CPU time of this process in that loop",
    "realtime_factor": "-: sim_seconds / wall_seconds",
    "realtime_factor_cpu": "-: sim_seconds / cpu_seconds",
    # KUKA only
    "gains": "-: KUKA: learned (LQR of Q_t) or constant gains",
    "friction_coefficient": "-: KUKA: dynamic friction pen/paper from the model files",
    "pen_force_command_N": "N: KUKA: the force regulator's set point; Allegro physical: the paper force of the static balance (feedforward)",
    "pen_force_mean_N": "N: KUKA, Allegro physical: mean normal (z) contact force of the table on the pen over the writing time",
    "pen_force_std_N": "N: KUKA: its standard deviation",
    "contact_fraction": "-: KUKA: share of writing-time samples in which the paper pushes on the pen with at least 25 % of the set pen force (the pen inks; Drake's contact results, not the sensor); Allegro physical: share in which the paper touches the pen (> 1 mN)",
    "pen_force_sensor_mean_N": "N: KUKA: mean over the writing time of the wrist sensor's normal force (what the force regulator sees: bias and noise included)",
    "estimator": "-: KUKA: what the controller acts on (perfect, finite_difference, filtered_difference, kalman)",
    "pen_force_joint_torque_mean_N": "N: KUKA (force_sensor: joint_torque): mean over the writing time of the pen force the controller estimated from iiwa.torque_external through the pen tip's Jacobian (low-passed), z in W",
    "plant": "KUKA: the drawn plant errors of the run (seed, per body mass and inertia factors, joint Coulomb [N m] and viscous [N m s/rad] friction, actuation and sensing delay and jitter [s]); absent when the plant is the model",
    "force_sensor": "KUKA: what the pen-force regulator read: wrist (F/T sensor) or joint_torque (iiwa.torque_external through the pen tip's Jacobian)",
    "estimate_rmse_q_rad": "rad: KUKA: RMS over the writing time and the joints of the estimated minus the true joint position",
    "estimate_rmse_v_rad_per_s": "rad/s: KUKA: the same for the joint velocities",
    "tool_model": "-: KUKA: the LQR's tool model (apparent_mass, point_mass)",
    "stiffness_range_N_per_m": "N/m: KUKA, Allegro physical: smallest and largest eigenvalue of the stiffness K_t over the plan",
    "stiffness_mean_N_per_m": "N/m: KUKA, Allegro physical: mean over the plan of trace(K_t) / 2",
    # A text (cewrite write; KUKA): the writing time is the strokes' (pen down), the transits are the planned pen-up intervals
    "text": "-: the text written",
    "text_strokes": "list: per stroke in writing order: char, glyph_index, stroke_index, window [s], and its own contour_rmse_mm, contour_ink_to_reference_rmse_mm, contour_reference_to_ink_rmse_mm, coverage, coverage_tolerance_mm (the stroke's ink against its reference, as for a letter)",
    "text_glyphs": "list: per glyph: char, glyph_index, line, the two-sided contour and coverage of its strokes together (each stroke's ink against its own reference; reference to ink and coverage weighted by the strokes' lengths), ink_box_mm and reference_box_mm [x_min, y_min, x_max, y_max] on the paper [mm], baseline_offset_mm (the ink's lowest point minus the reference's [mm]), ink_length_mm (the pen tip's path over its strokes [mm])",
    "text_transits": "list: per pen-up transit: window [s] (from the previous stroke's end to the next one's start), to_char, to_glyph_index, to_stroke_index, ink_length_mm (the pen tip's in-plane path over consecutive log samples in contact with the paper, Drake's contact results, while the pen is planned in the air: from the lift to the guarded descent [mm]), contact_s (how long it touched then [s]), ink_from_stroke_end_max_mm (the farthest that ink lies from the previous stroke's planned end point, in the plane [mm]; 0 without ink), max_height_mm (the tip's highest point over the paper then [mm]), touchdown_s (the first contact of the guarded descent minus the planned touch-down [s]), touchdown_force_peak_N (largest normal contact force of the paper on the pen from the guarded descent's start to 0.2 s into the next stroke [N]), touchdown_force_ratio (that over the set point), touchdown_slide_mm (the in-contact path from the descent's start to the stroke's start [mm])",
    "text_glyph_contour_rmse_max_mm": "mm: the largest contour_rmse_mm of the text's glyphs",
    "text_glyph_coverage_min": "-: the smallest coverage of the text's glyphs",
    "text_transit_ink_length_mm": "mm: the sum over the transits of ink_length_mm (ink where the pen is planned in the air)",
    "text_touchdown_force_ratio_max": "-: the largest touchdown_force_ratio over the transits (null: a text of one stroke)",
    "text_baseline_spread_mm": "mm: per line, the largest minus the smallest baseline_offset_mm of its glyphs; the largest over the lines",
    "text_glyph_box_overlap_mm": "mm: the widest overlap in x of two glyphs' ink boxes on a line whose y ranges meet (0: no two boxes overlap)",
    "stiffness_clip": "KUKA, Allegro physical: what the clip of the LQR's gains into [0, max_stiffness_N_per_m] (Allegro: [0, inf)) changed (robots/kuka/plan.py, robots/allegro/decoding.py): negative and above_max (count: samples whose stiffness, the symmetric part of K_t, had an eigenvalue below 0 or above the limit), negative_damping (count: samples whose damping had an eigenvalue below 0; raised to 0), range_N_per_m ([min, max] N/m eigenvalues before the clip); with constant gains, of the learned gains they replace",
    # Allegro only
    "decoded_tracking_rmse_mm": "mm: Allegro: tracking_rmse_mm of the decoded kappa(q) (before simulation), at the trajectory's samples",
    "tracking_rmse_ratio": "-: Allegro: tracking_rmse_mm / decoded_tracking_rmse_mm (what the PD loses)",
    "grasp_distance_error_mm": "mm: Allegro: largest change of a thumb/index/middle fingertip distance from its first logged value",
    "decoded_grasp_distance_error_mm": "mm: Allegro: the same of the decoded joints through this hand's kinematics (not read from the file)",
    "decoded_joint_limit_violations": "count: Allegro: samples x joints of the decoded trajectory outside the limits",
    "joint_tracking_rmse_rad": "rad: Allegro: RMS of q - q_desired over all logged samples and joints",
    "max_abs_actuation_Nm": "N m: Allegro: largest commanded joint torque after the limit",
    "decode_seconds": "s: Allegro: wall time of the decoding (null if the trajectory was loaded)",
    "pen": "-: Allegro: physical (a free pen body held by contact) or virtual (a fixed point of the fingertips' virtual frame)",
    "effort_limit_Nm": "N m: Allegro: the joint torque bound the actuation is limited to",
    "pen_slip_mm": "mm: Allegro physical: largest over the run and the pads of how far the pen has slid over a pad (the time integral of the tangential velocity of the pen's material relative to the pad's at the contact, in the pen's frame; zero for rolling)",
    "pen_slip_per_pad_mm": "mm: Allegro physical: pen_slip_mm of each pad (thumb, index, middle)",
    "pen_slip_path_mm": "mm: Allegro physical: per pad (thumb, index, middle) the path length slid over the run (the integral of the sliding speed)",
    "pen_in_virtual_frame_mm": "mm: Allegro physical: largest change over the run of the pen tip's position in the fingertips' virtual frame (rolling pads move it without slip)",
    "pen_tilt_in_grasp_deg": "deg: Allegro physical: largest change of the pen axis' direction in the virtual frame",
    "kappa_pen_distance_max_mm": "mm: Allegro physical: largest distance between the pen body's tip and kappa(q), the decoder's pen",
    "hand_errors": "dict: Allegro physical: the run's true hand, drawn from its seed (the controller keeps the nominal): pad_friction (3, thumb/index/middle pad on the barrel), pad_modulus_Pa (3) [Pa], pen_mass_kg [kg], pen_radius_m [m], pen_spawn_offset_m [m] up the pen's axis from the believed start, joint_coulomb_Nm (16) [N m], torque_gain (16) applied over commanded torque",
    "pen_estimate_error_max_mm": "mm: Allegro physical: largest distance between the controller's pen-tip estimate (rolling contacts from the encoders) and the pen body's tip",
    "pen_estimate_error_final_mm": "mm: Allegro physical: that distance at the last logged sample",
    "pen_force_band_N": "N: Allegro physical: [low, high] band of the paper's normal force on the pen",
    "pen_force_in_band_fraction": "-: Allegro physical: share of writing-time samples with the paper's normal force in its band",
    "fingertip_contact_fraction": "-: Allegro physical: per pad (thumb, index, middle), share of writing-time samples in which it touches the pen (Drake's contact results, > 1 mN)",
    "fingertip_force_mean_N": "N: Allegro physical: per pad, mean magnitude of its contact force on the pen over the run",
    "tool_mass_kg": "kg: Allegro physical: the Riccati's tool model mass (the pads' apparent mass at the grasp plus the pen)",
}


def in_plane(letter: LetterPlan, p) -> np.ndarray:
    """(..., 2) coordinates of points ``p`` (..., 3) on the paper, relative to its origin [m]."""
    return (np.asarray(p, dtype=float) - letter.plane.origin) @ letter.plane.axes


def reference_at(letter: LetterPlan, t) -> np.ndarray:
    """(N, 3) the reference pen tip at times ``t`` (N,) [s], linear between samples, held outside."""
    t = np.asarray(t, dtype=float)
    return np.stack([np.interp(t, letter.t, letter.reference[:, j]) for j in range(3)], axis=1)


def distance_to_curve(points, curve, *, chunk: int = 512) -> np.ndarray:
    """(N,) distance of each of ``points`` (N, d) to the polyline ``curve`` (M, d), M >= 2."""
    points = np.asarray(points, dtype=float)
    a, b = np.asarray(curve[:-1], dtype=float), np.asarray(curve[1:], dtype=float)
    ab = b - a
    ab2 = np.maximum(np.einsum("md,md->m", ab, ab), 1e-300)
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        p = points[s:s + chunk, None, :]  # (n, 1, d)
        u = np.clip(np.einsum("nmd,md->nm", p - a, ab) / ab2, 0.0, 1.0)
        d = p - (a + u[..., None] * ab)
        out[s:s + chunk] = np.sqrt(np.min(np.einsum("nmd,nmd->nm", d, d), axis=1))
    return out


def _rms(e, mask) -> float:
    return float(np.sqrt(np.mean(e[mask] ** 2))) if mask.any() else float("nan")


class MetricError(UserError):
    """A metric of a finished run that cannot be computed (e.g. no log sample in the writing
    time): one line naming the metric, why, and the setting to change."""


def polyline_length(curve) -> float:
    """Arc length [units of ``curve``] of the polyline ``curve`` (M, d)."""
    curve = np.asarray(curve, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(curve, axis=0), axis=1))) if len(curve) > 1 else 0.0


def resample_by_arc_length(curve, n: int) -> np.ndarray:
    """(n, d) points uniformly spaced in arc length along the polyline ``curve`` (M, d): the
    midpoints of n equal pieces (so that each stands for 1/n of the length). A curve of zero
    length gives n copies of its first point."""
    curve = np.asarray(curve, dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    if s[-1] <= 0:
        return np.repeat(curve[:1], n, axis=0)
    targets = (np.arange(n) + 0.5) * (s[-1] / n)
    return np.stack([np.interp(targets, s, curve[:, j]) for j in range(curve.shape[1])], axis=1)


#: Points of the reference per coverage tolerance of its length (``coverage``), and their bounds.
ARC_SAMPLES_PER_TOLERANCE = 10
ARC_SAMPLES_MIN, ARC_SAMPLES_MAX = 1000, 20000


def contour_metrics(ink, reference, tolerance_m: float) -> dict:
    """The two-sided contour error and the coverage (see :data:`SCHEMA`) of the ink ``ink``
    (N, 2) in-plane pen-tip positions at the log samples [m] (N >= 1) against the reference
    polyline ``reference`` (M, 2) [m] (M >= 1), ``tolerance_m`` the coverage tolerance [m].

    Ink to reference: each log sample's distance to the reference polyline (time-weighted, as
    tracking is). Reference to ink: the reference resampled uniformly in arc length
    (:data:`ARC_SAMPLES_PER_TOLERANCE` points per tolerance, within the bounds), each point's
    distance to the ink polyline (a pen that stands still is a point)."""
    a, b, _ = _contour_distances(ink, reference, tolerance_m)
    rms_a, rms_b = float(np.sqrt(np.mean(a**2))), float(np.sqrt(np.mean(b**2)))
    return _contour_summary(rms_a, rms_b, float(np.mean(b <= tolerance_m)), tolerance_m)


def _contour_distances(ink, reference, tolerance_m: float):
    """``(a (N,), b (n,), length)``: the ink's distances to the reference, the reference's
    (resampled in arc length) to the ink [m], and the reference's length [m] (see :func:`contour_metrics`)."""
    ink = np.asarray(ink, dtype=float)
    reference = np.asarray(reference, dtype=float)
    ink_curve = ink if len(ink) > 1 else np.repeat(ink, 2, axis=0)
    ref_curve = reference if len(reference) > 1 else np.repeat(reference, 2, axis=0)
    a = distance_to_curve(ink, ref_curve)
    length = polyline_length(ref_curve)
    n = int(np.clip(np.ceil(ARC_SAMPLES_PER_TOLERANCE * length / tolerance_m), ARC_SAMPLES_MIN, ARC_SAMPLES_MAX))
    b = distance_to_curve(resample_by_arc_length(ref_curve, n), ink_curve)
    return a, b, length


def _contour_summary(rms_a: float, rms_b: float, coverage: float, tolerance_m: float) -> dict:
    return {
        "contour_rmse_mm": float(np.sqrt(0.5 * (rms_a**2 + rms_b**2))) * 1e3,
        "contour_ink_to_reference_rmse_mm": rms_a * 1e3,
        "contour_reference_to_ink_rmse_mm": rms_b * 1e3,
        "coverage": float(coverage),
        "coverage_tolerance_mm": float(tolerance_m) * 1e3,
    }


def strokes_contour_metrics(pairs, tolerance_m: float) -> dict:
    """:func:`contour_metrics` of several strokes together: ``pairs`` a list of (ink (N_i, 2),
    reference (M_i, 2)) [m], each stroke's ink against its own reference (a pen lifted between
    strokes draws no line from one to the next). Ink to reference: the RMS over all ink samples;
    reference to ink and coverage: over the strokes' references together, uniformly in arc length
    (each stroke weighted by its length). One pair: :func:`contour_metrics` itself."""
    pairs = list(pairs)
    if len(pairs) == 1:
        return contour_metrics(*pairs[0], tolerance_m)
    parts = [_contour_distances(ink, ref, tolerance_m) for ink, ref in pairs]
    a = np.concatenate([p[0] for p in parts])
    lengths = np.array([p[2] for p in parts])
    weights = lengths / lengths.sum() if lengths.sum() > 0 else np.full(len(parts), 1.0 / len(parts))
    rms_b = float(np.sqrt(sum(w * np.mean(p[1] ** 2) for w, p in zip(weights, parts))))
    coverage = float(sum(w * np.mean(p[1] <= tolerance_m) for w, p in zip(weights, parts)))
    return _contour_summary(float(np.sqrt(np.mean(a**2))), rms_b, coverage, tolerance_m)


def stroke_pairs(letter: LetterPlan, t, pen_tip, t_reached: float, spans=None) -> list:
    """``[(ink (N, 2), reference (M, 2)), ...]`` in the plane [m]: for each pen-down interval of
    ``letter`` (or each of ``spans``, ``[(t0, t1), ...]`` [s]) that began by ``t_reached`` [s]
    and has log samples, the pen tip ``pen_tip`` (N, 3) at the log times ``t`` inside it and the
    reference from its start to its end or ``t_reached``."""
    t = np.asarray(t, dtype=float)
    out = []
    for t0, t1 in (letter.strokes() if spans is None else spans):
        sel = (t >= t0) & (t <= t1)
        if t0 > t_reached or not sel.any():
            continue
        end = min(t1, t_reached)
        keep = (letter.t >= t0) & (letter.t < end)
        ref = np.concatenate([letter.reference[keep], reference_at(letter, [end])])
        out.append((in_plane(letter, np.asarray(pen_tip)[sel]), in_plane(letter, ref)))
    return out


def reference_reached(letter: LetterPlan, t_reached: float) -> np.ndarray:
    """(K, 3) the reference's samples up to the simulated time ``t_reached`` [s], with the
    reference at ``t_reached`` as the last point (K >= 1 once the writing began)."""
    keep = letter.t < t_reached
    points = letter.reference[keep]
    end = reference_at(letter, [min(t_reached, letter.t_end)])
    return np.concatenate([points, end]) if t_reached >= letter.t_start else points[:0]


def deviation_along_push(t, e_vec_mm, push_xy, t0: float, t1: float, axes) -> dict:
    """The pen's displacement along a push: ``push_vector`` (3,) the unit mean direction in W of the
    in-plane push force ``push_xy`` (N, 2) [N] over [t0, t1), and ``deviation_along_push_mm``, the
    largest of ``(e(t) - e_0) . u`` over [t0, t1 + RECOVERY_S] with e the in-plane error vectors
    ``e_vec_mm`` (N, 2) [mm] and e_0 their median over the BASELINE_S before t0 (the lag the pen
    had anyway). ``axes`` (3, 2): the paper's in-plane axes in W. NaN if the push force is zero."""
    t = np.asarray(t, dtype=float)
    during = (t >= t0) & (t < t1)
    sel = (t >= t0) & (t <= t1 + RECOVERY_S)
    before = (t >= t0 - BASELINE_S) & (t < t0)
    mean_push = np.asarray(push_xy, dtype=float)[during].mean(axis=0) if during.any() else np.zeros(2)
    norm = float(np.linalg.norm(mean_push))
    if norm == 0 or not sel.any():
        return {"push_vector": [float("nan")] * 3, "deviation_along_push_mm": float("nan")}
    u = mean_push / norm
    e0 = np.median(e_vec_mm[before], axis=0) if before.any() else np.zeros(2)
    along = (e_vec_mm[sel] - e0) @ u
    return {"push_vector": (np.asarray(axes) @ u).tolist(), "deviation_along_push_mm": float(along.max())}


def paired_push_deviations(pushed: dict, control: dict, windows) -> list[dict]:
    """Each push's effect measured against a control run: the same scenario without its pushes
    (the same hand, plan and sensor noise), so the letter's own tracking error cancels.

    Args:
        pushed, control: traces (``time`` (N,) [s], ``pen_tip`` (N, 3) p_WP [m], ``push`` (N, 3)
            [N] for ``pushed``), logged at the same times; the shorter (a run that stopped early)
            bounds both.
        windows: per push, its ``[t0, t1]`` [s].

    Returns: per push, ``paired_deviation_along_push_mm``, the largest ``(p_pushed - p_control) . u``
    over [t0, t1 + RECOVERY_S] with u the push force's unit direction at its peak [mm]
    (NaN when the push is not in the traces)."""
    n = min(len(pushed["time"]), len(control["time"]))
    t = np.asarray(pushed["time"][:n], dtype=float)
    diff = np.asarray(pushed["pen_tip"][:n], dtype=float) - np.asarray(control["pen_tip"][:n], dtype=float)
    force = np.asarray(pushed["push"][:n], dtype=float)
    out = []
    for t0, t1 in windows:
        sel = (t >= t0) & (t <= t1 + RECOVERY_S)
        peak = force[sel][np.argmax(np.linalg.norm(force[sel], axis=1))] if sel.any() else np.zeros(3)
        norm = float(np.linalg.norm(peak))
        dev = float(np.max(diff[sel] @ (peak / norm))) * 1e3 if norm > 0 else float("nan")
        out.append({"paired_deviation_along_push_mm": dev})
    return out


def shared_metrics(trace: dict, letter: LetterPlan, pushes, *, lower, upper, sim_seconds: float,
                   wall_seconds: float, cpu_seconds: float, coverage_tolerance_m: float) -> dict:
    """The metrics both robots have (see :data:`SCHEMA`) from the logged ``trace`` arrays
    (``time``, ``pen_tip``, ``state``; ``writing`` mask), ``coverage_tolerance_m`` [m] the
    ``coverage`` tolerance.

    Raises:
        MetricError: if the run reached the end of the writing and no log sample lies in the
            writing time (``log_period_s`` too long).
    """
    t = trace["time"]
    w = trace["writing"]
    if not w.any() and sim_seconds >= letter.t_end - 1e-9:
        raise MetricError(
            f"no log sample lies in the writing time [{letter.t_start:g}, {letter.t_end:g}] s: "
            f"the writing-time metrics (tracking_rmse_mm, contour_rmse_mm, coverage, ...) cannot be computed; "
            f"give a shorter log_period_s")
    e_vec = (in_plane(letter, trace["pen_tip"]) - in_plane(letter, trace["reference"])) * 1e3
    e = np.linalg.norm(e_vec, axis=1)
    push_xy = in_plane(letter, trace["push"] + letter.plane.origin) if "push" in trace else np.zeros((len(t), 2))
    quiet = w.copy()
    windows = []
    for p in pushes:
        t0, t1 = float(p.window[0]), float(p.window[1])
        sel = (t >= t0) & (t <= t1 + RECOVERY_S)
        quiet &= ~sel
        before = (t >= t0 - BASELINE_S) & (t < t0)
        max_dev = float(e[sel].max()) if sel.any() else float("nan")
        base = float(np.median(e[before])) if before.any() else 0.0
        window = {
            "window": [t0, t1], "direction": p.direction, "magnitude_N": float(p.magnitude_N), "profile": p.profile,
            "max_deviation_mm": max_dev, "push_deviation_mm": max_dev - base,
        }
        window.update(deviation_along_push(t, e_vec, push_xy, t0, t1, letter.plane.axes))
        windows.append(window)
    if w.any() and letter.pen_up:  # a text: each stroke against its own reference
        contour = strokes_contour_metrics(stroke_pairs(letter, t, trace["pen_tip"], float(sim_seconds)),
                                          coverage_tolerance_m)
    elif w.any():
        contour = contour_metrics(in_plane(letter, trace["pen_tip"][w]),
                                  in_plane(letter, reference_reached(letter, float(sim_seconds))), coverage_tolerance_m)
    else:  # stopped before the writing began: undefined by definition
        contour = dict.fromkeys(("contour_rmse_mm", "contour_ink_to_reference_rmse_mm",
                                 "contour_reference_to_ink_rmse_mm", "coverage"), float("nan"))
        contour["coverage_tolerance_mm"] = float(coverage_tolerance_m) * 1e3
    height = (trace["pen_tip"] - letter.plane.origin) @ letter.plane.normal
    n_q = len(lower)
    q = trace["state"][:, :n_q]
    return {
        "source": letter.source,
        "letter_height_m": float(letter.letter_height_m),
        "tracking_rmse_mm": _rms(e, w),
        "tracking_rmse_unperturbed_mm": _rms(e, quiet),
        "tracking_max_error_mm": float(e[w].max()) if w.any() else float("nan"),
        **contour,
        "plane_error_max_mm": float(np.max(np.abs(height[w]))) * 1e3 if w.any() else float("nan"),
        "joint_limit_violations": int(np.sum((q < np.asarray(lower) - 1e-9) | (q > np.asarray(upper) + 1e-9))),
        "perturbations": windows,
        "sim_seconds": float(sim_seconds),
        "wall_seconds": float(wall_seconds),
        "cpu_seconds": float(cpu_seconds),
        "realtime_factor": float(sim_seconds / wall_seconds) if wall_seconds > 0 else float("nan"),
        "realtime_factor_cpu": float(sim_seconds / cpu_seconds) if cpu_seconds > 0 else float("nan"),
    }


def json_safe(value):
    """``value`` with NaN/inf floats as None and numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
