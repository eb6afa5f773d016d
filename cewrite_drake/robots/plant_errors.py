"""Plant errors: what makes a simulated robot differ from its controller's model (robot-independent).

A station uses these to build a plant that is not the model its controller, its gain design
and its estimator are given (those keep the nominal model and are never told the drawn values):

- :func:`error_generator`: the numpy ``Generator`` of one purpose (``"link_inertia"``,
  ``"friction"``, ...) drawn from the scenario's simulation seed, so that adding a purpose never
  changes the draws of another.
- :func:`uniform_factors`: per-item factors ``1 + half_range * U(-1, 1)``.
- :func:`scale_body_inertias`: each body's mass and central rotational inertia scaled by its own
  factors, written into a finalized plant's Context (Drake keeps a body's spatial inertia as a
  Context parameter; a MultibodyPlant has no setter for its default).
- :class:`JointFriction`: smoothed Coulomb plus viscous joint friction ``-(tau_c tanh(v / v_s) +
  b v)``, a LeafSystem whose coefficients are numeric parameters of its Context; add its output
  to the plant's actuation.
- :func:`stable_smoothing_velocity`: the smallest ``v_s`` a discrete plant integrates stably
  (the smoothed Coulomb term is an explicit damping ``tau_c / v_s`` on the joint's inertia).
- :class:`DelayWithJitter`: ``y(t_k) = u(t_k - d_k)`` with ``d_k = delay + jitter * w_k``,
  ``w_k`` uniform in [-1, 1] per step (a Drake ``RandomSource`` on its ``noise`` input, seeded by
  ``SetRandomContext``), linear between the held samples: an actuation or sensing delay.

Units: SI (kg, kg m^2, N m, rad/s, s); shapes in each docstring.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import BasicVector, LeafSystem


def error_generator(seed: int, purpose: str) -> np.random.Generator:
    """A numpy ``Generator`` for the plant errors of one ``purpose`` (a short tag, e.g.
    ``"link_inertia"``), from the simulation ``seed`` (int >= 0): ``SeedSequence([seed,
    crc32(purpose)])``. The same (seed, purpose) gives the same draws on every machine."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(purpose.encode())]))


def uniform_factors(rng: np.random.Generator, n: int, half_range: float) -> np.ndarray:
    """(n,) factors ``1 + half_range * U(-1, 1)``, one draw each (``half_range`` 0.1: +-10 %).

    Raises:
        ValueError: ``half_range`` outside [0, 1) (a factor <= 0 is no mass).
    """
    if not 0.0 <= half_range < 1.0:
        raise ValueError(f"half_range must be in [0, 1), got {half_range}")
    return 1.0 + half_range * rng.uniform(-1.0, 1.0, size=int(n))


def scale_body_inertias(plant, plant_context, bodies, mass_factors, inertia_factors) -> list[dict]:
    """Write into ``plant_context`` (a finalized ``plant``'s) each body's spatial inertia with its
    mass times its mass factor and its rotational inertia about its centre of mass times its
    inertia factor (the centre of mass stays where the model has it).

    Args:
        bodies: the RigidBody objects to scale (n).
        mass_factors, inertia_factors: (n,) positive factors.

    Returns:
        Per body ``{"body", "mass_kg", "mass_factor", "inertia_factor"}``: the true values.
    """
    out = []
    for body, fm, fi in zip(bodies, mass_factors, inertia_factors, strict=True):
        if not (fm > 0 and fi > 0):
            raise ValueError(f"the factors of {body.name()} must be positive, got {fm}, {fi}")
        M = body.default_spatial_inertia()
        m, p_BoBcm = M.get_mass(), M.get_com()
        I_Bcm = M.Shift(p_BoBcm).CalcRotationalInertia()  # about the centre of mass
        body.SetSpatialInertiaInBodyFrame(
            plant_context, SpatialInertia.MakeFromCentralInertia(m * fm, p_BoBcm, I_Bcm * fi))
        out.append({"body": body.name(), "mass_kg": float(m * fm), "mass_factor": float(fm),
                    "inertia_factor": float(fi)})
    return out


