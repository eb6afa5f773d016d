"""A hand that is not its model: the Allegro station's per-run draws (seeded), and the sensors a
real Allegro has.

:func:`draw_hand_errors` draws, from the scenario's simulation seed and the robot section's
ranges (:class:`~.config.AllegroRobot`), what the station builds and the controller is never
told: each pad's friction on the barrel and its hydroelastic modulus, the pen's mass, radius
and where it starts up its axis, each joint's Coulomb friction and motor gain. Each kind of
draw has its own generator (:func:`~cewrite_drake.robots.plant_errors.error_generator`), so
adding one never changes another's. With the section's defaults every draw is nominal.

Sensor systems (station side; the joint encoders are the shared
:class:`~cewrite_drake.robots.sensors.JointEncoders`):

* :class:`PenTracker`: a camera's time-stamped frames of the pen's tip and axis, captured at a
  frame rate, each lost with a probability, delivered after a latency drawn per frame.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem

from ..plant_errors import error_generator
from .config import AllegroRobot

#: The nominal pads' hydroelastic modulus [Pa] and friction (``models/allegro``).
PAD_MODULUS, PAD_MU = 1.0e6, 1.0
#: The pen tracker's output: [capture time (s, -1 before the first frame); tip (3) [m]; unit axis (3)].
TRACKER_SIZE = 7


@dataclass(frozen=True)
class HandErrors:
    """One run's true hand and pen (the controller keeps the nominal values).

    Attributes:
        pad_friction: (3,) thumb, index, middle pads' friction coefficient on the barrel.
        pad_modulus_Pa: (3,) their hydroelastic modulus [Pa].
        pen_mass_kg: the pen's mass [kg]; pen_radius_m: its barrel radius [m].
        pen_spawn_offset_m: how far up its axis the pen starts from the grasp's pose [m].
        joint_coulomb_Nm: (16,) each joint's Coulomb friction [N m].
        torque_gain: (16,) each motor's torque over the commanded one.
    """

    pad_friction: tuple
    pad_modulus_Pa: tuple
    pen_mass_kg: float
    pen_radius_m: float
    pen_spawn_offset_m: float
    joint_coulomb_Nm: tuple
    torque_gain: tuple

    def as_dict(self) -> dict:
        """JSON-able (``metrics.json``'s ``hand_errors``)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def _uniform(rng, r, n=None):
    lo, hi = float(r[0]), float(r[1])
    x = rng.uniform(0.0, 1.0, size=n)
    return lo + (hi - lo) * x


def draw_hand_errors(section: AllegroRobot, seed: int, n_joints: int) -> HandErrors:
    """The true hand of one run (see the module doc), from ``seed`` (the scenario's simulation seed)."""
    def rng(purpose):
        return error_generator(seed, f"allegro.{purpose}")

    log_lo, log_hi = (math.log(v) for v in section.pad_modulus_factor)
    modulus = PAD_MODULUS * np.exp(_uniform(rng("pad_modulus"), (log_lo, log_hi), 3))
    g = section.torque_gain_error
    return HandErrors(
        pad_friction=tuple(float(v) for v in _uniform(rng("pad_friction"), section.pad_friction, 3)),
        pad_modulus_Pa=tuple(float(v) for v in modulus),
        pen_mass_kg=float(_uniform(rng("pen_mass"), section.pen_mass_kg)),
        pen_radius_m=float(section.pen_radius_m + _uniform(rng("pen_radius"), section.pen_radius_error_m)),
        pen_spawn_offset_m=float(_uniform(rng("pen_spawn"), section.pen_spawn_offset_m)),
        joint_coulomb_Nm=tuple(float(v) for v in _uniform(rng("joint_friction"), section.joint_friction_Nm, n_joints)),
        torque_gain=tuple(float(v) for v in 1.0 + _uniform(rng("torque_gain"), (-g, g), n_joints)),
    )


class PenTracker(LeafSystem):
    """A camera tracking the pen, as a real one delivers it: frames captured every ``1 / rate``
    seconds (on the first tick at or after each frame time), each with Gaussian noise
    (``noise_m`` on the tip's coordinates, ``noise_m / 0.07`` on the axis: a marker 70 mm up the
    pen), lost with probability ``dropout``, delivered ``latency`` [s] after its capture (uniform
    in [low, high] per frame). The output holds the newest delivered frame with its capture time.

    Args:
        pen_body_index: the pen body; rate [1/s]; noise_m [m]; latency (low, high) [s];
        dropout [0, 1); period: the tick [s] (the status period) at which frames are taken and delivered.

    Input ports: ``body_poses`` (the plant's); ``noise`` (8): 6 unit Gaussians and 2 uniforms in
    [0, 1) (latency, dropout) from Drake ``RandomSource`` s at ``period``.
    Output port: ``frame`` (:data:`TRACKER_SIZE`): [capture time (s; -1: none yet), tip (3) [m], unit axis (3)].
    Discrete state: [frames taken (1); the delivered frame (7); K pending frames (K x 8: capture
    time, delivery time (inf: free), tip, axis)].
    """

    def __init__(self, pen_body_index, *, rate: float, noise_m: float, latency, dropout: float, period: float):
        super().__init__()
        self._pen = int(pen_body_index)
        self._rate, self._period = float(rate), float(period)
        self._latency = (float(latency[0]), float(latency[1]))
        self._dropout = float(dropout)
        self._scale = np.concatenate([np.full(3, float(noise_m)), np.full(3, float(noise_m) / 0.07)])
        self._K = int(math.ceil(self._latency[1] * self._rate)) + 2
        self._poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.noise_port = self.DeclareVectorInputPort("noise", 8)
        pending = np.tile([0.0, np.inf, 0, 0, 0, 0, 0, 0], self._K)
        x0 = np.concatenate([[0.0, -1.0], np.zeros(6), pending])
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self.Tick)
        self.frame_port = self.DeclareVectorOutputPort(
            "frame", TRACKER_SIZE, self.CalcFrame, prerequisites_of_calc={self.discrete_state_ticket(self._state)})

    def step(self, x, t: float, X_WPen, w) -> np.ndarray:
        """The state ``x`` one tick at time ``t`` [s] later, the pen at ``X_WPen``, draws ``w`` (8,)."""
        x = np.array(x, dtype=float)
        pending = x[8:].reshape(self._K, 8)
        taken = int(x[0])
        if t + 1e-9 >= taken / self._rate:  # a frame is due
            x[0] = taken + 1
            if w[7] >= self._dropout:
                free = np.flatnonzero(np.isinf(pending[:, 1]))
                if free.size:  # (K covers the longest latency: always one free)
                    lo, hi = self._latency
                    reading = np.concatenate([X_WPen.translation(), X_WPen.rotation().matrix()[:, 2]])
                    reading = reading + self._scale * np.asarray(w[:6])
                    reading[3:] /= np.linalg.norm(reading[3:])
                    pending[free[0]] = np.concatenate([[t, t + lo + (hi - lo) * w[6]], reading])
        due = np.flatnonzero(pending[:, 1] <= t + 1e-9)
        if due.size:
            newest = due[np.argmax(pending[due, 0])]
            if pending[newest, 0] > x[1]:
                x[1:8] = np.concatenate([[pending[newest, 0]], pending[newest, 2:]])
            pending[due, 1] = np.inf
        x[8:] = pending.reshape(-1)
        return x

    def Tick(self, context, discrete_state):
        x = self.step(context.get_discrete_state(self._state).get_value(), context.get_time(),
                      self._poses_port.Eval(context)[self._pen], self.noise_port.Eval(context))
        discrete_state.set_value(self._state, x)
        return EventStatus.Succeeded()

    def CalcFrame(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[1:8])
