"""LeafSystems of the Allegro writing diagram.

* :class:`VirtualFramePen`: the pen tip (and the virtual frame's origin and the fingertip
  distances) from the plant's state, by the batched kinematics of :mod:`.kinematics`.
* :class:`ObjectImpedanceController`: the physical pen's controller (virtual-frame impedance
  with the letter's K_t, D_t, grasp-map force distribution, internal squeeze, null-space posture).
* :class:`PhysicalPen`: the pen body's tip and its pose in the virtual frame (slip).
* :class:`GraspContacts`: the pads' and the paper's forces on the pen from the contact results.
* :class:`PadSlip`: the sliding (not rolling) of the pen over each pad, integrated from the bodies' motion.

The decoded q(t) comes from Drake's ``TrajectorySource`` (see :mod:`.station`); the ink is the
simulation layer's, shared with the other robot.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer

from ...numerics import grasp_kernels as kernels
from .config import AllegroRobot
from .grasp import GRAVITY, PAD_PRELOAD, ConeProgram, cross, forces_in_cones, friction_ratio, null_space, skew, skews
from .kinematics import PenKappa, pen_from_components, virtual_frame
from .realtime import DirectConeProgram, TreeKinematics


class VirtualFramePen(LeafSystem):
    """The pen tip rigidly attached to the virtual frame of the three fingertips (Fig. 10).

    Input port ``state``: the plant's state [q; v] (2 n_q).
    Output ports: ``pen_tip`` (3) p_WP (m); ``pen_base`` (3) p_WV, the virtual frame's origin
    (m); ``grasp_distances`` (3) thumb-index, thumb-middle, index-middle fingertip distances (m).
    The fingertips are computed once per state, in a cache entry of the Context that all
    three outputs read.
    """

    def __init__(self, kappa: PenKappa):
        super().__init__()
        self._kappa = kappa
        n_q = kappa.fk.n_q
        self._n_q = n_q
        self.state_port = self.DeclareVectorInputPort("state", 2 * n_q)
        self._tips_entry = self.DeclareCacheEntry(
            description="fingertip components (3 tips, 3, 1) at the input state (m)",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros((3, 3, 1))), calc=self._CalcTips),
            prerequisites_of_calc={self.input_port_ticket(self.state_port.get_index())},
        )
        self.pen_tip_port = self.DeclareVectorOutputPort("pen_tip", 3, self.CalcPenTip)
        self.pen_base_port = self.DeclareVectorOutputPort("pen_base", 3, self.CalcPenBase)
        self.grasp_port = self.DeclareVectorOutputPort("grasp_distances", 3, self.CalcGraspDistances)

    def _CalcTips(self, context, value):
        q = self.state_port.Eval(context)[: self._n_q]
        value.set_value(self._kappa.fk.tip_components(q[None, :]))

    def _tips(self, context):
        return self._tips_entry.Eval(context)  # (3 tips, 3, 1)

    def CalcPenTip(self, context, output: BasicVector):
        output.SetFromVector(pen_from_components(self._tips(context), self._kappa.p_VP)[:, 0])

    def CalcPenBase(self, context, output: BasicVector):
        output.SetFromVector(self._tips(context)[:, :, 0].mean(axis=0))

    def CalcGraspDistances(self, context, output: BasicVector):
        p = self._tips(context)[:, :, 0]
        output.SetFromVector([np.linalg.norm(p[a] - p[b]) for a, b in ((0, 1), (0, 2), (1, 2))])


def _rotation_vector(R) -> np.ndarray:
    """Axis-angle vector (3,) of a rotation matrix (3, 3) near the identity (the log map, angle < pi)."""
    c = min(max(0.5 * (float(np.trace(R)) - 1.0), -1.0), 1.0)
    angle = math.acos(c)
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = math.sin(angle)
    return w * (angle / s) if s > 1e-9 else w


#: The most the squeeze may be scaled up to keep the pads in the cone (:func:`squeeze_scale`).
LARGEST_SQUEEZE = 3.0
#: The Kalman pen filter's prior on its error state (tip [m], tilt [rad], the pads' common offset
#: [m]): the pen starts up to 1 mm from where the controller believes, its radius +-0.5 mm.
KALMAN_PRIOR_STD = np.array([1e-3, 1e-3, 1e-3, 0.02, 0.02, 0.02, 5e-4])
#: The slip's angular random walk is ``pen_slip_std_m`` over this lever [m] (the pads ~35 mm from the tip).
SLIP_LEVER_M = 0.035
#: How fast the pads' common offset (the pen's radius, the pads' indentation) may drift [m per sqrt(s)].
OFFSET_DRIFT_STD = 2e-4
#: The tracker's axis noise is its tip noise over this lever [m] (a marker 70 mm up the pen; :class:`~.hand_errors.PenTracker`).
MARKER_LEVER_M = 0.07
#: The decoded joint speed [rad/s] at which the friction feedforward reaches ~76 % of its size (tanh(1); the "e" moves its joints at up to ~0.16 rad/s).
FRICTION_FEEDFORWARD_SPEED = 0.02
#: PD holding the unused ring finger [N m/rad, N m s/rad].
K_RING, D_RING = 1.0, 0.01


def rolling_pen_twist(pads, w_pads, v_pads, p_WTip, axis, pad_radius: float, normal_weight: float = 1.0):
    """The pen's twist (v_Tip (3,) [m/s], w (3,) [rad/s]) that the pads' material at the contacts
    imposes when nothing slips (least squares over the three contacts).

    Each pad is a sphere (centre p_i, velocity v_i, angular velocity w_i) touching the barrel at
    ``c_i = p_i - pad_radius n_i``, ``n_i`` the barrel's outward normal towards p_i (from the pen's
    axis through ``p_WTip`` along ``axis``); the pen's material there moves with the pad's:
    ``v_Tip + w x (c_i - p_WTip) = v_i + w_i x (c_i - p_i)``. Rolling moves a pad's centre over
    the pen, so the pads' centres alone (the virtual frame) do not say where the pen is.

    ``normal_weight`` in (0, 1] weighs each contact's normal row against its two tangential
    (no-slip) rows: a pad pressed deeper into the barrel (a soft pad, a squeeze that rises) moves
    its centre towards the axis without moving the pen, and with the weight 1 that indentation
    rate reads as the pen's motion (measured on the randomised hand: the estimate ran 4 mm from
    the pen in 16 ms while the thumb and middle pads, antipodal, pressed from 2 to 5 N).

    Returns (v_Tip, w, contacts (3, 3), normals (3, 3)).
    """
    if normal_weight != 1.0:  # the weighted rows: the general least squares (rare: an option)
        pads = np.asarray(pads, dtype=float)
        r = pads - p_WTip
        radial = r - np.outer(r @ axis, axis)
        normals = radial / np.linalg.norm(radial, axis=1, keepdims=True)
        contacts = pads - pad_radius * normals
        v_c = np.asarray(v_pads) + cross(np.asarray(w_pads), contacts - pads)
        A = np.empty((9, 6))
        A[:, :3] = np.tile(np.eye(3), (3, 1))
        A[:, 3:] = -skews(contacts - p_WTip).reshape(9, 3)
        b = v_c.reshape(-1)
        if normal_weight != 1.0:  # rows scaled by P_i = I - (1 - w) n_i n_i^T (the normal part by w)
            Wn = np.einsum("ki,kj->kij", normals, normals)
            P = np.eye(3)[None] - (1.0 - float(normal_weight)) * Wn
            A = np.einsum("kij,kjc->kic", P, A.reshape(3, 3, 6)).reshape(9, 6)
            b = np.einsum("kij,kj->ki", P, v_c).reshape(-1)
        x = np.linalg.solve(A.T @ A, A.T @ b)  # least squares (A: 9 x 6, full rank for 3 contacts not on a line)
        return x[:3], x[3:], contacts, normals
    # The least squares of ``v_Tip + w x (c_i - p_WTip) = v_c,i`` (9 equations, 6 unknowns) in closed
    # form about the contacts' centroid c: v_Tip = mean(v_c) - w x (c - p_WTip), and w from the 3 x 3
    # normal equations sum_i (|d_i|^2 I - d_i d_i^T) w = sum_i d_i x v_c,i, d_i = c_i - c (the 6 x 6
    # normal equations with the translation eliminated; regular for 3 contacts not on a line),
    # solved by Cramer's rule, compiled (the controller's tick).
    return kernels.rolling_twist(*(np.asarray(a, dtype=float) for a in (pads, w_pads, v_pads, p_WTip, axis)),
                                 float(pad_radius))


def squeeze_scale(external, internal, normals, friction: float, *, largest: float = 3.0, steps: int = 12) -> float:
    """The smallest s in [1, ``largest``] with every pad force ``external + s internal`` (3, 3)
    inside the cone ``friction`` (bisection). Continuous in the forces where such an s exists,
    so the squeeze rises and falls smoothly (jumps of it made the pads slip). If none exists:
    ``largest`` or 1, whichever leaves the worst pad nearer its cone (the internal force is the
    equal squeeze projected into the grasp map's null space; once the pads have rolled round the
    barrel it has tangential parts of its own, and then more of it can push a pad further out:
    measured on the "e", the worst ratio 0.96 at 1x and 1.48 at 3x)."""
    ends = friction_ratio(external + np.array([1.0, largest])[:, None, None] * internal, normals).max(axis=1)
    if ends[0] <= friction:
        return 1.0
    if ends[1] > friction:
        return largest if ends[1] <= ends[0] else 1.0
    lo, hi = 1.0, largest
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if float(np.max(friction_ratio(external + mid * internal, normals))) <= friction else (mid, hi)
    return hi


def task_scale(base, task, internal, normals, friction: float, *, largest: float = 3.0, steps: int = 12) -> float:
    """The largest a in [0, 1] with the pad forces ``base + a task + s internal`` (3, 3) all
    inside the cone ``friction`` at s = 1 or s = ``largest`` (bisection; 0 if even a = 0 is
    outside at both): how much of the impedance's task wrench the grasp can transmit.

    Saturating the task (instead of commanding forces no cone can hold) keeps a push from asking
    the pads for more tangential force than friction gives them (measured: without it the
    squeeze pinned at 3x, the index pad got 0.5 N of a commanded 4.7 N and the pen fell, seed 0
    at 3.5 s). Its cone is the controller's ``friction_limit`` (0.9, near the pads' 1.0), not the
    squeeze's design cone 0.8: saturating at 0.8 and at 3x squeeze only scaled the task down 65 %
    of the unpushed "e", the pen lagged its reference (tracking RMSE 9.1 mm against 1.0) and the
    compliant/stiff push ratio fell to 1.6."""
    both = np.stack([internal, largest * internal])  # the squeeze at s = 1 and s = largest

    def inside(a):
        return bool(np.any(np.all(friction_ratio(base + a * task + both, normals) <= friction, axis=1)))

    if inside(1.0):
        return 1.0
    if not inside(0.0):
        return 0.0
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inside(mid) else (lo, mid)
    return lo


def distribute(base, task, internal, normals, G, section: AllegroRobot, program: ConeProgram | None = None,
               basis=None, moment=None) -> np.ndarray:
    """The pad forces (3, 3) [N] from the balance ``base``, the impedance's task ``task`` and the
    equal squeeze's ``internal`` part (each (3, 3), the last in the null space of the grasp map
    ``G`` (6, 9)), for the cones of the robot ``section`` (``friction_target``, ``friction_design``,
    ``friction_limit``, ``max_pad_force_N``).

    The equal squeeze ``base + task + internal`` where it keeps every pad inside the cone
    ``friction_target``; else the internal force nearest it that does, or that keeps them inside
    ``friction_design`` (:func:`~.grasp.forces_in_cones`): a push across the pen loads the index pad's
    tangent 2.3x the push, and the equal squeeze can barely press that pad (report: "Slip under
    random pushes"), while a chosen internal force moves the tangential load to the thumb and
    middle pads. Where no internal force keeps the whole task inside ``friction``, the largest
    share of the task one can (the impedance saturates). With ``friction_target`` 0, or if even
    the balance alone cannot be held, the squeeze and task scalings of :func:`squeeze_scale` and
    :func:`task_scale`.

    ``basis`` (9, d): the null space of ``G`` if the caller has it (:func:`~.grasp.internal_force_basis`
    of the contacts, in closed form), else :func:`~.grasp.null_space` (an SVD). At most two cone
    programs a call, usually one (``program``: a :class:`~.grasp.ConeProgram` to re-use, else
    one is built): first the one at ``friction_design`` with the task's share as a variable; only
    if that holds the whole task (share 1) can the nearest internal force inside the narrower
    ``friction_target`` exist, and only then is that program solved (the order of the checks
    does not change the result: a share below 1 at ``friction_design`` means no internal force
    holds the whole task inside ``friction_target``). Where ``base + task + internal`` is already
    inside the ``friction_design`` cones and caps, the first program's answer is known (share 1)
    and the target program is solved first; the first is solved only if its point is the answer.

    ``moment`` (3, 3): a second task (the orientation hold's pad forces), served after ``task``
    (the tip's): its share is the largest the cones leave once the whole of ``task`` is held (a
    second program, on the first one's forces), none of it if ``task`` is not. One share for both
    let a moment the grasp cannot hold (its capacity is ~0.005-0.02 N m at the cone 0.4, against
    ~3-5 N of force) scale the tip's force down with it: measured on the nominal hand with the
    real scenario's cones, the share fell to 0.05-0.3 from 2.6 s and the tip lost the letter."""
    g = section
    whole = task if moment is None else task + moment
    if g.friction_target > 0:
        f = base + whole + internal
        if kernels.worst_ratio(f, normals) <= g.friction_target:
            return f
        basis = null_space(G) if basis is None else basis
        solve = forces_in_cones if program is None else program.solve
        low = g.min_pad_force_N
        target_solved = False
        if moment is None and kernels.in_cones(f, normals, g.friction_design, g.max_pad_force_N, low):
            # The whole task fits the design cones: the first program's optimum is z = 0, a = 1 (its
            # cost |B z|^2 - w a is least there and nowhere else), so it holds the task, and only the
            # target program is solved. Clarabel's point of the first is wanted only if that one is
            # infeasible (then it is returned, as below). (Measured, allegro_write_e_real seed 2:
            # 102 of the 158 ticks that solved two programs; the same forces, one program fewer.)
            chosen = solve(f, normals, basis, g.friction_target, g.max_pad_force_N, min_normal=low)
            if chosen is not None:
                return chosen[0]
            target_solved = True
        shared = solve(base + internal, normals, basis, g.friction_design, g.max_pad_force_N, task=task, min_normal=low)
        if shared is not None:
            held = shared[1] >= 1.0 - 1e-4
            if held and moment is not None:
                second = solve(shared[0], normals, basis, g.friction_design, g.max_pad_force_N, task=moment,
                               min_normal=low)
                if second is None:
                    return shared[0]
                shared, held = second, second[1] >= 1.0 - 1e-4
            if held and not target_solved and (chosen := solve(f, normals, basis, g.friction_target,
                                                               g.max_pad_force_N, min_normal=low)) is not None:
                return chosen[0]
            return shared[0]
    task = whole
    external = base + kernels.task_scale(base, task, internal, normals, g.friction_limit, LARGEST_SQUEEZE, 12) * task
    s = kernels.squeeze_scale(external, internal, normals, g.friction_design, LARGEST_SQUEEZE, 12)
    return external + s * internal


def _orthonormal(R) -> np.ndarray:
    """(3, 3) the rotation nearest a near-rotation ``R`` (3, 3) by Gram-Schmidt from its third
    column (the pen's axis) (keeps the integrated estimate a rotation; rounding only; compiled:
    :func:`~cewrite_drake.numerics.grasp_kernels.orthonormal`)."""
    return kernels.orthonormal(np.asarray(R, dtype=float))


def _exp_so3(w) -> np.ndarray:
    """exp([w]x) (3, 3) of a rotation vector w (3,) [rad] (Rodrigues; compiled:
    :func:`~cewrite_drake.numerics.grasp_kernels.exp_so3`)."""
    return kernels.exp_so3(float(w[0]), float(w[1]), float(w[2]))


class ObjectImpedanceController(LeafSystem):
    """Object-level impedance of the pen held by three pads (the paper's ref. [14] style).

    The pen's pose is estimated from the joint encoders alone: from the known grasp at t = 0 it
    moves with the pads' material at the contacts (:func:`rolling_pen_twist`: no slip, rolling
    allowed), integrated at the controller's period (discrete state). With the estimated tip P
    and orientation R, the pads' centres p_i, Jacobians J_i (6 x 16) at the measured q and the
    estimate v of its rate, and the decoded pen at q_ref(t) (kappa: the virtual frame of the
    reference pads with the grasp's p_VP; its orientation R_ref = R_Vref R_V0^T R_0):

        F   = [K_t e_xy + D_t edot_xy ; d_n edot_z ; P_a (k_rot log(R_ref R^T) - d_rot w)]   (about the pads' centre)
        f   = G^+ (F - w_ext) + (I - G^+ G) f_squeeze + N z     (f: forces of the pads ON the pen)
        tau = sum_i J_i^T f_i - tau_g(q) + N_i (k_p (q_ref - q) + d_p (qdot_ref - v)) + ring PD

    with e = kappa(q_ref) - P, the letter's K_t, D_t (2 x 2, the Riccati of Q_t, in the paper's
    x, y) on ports, P_a the projection across the pen's axis (no spin moment), G the grasp map of the estimated contacts about P, w_ext the pen's weight
    plus the paper's reaction ``pen_force`` at the tip (the static balance: the pen-tip force is
    regulated by feedforward, the hand has no force sensor there), f_squeeze an equal inward
    squeeze, N z a further internal force (N: a basis of null(G)), N_i the null-space projector
    of finger i. z = 0 while every pad force is inside the cone ``friction_target``; else z is
    the least that puts them inside it (or inside ``friction``), and if none does the task [F]
    is scaled to the largest share the cone ``friction`` holds (:func:`distribute`, one small
    second-order cone program: the impedance saturates instead of commanding forces friction
    cannot give).

    The rolling estimate drifts where the pads creep over the barrel (~1 mm/s of slip at the
    contacts while writing, measured on Drake's contact; 5 mm over the "e"); with
    a camera (``section.camera_rate_hz`` > 0) a ``pen_camera`` input (the pen's tip and axis from a
    camera, :class:`PenCamera`) pulls the estimate towards it with the time constant
    ``section.camera_time_constant_s``. Its gains are the robot section's
    (:class:`~.config.AllegroRobot`: one configuration, passed as it is).

    Input ports: ``q`` (16) [rad], ``v`` (16) [rad/s], ``q_ref`` (16), ``v_ref`` (16), ``K`` (4),
    ``D`` (4) row-major 2x2 [N/m, N s/m]; with a camera ``pen_camera`` (6) [m, unit].
    Output ports: ``actuation`` (16) [N m] (before the torque limit), ``pad_forces`` (9) the
    commanded f [N], ``pen_estimate`` (6) the estimated tip [m] and axis.
    Discrete state: the pen estimate, p_WTip (3) [m] and R_WPn (9, row-major), updated every ``period``.
    Cache entries: the pads at q, v (compiled kinematics, :class:`~.realtime.TreeKinematics`), the rolling
    twist, the command.
    """

    def __init__(self, controller_plant, tips, *, X_WPen0, p_VTip, R_V0, pad_radius: float, pen_mass: float,
                 com_s: float, q_ring, period: float, section: AllegroRobot, known_wrench=None):
        super().__init__()
        # A study's extra wrench on the pen the controller is told of (benchmarks/allegro_ideal_support.py):
        # known_wrench(tip, R, tip_ref, R_ref, o) -> (6,) [N; N m about o] from the estimate and the
        # reference; None (every scenario) adds nothing.
        self._known_wrench = known_wrench
        self._no_wrench = np.zeros(6)  # (none told: the kernel's extra wrench)
        self._plant = controller_plant
        self._frames = [controller_plant.GetFrameByName(t) for t in tips]
        self._W = controller_plant.world_frame()
        n = controller_plant.num_positions()
        self._n = n
        self._p_VTip = np.asarray(p_VTip, dtype=float)  # the grasp's pen tip in V (kappa's p_VP)
        self._R_V0 = np.asarray(R_V0, dtype=float)  # V at the grasp
        self._pad_radius = float(pad_radius)
        self._pen_mass = float(pen_mass)
        self._period = float(period)
        self._com_s = float(com_s)
        self._ring = np.asarray(q_ring, dtype=int)
        self._g = section
        self._program = DirectConeProgram(3, 3)  # the force distribution's workspace (re-used every tick)
        self._columns = []  # per finger: the joints that move its pad (from the model's Jacobian sparsity)
        self._q_port = self.DeclareVectorInputPort("q", n)
        # The joint velocities: the station's (``v``), or the controller's own low-pass of the
        # encoders' backward difference (a real Allegro reports positions only).
        fc = section.velocity_filter_hz
        self._v_alpha = 1.0 - math.exp(-2.0 * math.pi * fc * self._period) if fc > 0 else 0.0
        self._v_port = self.DeclareVectorInputPort("v", n) if fc <= 0 else None
        self._q_ref_port = self.DeclareVectorInputPort("q_ref", n)
        self._v_ref_port = self.DeclareVectorInputPort("v_ref", n)
        self._K_port = self.DeclareVectorInputPort("K", 4)
        self._D_port = self.DeclareVectorInputPort("D", 4)
        # The tracker's correction: each new frame moves the estimate the share 1 - exp(-1 / (rate
        # tau)) of the way from what it was at the frame's capture time to the frame (a
        # complementary filter: rolling kinematics at high, vision at low rates; the latency is
        # undone from a history of the estimate, the correction applied to the whole history).
        tau = section.camera_time_constant_s if section.camera_rate_hz > 0 else 0.0
        self._blend = 1.0 - math.exp(-1.0 / (section.camera_rate_hz * tau)) if tau > 0 else 0.0
        self._kalman = section.pen_fusion == "kalman"
        camera = section.camera_rate_hz > 0 and (self._kalman or self._blend > 0)
        self._camera_port = self.DeclareVectorInputPort("pen_camera", 7) if camera else None
        self._no_frame = np.full(7, -1.0)  # (the compiled update's frame argument without a camera)
        latest = section.camera_latency_s[1] if camera else 0.0
        self._L = int(math.ceil(latest / self._period)) + 3  # estimates kept: the longest latency and a tick
        # [the last fused frame's capture time; L x (tip (3), axis (3)), newest first]
        self._history = self.DeclareDiscreteState(np.concatenate(
            [[-1.0], np.tile(np.concatenate([X_WPen0.translation(), X_WPen0.rotation().matrix()[:, 2]]), self._L)]))
        self._velocity = self.DeclareDiscreteState(2 * n)  # [v_hat (n); q at the last tick (n)]
        ctx = controller_plant.CreateDefaultContext()
        for f in self._frames:
            J = controller_plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, f, np.zeros(3),
                                                                   self._W, self._W)
            self._columns.append(np.flatnonzero(np.abs(J).sum(axis=0) > 0))
        self._columns = np.array(self._columns)  # (3, 4): each finger moves its pad by 4 joints
        self._kinematics = TreeKinematics(controller_plant, self._frames)  # (the pads' and gravity's, compiled)
        X0 = X_WPen0
        self._z_paper = float(X0.translation()[2])  # the grasp's tip is on the paper
        self._R_0 = X0.rotation().matrix()
        self._R_V0T_R0 = self._R_V0.T @ self._R_0
        self._weight = np.array([0.0, 0.0, -self._pen_mass * GRAVITY])  # the pen's weight [N]
        self._paper = np.array([0.0, 0.0, section.pen_force_N])  # the paper's reaction the grasp balances [N]
        self._estimate = self.DeclareDiscreteState(np.concatenate([X0.translation(), self._R_0.reshape(-1)]))
        if self._kalman:  # [the error state's covariance (7 x 7, row-major); the pads' common offset (1) [m]]
            self._filter = self.DeclareDiscreteState(np.concatenate([np.diag(KALMAN_PRIOR_STD ** 2).reshape(-1), [0.0]]))
            s = section.pen_slip_std_m
            self._Q = self._period * np.diag(np.array([s, s, s, s / SLIP_LEVER_M, s / SLIP_LEVER_M, s / SLIP_LEVER_M,
                                                       OFFSET_DRIFT_STD]) ** 2)
            self._pad_distance = section.pen_radius_m + self._pad_radius - PAD_PRELOAD
            self._pad_variance = section.pad_contact_noise_m ** 2
            c = section.camera_noise_m
            self._frame_variance = np.concatenate([np.full(3, c * c), np.full(3, (c / MARKER_LEVER_M) ** 2)])
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self.UpdateEstimate)
        if self._v_port is None:
            self._velocity_entry = self.DeclareCacheEntry(
                description="the filtered joint velocities at this tick (n) [rad/s]",
                value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(n)), calc=self._CalcVelocity),
                prerequisites_of_calc={self.input_port_ticket(self._q_port.get_index()),
                                       self.discrete_state_ticket(self._velocity), self.time_ticket()})
        # The pads at the measured q, v: read by the estimate's update and by the command alike.
        self._pads_entry = self.DeclareCacheEntry(
            description="pad centres, spatial Jacobians, angular and linear velocities, gravity torques at the measured q, v",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(()), calc=self._CalcPads),
            prerequisites_of_calc={self.input_port_ticket(self._q_port.get_index()), self._velocity_ticket()},
        )
        # The no-slip twist of the estimated pen: read by the estimate's update and by the command alike.
        self._rolling_entry = self.DeclareCacheEntry(
            description="rolling_pen_twist of the estimated pen at the measured pads",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(()), calc=self._CalcRolling),
            prerequisites_of_calc={self._pads_entry.ticket(), self.discrete_state_ticket(self._estimate)},
        )
        tickets = {self.input_port_ticket(p.get_index()) for p in
                   (self._q_port, self._q_ref_port, self._v_ref_port, self._K_port, self._D_port)}
        tickets.add(self._velocity_ticket())
        tickets.update({self._pads_entry.ticket(), self._rolling_entry.ticket()})
        tickets.add(self.discrete_state_ticket(self._estimate))
        self._command_entry = self.DeclareCacheEntry(
            description="tau (16) [N m] and the commanded pad forces (9) [N]",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(n + 9)), calc=self._CalcCommand),
            prerequisites_of_calc=tickets,
        )
        self.actuation_port = self.DeclareVectorOutputPort("actuation", n, self.CalcActuation)
        self.pad_forces_port = self.DeclareVectorOutputPort("pad_forces", 9, self.CalcPadForces)
        self.pen_estimate_port = self.DeclareVectorOutputPort(
            "pen_estimate", 6, self.CalcPenEstimate, prerequisites_of_calc={self.discrete_state_ticket(self._estimate)})

    def _velocity_ticket(self):
        if self._v_port is not None:
            return self.input_port_ticket(self._v_port.get_index())
        return self._velocity_entry.ticket()

    def velocity(self, context) -> np.ndarray:
        """(n,) the joint velocities the controller uses [rad/s]: the ``v`` input, or its own
        filter's value at the reading on ``q`` (:meth:`_filtered_velocity`, a cache entry)."""
        if self._v_port is not None:
            return self._v_port.Eval(context)
        return self._velocity_entry.Eval(context)

    def _CalcVelocity(self, context, value):
        value.set_value(self._filtered_velocity(context))

    def _filtered_velocity(self, context) -> np.ndarray:
        """The filter's value at the reading on ``q``: v_hat when it is the reading the last
        update already filtered (``q_last``), else one more filter step."""
        x = context.get_discrete_state(self._velocity).get_value()
        n = self._n
        if np.array_equal(self._q_port.Eval(context), x[n:]):
            # In one process the plant's step (an unrestricted update of its sampled outputs)
            # evaluates a tick's command before the controller's update, with the reading that
            # update filtered one tick before: a second filter step on it would give the command
            # (1 - alpha) v_hat, 0.37 v_hat at 40 Hz and 4 ms. On a real hand (status, command,
            # update) the reading is new, unless every joint stays within one encoder step: then
            # the command (and the update's estimate step) get v_hat for one tick where the filter
            # stores (1 - alpha) v_hat.
            return x[:n].copy() if self._started(context) else np.zeros(n)
        return self._filter_step(context)

    def _filter_step(self, context) -> np.ndarray:
        """(n,) ``v_hat + alpha ((q - q_last) / h - v_hat)`` at the reading on ``q`` [rad/s]: what
        the update stores (every status is a new reading, a repeated one included)."""
        x = context.get_discrete_state(self._velocity).get_value()
        n = self._n
        if not self._started(context):
            return np.zeros(n)
        v_hat, q_last = x[:n], x[n:]
        return v_hat + self._v_alpha * ((self._q_port.Eval(context) - q_last) / self._period - v_hat)

    def _started(self, context) -> bool:
        """Has the controller ticked before (its last q known)?"""
        return context.get_time() > 0.5 * self._period

    def _CalcPads(self, context, value):
        value.set_value(self._kinematics.pads(self._q_port.Eval(context), self.velocity(context)))

    def _CalcRolling(self, context, value):
        tip, R = self._unpack(context.get_discrete_state(self._estimate).get_value())
        p, _, w_p, v_p, _ = self._pads_entry.Eval(context)
        value.set_value(rolling_pen_twist(p, w_p, v_p, tip, R[:, 2], self._pad_radius, self._g.rolling_normal_weight))

    @staticmethod
    def _unpack(x):
        x = np.asarray(x, dtype=float)
        return x[:3], x[3:].reshape(3, 3)

    def estimate_step(self, x, q, v, pads=None, rolling=None):
        """The pen estimate (12,) one period later, from the estimate ``x`` (12,) and the measured q, v
        (``pads``: the pads' kinematics at them, ``TreeKinematics.pads``, ``rolling``: :func:`rolling_pen_twist` of ``x`` there, if
        already computed): ``[tip + v_tip h; orthonormal(exp([w h]x) R)]`` (compiled:
        :func:`~cewrite_drake.numerics.grasp_kernels.estimate_step`)."""
        if pads is None:
            pads = self._kinematics.pads(q, v)
        x = np.asarray(x, dtype=float)
        if rolling is None:
            p, _, w_p, v_p, _ = pads
            rolling = rolling_pen_twist(p, w_p, v_p, x[:3], x[3:].reshape(3, 3)[:, 2], self._pad_radius,
                                        self._g.rolling_normal_weight)
        return kernels.estimate_step(x, rolling[0], rolling[1], self._period)

    def UpdateEstimate(self, context, discrete_state):
        x = context.get_discrete_state(self._estimate).get_value()
        q, v = self._q_port.Eval(context), self.velocity(context)
        # what the velocity filter keeps: one step of this reading (v may be the value of a reading
        # the last update filtered, see _filtered_velocity; a repeated reading still decays)
        v_stored = v if self._v_port is not None else self._filter_step(context)
        if not self._kalman:  # the step, the history and the tracker's frame in one compiled call (see fused)
            camera = self._camera_port is not None
            rolling = self._rolling_entry.Eval(context)
            out = kernels.blend_update(np.asarray(x, dtype=float), rolling[0], rolling[1],
                                       context.get_discrete_state(self._history).get_value(),
                                       self._camera_port.Eval(context) if camera else self._no_frame, camera,
                                       context.get_time() + self._period, self._period, self._blend)
            discrete_state.set_value(self._estimate, out[:12])
            discrete_state.set_value(self._history, out[12:])
            discrete_state.set_value(self._velocity, np.concatenate([v_stored, q]))
            return EventStatus.Succeeded()
        # the Kalman filter's update (pen_fusion: kalman)
        pads = self._pads_entry.Eval(context)
        x = self.estimate_step(x, q, v, pads=pads, rolling=self._rolling_entry.Eval(context))
        history = context.get_discrete_state(self._history).get_value().copy()
        # newest first: the estimate at this tick's end (the time t + h)
        history[7:] = history[1:-6]
        history[1:4], history[4:7] = x[:3], x[3:].reshape(3, 3)[:, 2]
        P, offset = self._unpack_filter(context.get_discrete_state(self._filter).get_value())
        x, history, P, offset = self.pads_fused(x, history, P + self._Q, offset, pads[0] + self._period * pads[3])
        if self._camera_port is not None:
            x, history, P, offset = self.frame_fused(x, history, P, offset, self._camera_port.Eval(context),
                                                     context.get_time() + self._period)
        discrete_state.set_value(self._filter, np.concatenate([P.reshape(-1), [offset]]))
        discrete_state.set_value(self._estimate, x)
        discrete_state.set_value(self._history, history)
        discrete_state.set_value(self._velocity, np.concatenate([v_stored, q]))
        return EventStatus.Succeeded()

    @staticmethod
    def _unpack_filter(f):
        return np.asarray(f[:49], dtype=float).reshape(7, 7), float(f[49])

    def _corrected(self, x, history, P, offset, H, innovation, variance):
        """The error-state Kalman update: with the measurement rows ``H`` (m, 7) of the error
        [d tip (3) [m]; d theta (3) [rad] (R <- exp(d theta) R); d offset [m]], the ``innovation``
        (m,) and the measurement variances (m,): the gain, the estimate ``x`` (12,), its
        ``history`` (the same correction to every entry: the error is taken as constant over the
        latency) and the covariance ``P`` (7, 7) corrected. Returns (x, history, P, offset)."""
        S = H @ P @ H.T + np.diag(variance)
        K = np.linalg.solve(S, H @ P).T  # P H^T S^-1 (P, S symmetric)
        d = K @ innovation
        P = P - K @ S @ K.T
        P = 0.5 * (P + P.T)
        R_c = _exp_so3(d[3:6])
        tip, R = self._unpack(x)
        x = np.concatenate([tip + d[:3], _orthonormal(R_c @ R).reshape(-1)])
        history = history.copy()
        entries = history[1:].reshape(self._L, 6)
        entries[:, :3] += d[:3]
        entries[:, 3:] = entries[:, 3:] @ R_c.T
        return x, history, P, offset + float(d[6])

    def pads_fused(self, x, history, P, offset, pads):
        """The estimate after the pads' constraint (Kalman): each pad centre (``pads`` (3, 3) [m], at
        the time of ``x``) lies ``pen_radius_m + pad_radius - preload + offset`` from the pen's
        axis, with the variance ``pad_contact_noise_m^2``. Slip moves the pen in the grasp; the
        constraint says where its axis is whether it slid or rolled (not where along the axis:
        that the tracker tells)."""
        tip, R = self._unpack(x)
        z = R[:, 2]
        r = np.asarray(pads) - tip
        along = r @ z
        u = r - np.outer(along, z)
        d = np.sqrt(np.sum(u * u, axis=1))
        n = u / d[:, None]
        H = np.empty((3, 7))
        H[:, :3] = -n
        H[:, 3:6] = -along[:, None] * cross(z, n)
        H[:, 6] = -1.0
        return self._corrected(x, history, P, offset, H, self._pad_distance + offset - d, np.full(3, self._pad_variance))

    def frame_fused(self, x, history, P, offset, frame, t_next: float):
        """The estimate after a tracker ``frame`` (7,) if it is new (Kalman): the innovation is the
        frame minus the history's estimate at its capture time (as :meth:`fused`), the tip with the
        variance ``camera_noise_m^2``, the axis with that over the marker's lever squared; the
        gain from the present covariance (an approximation: the covariance at capture time is
        smaller by the process noise of the latency)."""
        s = float(frame[0])
        if s <= history[0]:
            return x, history, P, offset
        history = history.copy()
        history[0] = s
        j = int(round((t_next - s) / self._period))
        if j >= self._L:
            return x, history, P, offset
        past = history[1 + 6 * j:7 + 6 * j]
        z_m = np.asarray(frame[4:7]) / math.sqrt(float(np.dot(frame[4:7], frame[4:7])))
        H = np.zeros((6, 7))
        H[:3, :3] = np.eye(3)
        H[3:, 3:6] = -skew(past[3:])  # d z = d theta x z
        innovation = np.concatenate([np.asarray(frame[1:4]) - past[:3], z_m - past[3:]])
        return self._corrected(x, history, P, offset, H, innovation, self._frame_variance)

    def fused(self, x, history, frame, t_next: float):
        """The estimate ``x`` (12,) and its ``history`` (1 + 6 L) with a tracker ``frame`` (7,)
        fused if it is new: the frame's capture time s picks the estimate of that time (the
        history's entry ``round((t_next - s) / h)``, t_next the time the newest entry is for);
        the tip moves the share :attr:`_blend` of the way from it to the frame's tip, the axis
        turns that share of the way towards the frame's, and the whole history with them (a
        later frame then sees the corrected past, not the same error again). A frame older than
        the history is dropped."""
        s = float(frame[0])
        if s <= history[0]:
            return x, history
        history = history.copy()
        history[0] = s
        j = int(round((t_next - s) / self._period))
        if j >= self._L:
            return x, history
        past = history[1 + 6 * j:7 + 6 * j]
        a = self._blend
        d_tip = a * (np.asarray(frame[1:4]) - past[:3])
        z_m = np.asarray(frame[4:7]) / np.linalg.norm(frame[4:7])
        R_c = _exp_so3(a * cross(past[3:], z_m))
        tip, R = self._unpack(x)
        x = np.concatenate([tip + d_tip, (R_c @ R).reshape(-1)])
        entries = history[1:].reshape(self._L, 6)
        entries[:, :3] += d_tip
        entries[:, 3:] = entries[:, 3:] @ R_c.T
        return x, history

    def command(self, x, q, v, q_ref, v_ref, K, D, pads=None, rolling=None):
        """(tau (16,) [N m], pad forces (3, 3) [N]) for the pen estimate ``x`` (12,) and the inputs
        (see the class doc); ``pads``, ``rolling``: :meth:`_pads` at q, v and :func:`rolling_pen_twist` of ``x`` there if
        already computed."""
        g = self._g
        tip, R = self._unpack(x)
        p, J, w_p, v_p, tau_g = self._kinematics.pads(q, v) if pads is None else pads
        p_r, v_pr = self._kinematics.reference_pads(q_ref, v_ref)
        v_tip, w, contacts, normals = (rolling_pen_twist(p, w_p, v_p, tip, R[:, 2], self._pad_radius,
                                                         g.rolling_normal_weight) if rolling is None else rolling)
        # The impedance's wrench on the pen about the pads' centre o (its force from the tip's error in
        # the paper's x, y, damping along the normal; a moment across the pen's axis only), the
        # balance of the pen's weight and the paper's reaction, and the equal squeeze, each split over
        # the contacts by G^+ (one compiled call: :func:`~cewrite_drake.numerics.grasp_kernels.object_wrenches`,
        # whose doc says each step's why). The wrench acts about the pads' centre: a force at the tip
        # would need pad forces ~2.5x larger (the tip is 35 mm from the contacts, 14 mm apart along
        # the axis); no moment about the pen's own axis: spinning a 4 mm barrel takes tangential pad
        # forces 1 / radius times the moment, and the spin does not move the tip.
        told = self._no_wrench
        if self._known_wrench is not None:  # (a study's; from the estimate and kappa(q_ref), about o, as the kernel has them)
            p_Vr, R_Vr = kernels.virtual_frame(p_r)
            told = np.asarray(self._known_wrench(tip, R, p_Vr + R_Vr @ self._p_VTip, R_Vr @ self._R_V0T_R0,
                                                 (p[0] + p[1] + p[2]) / 3.0), dtype=float)
        rows = kernels.object_wrenches(
            tip, R, p, contacts, normals, v_tip, w, p_r, v_pr, np.asarray(K, dtype=float), np.asarray(D, dtype=float),
            self._p_VTip, self._R_V0T_R0, self._weight, self._paper, told, self._z_paper, g.normal_damping,
            g.lift_stiffness_N_per_m, g.task_force_limit_N, g.rotation_error_limit_rad, g.rotation_stiffness,
            g.rotation_damping, self._com_s, g.squeeze_N)
        base, internal, basis = rows[0].reshape(3, 3), rows[3].reshape(3, 3), rows[4:].T
        if g.moment_after_force:  # the tip's force first, the orientation hold with what the cones leave
            f = distribute(base, rows[1].reshape(3, 3), internal, normals, None, g, self._program, basis,
                           moment=rows[2].reshape(3, 3))
        else:
            f = distribute(base, (rows[1] + rows[2]).reshape(3, 3), internal, normals, None, g, self._program, basis)
        # -tau_g + sum_i J_i^T f_i + the posture minus its part that moves the pad (J^+ J, J^+ =
        # J^T (J J^T)^-1: a finger's 3 x 4 Jacobian, full row rank in the grasp), the joints' friction
        # feedforward (the low end of their Coulomb friction, along the decoded motion), the ring's PD
        tau = kernels.command_torques(np.asarray(J), f, self._columns, tau_g, q, v, q_ref, v_ref, g.posture_kp,
                                      g.posture_kd, g.joint_friction_feedforward_Nm, FRICTION_FEEDFORWARD_SPEED,
                                      self._ring, K_RING, D_RING)
        return tau, f

    def _CalcCommand(self, context, value):
        tau, f = self.command(context.get_discrete_state(self._estimate).get_value(), self._q_port.Eval(context),
                              self.velocity(context), self._q_ref_port.Eval(context),
                              self._v_ref_port.Eval(context), self._K_port.Eval(context), self._D_port.Eval(context),
                              pads=self._pads_entry.Eval(context),
                              rolling=self._rolling_entry.Eval(context))
        value.set_value(np.concatenate([tau, f.reshape(-1)]))

    def CalcActuation(self, context, output):
        output.SetFromVector(self._command_entry.Eval(context)[: self._n])

    def CalcPadForces(self, context, output):
        output.SetFromVector(self._command_entry.Eval(context)[self._n:])

    def CalcPenEstimate(self, context, output):
        tip, R = self._unpack(context.get_discrete_state(self._estimate).get_value())
        output.SetFromVector(np.concatenate([tip, R[:, 2]]))