def stable_smoothing_velocity(coulomb, inertia_diagonal, time_step: float, *, floor: float = 1e-3,
                              margin: float = 0.5) -> np.ndarray:
    """(n,) the smoothing velocity ``v_s`` [rad/s] of :class:`JointFriction` per joint: the largest
    of ``floor`` and ``coulomb * time_step / (margin * M_jj)``, so that the friction's slope at
    rest, ``tau_c / v_s``, times the step over the joint's inertia ``M_jj`` [kg m^2] stays at most
    ``margin`` (the explicit term is stable below 2).

    Args:
        coulomb: (n,) Coulomb torques [N m]; inertia_diagonal: (n,) the mass matrix's diagonal.
        time_step: the discrete plant's step [s].
    """
    c = np.asarray(coulomb, dtype=float)
    M = np.asarray(inertia_diagonal, dtype=float)
    return np.maximum(floor, c * float(time_step) / (margin * M))


class JointFriction(LeafSystem):
    """Joint friction ``tau_f = -(tau_c * tanh(v / v_s) + b * v)`` per joint (n joints).

    A smoothed Coulomb term (``tau_c`` at speed, linear with slope ``tau_c / v_s`` through rest:
    no stiction) plus viscous ``b``. Add ``friction_torque`` to the plant's actuation input. For a
    stiff viscous term prefer the plant's own joint damping (Drake integrates it implicitly).

    Parameters (numeric parameters of the Context, index order): 0 ``coulomb`` (n) [N m],
    1 ``smoothing_velocity`` (n) [rad/s] (> 0), 2 ``viscous`` (n) [N m s/rad]; defaults from the
    constructor, changeable per Context with :meth:`set_coefficients`.

    Input port: ``state`` (2n) the plant's [q; v] of these joints [rad, rad/s].
    Output port: ``friction_torque`` (n) [N m].
    """

    def __init__(self, coulomb, smoothing_velocity, viscous=None):
        super().__init__()
        c = np.asarray(coulomb, dtype=float)
        n = len(c)
        vs = np.broadcast_to(np.asarray(smoothing_velocity, dtype=float), (n,)).copy()
        b = np.zeros(n) if viscous is None else np.broadcast_to(np.asarray(viscous, dtype=float), (n,)).copy()
        check_friction(c, vs, b)
        self._n = n
        self._coulomb = self.DeclareNumericParameter(BasicVector(c))
        self._smoothing = self.DeclareNumericParameter(BasicVector(vs))
        self._viscous = self.DeclareNumericParameter(BasicVector(b))
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareVectorOutputPort("friction_torque", n, self.CalcFriction,
                                     prerequisites_of_calc={self.all_input_ports_ticket(),
                                                            self.all_parameters_ticket()})

    def set_coefficients(self, context, coulomb, smoothing_velocity, viscous) -> None:
        """Set the coefficients (each (n,)) in this system's ``context``."""
        c, vs, b = (np.asarray(x, dtype=float) for x in (coulomb, smoothing_velocity, viscous))
        check_friction(c, vs, b)
        context.get_mutable_numeric_parameter(self._coulomb).SetFromVector(c)
        context.get_mutable_numeric_parameter(self._smoothing).SetFromVector(vs)
        context.get_mutable_numeric_parameter(self._viscous).SetFromVector(b)

    def friction(self, v, coulomb, smoothing_velocity, viscous) -> np.ndarray:
        """(n,) the friction torque [N m] at joint velocities ``v`` (n,) [rad/s]."""
        return -(coulomb * np.tanh(v / smoothing_velocity) + viscous * v)

    def CalcFriction(self, context, output):
        v = self._state_port.Eval(context)[self._n:]
        output.SetFromVector(self.friction(
            v, context.get_numeric_parameter(self._coulomb).value(),
            context.get_numeric_parameter(self._smoothing).value(), context.get_numeric_parameter(self._viscous).value()))


def check_friction(coulomb, smoothing_velocity, viscous) -> None:
    """Raise ValueError unless the coefficients are finite, Coulomb and viscous >= 0, v_s > 0."""
    for name, x, strict in (("coulomb", coulomb, False), ("smoothing_velocity", smoothing_velocity, True),
                            ("viscous", viscous, False)):
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)) or np.any(x <= 0 if strict else x < 0):
            raise ValueError(f"friction {name} must be finite and {'positive' if strict else 'non-negative'}, "
                             f"got {x.tolist()}")


