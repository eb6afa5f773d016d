"""The robot-independent plant errors (cewrite_drake.robots.plant_errors) against closed forms and
Drake's own systems."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import DiscreteTimeDelay, Multiplexer, RandomSource, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from cewrite_drake.robots.kuka.model import add_arm
from cewrite_drake.robots.plant_errors import (
    DelayWithJitter, JointFriction, error_generator, scale_body_inertias, stable_smoothing_velocity, uniform_factors,
)


def test_error_generator_is_reproducible_and_purposes_are_independent():
    a = error_generator(3, "link_inertia").uniform(size=5)
    assert np.array_equal(a, error_generator(3, "link_inertia").uniform(size=5))
    assert not np.allclose(a, error_generator(3, "friction").uniform(size=5))
    assert not np.allclose(a, error_generator(4, "link_inertia").uniform(size=5))


def test_uniform_factors_stay_in_their_range():
    f = uniform_factors(error_generator(0, "x"), 10_000, 0.1)
    assert f.min() >= 0.9 and f.max() <= 1.1 and abs(f.mean() - 1.0) < 0.005
    with pytest.raises(ValueError):
        uniform_factors(error_generator(0, "x"), 3, 1.0)


def test_scaled_inertias_match_drakes_total_mass_and_central_inertia():
    plant = MultibodyPlant(0.0)
    model = add_arm(plant)
    plant.Finalize()
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(model) if plant.get_body(i).default_mass() > 0]
    rng = error_generator(1, "link_inertia")
    fm, fi = uniform_factors(rng, len(bodies), 0.1), uniform_factors(rng, len(bodies), 0.1)
    context = plant.CreateDefaultContext()
    truth = scale_body_inertias(plant, context, bodies, fm, fi)
    expected = sum(b.default_mass() * f for b, f in zip(bodies, fm))
    assert plant.CalcTotalMass(context) == pytest.approx(expected, rel=1e-12)
    assert [t["mass_kg"] for t in truth] == pytest.approx([b.get_mass(context) for b in bodies], rel=1e-12)
    for body, f in zip(bodies, fi):
        M, M0 = body.CalcSpatialInertiaInBodyFrame(context), body.default_spatial_inertia()
        assert np.allclose(M.get_com(), M0.get_com())
        I_c = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        I_c0 = M0.Shift(M0.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        assert np.allclose(I_c, f * I_c0, rtol=1e-10, atol=1e-14)
    # Another context keeps the model's inertias (the errors live in this Context only).
    assert plant.CalcTotalMass(plant.CreateDefaultContext()) == pytest.approx(sum(b.default_mass() for b in bodies))


def test_joint_friction_is_the_closed_form_and_its_parameters_live_in_the_context():
    friction = JointFriction([1.0, 0.5], [0.01, 0.1], [0.2, 0.0])
    context = friction.CreateDefaultContext()
    v = np.array([0.003, -2.0])
    friction.get_input_port().FixValue(context, np.concatenate([np.zeros(2), v]))
    expected = -(np.array([1.0, 0.5]) * np.tanh(v / [0.01, 0.1]) + np.array([0.2, 0.0]) * v)
    assert np.allclose(friction.get_output_port().Eval(context), expected)
    friction.set_coefficients(context, [2.0, 0.0], [0.01, 0.1], [0.0, 1.0])
    assert np.allclose(friction.get_output_port().Eval(context), [-2.0 * np.tanh(0.3), 2.0])
    with pytest.raises(ValueError):
        JointFriction([-1.0], [0.1])
    with pytest.raises(ValueError):
        JointFriction([1.0], [0.0])


def test_stable_smoothing_velocity_bounds_the_slope_at_rest():
    vs = stable_smoothing_velocity([1.0, 1.0, 0.0], [2.0, 0.001, 0.001], 0.002, floor=1e-3, margin=0.5)
    assert vs[0] == pytest.approx(1e-3 * 2)  # 1 * 0.002 / (0.5 * 2) = 0.002
    assert 1.0 / vs[1] * 0.002 / 0.001 == pytest.approx(0.5)
    assert vs[2] == 1e-3


def _delay_log(delay, jitter, period=0.001, seed=0, end=0.05):
    """Simulate the delay on a clock (u = t) and return (t, y) at the ticks, as a discrete reader sees it."""
    builder = DiagramBuilder()
    clock = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], [[0.0, 1.0]])))
    d = builder.AddSystem(DelayWithJitter(1, period, delay, jitter))
    builder.Connect(clock.get_output_port(), d.GetInputPort("u"))
    if jitter:
        noise = builder.AddSystem(RandomSource(RandomDistribution.kUniform, 1, period))
        builder.Connect(noise.get_output_port(), d.GetInputPort("noise"))
    ref = builder.AddSystem(DiscreteTimeDelay(period, max(1, int(round(delay / period)) - 1), 1))
    builder.Connect(clock.get_output_port(), ref.get_input_port())
    log = builder.AddSystem(VectorLogSink(2, period))  # a discrete reader: samples at the ticks
    mux = builder.AddSystem(Multiplexer([1, 1]))
    builder.Connect(d.GetOutputPort("y"), mux.get_input_port(0))
    builder.Connect(ref.get_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), log.get_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    diagram.SetRandomContext(sim.get_mutable_context(), RandomGenerator(seed))
    sim.AdvanceTo(end)
    data = log.FindLog(sim.get_context())
    return data.sample_times(), data.data()


def test_delay_of_whole_periods_equals_drakes_discrete_time_delay():
    # A log sample at a tick reads the output before that tick's updates, as a discrete plant does.
    t, y = _delay_log(0.003, 0.0)
    assert np.allclose(y[0], y[1])
    late = t > 0.004
    assert np.allclose(y[0][late], t[late] - 0.003, atol=1e-12)


def test_jittered_delay_stays_within_its_bounds_and_is_seeded():
    t, y = _delay_log(0.002, 0.001, seed=1)
    late = t > 0.004
    d = t[late] - y[0][late]
    assert d.min() >= 0.001 - 1e-12 and d.max() <= 0.003 + 1e-12
    assert d.std() > 1e-4  # it does jitter
    _, y2 = _delay_log(0.002, 0.001, seed=1)
    _, y3 = _delay_log(0.002, 0.001, seed=2)
    assert np.array_equal(y[0], y2[0]) and not np.array_equal(y[0], y3[0])


def test_bad_delays_are_refused():
    with pytest.raises(ValueError, match="larger than the delay"):
        DelayWithJitter(1, 0.001, 0.001, 0.002)
    with pytest.raises(ValueError):
        DelayWithJitter(1, 0.001, -0.001)