class PhysicalPen(LeafSystem):
    """The pen body's writing point and its pose in the fingertips' virtual frame (the simulated
    truth, for logs, metrics and checks; no controller reads it).

    Input ports: ``body_poses`` (the plant's), ``state`` (the hand's [q; v]).
    Output ports: ``pen_tip`` (3) p_WTip [m]; ``pen_in_grasp`` (6) the pen tip and the pen's axis
    in the virtual frame V of the pads (p_VTip [m], unit z_V), whose drift is the slip.
    """

    def __init__(self, pen_body_index, fk, n_q: int):
        super().__init__()
        self._pen = int(pen_body_index)
        self._fk = fk
        self._n_q = n_q
        self._poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.state_port = self.DeclareVectorInputPort("state", 2 * n_q)
        self.pen_tip_port = self.DeclareVectorOutputPort("pen_tip", 3, self.CalcPenTip)
        self.pen_in_grasp_port = self.DeclareVectorOutputPort("pen_in_grasp", 6, self.CalcPenInGrasp)

    def _pose(self, context):
        return self._poses_port.Eval(context)[self._pen]

    def CalcPenTip(self, context, output):
        output.SetFromVector(self._pose(context).translation())

    def CalcPenInGrasp(self, context, output):
        X = self._pose(context)
        tips = self._fk.tip_positions(self.state_port.Eval(context)[: self._n_q])
        p_V, R_V = virtual_frame(*tips)
        output.SetFromVector(np.concatenate([R_V.T @ (X.translation() - p_V), R_V.T @ X.rotation().matrix()[:, 2]]))


