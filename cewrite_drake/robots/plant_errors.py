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
- :func:`jittered_delay`: the same delay, to the bit, with its samples held by Drake's C++
  ``ZeroOrderHold`` s and one Python output (:class:`DelayedSample`); the stations use it,
  :class:`DelayWithJitter` is its specification.

Units: SI (kg, kg m^2, N m, rad/s, s); shapes in each docstring.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer, PassThrough, ZeroOrderHold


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

    Parameters: one numeric parameter of the Context, ``[coulomb (n) [N m]; smoothing_velocity
    (n) [rad/s] (> 0); viscous (n) [N m s/rad]]`` (one lookup per evaluation: the plant asks at
    every step); defaults from the constructor, changeable per Context with :meth:`set_coefficients`.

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
        self._coefficients = self.DeclareNumericParameter(BasicVector(np.concatenate([c, vs, b])))
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareVectorOutputPort("friction_torque", n, self.CalcFriction,
                                     prerequisites_of_calc={self.all_input_ports_ticket(),
                                                            self.all_parameters_ticket()})

    def set_coefficients(self, context, coulomb, smoothing_velocity, viscous) -> None:
        """Set the coefficients (each (n,)) in this system's ``context``."""
        c, vs, b = (np.asarray(x, dtype=float) for x in (coulomb, smoothing_velocity, viscous))
        check_friction(c, vs, b)
        context.get_mutable_numeric_parameter(self._coefficients).SetFromVector(np.concatenate([c, vs, b]))

    def friction(self, v, coulomb, smoothing_velocity, viscous) -> np.ndarray:
        """(n,) the friction torque [N m] at joint velocities ``v`` (n,) [rad/s]."""
        return -(coulomb * np.tanh(v / smoothing_velocity) + viscous * v)

    def CalcFriction(self, context, output):
        n = self._n
        v = self._state_port.Eval(context)[n:]
        p = context.get_numeric_parameter(self._coefficients).value()
        output.SetFromVector(self.friction(v, p[:n], p[n:2 * n], p[2 * n:]))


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


def delay_weights(period: float, delay: float, jitter: float, w: float, *, taps: int) -> np.ndarray:
    """(taps,) the weights of :class:`DelayWithJitter`'s output on the samples ``0 .. taps - 1``
    ticks ago (0: the input now) for a noise sample ``w`` in [0, 1]: at most two are non-zero,
    ``1 - f`` on ``i`` ticks ago and ``f`` on ``i + 1`` (its ``CalcOutput``, written as weights)."""
    N = max(1, int(math.ceil((delay + jitter) / period - 1e-9)))
    s = max(0.0, delay + jitter * (2.0 * w - 1.0)) / period
    i = min(int(math.floor(s + 1e-9)), N)
    f = 0.0 if i == N else min(max(s - i, 0.0), 1.0)
    c = np.zeros(taps)
    c[i] += 1.0 - f
    if f > 0.0:
        c[i + 1] += f
    return c


class DelayedSample(LeafSystem):
    """The output of :class:`DelayWithJitter` from held samples: ``y = (1 - f) s_i + f s_{i+1}``
    with ``s_j`` the input of ``j`` ticks ago (``s_0 = u``) and ``(i, f)`` from the noise sample
    w (:func:`delay_weights`), the same arithmetic as :meth:`DelayWithJitter.CalcOutput`.

    Input ports: ``u`` (n) (only when the delay can be under a period); ``hold_j`` (n, or n + 1
    with ``initial``: the sample and a flag, 1 once the hold has latched) for j = 1 .. N, the
    sample of j ticks ago (a chain of ``ZeroOrderHold`` s, :func:`jittered_delay`); ``noise`` (1)
    (only with a jitter). Output port: ``y`` (n). ``initial`` (n): what a hold reads before it
    has latched (its flag 0).
    """

    def __init__(self, n: int, period: float, delay: float, jitter: float, *, with_u: bool, initial=None):
        super().__init__()
        check_delay(delay, jitter, period)
        self._n, self._period = int(n), float(period)
        self._delay, self._jitter = float(delay), float(jitter)
        self._N = max(1, int(math.ceil((self._delay + self._jitter) / self._period - 1e-9)))
        self._initial = None if initial is None else np.asarray(initial, dtype=float)
        size = self._n if initial is None else self._n + 1
        self._u_port = self.DeclareVectorInputPort("u", self._n) if with_u else None
        self._hold_ports = [self.DeclareVectorInputPort(f"hold_{j}", size) for j in range(1, self._N + 1)]
        self._noise_port = self.DeclareVectorInputPort("noise", 1) if self._jitter > 0 else None
        self.DeclareVectorOutputPort("y", self._n, self.CalcOutput)

    def _sample(self, context, j: int) -> np.ndarray:
        """(n,) the input of ``j`` ticks ago (0: now)."""
        if j == 0:
            return self._u_port.Eval(context)
        held = self._hold_ports[j - 1].Eval(context)
        if self._initial is None:
            return held
        return held[: self._n] if held[self._n] > 0.5 else self._initial

    def CalcOutput(self, context, output):
        w = float(self._noise_port.Eval(context)[0]) if self._noise_port is not None else 0.5
        s = max(0.0, self._delay + self._jitter * (2.0 * w - 1.0)) / self._period
        i = min(int(math.floor(s + 1e-9)), self._N)
        f = 0.0 if i == self._N else min(max(s - i, 0.0), 1.0)
        y = self._sample(context, i)
        if f > 0.0:
            y = (1.0 - f) * y + f * self._sample(context, i + 1)
        output.SetFromVector(y)


