"""LeafSystems of the KUKA writing diagram.

- :class:`ImpedanceController`: pen-tip Cartesian impedance (LQR gains) in the writing plane, a PI
  force regulator (feedforward + PI on the wrist sensor's normal force, anti-windup) along the
  surface normal, orientation hold, gravity, Coriolis and joint-damping compensation, null-space
  posture; a discrete controller (1 kHz by default) with its own contact-free plant, acting on
  the state estimate (:mod:`.sensing`).
- :class:`PenTrace`: pen tip position, contact force and contact flag (for the logs and metrics).

The reference and its gains come from Drake's ``TrajectorySource`` (see :mod:`.station`);
pushes and ink are the simulation layer's, shared with the other robot.

Notation: monogram (p_WP: position of the pen tip P in the world W; X_WE: pose of E in W).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer

from ...numerics.linalg import spd_solve
from .model import PEN_BODY, PEN_TIP_FRAME, R_WPen_desired, joint_damping, p_PenTip  # noqa: F401 (PEN_BODY: the pen's name)

def _floats(a) -> list:
    """The entries of a small vector (array or sequence) as Python floats."""
    return a.tolist() if isinstance(a, np.ndarray) else [float(v) for v in a]


def pen_contact(results, pen_index) -> tuple[np.ndarray, float, bool]:
    """The table's push on the pen from Drake's ``ContactResults`` (point contact).

    Returns ``(f_W, f_normal, touching)``: the total contact force on the pen (3,) [N] in the
    world, its component along the contact normals pointing out of the other body into the pen
    [N] (>= 0 when pressing), and whether the pen touches anything.
    """
    f = np.zeros(3)
    f_n = 0.0
    touching = False
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        if info.bodyB_index() == pen_index:
            f_on_pen = info.contact_force()
        elif info.bodyA_index() == pen_index:
            f_on_pen = -info.contact_force()
        else:
            continue
        # nhat_BA_W points from B into A; the force on B pushes it along -nhat, the force on A along +nhat.
        nhat = info.point_pair().nhat_BA_W
        f_n += float(f_on_pen @ (-nhat if info.bodyB_index() == pen_index else nhat))
        f = f + f_on_pen
        touching = True
    return f, f_n, touching


class ImpedanceController(LeafSystem):
    """LQR Cartesian impedance of the pen tip (acting on a state estimate: with the Kalman filter of
    :mod:`.sensing`, an LQR impedance with a Kalman state observer), a discrete controller at ``period`` seconds.

    With the pen tip P, its Jacobian J (6 x 7, [angular; translational] in W), the controller
    plant's mass matrix M, bias C v and gravity tau_g, and the task inertia
    Lambda = (J M^-1 J^T)^-1, the torque is

        F = Lambda (a_ff + [a_rot; 0] - Jdot v) + [0; F_xy; F_z]
        tau = J^T F + C v + tau_fric(v) + (I - J^T Lambda J M^-1) M a_null,  a_null = k_null (q0 - q) - d_null v
        tau_fric(v) = b v + tau_c tanh(v / v_c)

    (tau_fric the joint friction the controller believes the arm has and compensates, per joint:
    ``joint_viscous`` b, default the model files' damping, and ``joint_coulomb`` tau_c, default
    none, smoothed at ``coulomb_velocity`` v_c; its own nominal values, not the plant's; no gravity term: the robot's driver adds its
    gravity compensation -tau_g to the command, as a real iiwa in torque mode does and Drake's
    ``SimIiwaDriver`` does in ``torque_only`` mode, so the command is the torque *beyond* gravity) with F_xy = K_t (x_ref - p_xy) + D_t (xdot_ref - v_xy) (the LQR gains), a_ff = (0, xddot_ref, 0),
    a_rot = k_rot * axis_angle(R_des R_WP^T) - d_rot w (orientation hold and posture are set in
    acceleration units [1/s^2, 1/s], so the light wrist stays stable at 1 kHz), and the normal
    force regulator

        F_z = -f_cmd - d_z v_z,  f_cmd = pen_force + k_pf e_k + I_k,  e_k = pen_force - f_meas_k
        I_k = clip(I_{k-1} + k_if * period * e_k, -i_max, i_max)   (only while f_meas_k > 0)

    plus, with ``d_z_accel`` [1/s] > 0, the normal damping in acceleration units, a_task_z = -d_z_accel v_z
    (through Lambda: the arm's apparent mass along z at the tip, 6-8 kg here against 0.3-0.5 kg
    in the plane, so that the pen bouncing on the paper's contact stiffness, a 6-10 Hz mode, is
    damped by the state rather than by the delayed force reading).

    (feedforward + PI on the measured normal force f_meas = z component of the wrist sensor's
    ``f_W``; anti-windup: the integral is
    clamped and frozen while the pen is off the paper, so a lift does not wind it up). The
    integral I [N] is discrete state in the Context. With ``k_pf = k_if = 0`` it is the plain
    feedforward.

    The pen-up phase (a text's transits; the plan's ``pen_phase`` input: 1 pen down, 0 pen up, 0.5
    the guarded descent): the controller's pen mode (discrete state, 1 down, 0 up) goes up when
    the phase falls below 0.25 and down when it rises above 0.75 or, during the descent, when the
    measured normal force exceeds ``touch_force``. Pen up, z is under position control in
    acceleration units and the integral is frozen and applied as the feedforward of the gravity
    error it learned on the paper:

        a_task_z = zddot_ref + k_z (z_ref - z) + d_zu (zdot_ref - v_z),   F_z = -I - f_rel

    with f_rel the release: at the lift the set point f_set it pressed with, decaying by
    exp(-period / release_tau) every tick (the pen unloads over a few ticks instead of one, so the
    hand-over to the height control does not kick the pen across the paper). At a touch-down the force set point f_set (discrete state, ``pen_force`` while writing)
    starts at the measured force and ramps to ``pen_force`` at ``force_ramp`` N/s, so that the
    regulator takes over from the touch without a jump (e_k = f_set - f_meas_k, f_cmd = f_set +
    k_pf e_k + I_k). A plan that never lifts (phase 1 throughout) never leaves the down mode, and
    f_set stays ``pen_force``: the regulator above, unchanged.

    The controller plant is the arm with its pen and no table (no contact), as Drake practice does;
    ``model_context`` (optional) is a context of it whose parameters (e.g. link masses with an
    error) the controller's model uses.

    Its model also predicts the joint acceleration the torque gives (for the Kalman filter,
    :func:`.sensing.kalman_estimator`): with the driver's gravity compensation applied too,
    ``a = M^-1 (tau - C v - tau_fric(v) + J_P^T f_W) = M^-1 J^T (F + [0; f_W]) + a_null`` (the terms of
    tau cancel: the friction its model has is the friction it compensates), one product with the
    ``M^-1 J^T`` that Lambda needs: the filter evaluates no dynamics of its own.

    Input ports: ``iiwa.state`` (14) the state estimate [rad, rad/s], ``x_ref`` (2), ``xdot_ref`` (2),
    ``xddot_ref`` (2), ``K`` (4), ``D`` (4), ``f_W`` (3) the wrist sensor's force on the pen [N],
    ``z_ref`` (3) the pen tip's planned height, its rate and acceleration in W [m, m/s, m/s^2]
    (read pen up only), ``pen_phase`` (1) the plan's phase (both optional: unconnected, the pen
    stays down); with ``disturbance_compensation`` > 0, ``disturbance`` (7) the Kalman filter's
    disturbance estimate d [rad/s^2], of which that share is cancelled (``tau -= g M d``).
    Output ports: ``iiwa.torque`` (7) [N m] the command beyond gravity, held between updates (discrete state);
    ``impedance_force`` (2) F_xy [N] of the same update (the LQR's input u);
    ``model_acceleration`` (7) a [rad/s^2] of the same update.
    Discrete state: the torque (7) [N m], the force integral I (1) [N], F_xy (2) [N], a (7) [rad/s^2],
    the pen mode (1), the force set point f_set (1) [N].
    Cache entry: the controller plant's Context at the measured state (allocated in this
    system's Context, so the system itself holds no mutable state).
    """

    def __init__(
        self, controller_plant, *, period: float, pen_force: float, q_nominal,
        k_rot: float = 400.0, d_rot: float = 40.0, d_z: float = 40.0, d_z_accel: float = 0.0, k_null: float = 10.0,
        d_null: float = 6.0,
        force_kp: float = 1.0, force_ki: float = 20.0, force_i_max: float = 1.0, model_context=None,
        k_z_up: float = 400.0, d_z_up: float = 40.0, touch_force: float = 0.5, force_ramp: float = 10.0,
        release_tau: float = 0.03, joint_viscous=None, joint_coulomb=None, coulomb_velocity: float = 0.02,
        disturbance_gain: float = 0.0,
    ):
        super().__init__()
        self._plant = controller_plant
        self._frame_P = controller_plant.GetFrameByName(PEN_TIP_FRAME)
        self._W = controller_plant.world_frame()
        n = controller_plant.num_positions()
        self._n = n
        self._period = float(period)
        self._pen_force = float(pen_force)
        self._q0 = np.asarray(q_nominal, dtype=float)
        self._R_des = R_WPen_desired
        self._origin = np.zeros(3)
        self._gains = dict(k_rot=k_rot, d_rot=d_rot, d_z=d_z, d_z_accel=float(d_z_accel), k_null=k_null, d_null=d_null)
        self._force_gains = (float(force_kp), float(force_ki), float(force_i_max))
        self._pen_up = (float(k_z_up), float(d_z_up), float(touch_force), float(force_ramp))
        self._release_decay = float(np.exp(-self._period / release_tau))
        self._state_port = self.DeclareVectorInputPort("iiwa.state", 2 * n)
        self._disturbance_gain = float(disturbance_gain)
        if not 0.0 <= self._disturbance_gain <= 1.0:
            raise ValueError(f"disturbance_gain must be in [0, 1], got {disturbance_gain}")
        self._disturbance_port = (self.DeclareVectorInputPort("disturbance", n) if self._disturbance_gain > 0 else None)
        self._x_port = self.DeclareVectorInputPort("x_ref", 2)
        self._xdot_port = self.DeclareVectorInputPort("xdot_ref", 2)
        self._xddot_port = self.DeclareVectorInputPort("xddot_ref", 2)
        self._K_port = self.DeclareVectorInputPort("K", 4)
        self._D_port = self.DeclareVectorInputPort("D", 4)
        self._f_port = self.DeclareVectorInputPort("f_W", 3)
        self._z_port = self.DeclareVectorInputPort("z_ref", 3)
        self._phase_port = self.DeclareVectorInputPort("pen_phase", 1)
        self._damping = joint_damping(controller_plant) if joint_viscous is None else np.asarray(joint_viscous, dtype=float)
        self._coulomb = np.zeros(n) if joint_coulomb is None else np.asarray(joint_coulomb, dtype=float)
        self._coulomb_velocity = float(coulomb_velocity)
        if self._damping.shape != (n,) or self._coulomb.shape != (n,) or not self._coulomb_velocity > 0:
            raise ValueError(f"joint_viscous and joint_coulomb must be ({n},), coulomb_velocity > 0")
        context0 = controller_plant.CreateDefaultContext() if model_context is None else model_context
        # The controller plant's Context lives in this system's Context (a cache entry that
        # depends on the measured state only), not on the system: clones and parallel
        # simulations of the diagram each get their own.
        self._plant_context_entry = self.DeclareCacheEntry(
            description="controller plant context at the measured state",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(context0.Clone()),
                calc=self._CalcPlantContext,
            ),
            prerequisites_of_calc={self.input_port_ticket(self._state_port.get_index())},
        )
        self._torque_state = self.DeclareDiscreteState(n)
        self._integral_state = self.DeclareDiscreteState(1)
        self._force_state = self.DeclareDiscreteState(2)
        self._accel_state = self.DeclareDiscreteState(n)
        self._mode_state = self.DeclareDiscreteState(np.ones(1))
        self._setpoint_state = self.DeclareDiscreteState(np.full(1, self._pen_force))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.UpdateTorque)
        # No zero-torque first step: the initial torque is the feedforward (no measurement yet).
        self.DeclareInitializationDiscreteUpdateEvent(self.InitializeTorque)
        self._torque_port = self.DeclareStateOutputPort("iiwa.torque", self._torque_state)
        self.DeclareStateOutputPort("impedance_force", self._force_state)
        self.DeclareStateOutputPort("model_acceleration", self._accel_state)

    def _CalcPlantContext(self, context, value):
        self._plant.SetPositionsAndVelocities(value.get_mutable_value(), self._state_port.Eval(context))

    def normal_force_command(self, f_meas: float, integral: float, f_set: float | None = None) -> tuple[float, float]:
        """One step of the PI force regulator: ``(f_cmd, integral')`` [N] (see the class doc).

        Args:
            f_meas: measured normal force of the table on the pen [N] (0: not touching).
            integral: the regulator's integral I_{k-1} [N].
            f_set: the force set point [N] (None: ``pen_force``).
        """
        kp, ki, i_max = self._force_gains
        f_set = self._pen_force if f_set is None else f_set
        e = f_set - f_meas
        if f_meas > 0.0:
            integral = min(max(integral + ki * self._period * e, -i_max), i_max)
        return f_set + kp * e + integral, integral

    def pen_mode_step(self, mode: float, phase: float, f_meas: float, f_set: float) -> tuple[float, float]:
        """The pen mode and force set point of this tick: ``(mode', f_set')`` (see the class doc;
        pen up, f_set is the release f_rel).

        Args:
            mode: the last tick's mode (1 down, 0 up); phase: the plan's pen phase now.
            f_meas: the measured normal force [N]; f_set: the last tick's set point [N].
        """
        _, _, touch, ramp = self._pen_up
        if phase < 0.25:  # up: the release decays from the set point pressed with at the lift
            return 0.0, f_set * self._release_decay if mode < 0.5 else f_set
        if mode < 0.5:
            if not (phase > 0.75 or f_meas > touch):
                return 0.0, f_set * self._release_decay
            f_set = min(max(f_meas, 0.0), self._pen_force)  # the touch-down: the ramp starts at the force felt
        return 1.0, min(f_set + ramp * self._period, self._pen_force) if f_set < self._pen_force else f_set

    def friction_compensation(self, v) -> np.ndarray:
        """tau_fric(v) = b v + tau_c tanh(v / v_c) (7,) [N m] at the joint velocities v (7,) [rad/s]
        (see the class doc)."""
        v = np.asarray(v, dtype=float)
        return self._damping * v + self._coulomb * np.tanh(v / self._coulomb_velocity)

    def torque(self, x, x_ref, xdot_ref, xddot_ref, K, D, f_cmd: float, *, plant_context=None) -> np.ndarray:
        """The commanded torque (7,) [N m] (see the class doc); arguments as :meth:`command`."""
        return self.command(x, x_ref, xdot_ref, xddot_ref, K, D, f_cmd, plant_context=plant_context)[0]

    def command(self, x, x_ref, xdot_ref, xddot_ref, K, D, f_cmd: float, *, f_W=None, plant_context=None,
                z_ref=None, disturbance=None):
        """``(tau (7,) [N m], F_xy (2,) [N], a (7,) [rad/s^2])``: the commanded torque, its impedance
        force F_xy = K_t e + D_t edot (the LQR's u) and the joint acceleration the model predicts
        under tau and the force ``f_W`` (see the class doc).

        Args:
            x: (14,) arm state q [rad], v [rad/s].
            x_ref, xdot_ref, xddot_ref: (2,) reference pen tip in the world xy plane [m, m/s, m/s^2].
            K, D: (4,) row-major 2x2 stiffness [N/m] and damping [N s/m].
            f_cmd: the normal force to press the pen down with [N] (:meth:`normal_force_command`);
                pen up (``z_ref`` given) the frozen integral I, the gravity error's feedforward.
            f_W: (3,) the measured force of the environment on the pen [N] (None: zero), for a only.
            plant_context: a context of the controller plant whose positions and velocities are
                already ``x`` (the system's cache entry), or None to make one here.
            z_ref: pen up: (3,) the planned height, rate, acceleration [m, m/s, m/s^2] (z under
                position control); None: pen down (z under the force regulator).
            disturbance: (7,) the estimated disturbance acceleration d_hat [rad/s^2] (the Kalman
                filter's), cancelled with ``disturbance_gain`` g: tau -= g M d_hat, a -= g d_hat
                (None: none).
        """
        plant, g = self._plant, self._gains
        n = self._n
        x = np.asarray(x)
        q, v = x[:n], x[n:]
        ctx = plant_context
        if ctx is None:
            ctx = plant.CreateDefaultContext()
            plant.SetPositionsAndVelocities(ctx, x)
        frame, W, o = self._frame_P, self._W, self._origin
        X_WP = frame.CalcPoseInWorld(ctx)
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame, o, W, W)
        Jdot_v = plant.CalcBiasSpatialAcceleration(ctx, JacobianWrtVariable.kV, frame, o, W, W).get_coeffs()
        M = plant.CalcMassMatrix(ctx)
        Minv_Jt = spd_solve(M, J.T)
        # The planar error terms in Python floats: a dozen 2-vector numpy operations cost more
        # than the arithmetic (this runs every controller tick).
        V = (J @ v).tolist()
        px, py, _ = X_WP.translation().tolist()
        xr, yr = _floats(x_ref)
        vxr, vyr = _floats(xdot_ref)
        k0, k1, k2, k3 = _floats(K)
        d0, d1, d2, d3 = _floats(D)
        ex, ey, evx, evy = xr - px, yr - py, vxr - V[3], vyr - V[4]
        F_x = k0 * ex + k1 * ey + d0 * evx + d1 * evy
        F_y = k2 * ex + k3 * ey + d2 * evx + d3 * evy
        # Orientation error: Drake's axis-angle of R_des R_WP^T (quaternion-based, exact near 0 and pi).
        aa = self._R_des.multiply(X_WP.rotation().inverse()).ToAngleAxis()
        k_rot = g["k_rot"] * aa.angle()
        ux, uy, uz = aa.axis().tolist()
        d_rot = g["d_rot"]
        axx, ayy = _floats(xddot_ref)
        # Null-space posture as an acceleration a_null, projected dynamically consistently:
        # (I - J^T Lambda J M^-1) M a_null = M a_null - J^T Lambda J a_null.
        a_null = g["k_null"] * (self._q0 - q) - g["d_null"] * v
        if z_ref is None:  # pen down: the force regulator
            a_z, F_z = -g["d_z_accel"] * V[5], -f_cmd - g["d_z"] * V[5]
        else:  # pen up: the height under position control, the gravity error's feedforward
            k_z, d_z = self._pen_up[:2]
            z, zd, zdd = _floats(z_ref)
            a_z, F_z = zdd + k_z * (z - X_WP.translation()[2]) + d_z * (zd - V[5]), -f_cmd
        a_task = np.array([k_rot * ux - d_rot * V[0], k_rot * uy - d_rot * V[1], k_rot * uz - d_rot * V[2], axx, ayy, a_z])
        F = spd_solve(J @ Minv_Jt, a_task - Jdot_v - J @ a_null)  # Lambda (a_task - Jdot v - J a_null)
        F += (0.0, 0.0, 0.0, F_x, F_y, F_z)
        tau = J.T @ F + M @ a_null + plant.CalcBiasTerm(ctx) + self.friction_compensation(v)
        if f_W is not None:
            F[3:] += f_W
        a = Minv_Jt @ F + a_null
        if disturbance is not None and self._disturbance_gain > 0:
            # The disturbance observer's cancellation, in the model acceleration too: the filter
            # then sees the arm it drives (its d stays the disturbance, not the residual).
            d = self._disturbance_gain * np.asarray(disturbance, dtype=float)
            tau = tau - M @ d
            a = a - d
        return tau, np.array([F_x, F_y]), a

    def _command_now(self, context, f_cmd: float, f_W, pen_down: bool = True):
        return self.command(
            self._state_port.Eval(context), self._x_port.Eval(context), self._xdot_port.Eval(context),
            self._xddot_port.Eval(context), self._K_port.Eval(context), self._D_port.Eval(context), f_cmd,
            f_W=f_W, plant_context=self._plant_context_entry.Eval(context),
            disturbance=None if self._disturbance_port is None else self._disturbance_port.Eval(context),
            z_ref=None if pen_down else self._z_port.Eval(context),
        )

    def UpdateTorque(self, context, discrete_state):
        """Periodic update: the pen mode, one PI step on the measured normal force (pen down), then the torque."""
        integral = context.get_discrete_state(self._integral_state).GetAtIndex(0)
        f_W = self._f_port.Eval(context)
        f_meas = float(f_W[2])
        # (pen_phase unconnected: a controller that never lifts, e.g. built alone in a test)
        phase = float(self._phase_port.Eval(context)[0]) if self._phase_port.HasValue(context) else 1.0
        mode, f_set = self.pen_mode_step(context.get_discrete_state(self._mode_state).GetAtIndex(0), phase, f_meas,
                                         context.get_discrete_state(self._setpoint_state).GetAtIndex(0))
        if mode > 0.5:
            f_cmd, integral = self.normal_force_command(f_meas, integral, f_set)
        else:
            f_cmd = integral + f_set
        tau, F_xy, a = self._command_now(context, f_cmd, f_W, mode > 0.5)
        discrete_state.set_value(self._torque_state, tau)
        discrete_state.set_value(self._force_state, F_xy)
        discrete_state.set_value(self._accel_state, a)
        discrete_state.get_mutable_vector(self._integral_state).SetAtIndex(0, integral)
        discrete_state.get_mutable_vector(self._mode_state).SetAtIndex(0, mode)
        discrete_state.get_mutable_vector(self._setpoint_state).SetAtIndex(0, f_set)
        return EventStatus.Succeeded()

    def InitializeTorque(self, context, discrete_state):
        """Initialization: the feedforward torque with the integral as it is (no force reading yet)."""
        integral = context.get_discrete_state(self._integral_state).GetAtIndex(0)
        tau, F_xy, a = self._command_now(context, self._pen_force + integral, self._f_port.Eval(context))
        discrete_state.set_value(self._torque_state, tau)
        discrete_state.set_value(self._force_state, F_xy)
        discrete_state.set_value(self._accel_state, a)
        return EventStatus.Succeeded()


class PenTrace(LeafSystem):
    """Pen tip position and the contact force the table applies on the pen (the simulated truth,
    for logs and metrics; no controller reads it).

    Input ports: ``body_poses`` (the plant's body poses), ``contact_results``.
    Output ports: ``pen_tip`` (3) p_WP [m], ``contact_force`` (3) f_W on the pen [N],
    ``in_contact`` (1) 1 while the pen touches anything, else 0.
    Cache entry: the pen's contact (f_W (3), touching (1)), read once per contact result by both
    contact ports.
    """

    def __init__(self, pen_body_index):
        super().__init__()
        self._pen = pen_body_index
        self._poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._contact_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._contact_entry = self.DeclareCacheEntry(
            description="the pen's contact force f_W (3) [N] and touching flag (1)",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(4)), calc=self._CalcContact),
            prerequisites_of_calc={self.input_port_ticket(self._contact_port.get_index())},
        )
        self.pen_tip_port = self.DeclareVectorOutputPort("pen_tip", 3, self.CalcPenTip)
        self.contact_force_port = self.DeclareVectorOutputPort("contact_force", 3, self.CalcContactForce)
        self.in_contact_port = self.DeclareVectorOutputPort("in_contact", 1, self.CalcInContact)

    def _CalcContact(self, context, value):
        f, _, touching = pen_contact(self._contact_port.Eval(context), self._pen)
        value.set_value(np.concatenate([f, [1.0 if touching else 0.0]]))

    def CalcPenTip(self, context, output):
        X_WPen = self._poses_port.Eval(context)[int(self._pen)]
        output.SetFromVector(X_WPen.multiply(p_PenTip))

    def CalcContactForce(self, context, output):
        output.SetFromVector(self._contact_entry.Eval(context)[:3])

    def CalcInContact(self, context, output):
        output.SetFromVector(self._contact_entry.Eval(context)[3:])
