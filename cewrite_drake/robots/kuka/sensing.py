"""What the KUKA's controller measures, and the state it acts on.

- :class:`WristForceSensor`: a force/torque sensor at the pen mount, from the plant's reaction
  forces at the weld that holds the pen (seeded noise and a per-run bias, the pen's weight
  compensated); its 100 Hz low-pass is Drake's discrete ``LinearSystem`` (see :mod:`.station`).
- :func:`finite_difference_estimator`: the encoders' positions and their backward difference.
- :func:`kalman_estimator`: a joint-space Kalman filter per joint, state ``(q, v, d)``, that
  predicts with the arm's dynamics under the applied torque and the measured contact force
  (the controller's ``model_acceleration``, ``M^-1 (tau - C v - b v + tau_g + J^T f)``) plus a
  disturbance acceleration d (friction, pushes, model error) driven by white jerk.

Both estimators are linear in their inputs, so they are Drake's C++ systems (a
``TrajectoryLinearSystem`` with the time-varying Kalman gains, a ``LinearSystem`` for the
difference) in a small Diagram with named ports: nothing of them runs in Python in the loop.

Randomness comes from Drake's ``RandomSource`` systems wired into the noise inputs, seeded per
Context by ``SetRandomContext``. Notation: monogram (f_W: a force expressed in the world W).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder, LeafSystem, ValueProducer
from pydrake.systems.primitives import LinearSystem, MatrixGain, Multiplexer, TrajectoryLinearSystem
from pydrake.trajectories import PiecewisePolynomial

from ...numerics.linalg import spd_solve
from ...numerics.estimation import (
    joint_filter_model, measurement_variance, posterior_matrices, process_noise_for_bandwidth, settled_kalman_gains,
)
from .model import mass_bodies

#: Prior standard deviations of the Kalman filter's initial (v [rad/s], d [rad/s^2]): the arm
#: starts at rest, the disturbance is unknown.
PRIOR_V_STD = 0.01
PRIOR_D_STD = 1.0


class WristForceSensor(LeafSystem):
    """A force/torque sensor between the wrist and the pen: the force f_W (3) [N] the
    environment (paper, pushes) applies on the pen, expressed in the world.

    From the plant's reaction force at the weld of the pen (the force of the wrist on the pen,
    F_CJc_Jc): ``f_W = -R_WJc f_Jc - m_pen g_W`` (the pen's weight compensated; its inertial force
    m_pen a, about 1 mN here, is not), plus ``noise_std * noise + bias_std * bias``.

    Args:
        weld_index: JointIndex of the weld joint that holds the pen (the pen its child).
        pen_body_index: BodyIndex of the pen; X_PenJc: pose of the weld's child frame in the pen.
        pen_mass: the pen's mass [kg]; gravity_W: (3,) [m/s^2].

    Input ports: ``reaction_forces`` (the plant's), ``body_poses`` (the plant's), ``noise`` (3)
    unit white noise, ``bias`` (3) a unit Gaussian drawn once per run.
    Output port: ``f_W`` (3) [N], before the sensor's low-pass.
    """

    def __init__(self, weld_index, pen_body_index, X_PenJc: RigidTransform, *, pen_mass: float, gravity_W,
                 noise_std: float, bias_std: float):
        super().__init__()
        self._weld = int(weld_index)
        self._pen = int(pen_body_index)
        self._R_PenJc = X_PenJc.rotation().matrix()
        self._weight_W = float(pen_mass) * np.asarray(gravity_W, dtype=float)
        self._noise_std = float(noise_std)
        self._bias_std = float(bias_std)
        self._reaction_port = self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._noise_port = self.DeclareVectorInputPort("noise", 3)
        self._bias_port = self.DeclareVectorInputPort("bias", 3)
        self.DeclareVectorOutputPort("f_W", 3, self.CalcForce)

    def CalcForce(self, context, output):
        F_Jc = self._reaction_port.Eval(context)[self._weld]
        R_WPen = self._poses_port.Eval(context)[self._pen].rotation().matrix()
        f_W = -(R_WPen @ (self._R_PenJc @ F_Jc.translational())) - self._weight_W
        output.SetFromVector(f_W + self._noise_std * self._noise_port.Eval(context)
                             + self._bias_std * self._bias_port.Eval(context))


def _hold(n: int, period: float, x0) -> LinearSystem:
    """Drake's discrete ``LinearSystem`` ``x_{k+1} = u_k``, ``y = x``: the input sampled at each tick
    and held (a zero-order hold that starts at ``x0``, not at zero)."""
    hold = LinearSystem(np.zeros((n, n)), np.eye(n), np.eye(n), np.zeros((n, n)), period)
    hold.configure_default_state(np.asarray(x0, dtype=float))
    return hold


def _estimator_diagram(name: str, builder: DiagramBuilder, estimate, size: int, period: float, x0):
    """Export ``estimate`` as ``state_estimate`` and its value at the last tick as ``last_estimate``
    (for the logs: between ticks ``state_estimate`` would use a newer reading), then build."""
    hold = builder.AddNamedSystem("last_tick", _hold(size, period, x0))
    builder.Connect(estimate, hold.get_input_port())
    builder.ExportOutput(estimate, "state_estimate")
    builder.ExportOutput(hold.get_output_port(), "last_estimate")
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def finite_difference_estimator(n: int, *, period: float, q_initial, name: str = "state_estimator"):
    """The encoders' positions and their backward difference as the velocity (a Diagram).

    ``v_k = (q_k - q_{k-1}) / period``: Drake's discrete ``LinearSystem`` whose state is the last
    reading (by default ``q_initial``, so the first velocity is not a jump from zero) and whose
    output ``[q_k; (q_k - x) / period]`` feeds the reading through.

    Input port: ``q_measured`` (n) [rad].
    Output ports: ``state_estimate`` (2n) [rad, rad/s] from this tick's reading (for the
    controller); ``last_estimate`` (2n) the one of the last tick (for logs, as the Kalman filter's).
    """
    I, Z = np.eye(n), np.zeros((n, n))
    diff = LinearSystem(Z, I, np.vstack([Z, -I / period]), np.vstack([I, I / period]), period)
    diff.configure_default_state(np.asarray(q_initial, dtype=float))
    builder = DiagramBuilder()
    diff = builder.AddNamedSystem("difference", diff)
    builder.ExportInput(diff.get_input_port(), "q_measured")
    return _estimator_diagram(name, builder, diff.get_output_port(), 2 * n, period,
                              np.concatenate([q_initial, np.zeros(n)]))


@dataclass(frozen=True)
class JointKalmanDesign:
    """The per-joint Kalman filter, designed before the run (its covariance depends on no data).

    Attributes:
        period: the filter's step [s].
        A (3, 3), B (3,), C (1, 3): :func:`~cewrite_drake.numerics.estimation.joint_filter_model`.
        W: (3, 3) process noise of one step (from the bandwidth); r: the encoders' variance [rad^2].
        P_prior0: (3, 3) the prior covariance at the first tick, P_{0|-1} = A P0 A^T + W, P0 the
            start's (the arm at rest: v known to :data:`PRIOR_V_STD`, d unknown to :data:`PRIOR_D_STD`).
        G: (K, 3) the gain of ticks 0..K-1; every later tick uses G[-1] (the gains have settled,
            :func:`~cewrite_drake.numerics.estimation.settled_kalman_gains`).
        P_post: (K, 3, 3) the posterior covariance of the same ticks (every joint's).
    """

    period: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    W: np.ndarray
    r: float
    P_prior0: np.ndarray
    G: np.ndarray
    P_post: np.ndarray


def joint_kalman_design(period: float, *, noise_std: float, step: float, bandwidth_hz: float) -> JointKalmanDesign:
    """The :class:`JointKalmanDesign` of encoders with white noise ``noise_std`` [rad] and
    quantisation ``step`` [rad], for a disturbance bandwidth ``bandwidth_hz`` [Hz]."""
    A, B, C = joint_filter_model(period)
    r = measurement_variance(noise_std, step)
    W = process_noise_for_bandwidth(period, bandwidth_hz, r)
    P0 = np.diag([r, PRIOR_V_STD**2, PRIOR_D_STD**2])
    P_prior0 = A @ P0 @ A.T + W
    G, P_post = settled_kalman_gains(A, C, W, [[r]], P_prior0)
    return JointKalmanDesign(period=float(period), A=A, B=B, C=C, W=W, r=r, P_prior0=P_prior0,
                             G=G[:, :, 0], P_post=P_post)


def kalman_estimator(n: int, design: JointKalmanDesign, *, q_initial, name: str = "state_estimator",
                     posterior: bool = False):
    """A Kalman filter per joint on the arm's dynamics (a Diagram of Drake's C++ systems).

    Per joint i the state is ``(q_i, v_i, d_i)``: the model's joint acceleration a_i (the
    ``model_acceleration`` input, ``M^-1 (tau - C v - b v + tau_g + J_P^T f_W)`` from the
    controller's model at the estimate, with the torque it applies and the wrist sensor's force)
    plus a disturbance acceleration d that a white jerk moves; the measurement is the encoder's
    q_i. A, B, C, W, V are the same for every joint and the covariance depends on no data, so the
    gains are the time-varying recursion of
    :func:`~cewrite_drake.numerics.lqr.finite_horizon_kalman` run before the simulation
    (:func:`joint_kalman_design`), and the whole filter step is linear: at tick k

        ``xhat_{k|k} = (I - G_k C) (A xhat_{k-1|k-1} + B a_k) + G_k y_k``

    a ``TrajectoryLinearSystem`` (its matrices piecewise constant in time, one piece per tick
    until the gains settle) whose state is the last posterior (quantity-major: q (n), v (n),
    d (n); by default ``q_initial`` at rest, d = 0) and whose output is the new posterior's
    [q; v] (fed through: the controller acts on it in the same tick).

    Timing: Drake's discrete plant steps before the discrete updates of the same tick, so a
    reading at tick k sees the state the torque held since tick k - 1 produced, and
    ``model_acceleration`` is the controller's output held since tick k - 1 (the acceleration
    that torque gives).

    Input ports: ``model_acceleration`` (n) [rad/s^2], ``q_measured`` (n) [rad].
    Output ports: ``state_estimate`` (2n) [q; v] [rad, rad/s] (this tick's posterior);
    ``last_estimate`` (2n) the posterior of the last tick (for logs); with ``posterior``,
    ``posterior`` (3n) the whole posterior [q; v; d] (for :func:`delay_predictor_gain`; the filter
    then outputs it and a ``MatrixGain`` selects [q; v]).
    """
    F, H_a, H_y = posterior_matrices(design.A, design.B[:, None], design.C, design.G[:, :, None])
    K = len(design.G)
    h = design.period
    I = np.eye(n)
    blocks = [(np.kron(F[k], I), np.kron(np.hstack([H_a[k], H_y[k]]), I)) for k in range(K)]
    # Piece k holds on [(k - 1/2) h, (k + 1/2) h) (tick k inside it, never on a break); past the
    # last break the trajectory holds its last value (the settled gain).
    breaks = (np.arange(K + 1) - 0.5) * h
    blocks.append(blocks[-1])

    def pieces(select):
        return PiecewisePolynomial.ZeroOrderHold(breaks, [select(b) for b in blocks])

    rows = 3 * n if posterior else 2 * n
    filt = TrajectoryLinearSystem(pieces(lambda b: b[0]), pieces(lambda b: b[1]),
                                  pieces(lambda b: b[0][:rows]), pieces(lambda b: b[1][:rows]), h)
    filt.configure_default_state(np.concatenate([q_initial, np.zeros(2 * n)]))
    builder = DiagramBuilder()
    filt = builder.AddNamedSystem("filter", filt)
    inputs = builder.AddNamedSystem("inputs", Multiplexer([n, n]))
    builder.Connect(inputs.get_output_port(), filt.get_input_port())
    builder.ExportInput(inputs.get_input_port(0), "model_acceleration")
    builder.ExportInput(inputs.get_input_port(1), "q_measured")
    estimate = filt.get_output_port()
    if posterior:
        builder.ExportOutput(estimate, "posterior")
        select = builder.AddNamedSystem("q_v", MatrixGain(np.eye(3 * n)[: 2 * n]))
        builder.Connect(estimate, select.get_input_port())
        estimate = select.get_output_port()
    return _estimator_diagram(name, builder, estimate, 2 * n, h, np.concatenate([q_initial, np.zeros(n)]))


def delay_predictor_gain(n: int, period: float, delay: float) -> tuple[np.ndarray, int, int]:
    """The state predictor over a loop delay: ``[q_p; v_p] = G [q; v; d; a_1; ...; a_m]``.

    The Kalman posterior ``(q, v, d)`` (n each: quantity-major, as :func:`kalman_estimator`'s) is
    of the arm as the sensors saw it, ``delay`` [s] (sensing plus actuation) before the command of
    this tick acts. Over that window the arm moved under the commands not yet seen, each a
    constant acceleration for one ``period``: ``a_p`` the model acceleration of the command of
    ``p`` ticks before (tap p, newest first), plus the disturbance d throughout. In window time
    s in [0, delay], command p acts on [delay - p period, delay - (p - 1) period] clipped to the
    window; a constant acceleration on [s0, s1] adds ``(s1 - s0)`` to v and
    ``((delay - s0)^2 - (delay - s1)^2) / 2`` to q at its end; q also moves by ``delay v`` and
    ``delay^2 / 2 d`` (exact for piecewise-constant accelerations).

    Returns ``(G (2n, (3 + taps) n), taps, filter_tap)``: the gain (every joint alike, a Kronecker
    product with I_n), the number of past accelerations it reads, and which tap (1-based) is the
    acceleration that acted over the filter's last step (``1 + round(delay / period)``: the
    filter's model input).
    """
    h, D = float(period), float(delay)
    filter_tap = 1 + int(round(D / h))
    taps = max(filter_tap, int(np.ceil(D / h - 1e-9)))
    row_q = [1.0, D, 0.5 * D * D]
    row_v = [0.0, 1.0, D]
    for p in range(1, taps + 1):
        s0, s1 = max(D - p * h, 0.0), min(max(D - (p - 1) * h, 0.0), D)
        s1 = max(s1, s0)
        row_q.append(0.5 * ((D - s0) ** 2 - (D - s1) ** 2))
        row_v.append(s1 - s0)
    G = np.kron(np.array([row_q, row_v]), np.eye(n))
    return G, taps, filter_tap


def past_inputs(n: int, taps: int, period: float) -> LinearSystem:
    """The last ``taps`` samples of an input (n) sampled every ``period`` [s], newest first: Drake's
    discrete ``LinearSystem`` with state ``x_k = [u_{k-1}; ...; u_{k-taps}]`` shifted at each tick,
    output ``[u_k; u_{k-1}; ...; u_{k-taps+1}]`` (the newest fed through; zeros before the start).
    Fed the controller's held ``model_acceleration`` (at tick k the command of tick k - 1), tap p
    is the model acceleration of the command of p ticks before (:func:`delay_predictor_gain`)."""
    m = n * taps
    return LinearSystem(np.eye(m, k=-n), np.eye(m)[:, :n], np.vstack([np.zeros((n, m)), np.eye(m)[: m - n]]),
                        np.eye(m)[:, :n], period)


def gravity_mass_regressor(arm_model, context) -> np.ndarray:
    """(n, L) the joint torques [N m] of gravity on one kilogram at the centre of mass of each of the
    arm model's L bodies with a mass (``J_Bcm^T g_W``, J_Bcm the translational Jacobian of the
    body's centre of mass in W, at ``context``'s positions): ``tau_g`` is linear in the link
    masses, ``tau_g = Y m`` with the centres of mass fixed."""
    W = arm_model.world_frame()
    g_W = arm_model.gravity_field().gravity_vector()
    bodies = mass_bodies(arm_model)
    return np.column_stack([
        arm_model.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, b.body_frame(), b.default_com(),
                                                    W, W).T @ g_W for b in bodies])


class TorqueTare(LeafSystem):
    """The joint torque sensors tared in the air: ``tau_ext - Y(q) dm``, the gravity the driver's
    model misses as link mass errors dm (L) [kg] identified while the plan has the pen up
    (``pen_phase`` < 0.25: the external torque known to be zero).

    Pen up, every tick: b (7) [N m], an exponential average (time constant ``tau`` [s], afresh at
    each pen-up interval) of what the sensors read, and ``dm = pinv(Y(q)) b`` (the least-norm mass
    errors that explain it; :func:`gravity_mass_regressor` of the arm model at the estimate q).
    Pen down: dm held, so the tare follows the posture, ``Y(q) dm`` (a constant b would not: the
    gravity error changes along a letter by up to 0.7 N at the tip on ``kuka_write_G_real``).
    The centres of mass are the model's: an error of theirs would need tares at more postures. A
    plan that never lifts never tares (dm = 0: the reading unchanged).

    Input ports: ``iiwa.state`` (14) the estimate [rad, rad/s]; ``torque_external`` (7) [N m];
    ``pen_phase`` (1) the plan's phase.
    Output port: ``torque_external_tared`` (7) [N m].
    Discrete state: b (7) [N m], dm (L) [kg], whether the last tick was pen up (1); updated every
    ``period`` [s]. Cache entry: the arm model's Context at the estimate whose body masses are dm
    (the tare ``Y(q) dm`` is then Drake's gravity torques of that context: they are linear in the
    masses with the centres of mass fixed, so one call in C++ instead of the regressor's L
    Jacobians; a mass error may be negative, which this context, never simulated, allows).
    """

    def __init__(self, arm_model, *, period: float, tau: float = 0.05):
        super().__init__()
        self._plant = arm_model
        n = arm_model.num_positions()
        self._n = n
        self._alpha = float(1.0 - np.exp(-period / tau))
        self._state_port = self.DeclareVectorInputPort("iiwa.state", 2 * n)
        self._tau_port = self.DeclareVectorInputPort("torque_external", n)
        self._phase_port = self.DeclareVectorInputPort("pen_phase", 1)
        self._bodies = mass_bodies(arm_model)
        self._L = len(self._bodies)
        self._state = self.DeclareDiscreteState(n + self._L + 1)
        self._context_entry = self.DeclareCacheEntry(
            description="arm model context at the estimate, its body masses the mass errors dm",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make([arm_model.CreateDefaultContext(), np.full(self._L, np.nan)]),
                calc=self._CalcContext),
            prerequisites_of_calc={self.input_port_ticket(self._state_port.get_index()), self.xd_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareVectorOutputPort("torque_external_tared", n, self.CalcTared,
                                     prerequisites_of_calc={self.all_input_ports_ticket(), self.xd_ticket()})

    def _CalcContext(self, context, value):
        # The value: [the context, the masses it holds] (masses written only when dm changes:
        # pen down it is held, and a tick then only moves the positions).
        ctx, masses = value.get_mutable_value()
        self._plant.SetPositions(ctx, self._state_port.Eval(context)[: self._n])
        dm = context.get_discrete_state(self._state).get_value()[self._n:-1]
        if not np.array_equal(dm, masses):
            for body, m in zip(self._bodies, dm.tolist()):
                body.SetMass(ctx, m)
            masses[:] = dm

    def regressor(self, context) -> np.ndarray:
        """(7, L) :func:`gravity_mass_regressor` at the estimate."""
        return gravity_mass_regressor(self._plant, self._context_entry.Eval(context)[0])

    def Update(self, context, discrete_state):
        n = self._n
        x = context.get_discrete_state(self._state).CopyToVector()
        if self._phase_port.Eval(context)[0] < 0.25:
            tau = np.asarray(self._tau_port.Eval(context))
            b = x[:n] + self._alpha * (tau - x[:n]) if x[-1] > 0.5 else tau
            dm = np.linalg.pinv(self.regressor(context)) @ b
            discrete_state.set_value(self._state, np.concatenate([b, dm, [1.0]]))
        elif x[-1] > 0.5:
            x[-1] = 0.0
            discrete_state.set_value(self._state, x)

    def CalcTared(self, context, output):
        tau = self._tau_port.Eval(context)
        if not context.get_discrete_state(self._state).get_value()[self._n:-1].any():
            output.SetFromVector(tau)
            return
        output.SetFromVector(tau - self._plant.CalcGravityGeneralizedForces(self._context_entry.Eval(context)[0]))


class JointTorqueForce(LeafSystem):
    """The environment's force on the pen tip f_W (3) [N] from the iiwa's joint torque sensors:
    the wrench ``w = (J J^T)^-1 J tau_ext`` whose ``J^T w`` is closest to the measured external
    joint torques ``tau_ext`` (J the 6 x 7 spatial Jacobian of the pen tip in W, at the
    controller's estimate of q), its translational part. A push elsewhere on the arm (the elbow)
    reads as some tip force: the joint torques cannot tell where a force acts, but they can tell
    when no force at the tip explains them.

    With ``isolation_N_m`` > 0 (contact isolation): every ``period`` the residual
    ``r = |tau_ext - J_v^T f|`` of the least-squares pure tip force ``f`` (J_v the 3 x 7
    translational Jacobian: the pen touches the paper and is pushed at its tip, so its wrench is a
    force there, and 4 of the 7 torques are left to check it) is low-passed (first order,
    ``cutoff_hz``); while it is above ``isolation_N_m`` the output holds the last estimate made
    while both it and the unfiltered residual were below (a contact elsewhere on the arm must not
    read as pen force; the unfiltered test keeps the few ticks the filter takes to rise out of
    the value held).

    Input ports: ``iiwa.state`` (14) the state estimate [rad, rad/s]; ``iiwa.torque_external`` (7) [N m].
    Output port: ``f_W`` (3) [N].
    Discrete state (with isolation): the held force (3) [N], the low-passed residual and the
    last residual (2) [N m].
    Cache entries: the arm model's Context at the estimate; the tip's spatial Jacobian (6, 7) there.
    """

    def __init__(self, arm_model, frame_name: str, *, isolation_N_m: float = 0.0, period: float = 0.0,
                 cutoff_hz: float = 20.0):
        super().__init__()
        self._plant = arm_model
        self._frame = arm_model.GetFrameByName(frame_name)
        n = arm_model.num_positions()
        self._n = n
        self._state_port = self.DeclareVectorInputPort("iiwa.state", 2 * n)
        self._tau_port = self.DeclareVectorInputPort("iiwa.torque_external", n)
        self._context_entry = self.DeclareCacheEntry(
            description="arm model context at the estimate",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(arm_model.CreateDefaultContext()),
                                         calc=self._CalcContext),
            prerequisites_of_calc={self.input_port_ticket(self._state_port.get_index())},
        )
        self._jacobian_entry = self.DeclareCacheEntry(
            description="the pen tip's spatial Jacobian in W at the estimate",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros((6, n))),
                                         calc=self._CalcJacobian),
            prerequisites_of_calc={self._context_entry.ticket()},
        )
        self._threshold = float(isolation_N_m)
        self._isolation = None
        if self._threshold > 0:
            self._a = float(np.exp(-2.0 * np.pi * cutoff_hz * period))
            self._isolation = self.DeclareDiscreteState(5)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.UpdateIsolation)
        self.DeclareVectorOutputPort("f_W", 3, self.CalcForce)

    def _CalcContext(self, context, value):
        self._plant.SetPositions(value.get_mutable_value(), self._state_port.Eval(context)[: self._n])

    def _CalcJacobian(self, context, value):
        W = self._plant.world_frame()
        value.set_value(self._plant.CalcJacobianSpatialVelocity(
            self._context_entry.Eval(context), JacobianWrtVariable.kV, self._frame, np.zeros(3), W, W))

    def force(self, J, tau_ext) -> np.ndarray:
        """(3,) the tip force [N] of the least-squares wrench for ``J`` (6, n) and ``tau_ext`` (n,)."""
        return spd_solve(J @ J.T, J @ np.asarray(tau_ext))[3:]

    @staticmethod
    def residual(J, tau_ext) -> float:
        """|tau_ext - J_v^T f| [N m] for the least-squares pure tip force f (J_v: ``J``'s (6, n)
        translational rows): the external torque no force at the tip explains."""
        tau_ext = np.asarray(tau_ext)
        Jv = J[3:]
        return float(np.linalg.norm(tau_ext - Jv.T @ spd_solve(Jv @ Jv.T, Jv @ tau_ext)))

    def UpdateIsolation(self, context, discrete_state):
        J = self._jacobian_entry.Eval(context)
        tau = self._tau_port.Eval(context)
        x = context.get_discrete_state(self._isolation).get_value()
        raw = self.residual(J, tau)
        r = self._a * x[3] + (1.0 - self._a) * raw
        held = self.force(J, tau) if max(r, raw) <= self._threshold else x[:3]
        discrete_state.set_value(self._isolation, np.r_[held, r, raw])

    def CalcForce(self, context, output):
        if self._isolation is not None:
            x = context.get_discrete_state(self._isolation).get_value()
            if x[3] > self._threshold:
                output.SetFromVector(x[:3])
                return
        output.SetFromVector(self.force(self._jacobian_entry.Eval(context), self._tau_port.Eval(context)))