class GraspContacts(LeafSystem):
    """The contact forces on the pen, by what touches it, from the plant's ``ContactResults``
    (hydroelastic patches and point pairs alike; the simulated truth, for logs and metrics).

    Args:
        pen_geometries: GeometryIds of the pen's collision geometry; pen_body: its body index.
        others: [(GeometryIds, body index)] of the thumb, index and middle pads and the paper.

    Input port: ``contact_results``.
    Output port: ``forces`` (4) [N]: the magnitude of each pad's force on the pen (thumb, index,
    middle), and the paper's normal (+z) force on the pen.
    """

    def __init__(self, pen_geometries, pen_body, others):
        super().__init__()
        self._pen_geometries = set(pen_geometries)
        self._pen_body = pen_body
        self._slot_of_geometry = {g: k for k, (geometries, _) in enumerate(others) for g in geometries}
        self._slot_of_body = {body: k for k, (_, body) in enumerate(others)}
        self._contact_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.forces_port = self.DeclareVectorOutputPort("forces", 4, self.CalcForces)

    def forces(self, results) -> np.ndarray:
        """(4,) the output for one ``ContactResults``: per pad |f| [N], then the paper's f_z [N]."""
        sums = np.zeros((4, 3))
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            f_on_m = info.F_Ac_W().translational()  # on the body of geometry M
            if surface.id_M() in self._pen_geometries:
                k, f_pen = self._slot_of_geometry.get(surface.id_N()), f_on_m
            elif surface.id_N() in self._pen_geometries:
                k, f_pen = self._slot_of_geometry.get(surface.id_M()), -f_on_m
            else:
                continue
            if k is not None:
                sums[k] += f_pen
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            f_on_b = info.contact_force()  # on body B
            if info.bodyB_index() == self._pen_body:
                k, f_pen = self._slot_of_body.get(info.bodyA_index()), f_on_b
            elif info.bodyA_index() == self._pen_body:
                k, f_pen = self._slot_of_body.get(info.bodyB_index()), -f_on_b
            else:
                continue
            if k is not None:
                sums[k] += f_pen
        return np.concatenate([np.linalg.norm(sums[:3], axis=1), [sums[3, 2]]])

    def CalcForces(self, context, output):
        output.SetFromVector(self.forces(self._contact_port.Eval(context)))


