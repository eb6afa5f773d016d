"""The KUKA's LQG: sensors, estimators, the tool model and the metrics, each against an oracle
(short horizons)."""

import dataclasses

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, RandomSource

from cewrite_drake.cli import main as cli_main
from cewrite_drake.numerics.estimation import identify_second_order, settled_kalman_gains, undo_lowpass
from cewrite_drake.numerics.lqr import finite_horizon_kalman
from cewrite_drake.numerics.signals import high_frequency_rms, pen_force_metrics, realised_cost
from cewrite_drake.robots.kuka.config import KukaSensors
from cewrite_drake.robots.kuka.design import apparent_mass
from cewrite_drake.studies import design_response, fit_second_order, push_response_fit, second_order_response
from cewrite_drake.robots.kuka.plan import SURFACE_Z
from cewrite_drake.numerics.lqr import kalman_update_covariance
from cewrite_drake.robots.base import find_subsystem
from cewrite_drake.robots.kuka.controller import make_controller
from cewrite_drake.robots.kuka.sensing import finite_difference_estimator, joint_kalman_design, kalman_estimator
from cewrite_drake.robots.sensors import JointEncoders
from cewrite_drake.robots.kuka.model import make_controller_plant, solve_pen_pose
from cewrite_drake.robots.kuka.systems import PEN_BODY, PEN_TIP_FRAME
from cewrite_drake.simulation.metrics import deviation_along_push
from cewrite_drake.simulation.runner import run
from cewrite_drake.simulation.scenario import Push

SIGMA = 2e-5


def _encoder_log(seed: int, sigma=SIGMA, step=1e-5, T=0.5, dt=1e-3):
    builder = DiagramBuilder()
    q = np.linspace(0.1, 0.7, 7)
    state = builder.AddSystem(ConstantVectorSource(np.concatenate([q, np.zeros(7)])))
    noise = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, 7, dt))
    enc = builder.AddSystem(JointEncoders(7, noise_rad=sigma, step_rad=step))
    builder.Connect(state.get_output_port(), enc.GetInputPort("state"))
    builder.Connect(noise.get_output_port(), enc.GetInputPort("noise"))
    log = LogVectorOutput(enc.GetOutputPort("q_measured"), builder, dt)
    diagram = builder.Build()
    sim = Simulator(diagram)
    diagram.SetRandomContext(sim.get_mutable_context(), RandomGenerator(seed))
    sim.AdvanceTo(T)
    return q, log.FindLog(sim.get_context()).data().T


def test_encoders_are_seeded_noisy_and_quantised():
    q, a = _encoder_log(0)
    _, b = _encoder_log(0)
    _, c = _encoder_log(1)
    np.testing.assert_array_equal(a, b)  # same seed, same bytes
    assert not np.array_equal(a, c)
    steps = a / 1e-5
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)  # on the encoder's grid
    err = a - q
    # Noise + rounding: variance sigma^2 + step^2 / 12, mean zero (3500 samples: 5 % / 4 sigma).
    assert np.std(err) == pytest.approx(np.sqrt(SIGMA**2 + 1e-10 / 12), rel=0.05)
    assert abs(np.mean(err)) < 4 * SIGMA / np.sqrt(err.size)


def _tick(system, context, k: int, period: float, **inputs):
    """Tick k of a discrete estimator Diagram: fix its inputs, read ``state_estimate``, apply the update."""
    context.SetTime(k * period)
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, value)
    est = system.GetOutputPort("state_estimate").Eval(context).copy()
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    return est


def test_finite_difference_is_the_backward_difference_of_the_readings():
    fd = finite_difference_estimator(7, period=0.002, q_initial=np.zeros(7))
    ctx = fd.CreateDefaultContext()
    readings = np.random.default_rng(0).normal(size=(4, 7))
    prev = np.zeros(7)
    for k, y in enumerate(readings):
        est = _tick(fd, ctx, k, 0.002, q_measured=y)
        np.testing.assert_allclose(est, np.concatenate([y, (y - prev) / 0.002]), rtol=1e-12)
        np.testing.assert_allclose(fd.GetOutputPort("last_estimate").Eval(ctx), est)
        prev = y


def test_filtered_difference_low_passes_the_drivers_velocity_at_the_filter_bandwidth(kuka_scenario):
    # The push study's baseline: y_k = a y_{k-1} + (1 - a) v_k with a = exp(-2 pi f_c T), the
    # driver's backward-difference velocity v_k the input, y_0 from rest (closed form below).
    scenario, plan = kuka_scenario(settle_s=0.05, writing_s=0.5, estimator="filtered_difference",
                                   estimator_bandwidth_hz=25.0)
    T = scenario.robot.controller_period
    lowpass = find_subsystem(make_controller(plan, scenario.robot), "velocity_lowpass")
    ctx = lowpass.CreateDefaultContext()
    a = np.exp(-2 * np.pi * 25.0 * T)
    v = np.random.default_rng(1).normal(size=(6, 7))
    y = np.zeros(7)
    for k, vk in enumerate(v):
        ctx.SetTime(k * T)
        lowpass.get_input_port().FixValue(ctx, vk)
        y = a * y + (1 - a) * vk
        np.testing.assert_allclose(lowpass.get_output_port().Eval(ctx), y, rtol=1e-12, atol=1e-15)
        ctx.SetDiscreteState(lowpass.EvalUniquePeriodicDiscreteUpdate(ctx))


def test_kalman_estimator_is_the_time_varying_filter_of_an_independent_loop():
    # Oracle: the textbook per-joint loop (predict with the model acceleration, update the
    # covariance, correct with the reading), written out here, against the C++ filter's output,
    # over the ticks where the gain varies and after it has settled.
    period = 0.002
    design = joint_kalman_design(period, noise_std=2e-5, step=6e-6, bandwidth_hz=25.0)
    q0 = np.linspace(-0.5, 0.5, 7)
    est = kalman_estimator(7, design, q_initial=q0)
    ctx = est.CreateDefaultContext()
    rng = np.random.default_rng(2)
    x = np.zeros((7, 3))
    x[:, 0] = q0
    P = design.P_prior0
    A, B, C, W = design.A, design.B, design.C, design.W
    for k in range(3 * len(design.G)):
        a, y = rng.normal(size=7), q0 + 1e-4 * rng.normal(size=7)
        out = _tick(est, ctx, k, period, model_acceleration=a, q_measured=y)
        if k > 0:
            P = A @ P @ A.T + W
        x_prior = x @ A.T + np.outer(a, B)
        G, P = kalman_update_covariance(P, C, [[design.r]])
        x = x_prior + np.outer(y - x_prior[:, 0], G[:, 0])
        ref = np.concatenate([x[:, 0], x[:, 1]])
        # (after K ticks the filter holds the settled gain, within 1e-9 of the recursion's)
        assert np.abs(out - ref).max() <= (1e-12 if k < len(design.G) else 1e-8) * np.abs(ref).max(), k
        np.testing.assert_allclose(est.GetOutputPort("last_estimate").Eval(ctx), out)
        if k < len(design.G):
            np.testing.assert_allclose(P, design.P_post[k], rtol=1e-9)
    assert design.P_post[-1][1, 1] < 0.5 * design.P_post[0][1, 1]  # the velocity uncertainty shrinks


@pytest.mark.parametrize("bandwidth_hz", [5.0, 25.0, 100.0])
def test_settled_gains_are_the_recursion_until_it_stops_moving(bandwidth_hz):
    # Oracle: finite_horizon_kalman over a horizon much longer than the settling: its first K
    # gains are the settled schedule's, every later gain is the schedule's last within rtol.
    d = joint_kalman_design(0.001, noise_std=2e-5, step=6e-6, bandwidth_hz=bandwidth_hz)
    G_long, _, P_long = finite_horizon_kalman(d.A, d.C, d.W, [[d.r]], d.P_prior0, steps=4000)
    K = len(d.G)
    assert 1 < K < 1000
    np.testing.assert_allclose(d.G, G_long[:K, :, 0], rtol=1e-12)
    np.testing.assert_allclose(d.P_post, P_long[:K], rtol=1e-12)
    change = np.abs(G_long[:, :, 0] - G_long[-1, :, 0]).max(axis=1) / np.abs(G_long[-1]).max()
    assert change[K - 1:].max() <= 1.001e-9 < change[K - 2] / 0.999  # settled from K - 1 on, not before
    if K > 64:  # a horizon too short to see it settle is an error, not a truncated schedule
        with pytest.raises(ValueError, match="settled"):
            settled_kalman_gains(d.A, d.C, d.W, [[d.r]], d.P_prior0, max_steps=64)


def test_apparent_mass_is_the_inverse_mobility_drake_computes():
    # Oracle: with z held, a force F_xy at the pen tip of a free arm gives the tip acceleration
    # (J M^-1 J^T F) of Drake's forward dynamics; the apparent mass maps the in-plane part of it
    # back to F once the z component is cancelled by a z force (the contact's).
    from pydrake.multibody.tree import JacobianWrtVariable

    plant = make_controller_plant()
    ctx = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(PEN_TIP_FRAME)
    W = plant.world_frame()
    for p in ([0.6, 0.0], [0.55, 0.08], [0.65, -0.07]):
        plant.SetPositions(ctx, solve_pen_pose(plant, [p[0], p[1], SURFACE_Z]))
        Mapp = apparent_mass(plant, ctx, frame)
        J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, frame, np.zeros(3), W, W)
        Minv = np.linalg.inv(plant.CalcMassMatrix(ctx))
        rng = np.random.default_rng(1)
        F_xy = rng.normal(size=2)
        # The z force that keeps the tip's z acceleration zero (6-D mobility, orientation free).
        Js = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame, np.zeros(3), W, W)
        mob = (Js @ Minv @ Js.T)[3:, 3:]
        f_z = -(mob[2, :2] @ F_xy) / mob[2, 2]
        a = J @ Minv @ J.T @ np.array([F_xy[0], F_xy[1], f_z])
        assert abs(a[2]) < 1e-9
        np.testing.assert_allclose(Mapp @ a[:2], F_xy, rtol=1e-9)
        assert np.all(np.linalg.eigvalsh(Mapp) > 0.2) and np.all(np.linalg.eigvalsh(Mapp) < 0.7)


def test_identify_second_order_recovers_a_known_system():
    # Closed form: m x'' + c x' + k x = F step then release, simulated exactly (matrix exponential).
    from scipy.linalg import expm

    for zeta, omega in ((0.7, 50.0), (0.3, 80.0), (1.6, 40.0)):
        m = 0.4
        k, c = m * omega**2, 2 * zeta * omega * m
        dt = 1e-3
        Ad = expm(np.array([[0.0, 1.0, 0.0], [-k / m, -c / m, 1.0 / m], [0.0, 0.0, 0.0]]) * dt)
        t = np.arange(0, 0.5, dt)
        f = np.where((t >= 0.02) & (t < 0.22), 3.0, 0.0)
        x = np.zeros(3)
        xs = []
        for fk in f:
            xs.append(x[0])
            x = Ad @ np.array([x[0], x[1], fk])
        r = identify_second_order(t, np.array(xs), f)
        assert r["omega_rad_per_s"] == pytest.approx(omega, rel=1e-4)
        assert r["damping_ratio"] == pytest.approx(zeta, rel=1e-4)
        assert r["static_gain"] == pytest.approx(1 / k, rel=1e-3)


def test_friction_biases_the_push_only_fit_and_the_measured_force_removes_it():
    # Closed form: a pen sliding along x at v0 under the loop m e'' + c e' + k e = f_push + f_fric,
    # pushed along y; Coulomb friction mu N against the total sliding velocity has the y part
    # -mu N e' / |(v0, e')|, a damping the loop does not have. Fitted to the push alone the
    # damping ratio comes out high; fitted to the net external force (push + friction, what a
    # wrist F/T sensor measures) it is the loop's own.
    m, zeta, omega, muN, v0 = 0.4, 0.7, 60.0, 0.6, 0.04
    k, c = m * omega**2, 2 * zeta * omega * m
    dt, sub = 1e-3, 20
    t = np.arange(0, 0.5, dt)
    push = np.where((t >= 0.02) & (t < 0.22), 6.0, 0.0)
    e = de = 0.0
    xs, fr = [], []
    for f in push:
        xs.append(e)
        f_fric = 0.0
        for _ in range(sub):  # fine semi-implicit Euler within the sample
            f_fric = -muN * de / np.hypot(v0, de)
            de += (f + f_fric - c * de - k * e) / m * (dt / sub)
            e += de * (dt / sub)
        fr.append(f_fric)
    xs, fr = np.array(xs), np.array(fr)
    push_only = identify_second_order(t, xs, push)
    net = identify_second_order(t, xs, push + fr)
    assert push_only["damping_ratio"] > 1.15 * zeta
    assert net["damping_ratio"] == pytest.approx(zeta, rel=0.03)
    assert net["omega_rad_per_s"] == pytest.approx(omega, rel=0.03)


def test_undo_lowpass_recovers_the_filtered_signal():
    u = np.random.default_rng(5).normal(size=(200, 3))
    a = np.exp(-2 * np.pi * 100 * 0.002)
    y = np.empty_like(u)
    y[0] = u[0]
    for i in range(1, len(u)):
        y[i] = a * y[i - 1] + (1 - a) * u[i]
    np.testing.assert_allclose(undo_lowpass(y, a), u, rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError):
        undo_lowpass(y, 1.0)


def test_shared_signal_metrics_against_closed_forms():
    t = np.arange(0, 2.0, 1e-3)
    F = np.stack([0.3 * np.sin(2 * np.pi * 120 * t) + 2.0 * np.sin(2 * np.pi * 5 * t), 0.4 * np.sin(2 * np.pi * 200 * t)], 1)
    w = np.ones_like(t, dtype=bool)
    assert high_frequency_rms(t, F, w) == pytest.approx(np.sqrt(0.3**2 / 2 + 0.4**2 / 2), rel=1e-6)
    assert high_frequency_rms(t, F[:, :1] * 0 + 1.0, w) == pytest.approx(0.0, abs=1e-12)
    xbar = np.tile([1e-3, 0, 0.01, 0], (len(t), 1))
    Q = np.tile(np.diag([2e4, 1e4, 1e-4, 1e-4]), (len(t), 1, 1))
    u = np.tile([0.5, -1.0], (len(t), 1))
    c = realised_cost(xbar, Q, w, u, 0.01 * np.eye(2), w)
    assert c["realised_cost_state_per_s"] == pytest.approx(2e4 * 1e-6 + 1e-4 * 1e-4)
    assert c["realised_cost_input_per_s"] == pytest.approx(0.01 * 1.25)
    f = np.array([2.0, 0.2, 1.9, 2.1, 0.0])
    m = pen_force_metrics(f, np.array([1, 1, 1, 1, 0], dtype=bool), 2.0)
    assert (m["pen_force_min_N"], m["contact_fraction"]) == (0.2, 0.75)
    # A push along u moving the pen 3 mm along u and 4 mm across: 3 mm along the push, whatever
    # the lag the pen had before (the norm difference would say 5 - 1 = 4 mm).
    t = np.arange(0, 1.0, 0.005)
    u = np.array([0.6, 0.8])
    e = np.tile([1.0, 0.0], (len(t), 1))  # 1 mm of lag along x before and after
    bump = (t >= 0.5) & (t < 0.6)
    e[bump] += 3.0 * u + 4.0 * np.array([-0.8, 0.6])
    push = np.where(bump[:, None], 2.0 * u, 0.0)
    r = deviation_along_push(t, e, push, 0.5, 0.6, np.eye(3)[:, :2])
    assert r["deviation_along_push_mm"] == pytest.approx(3.0)
    np.testing.assert_allclose(r["push_vector"], [0.6, 0.8, 0.0])


