"""The robot-independent plant errors (cewrite_drake.robots.plant_errors) against closed forms and
Drake's own systems."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    DiscreteTimeDelay, LinearSystem, Multiplexer, RandomSource, TrajectorySource, VectorLogSink,
)
from pydrake.trajectories import PiecewisePolynomial

from cewrite_drake.robots.kuka.model import add_arm
from cewrite_drake.robots.plant_errors import (
    DelayWithJitter, JointFriction, delay_weights, error_generator, jittered_delay,
    scale_body_inertias, stable_smoothing_velocity, uniform_factors,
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


def _both_delays_log(n, period, delay, jitter, initial, seed, end=0.06):
    """Run :class:`DelayWithJitter` and :func:`jittered_delay` side by side on one smooth random
    input and one jitter source; return ``(t, y_python (n, K), y_cpp (n, K))`` at the ticks."""
    rng = np.random.default_rng(seed)
    builder = DiagramBuilder()
    t = np.linspace(0.0, end, 25)
    u = builder.AddSystem(TrajectorySource(PiecewisePolynomial.CubicShapePreserving(t, rng.normal(size=(n, 25)))))
    a = builder.AddSystem(DelayWithJitter(n, period, delay, jitter, initial=initial))
    b = builder.AddSystem(jittered_delay(n, period, delay, jitter, initial=initial))
    for d in (a, b):
        builder.Connect(u.get_output_port(), d.GetInputPort("u"))
    if jitter > 0:
        noise = builder.AddSystem(RandomSource(RandomDistribution.kUniform, 1, period))
        for d in (a, b):
            builder.Connect(noise.get_output_port(), d.GetInputPort("noise"))
    mux = builder.AddSystem(Multiplexer([n, n]))
    builder.Connect(a.GetOutputPort("y"), mux.get_input_port(0))
    builder.Connect(b.GetOutputPort("y"), mux.get_input_port(1))
    log = builder.AddSystem(VectorLogSink(2 * n, period))
    builder.Connect(mux.get_output_port(), log.get_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    diagram.SetRandomContext(sim.get_mutable_context(), RandomGenerator(seed))
    sim.AdvanceTo(end)
    data = log.FindLog(sim.get_context())
    return data.sample_times(), data.data()[:n], data.data()[n:]


def test_jittered_delay_is_delay_with_jitter_to_the_bit_on_generated_cases():
    # Random sizes, periods, delays (under and over a period) and jitters (some none), initial
    # states: the held samples give DelayWithJitter's output at every tick, to the bit.
    rng = np.random.default_rng(7)
    cases = [(14, 0.001, 0.001, 0.0005), (7, 0.001, 0.002, 0.001), (3, 0.001, 0.003, 0.0)]
    for _ in range(12):
        h = float(rng.choice([0.0005, 0.001, 0.002]))
        delay = float(rng.uniform(0.0, 4.5 * h))
        cases.append((int(rng.integers(1, 6)), h, delay, float(rng.uniform(0.0, delay)) if rng.uniform() < 0.8 else 0.0))
    for seed, (n, h, delay, jitter) in enumerate(cases):
        initial = rng.normal(size=n) if seed % 2 else None
        t, y_py, y_cpp = _both_delays_log(n, h, delay, jitter, initial, seed)
        assert len(t) > 20
        assert np.array_equal(y_py, y_cpp), (n, h, delay, jitter)  # to the bit


def _draw_after(add) -> float:
    """The first sample of a RandomSource seeded after the systems ``add(builder)`` adds."""
    builder = DiagramBuilder()
    add(builder)
    marker = builder.AddSystem(RandomSource(RandomDistribution.kUniform, 1, 0.001))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(3))
    return marker.get_output_port().Eval(marker.GetMyContextFromRoot(context))[0]


def test_jittered_delay_leaves_the_seeds_of_later_random_sources():
    # Its systems draw nothing in SetRandomContext, so a station's later noise sources keep their
    # seeds; a stateful LinearSystem (the obvious shift register) draws its initial state.
    alone = _draw_after(lambda b: None)
    for jitter in (0.0, 0.001):
        assert _draw_after(lambda b: b.AddSystem(jittered_delay(3, 0.001, 0.002, jitter, initial=np.ones(3)))) == alone
    register = LinearSystem(np.zeros((3, 3)), np.eye(3), np.eye(3), np.zeros((3, 3)), 0.001)
    assert _draw_after(lambda b: b.AddSystem(register)) != alone


def test_delay_weights_sum_to_one_and_select_the_delayed_sample():
    for delay, jitter, w in [(0.002, 0.001, 0.0), (0.002, 0.001, 1.0), (0.001, 0.0005, 0.5), (0.0025, 0.0, 0.3)]:
        c = delay_weights(0.001, delay, jitter, w, taps=5)
        assert c.sum() == pytest.approx(1.0) and np.count_nonzero(c) <= 2
        d = max(0.0, delay + jitter * (2 * w - 1)) / 0.001
        assert c @ np.arange(5) == pytest.approx(d)  # the weighted age is the delay in ticks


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
