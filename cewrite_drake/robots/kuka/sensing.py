"""What the KUKA's controller measures, and the state it acts on.

- :class:`JointEncoders`: joint positions with seeded white noise and quantisation (an arm's
  encoders measure no velocity).
- :class:`WristForceSensor`: a force/torque sensor at the pen mount, from the plant's reaction
  forces at the weld that holds the pen (seeded noise and a per-run bias, the pen's weight
  compensated); its 100 Hz low-pass is Drake's discrete ``LinearSystem`` (see :mod:`.station`).
- :class:`FiniteDifferenceEstimator`: the encoders' positions and their backward difference.
- :class:`KalmanEstimator`: a joint-space Kalman filter per joint, state ``(q, v, d)``, that
  predicts with the arm's dynamics under the applied torque and the measured contact force
  (``M^-1 (tau - C v - b v + tau_g + J^T f)``) plus a disturbance acceleration d (friction,
  pushes, model error) driven by white jerk; estimate and covariance live in the Context.

Randomness comes from Drake's ``RandomSource`` systems wired into the noise inputs, seeded per
Context by ``SetRandomContext``. Notation: monogram (f_W: a force expressed in the world W).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer

from ...numerics.estimation import joint_filter_model, measurement_variance, process_noise_for_bandwidth
from ...numerics.lqr import kalman_update_covariance
from .systems import PEN_TIP_FRAME, joint_damping

#: Prior standard deviations of the Kalman filter's initial (v [rad/s], d [rad/s^2]): the arm
#: starts at rest, the disturbance is unknown.
PRIOR_V_STD = 0.01
PRIOR_D_STD = 1.0


class JointEncoders(LeafSystem):
    """Joint encoders: ``q_measured = step * round((q + noise_std * n) / step)`` (no rounding for step 0).

    Input ports: ``state`` (2n) the plant's [q; v] [rad, rad/s]; ``noise`` (n) unit white noise
    (a ``RandomSource`` held over the sensor period).
    Output port: ``q_measured`` (n) [rad] (direct feedthrough: the encoders are read at the
    controller's tick, before the plant steps).
    """

    def __init__(self, n: int, *, noise_std: float, step: float):
        super().__init__()
        self._n = int(n)
        self._noise_std = float(noise_std)
        self._step = float(step)
        self._state_port = self.DeclareVectorInputPort("state", 2 * self._n)
        self._noise_port = self.DeclareVectorInputPort("noise", self._n)
        self.DeclareVectorOutputPort("q_measured", self._n, self.CalcMeasurement)

    def measure(self, q, noise) -> np.ndarray:
        """The reading (n,) [rad] of the true positions ``q`` with unit noise ``noise``."""
        y = np.asarray(q) + self._noise_std * np.asarray(noise)
        return self._step * np.round(y / self._step) if self._step > 0 else y

    def CalcMeasurement(self, context, output):
        x = self._state_port.Eval(context)
        output.SetFromVector(self.measure(x[: self._n], self._noise_port.Eval(context)))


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


class FiniteDifferenceEstimator(LeafSystem):
    """The encoders' positions and their backward difference as the velocity.

    ``v_k = (q_k - q_{k-1}) / period``; the last reading and its velocity are discrete state
    (by default the start posture at rest, so the first velocity is not a jump from zero).

    Input port: ``q_measured`` (n) [rad].
    Output ports: ``state_estimate`` (2n) [rad, rad/s] from this tick's reading (for the
    controller); ``last_estimate`` (2n) the one stored at the last tick (for logs, as
    :class:`KalmanEstimator`'s).
    """

    def __init__(self, n: int, *, period: float, q_initial):
        super().__init__()
        self._n = int(n)
        self._period = float(period)
        self._q_port = self.DeclareVectorInputPort("q_measured", self._n)
        self._last = self.DeclareDiscreteState(BasicVector(np.concatenate([np.asarray(q_initial, dtype=float),
                                                                             np.zeros(self._n)])))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self.Update)
        self.DeclareVectorOutputPort("state_estimate", 2 * self._n, self.CalcEstimate,
                                     {self.xd_ticket(), self.input_port_ticket(self._q_port.get_index())})
        self.DeclareStateOutputPort("last_estimate", self._last)

    def _estimate(self, context) -> np.ndarray:
        q = self._q_port.Eval(context)
        q_prev = context.get_discrete_state(self._last).get_value()[: self._n]
        return np.concatenate([q, (q - q_prev) / self._period])

    def CalcEstimate(self, context, output):
        output.SetFromVector(self._estimate(context))

    def Update(self, context, discrete_state):
        discrete_state.set_value(self._last, self._estimate(context))
        return EventStatus.Succeeded()


class KalmanEstimator(LeafSystem):
    """A Kalman filter per joint on the arm's dynamics, at ``period`` seconds.

    Per joint i the state is ``(q_i, v_i, d_i)`` (:func:`~cewrite_drake.numerics.estimation.joint_filter_model`):
    the model's joint acceleration ``a = M^-1 (tau - C v - b v + tau_g + J_P^T f_W)`` (the
    controller's model at the estimate, the applied torque ``tau``, the joint damping b, the wrist
    sensor's force f_W at the pen tip P) plus a disturbance acceleration d that a white jerk moves
    (process noise from ``bandwidth_hz``, :func:`~cewrite_drake.numerics.estimation.process_noise_for_bandwidth`);
    the measurement is the encoder's q_i with variance noise^2 + step^2 / 12. The joints share
    the model only through a (the inertia couples them there, and a is known), and A, C, W, V are
    the same for every joint, so they share one 3 x 3 covariance (a joint's covariance does not
    depend on its data).

    Timing: Drake's discrete plant steps before the discrete updates of the same tick, so a
    reading at tick k sees the state the torque held since tick k - 1 produced. The Context
    holds the posterior of the last tick; at tick k the estimate is that posterior predicted
    with the torque applied since then (the ``tau`` input, the controller's held output), then
    corrected with the reading y_k: ``xhat_{k|k}``, what the controller acts on in the same
    tick. The periodic update stores it. The covariances follow the time-varying recursion of
    :func:`~cewrite_drake.numerics.lqr.finite_horizon_kalman`.

    Input ports: ``q_measured`` (n) [rad], ``tau`` (n) the applied torque [N m], ``f_W`` (3) the
    measured force on the pen [N].
    Output ports: ``state_estimate`` (2n) [q; v] [rad, rad/s] (this tick's posterior, for the
    controller); ``disturbance`` (n) d [rad/s^2]; ``covariance`` (9) the posterior covariance,
    row-major 3 x 3 (every joint's); ``last_estimate`` (2n) the stored posterior of the last
    tick (for logs: between ticks it is the estimate of the plant's current state, while
    ``state_estimate`` would predict once more with the torque computed since).
    Discrete state: the last posterior estimate (3n, joint-major (q_i, v_i, d_i)) and its
    covariance (9), by default the start posture at rest with an uncertain disturbance.
    Cache entries: the model plant's Context at the last posterior; the new posterior.
    """

    def __init__(self, controller_plant, *, period: float, q_initial, noise_std: float, step: float,
                 bandwidth_hz: float, model_context=None):
        super().__init__()
        self._plant = controller_plant
        n = controller_plant.num_positions()
        self._n = n
        self._period = float(period)
        self._frame_P = controller_plant.GetFrameByName(PEN_TIP_FRAME)
        self._W = controller_plant.world_frame()
        self._damping = joint_damping(controller_plant)
        A, B, C = joint_filter_model(self._period)
        self._A, self._B, self._C = A, B, C
        self._r = measurement_variance(noise_std, step)
        self._V = np.array([[self._r]])
        self._Wq = process_noise_for_bandwidth(self._period, bandwidth_hz, self._r)
        self._q_port = self.DeclareVectorInputPort("q_measured", n)
        self._tau_port = self.DeclareVectorInputPort("tau", n)
        self._f_port = self.DeclareVectorInputPort("f_W", 3)
        x0 = np.zeros((n, 3))
        x0[:, 0] = np.asarray(q_initial, dtype=float)
        P0 = np.diag([self._r, PRIOR_V_STD**2, PRIOR_D_STD**2])
        self._x_state = self.DeclareDiscreteState(BasicVector(x0.ravel()))
        self._P_state = self.DeclareDiscreteState(BasicVector(P0.ravel()))
        context0 = controller_plant.CreateDefaultContext() if model_context is None else model_context
        self._plant_context = self.DeclareCacheEntry(
            description="model plant context at the last posterior",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(context0.Clone()),
                                         calc=self._CalcPlantContext),
            prerequisites_of_calc={self.xd_ticket()},
        )
        inputs = {self.xd_ticket()} | {self.input_port_ticket(p.get_index())
                                       for p in (self._q_port, self._tau_port, self._f_port)}
        self._posterior = self.DeclareCacheEntry(
            description="new posterior estimate (n, 3) and covariance (3, 3)",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make((np.zeros((n, 3)), np.zeros((3, 3)))),
                                         calc=self._CalcPosterior),
            prerequisites_of_calc=inputs,
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self.Update)
        self.DeclareVectorOutputPort("state_estimate", 2 * n, self.CalcEstimate, inputs)
        self.DeclareVectorOutputPort("disturbance", n, self.CalcDisturbance, inputs)
        self.DeclareVectorOutputPort("covariance", 9, self.CalcCovariance, inputs)
        self.DeclareVectorOutputPort("last_estimate", 2 * n, self.CalcLastEstimate, {self.xd_ticket()})

    @property
    def process_noise(self) -> np.ndarray:
        """(3, 3) the per-joint process noise of one step."""
        return self._Wq.copy()

    @property
    def measurement_variance(self) -> float:
        """The encoders' variance [rad^2] the filter assumes."""
        return self._r

    def _last(self, context):
        x = context.get_discrete_state(self._x_state).get_value().reshape(self._n, 3)
        P = context.get_discrete_state(self._P_state).get_value().reshape(3, 3)
        return x, P

    def _CalcPlantContext(self, context, value):
        x, _ = self._last(context)
        self._plant.SetPositionsAndVelocities(value.get_mutable_value(), np.concatenate([x[:, 0], x[:, 1]]))

    def _CalcPosterior(self, context, value):
        x, P = self._last(context)
        a = self.model_acceleration(self._plant_context.Eval(context), x[:, 1], self._tau_port.Eval(context),
                                    self._f_port.Eval(context))
        x_prior = x @ self._A.T + a[:, None] * self._B[None, :]
        P_prior = self._A @ P @ self._A.T + self._Wq  # the prediction step of finite_horizon_kalman
        G, P_post = kalman_update_covariance(P_prior, self._C, self._V)
        innovation = self._q_port.Eval(context) - x_prior[:, 0]
        value.set_value((x_prior + innovation[:, None] * G[:, 0][None, :], P_post))

    def CalcEstimate(self, context, output):
        x, _ = self._posterior.Eval(context)
        output.SetFromVector(np.concatenate([x[:, 0], x[:, 1]]))

    def CalcLastEstimate(self, context, output):
        x, _ = self._last(context)
        output.SetFromVector(np.concatenate([x[:, 0], x[:, 1]]))

    def CalcDisturbance(self, context, output):
        output.SetFromVector(self._posterior.Eval(context)[0][:, 2])

    def CalcCovariance(self, context, output):
        output.SetFromVector(self._posterior.Eval(context)[1].ravel())

    def model_acceleration(self, plant_context, v, tau, f_W) -> np.ndarray:
        """(n,) ``M^-1 (tau - C v - b v + tau_g + J_P^T f_W)`` [rad/s^2] at the model context's state."""
        plant = self._plant
        M = plant.CalcMassMatrix(plant_context)
        Cv = plant.CalcBiasTerm(plant_context)
        tau_g = plant.CalcGravityGeneralizedForces(plant_context)
        Jv = plant.CalcJacobianTranslationalVelocity(
            plant_context, JacobianWrtVariable.kV, self._frame_P, np.zeros(3), self._W, self._W)
        return np.linalg.solve(M, tau - Cv - self._damping * v + tau_g + Jv.T @ f_W)

    def Update(self, context, discrete_state):
        """Periodic update: keep this tick's posterior for the next."""
        x, P = self._posterior.Eval(context)
        discrete_state.set_value(self._x_state, x.ravel())
        discrete_state.set_value(self._P_state, P.ravel())
        return EventStatus.Succeeded()