def pad_slip_velocity(X_WPen, V_WPen, pads, pen_radius: float):
    """The sliding velocity at each pad's contact (3, 3) [m/s] in the pen's frame Pn: the pen's
    material minus the pad's material at the contact point, tangential part (rolling moves the
    contact over both surfaces with equal material velocities: zero sliding).

    Args:
        X_WPen: the pen's pose (RigidTransform); V_WPen: its spatial velocity (SpatialVelocity)
            at the pen frame's origin.
        pads: [(p_WPad (3,), w_WPad (3,), v_WPad (3,))] each pad body's origin (its sphere's
            centre), angular and linear velocity in W.
        pen_radius: the barrel's radius [m]; the contact is the barrel's point nearest the pad's centre.
    """
    R = X_WPen.rotation().matrix()
    o, z = X_WPen.translation(), R[:, 2]
    w_pen, v_pen = V_WPen.rotational(), V_WPen.translational()
    out = np.zeros((3, 3))
    for i, (p, w, v) in enumerate(pads):
        r = np.asarray(p) - o
        radial = r - (r @ z) * z
        n = radial / np.linalg.norm(radial)
        c = o + (r @ z) * z + pen_radius * n
        relative = (v_pen + cross(w_pen, c - o)) - (np.asarray(v) + cross(np.asarray(w), c - np.asarray(p)))
        out[i] = R.T @ (relative - (relative @ n) * n)
    return out