class DelayWithJitter(LeafSystem):
    """A delay of ``delay`` +- ``jitter`` seconds on a vector signal, sampled every ``period``.

    At a tick ``t_k = k * period`` the output is ``u(t_k - d_k)``, ``d_k = max(0, delay +
    jitter * (2 w - 1))`` with ``w`` the ``noise`` input (uniform in [0, 1): a Drake
    ``RandomSource(kUniform, 1, period)``; unconnected: no jitter), linear between the samples
    of ``u`` at the ticks, as a discrete system reading the output at its tick sees it (a
    discrete plant does; delay 0: ``u`` fed through). A delay of ``i >= 1`` whole periods gives
    such a reader the sample of ``i`` ticks ago, what Drake's ``DiscreteTimeDelay(period, i - 1)``
    gives it (that system's output is its state, updated at the tick: the reader sees it one
    tick late).

    Discrete state: the last ``N = max(1, ceil((delay + jitter) / period))`` samples of u
    (N n, newest first), by default ``initial`` (n) (zeros), shifted at every tick.

    Input ports: ``u`` (n), ``noise`` (1) (optional). Output port: ``y`` (n).
    """

    def __init__(self, n: int, period: float, delay: float, jitter: float = 0.0, *, initial=None):
        super().__init__()
        check_delay(delay, jitter, period)
        self._n, self._period = int(n), float(period)
        self._delay, self._jitter = float(delay), float(jitter)
        self._N = max(1, int(math.ceil((self._delay + self._jitter) / self._period - 1e-9)))
        x0 = np.zeros(self._n) if initial is None else np.asarray(initial, dtype=float)
        self._u_port = self.DeclareVectorInputPort("u", self._n)
        self._noise_port = self.DeclareVectorInputPort("noise", 1)
        self._buffer_state = self.DeclareDiscreteState(np.tile(x0, self._N))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self.Update)
        self.DeclareVectorOutputPort("y", self._n, self.CalcOutput)

    @property
    def buffer_length(self) -> int:
        """N: how many past samples the state keeps."""
        return self._N

    def delay_at(self, w: float) -> float:
        """The delay [s] for a noise sample ``w`` in [0, 1)."""
        return max(0.0, self._delay + self._jitter * (2.0 * w - 1.0))

    def CalcOutput(self, context, output):
        w = float(self._noise_port.Eval(context)[0]) if self._noise_port.HasValue(context) else 0.5
        s = self.delay_at(w) / self._period
        i = min(int(math.floor(s + 1e-9)), self._N)
        f = 0.0 if i == self._N else min(max(s - i, 0.0), 1.0)
        n = self._n
        # Only the one or two samples the output needs (u itself only for a delay under a period).
        past = context.get_discrete_state(self._buffer_state).get_value()
        y = self._u_port.Eval(context) if i == 0 else past[(i - 1) * n:i * n]
        if f > 0.0:
            y = (1.0 - f) * y + f * past[i * n:(i + 1) * n]
        output.SetFromVector(y)

    def Update(self, context, discrete_state):
        # The shift in place in the next state (a copy of this one): newest first.
        n = self._n
        buffer = discrete_state.get_mutable_vector(self._buffer_state).get_mutable_value()
        buffer[n:] = buffer[:-n].copy()
        buffer[:n] = self._u_port.Eval(context)


def check_delay(delay: float, jitter: float, period: float) -> None:
    """Raise ValueError unless ``delay >= 0``, ``0 <= jitter <= delay`` and ``period > 0`` [s]."""
    if not (math.isfinite(delay) and math.isfinite(jitter) and period > 0):
        raise ValueError(f"delay {delay}, jitter {jitter} and period {period} must be finite, the period positive")
    if delay < 0 or jitter < 0:
        raise ValueError(f"delay ({delay:g} s) and jitter ({jitter:g} s) must be non-negative")
    if jitter > delay:
        raise ValueError(f"the jitter ({jitter:g} s) is larger than the delay ({delay:g} s)")
