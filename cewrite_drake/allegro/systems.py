"""LeafSystems of the Allegro writing diagram.

* :class:`JointTrajectorySource`: the decoded q(t) as a cubic PiecewisePolynomial; outputs the
  desired state [q; v] and acceleration.
* :class:`VirtualFramePen`: the pen tip (and the virtual frame's origin and the fingertip
  distances) from the plant's state, by the batched kinematics of :mod:`.kinematics`.
* :class:`InkTrace`: draws the pen and the ink it leaves on the paper in Meshcat (and into a
  Meshcat recording), from the pen ports alone.

No system keeps mutable state on ``self``: outputs are functions of the context, and the ink
dots are named by their publish time.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer
from pydrake.trajectories import PiecewisePolynomial

from .kinematics import PenKappa, pen_from_components


class JointTrajectorySource(LeafSystem):
    """Desired joint state from a sampled joint trajectory.

    A cubic spline with zero end velocities (``PiecewisePolynomial.CubicWithContinuousSecondDerivatives``)
    through the samples; held at its end values outside ``[t[0], t[-1]]``, shifted by
    ``start_time`` (s) so that the diagram can settle at the grasp first.

    Args:
        t: (T,) sample times (s), increasing.
        q: (T, n) joint positions (rad).
        start_time: when the trajectory starts in simulation time (s).

    Output ports: ``desired_state`` (2 n) = [q; v], ``desired_acceleration`` (n).
    """

    def __init__(self, t, q, *, start_time: float = 0.0):
        super().__init__()
        t = np.asarray(t, dtype=float)
        q = np.asarray(q, dtype=float)
        n = q.shape[1]
        zero = np.zeros(n)
        self._q = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(t - t[0], q.T, zero, zero)
        self._v = self._q.derivative(1)
        self._a = self._q.derivative(2)
        self._t0 = float(start_time)
        self._duration = float(t[-1] - t[0])
        self._n = n
        self.state_port = self.DeclareVectorOutputPort("desired_state", 2 * n, self.CalcDesiredState)
        self.acceleration_port = self.DeclareVectorOutputPort("desired_acceleration", n, self.CalcDesiredAcceleration)

    def _phase_time(self, context):
        tau = context.get_time() - self._t0
        return min(max(tau, 0.0), self._duration), 0.0 <= tau <= self._duration

    def CalcDesiredState(self, context, output: BasicVector):
        tau, moving = self._phase_time(context)
        q = self._q.value(tau)[:, 0]
        v = self._v.value(tau)[:, 0] if moving else np.zeros(self._n)
        output.SetFromVector(np.concatenate([q, v]))

    def CalcDesiredAcceleration(self, context, output: BasicVector):
        tau, moving = self._phase_time(context)
        output.SetFromVector(self._a.value(tau)[:, 0] if moving else np.zeros(self._n))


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


class InkTrace(LeafSystem):
    """Draws the pen and its ink in Meshcat.

    Every ``period`` seconds it moves the pen (a cylinder from ``pen_base`` to ``pen_tip``) and,
    while the tip is within ``contact_tolerance`` of the writing plane, drops an ink dot at the
    tip. Dots are named by their publish index (a function of time, not of state), and in a
    Meshcat recording each is hidden until the moment it is drawn.

    Args:
        meshcat: the Meshcat instance.
        pen_length: distance from the virtual frame's origin to the pen tip (m), fixed.
        plane_height: z of the writing plane in the world (m).
        period: publish period (s).
        contact_tolerance: largest tip height over the plane that still inks (m).
        prefix: Meshcat path of the trace.

    Input ports: ``pen_tip`` (3), ``pen_base`` (3), world frame (m).
    """

    def __init__(self, meshcat, *, pen_length: float, plane_height: float, period: float = 0.02,
                 contact_tolerance: float = 0.002, prefix: str = "ink", dot_radius: float = 0.0006):
        super().__init__()
        self._meshcat = meshcat
        self._plane_height = float(plane_height)
        self._period = float(period)
        self._tolerance = float(contact_tolerance)
        self._prefix = prefix
        self._dot = Sphere(dot_radius)
        self._ink = Rgba(0.05, 0.1, 0.6, 1.0)
        self.pen_tip_port = self.DeclareVectorInputPort("pen_tip", 3)
        self.pen_base_port = self.DeclareVectorInputPort("pen_base", 3)
        self.DeclarePeriodicPublishEvent(self._period, 0.0, self.Draw)
        meshcat.Delete(prefix)
        meshcat.SetObject(f"{prefix}/pen", Cylinder(0.004, float(pen_length)), Rgba(0.8, 0.1, 0.1, 1.0))

    def Draw(self, context):
        t = context.get_time()
        tip = self.pen_tip_port.Eval(context)
        base = self.pen_base_port.Eval(context)
        axis = tip - base
        length = float(np.linalg.norm(axis))
        if length > 0:
            R = RotationMatrix.MakeFromOneVector(axis / length, 2)
            self._meshcat.SetTransform(f"{self._prefix}/pen", RigidTransform(R, 0.5 * (tip + base)), t)
        if tip[2] - self._plane_height <= self._tolerance:
            k = int(round(t / self._period))
            path = f"{self._prefix}/dots/{k:05d}"
            self._meshcat.SetObject(path, self._dot, self._ink)
            self._meshcat.SetTransform(path, RigidTransform(tip), t)
            self._meshcat.SetProperty(path, "visible", False, 0.0)
            self._meshcat.SetProperty(path, "visible", True, t)