def jittered_delay(n: int, period: float, delay: float, jitter: float = 0.0, *, initial=None,
                   name: str = "delay"):
    """:class:`DelayWithJitter` (same ports ``u`` (n), ``noise`` (1, only with a ``jitter`` > 0),
    ``y`` (n); the same output, to the bit, at every tick) as a Diagram whose shift register is
    Drake's C++: the last ``N`` samples of u (:class:`DelayWithJitter`'s state) in a chain of
    ``N`` ``ZeroOrderHold`` s at ``period`` (the first holds u_{k-1}, the next u_{k-2}, ...), read
    by :class:`DelayedSample` (one Python callback per evaluation instead of two per tick). The
    holds start at zero; with an ``initial`` x0 they carry ``[u; 1]`` (a ``Multiplexer`` with a
    constant 1) and a hold whose flag is still 0 reads x0. A whole-period delay without jitter
    and without ``initial`` is the chain alone (nothing in Python).

    (Not a ``LinearSystem`` shift register: its state is drawn in ``SetRandomContext``, which
    moves the seeds of every ``RandomSource`` after it; nor weights in C++: they would round
    differently from :class:`DelayWithJitter`, and the closed loop of a KUKA run amplifies a
    1-ulp difference tenfold every 0.5 s.)

    Raises:
        ValueError: as :func:`check_delay`.
    """
    check_delay(delay, jitter, period)
    n, h = int(n), float(period)
    N = max(1, int(math.ceil((delay + jitter) / h - 1e-9)))
    with_u = (delay - jitter) / h < 1.0 - 1e-9  # some delay under a period: y reads u itself
    x0 = None if initial is None or not np.any(initial) else np.asarray(initial, dtype=float)
    builder = DiagramBuilder()
    u = builder.AddNamedSystem("input", PassThrough(n))
    builder.ExportInput(u.get_input_port(), "u")
    sample = u.get_output_port()
    size = n
    if x0 is not None:
        flagged = builder.AddNamedSystem("with_flag", Multiplexer([n, 1]))
        one = builder.AddNamedSystem("latched", ConstantVectorSource(np.ones(1)))
        builder.Connect(sample, flagged.get_input_port(0))
        builder.Connect(one.get_output_port(), flagged.get_input_port(1))
        sample, size = flagged.get_output_port(), n + 1
    holds = []
    for k in range(1, N + 1):
        hold = builder.AddNamedSystem(f"hold_{k}", ZeroOrderHold(h, size))
        builder.Connect(sample, hold.get_input_port())
        sample = hold.get_output_port()
        holds.append(sample)
    steps = delay / h
    if jitter == 0.0 and x0 is None and abs(steps - round(steps)) < 1e-9 and round(steps) >= 1:
        builder.ExportOutput(holds[int(round(steps)) - 1], "y")
    else:
        out = builder.AddNamedSystem("sample", DelayedSample(n, h, delay, jitter, with_u=with_u, initial=x0))
        if with_u:
            builder.Connect(u.get_output_port(), out.GetInputPort("u"))
        for k, hold in enumerate(holds, start=1):
            builder.Connect(hold, out.GetInputPort(f"hold_{k}"))
        if jitter > 0:
            builder.ExportInput(out.GetInputPort("noise"), "noise")
        builder.ExportOutput(out.get_output_port(), "y")
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram
