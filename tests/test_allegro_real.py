"""What a real Allegro senses and a hand that is not its model (issue 20): the sensors against
closed forms, the per-run draws, and bad sensor levels and ranges refused before any run."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from cewrite_drake.errors import UserError
from cewrite_drake.robots.allegro.config import AllegroRobot
from cewrite_drake.robots.allegro.hand_errors import PenTracker, draw_hand_errors
from cewrite_drake.robots.sensors import JointEncoders
from cewrite_drake.simulation.scenario import load_scenario


@pytest.mark.parametrize("override, words", [
    ("robot.camera_noise_m=-0.001", "camera_noise_m"),
    ("robot.encoder_noise_rad=-1e-4", "encoder_noise_rad"),
    ("robot.camera_dropout=1.0", "camera_dropout"),
    ("robot.camera_latency_s=[0.03, 9.0]", "camera_latency_s"),
    ("robot.camera_latency_s=[0.06, 0.03]", "reversed"),
    ("robot.pad_friction=[1.0, 0.5]", "reversed"),
    ("robot.pen_mass_kg=[0.015]", "range [low, high]"),
    ("robot.torque_gain_error=0.7", "torque_gain_error"),
    ("robot.velocity_filter_hz=400", "Nyquist"),
])
def test_bad_sensing_and_randomisation_are_one_error_before_the_run(override, words):
    with pytest.raises(UserError, match=words.replace("[", r"\[")):
        load_scenario("allegro_write_e_real", [override])


def test_the_shipped_real_scenario_loads_and_its_control_is_the_ideal_hand():
    real = load_scenario("allegro_write_e_real").robot
    ideal = load_scenario("allegro_write_e").robot
    assert real.camera_latency_s == [0.03, 0.06] and real.camera_dropout > 0 and real.encoder_noise_rad > 0
    nominal = draw_hand_errors(ideal, 0, 16)
    assert nominal.pad_friction == (1.0, 1.0, 1.0) and nominal.pen_mass_kg == 0.015
    assert nominal.torque_gain == (1.0,) * 16 and max(nominal.joint_coulomb_Nm) == 0 and nominal.pen_spawn_offset_m == 0


def test_the_hand_errors_are_seeded_within_their_ranges_and_independent_by_kind():
    section = load_scenario("allegro_write_e_real").robot
    a, b, c = (draw_hand_errors(section, s, 16) for s in (3, 3, 4))
    assert a == b and a != c
    assert all(0.5 <= m <= 1.0 for m in a.pad_friction) and 0.010 <= a.pen_mass_kg <= 0.025
    assert all(1e6 / 3 - 1 <= e <= 3e6 + 1 for e in a.pad_modulus_Pa)
    assert abs(a.pen_radius_m - 0.004) <= 0.0005 and all(0.8 <= g <= 1.2 for g in a.torque_gain)
    # Another range for one kind changes only that kind's draws.
    other = draw_hand_errors(AllegroRobot(**{**section.__dict__, "pen_mass_kg": [0.02, 0.03]}), 3, 16)
    assert other.pad_friction == a.pad_friction and other.torque_gain == a.torque_gain and other.pen_mass_kg != a.pen_mass_kg


def test_encoders_round_to_their_step_and_add_their_noise():
    enc = JointEncoders(4, noise_rad=1e-3, step_rad=1e-2)
    q, w = np.array([0.004, 0.0151, -0.026, 1.0]), np.array([0.0, 0.0, 0.0, 2.0])
    np.testing.assert_allclose(enc.measure(q, w), [0.0, 0.02, -0.03, 1.0], atol=1e-15)
    assert np.all(np.abs(enc.measure(q, w) - (q + 1e-3 * w)) <= 0.005 + 1e-15)


def test_the_tracker_delivers_each_frame_its_latency_after_capture_and_loses_the_dropped():
    """Frames at 10 Hz, latency uniform in [0.03, 0.07] (the draw w[6] = 0.5: 0.05 s), ticks of 10 ms;
    frame 1 dropped (w[7] below the dropout 0.3): the output's stamp steps 0 -> 0.2 at 0.05 and 0.25 s."""
    tracker = PenTracker(0, rate=10.0, noise_m=0.0, latency=(0.03, 0.07), dropout=0.3, period=0.01)
    x = tracker.AllocateDiscreteVariables().get_vector(0).get_value().copy()
    X = RigidTransform(RotationMatrix.MakeYRotation(0.3), [0.1, 0.2, 0.3])
    stamps = []
    for k in range(40):
        t = 0.01 * k
        w = np.array([0, 0, 0, 0, 0, 0, 0.5, 0.1 if abs(t - 0.1) < 1e-9 else 0.9])
        x = tracker.step(x, t, X, w)
        stamps.append(x[1])
    stamps = np.array(stamps)
    assert np.all(stamps[:5] == -1) and stamps[5] == 0.0  # captured at 0, delivered at 0.05
    assert np.all(stamps[5:25] == 0.0) and abs(stamps[25] - 0.2) < 1e-12  # the frame of 0.1 s was lost
    np.testing.assert_allclose(x[2:5], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(x[5:8], X.rotation().matrix()[:, 2])


def _filtering_controller(hz=40.0, period=0.004, fusion="blend"):
    """The real scenario's controller with its own velocity filter and no tracker (the update
    then reads only the encoders)."""
    import dataclasses

    from cewrite_drake.robots.allegro import grasp, systems
    from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS, virtual_frame, writing_hand
    from cewrite_drake.robots.allegro.model import RING_JOINTS, hand_plant

    hand = writing_hand()
    section = dataclasses.replace(AllegroRobot(), velocity_filter_hz=hz, camera_rate_hz=0.0, pen_fusion=fusion)
    geometry = grasp.tripod_geometry(hand.pen_tip0)
    _, R_V0 = virtual_frame(*hand.fk.tip_positions(hand.q0))
    controller = systems.ObjectImpedanceController(
        hand_plant(), TRIPOD_TIPS, X_WPen0=RigidTransform(RotationMatrix(geometry.R_WPn), geometry.p_WTip),
        p_VTip=hand.p_VP, R_V0=R_V0, pad_radius=grasp.PAD_RADIUS, pen_mass=grasp.PEN_MASS, com_s=grasp.PEN_COM_S,
        q_ring=RING_JOINTS, period=period, section=section)
    return controller, hand.q0, 1.0 - np.exp(-2.0 * np.pi * hz * period)


@pytest.mark.parametrize("fusion", ["blend", "kalman"])
def test_the_velocity_filter_is_stepped_once_per_reading(fusion):
    """The controller's own velocity: a new reading is one filter step, v_hat + alpha ((q - q_last)
    / h - v_hat); the reading the last update filtered is v_hat again (in one process the command of a
    tick reads the reading the update consumed a tick before: a second step gave (1 - alpha) v_hat);
    and the update stores one filter step of every status, a repeated reading included (it decays)."""
    controller, q0, alpha = _filtering_controller(fusion=fusion)
    rng = np.random.default_rng(3)
    v_hat, h = rng.normal(size=16) * 0.2, 0.004
    ctx = controller.CreateDefaultContext()
    ctx.SetTime(0.1)
    ctx.SetDiscreteState(controller._velocity, np.concatenate([v_hat, q0]))
    for port, value in (("q_ref", q0), ("v_ref", np.zeros(16)), ("K", [300.0, 0, 0, 300.0]), ("D", [5.0, 0, 0, 5.0])):
        controller.GetInputPort(port).FixValue(ctx, np.asarray(value, dtype=float))
    q_port = controller.GetInputPort("q")
    q_port.FixValue(ctx, q0)  # the reading already filtered
    assert np.array_equal(controller.velocity(ctx), v_hat)
    stored = controller.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(controller._velocity).get_value()
    np.testing.assert_allclose(stored[:16], (1.0 - alpha) * v_hat, rtol=0, atol=1e-15)
    assert np.array_equal(stored[16:], q0)
    dq = rng.normal(size=16) * 1e-4  # a new reading
    q_port.FixValue(ctx, q0 + dq)
    expected = v_hat + alpha * (dq / h - v_hat)
    np.testing.assert_allclose(controller.velocity(ctx), expected, rtol=0, atol=1e-12)
    stored = controller.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(controller._velocity).get_value()
    np.testing.assert_allclose(stored[:16], expected, rtol=0, atol=1e-12)