@pytest.fixture(scope="module")
def lqg_runs(kuka_scenario):
    """G written in 2 s with each estimator on the same noisy sensors (1 kHz)."""
    make = kuka_scenario
    runs = {}
    plan = None
    for est in ("perfect", "finite_difference", "kalman"):
        scenario, p = make(settle_s=0.2, writing_s=2.0, hold_s=0.0, estimator=est)
        plan = plan or p
        runs[est] = run(scenario, plan=plan)
    return runs


def test_kalman_beats_the_encoders_and_finite_differences(lqg_runs):
    k, fd, perfect = (lqg_runs[e].metrics for e in ("kalman", "finite_difference", "perfect"))
    assert perfect["estimate_rmse_q_rad"] == 0.0
    assert fd["estimate_rmse_q_rad"] == pytest.approx(np.sqrt(SIGMA**2 + (2 * np.pi / 2**20) ** 2 / 12), rel=0.15)
    assert k["estimate_rmse_q_rad"] < 0.8 * fd["estimate_rmse_q_rad"]  # the filter beats the raw encoder
    assert k["estimate_rmse_v_rad_per_s"] < 0.1 * fd["estimate_rmse_v_rad_per_s"]
    assert k["force_chatter_N"] < 0.1 * fd["force_chatter_N"]
    assert k["tracking_rmse_mm"] < 1.05 * perfect["tracking_rmse_mm"]


def _push_response(m, k, c, *, dt=2e-3, sub=40, held=False):
    """A push of 6 N for 0.2 s on m x'' + c x' + k x = f, integrated finely (semi-implicit Euler
    at dt / sub, f held over each sample; ``held``: the loop's force -k x - c x' too, as a
    discrete controller at dt applies it): (t, x, f)."""
    t = np.arange(0, 0.52, dt)
    f = np.where((t >= 0.02) & (t < 0.22), 6.0, 0.0)
    e = de = 0.0
    xs = []
    for fk in f:
        xs.append(e)
        loop = -k * e - c * de
        for _ in range(sub):
            de += (fk + (loop if held else -k * e - c * de)) / m * (dt / sub)
            e += de * (dt / sub)
    return t, np.array(xs), f


def _known_response(zeta, omega, m=0.4):
    k, c = m * omega**2, 2 * zeta * omega * m
    return (*_push_response(m, k, c), k)


def test_second_order_response_matches_a_fine_integration():
    t, x, f, k = _known_response(0.7, 60.0)
    np.testing.assert_allclose(second_order_response(60.0, 0.7, 1 / k, f, t[1] - t[0]), x, atol=2e-3 * np.max(x))


def test_output_error_fit_recovers_a_known_system_where_noise_biases_the_equation_error_fit():
    # The force input carries white noise of 0.5 N per sample (the joint-torque estimate's order,
    # pushed minus unpushed), 8 draws per system: the output-error fit's median recovers zeta
    # and the static gain within 3 %, omega within 5 % (the overdamped pair's is the loosest); the equation-error fit on the same data is biased low
    # (errors in variables), by more than twice the output-error fit's error.
    rng = np.random.default_rng(3)
    for zeta, omega in ((0.7, 60.0), (0.45, 45.0), (1.2, 70.0)):
        t, x, f, k = _known_response(zeta, omega)
        draws = [f + rng.normal(0.0, 0.5, len(f)) for _ in range(8)]
        oe = [fit_second_order(t, x, fn) for fn in draws]
        median = lambda key, fits: float(np.median([r[key] for r in fits]))  # noqa: E731
        assert median("damping_ratio", oe) == pytest.approx(zeta, rel=0.03)
        assert median("omega_rad_per_s", oe) == pytest.approx(omega, rel=0.05)  # overdamped: 3.6 %
        assert median("static_gain", oe) == pytest.approx(1 / k, rel=0.03)
        arx = median("damping_ratio", [identify_second_order(t, x, fn) for fn in draws])
        assert arx < 0.98 * zeta
        assert zeta - arx > 2 * abs(median("damping_ratio", oe) - zeta)
    with pytest.raises(ValueError, match="finite"):
        fit_second_order(t, x * np.nan, f)