class PadSlip(LeafSystem):
    """How far the pen has slid over each pad since the start: the time integral of
    :func:`pad_slip_velocity` (the simulated truth, for metrics; no controller reads it).

    Rolling pads move the pen through the fingertips' virtual frame without any slip (the
    spheres turn with the finger links), so the pen's place in that frame is no measure of
    slip; this one is zero for pure rolling and equals the slid distance for pure sliding.

    Input ports: ``body_poses``, ``body_spatial_velocities`` (the plant's).
    Output port: ``slip`` (12): per pad (thumb, index, middle) the net slid displacement in
    the pen's frame (3) [m], then per pad the slid path length (1) [m].
    Discrete state: the same 12 numbers, updated every ``period`` (forward Euler).
    """

    def __init__(self, pen_body_index, pad_body_indices, *, pen_radius: float, period: float):
        super().__init__()
        self._pen = int(pen_body_index)
        self._pads = [int(b) for b in pad_body_indices]
        self._radius = float(pen_radius)
        self._period = float(period)
        self._poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._velocities_port = self.DeclareAbstractInputPort("body_spatial_velocities",
                                                              AbstractValue.Make([SpatialVelocity()]))
        self._slip = self.DeclareDiscreteState(12)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self.Integrate)
        self.slip_port = self.DeclareStateOutputPort("slip", self._slip)

    def Integrate(self, context, discrete_state):
        X = self._poses_port.Eval(context)
        V = self._velocities_port.Eval(context)
        pads = [(X[b].translation(), V[b].rotational(), V[b].translational()) for b in self._pads]
        u = pad_slip_velocity(X[self._pen], V[self._pen], pads, self._radius)
        x = context.get_discrete_state(self._slip).get_value()
        h = self._period
        discrete_state.set_value(self._slip, np.concatenate([x[:9] + h * u.reshape(-1),
                                                             x[9:] + h * np.linalg.norm(u, axis=1)]))
        return EventStatus.Succeeded()