def test_design_response_is_the_discrete_loop_the_lqr_was_designed_for(kuka_scenario):
    # Oracle: the design loop m x'' = -k x_j - c v_j with the force held over each period,
    # integrated finely and fitted: its omega and zeta are the design's discrete ones; with a
    # vanishing period the discrete values are the continuous closed forms.
    _, plan = kuka_scenario(settle_s=0.3, writing_s=1.5, hold_s=0.0, tool_model="apparent_mass")
    T = 0.002
    u = plan.normal[len(plan.t) // 2]
    t_mid = float(plan.t[len(plan.t) // 2])
    d = design_response(plan, t_mid, u, period=T)
    m, k, c = d["mass_kg"], d["stiffness_N_per_m"], d["damping_N_s_per_m"]
    assert d["continuous_omega_rad_per_s"] == pytest.approx(np.sqrt(k / m), rel=1e-12)
    assert d["continuous_damping_ratio"] == pytest.approx(c / (2 * np.sqrt(k * m)), rel=1e-12)
    fine = design_response(plan, t_mid, u, period=1e-6)
    assert fine["omega_rad_per_s"] == pytest.approx(d["continuous_omega_rad_per_s"], rel=1e-4)
    assert fine["damping_ratio"] == pytest.approx(d["continuous_damping_ratio"], rel=1e-4)
    t, xs, f = _push_response(m, k, c, dt=T, sub=50, held=True)
    fit = fit_second_order(t, np.array(xs), f)
    assert fit["omega_rad_per_s"] == pytest.approx(d["omega_rad_per_s"], rel=0.01)
    assert fit["damping_ratio"] == pytest.approx(d["damping_ratio"], rel=0.02)


@pytest.mark.parametrize("force_sensor", ["wrist", "joint_torque"])
def test_push_identification_matches_the_design_loop(kuka_scenario, force_sensor):
    # On a plant that is its model (exact state, the default sensors' noise): an 8 N normal
    # push at one point of G; the identified natural frequency and damping ratio of the
    # deviation along the push (pushed minus unpushed run, independent noise, against the
    # external force the robot's sensor measures) against the apparent-mass design loop at the
    # controller's period (the full study is benchmarks/bench_push_study.py); fitted to the push
    # alone the paper's friction reads as extra damping.
    push = Push(window=[1.0, 1.2], direction="normal", magnitude_N=8.0)
    scenario, plan = kuka_scenario(settle_s=0.3, writing_s=1.5, hold_s=0.0, force_sensor=force_sensor)
    period = scenario.robot.controller_period
    scenario = dataclasses.replace(scenario, log_period_s=period)
    free = run(dataclasses.replace(scenario, random_seed=1), plan=plan)
    pushed = run(dataclasses.replace(scenario, perturbations=[push]), plan=plan)
    a = np.exp(-2 * np.pi * scenario.robot.sensors.ft_cutoff_hz * period)
    pen_mass = make_controller_plant().GetBodyByName(PEN_BODY).default_mass()
    ident = push_response_fit(pushed.trace, free.trace, 1.0, lowpass_a=a, pen_mass=pen_mass, force=force_sensor)
    design = design_response(plan, 1.1, ident["u"], period=period)
    assert ident["omega_rad_per_s"] == pytest.approx(design["omega_rad_per_s"], rel=0.08)
    assert ident["damping_ratio"] == pytest.approx(design["damping_ratio"], rel=0.08)
    assert ident["static_gain"] == pytest.approx(1 / design["stiffness_N_per_m"], rel=0.05)
    assert ident["damping_ratio_push_only"] > ident["damping_ratio"]


def test_push_response_fit_refuses_an_unknown_force_and_a_missing_push():
    t = np.arange(0, 1.0, 0.002)
    trace = {"time": t, "pen_tip": np.zeros((len(t), 3)), "push": np.zeros((len(t), 3)), "f_W": np.zeros((len(t), 3))}
    with pytest.raises(ValueError, match="force must be one of"):
        push_response_fit(trace, trace, 0.5, lowpass_a=0.5, force="camera")
    with pytest.raises(ValueError, match="no push"):
        push_response_fit(trace, trace, 0.5, lowpass_a=0.5, force="wrist")


BAD = {
    "negative noise": ("robot.sensors.encoder_noise_rad=-1e-5", "encoder_noise_rad"),
    "nan noise": ("robot.sensors.ft_noise_N=.nan", "ft_noise_N"),
    "absurd noise": ("robot.sensors.encoder_noise_rad=0.5", "absurd"),
    "cutoff above nyquist": ("robot.sensors.ft_cutoff_hz=900", "Nyquist"),
    "unknown estimator": ("robot.estimator=particle", "estimator must be one of"),
    "unknown tool model": ("robot.tool_model=rigid", "tool_model"),
    "bandwidth above nyquist": ("robot.estimator_bandwidth_hz=600", "Nyquist"),
    "absurd delay": ("robot.actuation_delay_s=5", "absurd"),
    "delay past the writing": ("robot.actuation_delay_s=0.05", "longer than the run"),
    "delay off the step": ("robot.actuation_delay_s=0.0015", "multiple"),
    "mass error": ("robot.model_mass_error=-0.9", "model_mass_error"),
    "zero stiffness limit": ("robot.max_stiffness_N_per_m=0", "max_stiffness_N_per_m"),
    "constant stiffness above the limit": ("robot.constant_stiffness_N_per_m=6000", "is above max_stiffness_N_per_m (5000 N/m)"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_lqg_keys_are_one_line_errors_and_write_nothing(case, tmp_path, capsys, g_cost_file):
    override, message = BAD[case]
    out = tmp_path / "run"
    code = cli_main(["simulate", "kuka_write_G_lqg", "--out", str(out), "--set", f"letter.artifact={g_cost_file}",
                     "--set", "letter.shape=''", "--set", "timing.writing_s=0.04", "--set", "timing.settle_s=0.0",
                     "--set", "timing.hold_s=0.0", "--set", "perturbations=[]", "--set", "recording.enabled=false",
                     "--set", override])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_sensor_defaults_are_an_iiwa_class_arm():
    s = KukaSensors()
    assert s.encoder_noise_rad == 2e-5 and s.ft_noise_N == 0.05 and s.ft_cutoff_hz == 100.0


def test_weights_in_the_global_frame_are_the_weights_own_world_matrices(g_cost_file):
    # Oracle: a letter written with its own weights is its own plan in either frame; another
    # letter's weights in the global frame are that letter's world Q_t (placed alike), in time.
    from cewrite_drake.artifacts import CostModel
    from cewrite_drake.robots.kuka.config import KukaRobot
    from cewrite_drake.robots.kuka.plan import R_WL, make_plan

    g = CostModel.load(g_cost_file)
    section = KukaRobot(tool_model="point_mass")
    own = make_plan(section, g, settle_s=0.5, writing_s=2.0)
    for frame in ("local", "global"):
        p = make_plan(dataclasses.replace(section, weights_frame=frame), g, g, settle_s=0.5, writing_s=2.0)
        np.testing.assert_allclose(p.Q, own.Q, rtol=1e-9, atol=1e-6 * np.abs(own.Q).max())
    # A turned copy of G (x_ref, Q, demos turned by R): the local frame follows the letter (G's
    # weights come out turned), the global frame does not (G's world matrices as they are).
    c, s_ = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s_], [s_, c]])
    turned = dataclasses.replace(g, x_ref=g.x_ref @ R.T, Q=R @ g.Q @ R.T, demos=g.demos @ R.T)
    loc = make_plan(section, turned, g, settle_s=0.5, writing_s=2.0)
    glob = make_plan(dataclasses.replace(section, weights_frame="global"), turned, g, settle_s=0.5, writing_s=2.0)
    tol = 1e-6 * np.abs(own.Q).max()
    np.testing.assert_allclose(glob.Q, R_WL @ g.Q @ R_WL.T / own.scale**2, rtol=1e-9, atol=tol)
    np.testing.assert_allclose(loc.Q, R_WL @ R @ g.Q @ R.T @ R_WL.T / own.scale**2, rtol=1e-6, atol=tol)
    assert not np.allclose(loc.Q, glob.Q, rtol=0.05)
