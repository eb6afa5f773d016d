"""Batched Allegro kinematics against Drake's MultibodyPlant, and the virtual frame (Fig. 10)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from cewrite_drake.robots.allegro.kinematics import (
    TRIPOD_TIPS,
    BatchedTipKinematics,
    PenKappa,
    cos_sin,
    pen_from_tips,
    pen_offset,
    virtual_frame,
    writing_hand,
)
from cewrite_drake.studies import PlantPenKinematics
from cewrite_drake.robots.allegro.grasp import PAD_RADIUS, tripod_geometry
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, WRITING_JOINTS, hand_plant

ALL_TIPS = ("link_3_tip", "link_7_tip", "link_11_tip", "link_15_tip")


@pytest.fixture(scope="module")
def tilted_plant():
    """The hand mounted at an arbitrary pose, so no world axis is special."""
    return hand_plant(X_WH=RigidTransform(RollPitchYaw(2.9, 0.3, -0.7), [0.05, -0.02, 0.31]))


@pytest.fixture(scope="module")
def hand():
    return writing_hand()


def random_in_limits(fk, rng, n):
    return rng.uniform(fk.lower, fk.upper, size=(n, fk.n_q))


def test_model_has_the_public_names_limits_and_actuators(tilted_plant):
    plant = tilted_plant
    assert plant.num_positions() == 16 and plant.num_actuators() == 16
    for i in range(16):
        joint = plant.GetJointByName(f"joint_{i}")
        assert joint.position_start() == i
        assert joint.default_damping() == pytest.approx(0.015)
    for name in ("palm_link",) + ALL_TIPS:
        plant.GetBodyByName(name)
    # Actuators in joint order, so actuation = generalized force.
    np.testing.assert_array_equal(plant.MakeActuationMatrix(), np.eye(16))
    assert plant.GetJointByName("joint_12").position_lower_limits()[0] == pytest.approx(0.263)


def test_batched_tips_equal_drake_at_random_configurations(tilted_plant, rng):
    plant = tilted_plant
    fk = BatchedTipKinematics.from_plant(plant, ALL_TIPS)
    Q = random_in_limits(fk, rng, 300)
    batched = fk.tip_positions(Q.reshape(3, 100, 16))  # any leading shape
    assert batched.shape == (3, 100, 4, 3)
    batched = batched.reshape(300, 4, 3)
    context = plant.CreateDefaultContext()
    world = plant.world_frame()
    worst_points, worst_poses = 0.0, 0.0
    for q, tips in zip(Q, batched):
        plant.SetPositions(context, q)
        for k, name in enumerate(ALL_TIPS):
            frame = plant.GetFrameByName(name)
            p = plant.CalcPointsPositions(context, frame, np.zeros(3), world)[:, 0]
            X = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(name))
            worst_points = max(worst_points, np.abs(tips[k] - p).max())
            worst_poses = max(worst_poses, np.abs(tips[k] - X.translation()).max())
    assert worst_points < 1e-9
    assert worst_poses < 1e-9
    # The fingertips really move over the sampled configurations (no trivial agreement).
    assert np.ptp(batched[:, 0, :], axis=0).max() > 0.05


def test_fk_tables_come_from_the_plant(tilted_plant):
    fk = BatchedTipKinematics.from_plant(tilted_plant, TRIPOD_TIPS)
    assert fk.joint_names == tuple(f"joint_{i}" for i in range(16))
    assert fk.chain_joints("link_15_tip") == (12, 13, 14, 15)
    assert fk.chain_joints("link_3_tip") == (0, 1, 2, 3)
    np.testing.assert_allclose(fk.lower[[0, 12]], [-0.47, 0.263])
    with pytest.raises(ValueError):
        fk.tip_positions(np.zeros((2, 15)))


def test_virtual_frame_axes_are_orthonormal_and_right_handed(rng):
    tips = rng.normal(size=(500, 3, 3))
    origin, R = virtual_frame(tips[:, 0], tips[:, 1], tips[:, 2])
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), (500, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(origin, tips.mean(axis=1), atol=1e-15)
    # x points from the thumb to the index finger; z is normal to the fingertip triangle.
    a = tips[:, 1] - tips[:, 0]
    np.testing.assert_allclose(R[:, :, 0], a / np.linalg.norm(a, axis=1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(np.einsum("ni,ni->n", R[:, :, 2], tips[:, 2] - tips[:, 0]), 0.0, atol=1e-12)


def test_pen_is_rigid_in_the_virtual_frame(rng):
    tips = rng.normal(size=(50, 3, 3))
    p_VP = np.array([0.01, -0.02, -0.06])
    pen = pen_from_tips(tips, p_VP)
    origin, R = virtual_frame(tips[:, 0], tips[:, 1], tips[:, 2])
    np.testing.assert_allclose(pen, origin + np.einsum("nij,j->ni", R, p_VP), atol=1e-14)
    # Moving the grasp rigidly moves the pen with it.
    Rz = RollPitchYaw(0.3, -0.2, 1.1).ToRotationMatrix().matrix()
    moved = pen_from_tips(tips @ Rz.T + [0.1, 0.2, 0.3], p_VP)
    np.testing.assert_allclose(moved, pen @ Rz.T + [0.1, 0.2, 0.3], atol=1e-13)
    np.testing.assert_allclose(pen_offset(tips[0], pen[0]), p_VP, atol=1e-13)


def test_batched_kappa_equals_the_plant_kappa(hand, rng):
    reference = PlantPenKinematics(hand_plant(), hand.p_VP)
    Q = random_in_limits(hand.fk, rng, 100)
    pen, tips = hand.kappa(Q)
    np.testing.assert_allclose(pen, reference.pen_batch(Q), atol=1e-9, rtol=0)
    np.testing.assert_allclose(tips[7], reference.tip_positions(Q[7]), atol=1e-9, rtol=0)
    np.testing.assert_allclose(hand.kappa.pen(Q[:3]), pen[:3])


def test_writing_hand_holds_the_pen_on_the_paper(hand):
    q0 = np.asarray(DEFAULT_GRASP)
    np.testing.assert_array_equal(hand.q0, q0)
    assert np.all(q0 >= hand.lower) and np.all(q0 <= hand.upper)
    assert hand.active == WRITING_JOINTS and len(hand.active) == 12
    tips = hand.fk.tip_positions(q0)
    # The virtual pen's tip is the physical pen's writing point at the grasp (the world origin).
    np.testing.assert_allclose(hand.pen_tip0, tripod_geometry().p_WTip, atol=1e-12)
    origin, _ = virtual_frame(*tips)
    assert np.linalg.norm(hand.p_VP) == pytest.approx(np.linalg.norm(origin - hand.pen_tip0), abs=1e-12)
    d = [np.linalg.norm(tips[a] - tips[b]) for a, b in ((0, 1), (0, 2), (1, 2))]
    assert min(d) > 2 * PAD_RADIUS  # no two pads overlap
    # The plane's normal points up, to the hand: the divergence check reads pen height along it.
    plant = hand_plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    palm = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("palm_link")).translation()
    assert (palm - hand.plane.origin) @ hand.plane.normal > 0.05
    np.testing.assert_allclose(hand.plane.normal, [0, 0, 1], atol=1e-15)
    # Another pen tip: p_VP follows, the same grasp holds it.
    other = writing_hand(pen_tip=hand.pen_tip0 - [0, 0, 0.02])
    np.testing.assert_allclose(other.pen_tip0, hand.pen_tip0 - [0, 0, 0.02], atol=1e-12)
    with pytest.raises(ValueError):
        writing_hand(grasp=np.zeros(3))
    with pytest.raises(ValueError):
        writing_hand(pen_tip=[np.nan, 0.0, 0.0])
    with pytest.raises(ValueError):
        PenKappa(BatchedTipKinematics.from_plant(hand_plant(), ("link_3_tip",)), hand.p_VP)


def test_cos_sin_from_half_angle_tangent_matches_numpy():
    q = np.concatenate([np.linspace(-7.0, 7.0, 200_001), [np.pi, -np.pi, np.pi / 2, 0.0, 1e-300]])
    c, s = cos_sin(q)
    assert np.abs(c - np.cos(q)).max() < 2e-15
    assert np.abs(s - np.sin(q)).max() < 2e-15


def test_planar_runs_are_detected_from_the_joint_frames(tilted_plant):
    fk = BatchedTipKinematics.from_plant(tilted_plant, ALL_TIPS)
    assert fk.planar_groups("link_3_tip") == ((0,), (1, 2, 3))
    assert fk.planar_groups("link_11_tip") == ((8,), (9, 10, 11))
    assert fk.planar_groups("link_15_tip") == ((12,), (13,), (14, 15))


def test_kappa_equals_the_plant_far_outside_the_limits_and_for_any_batch_size(hand, rng):
    """Cumulative angles up to ~9 rad (the tangent of the half angle passes its poles), and
    batch sizes that cycle the cache of bound buffers: results stay exact and stay fresh."""
    plant = hand_plant()
    reference = PlantPenKinematics(plant, hand.p_VP)
    Q = rng.uniform(-3.0, 3.0, size=(40, hand.fk.n_q))
    expected = reference.pen_batch(Q)
    first_pen, first_tips = hand.kappa(Q)
    kept = first_pen.copy(), first_tips.copy()
    for n in (1, 7, 3, 40, 13, 2):
        pen, tips = hand.kappa(Q[:n])
        np.testing.assert_allclose(pen, expected[:n], atol=1e-9, rtol=0)
        np.testing.assert_allclose(tips[-1], reference.tip_positions(Q[n - 1]), atol=1e-9, rtol=0)
    # Earlier results are not overwritten by later calls (buffers are reused, results not).
    np.testing.assert_array_equal(first_pen, kept[0])
    np.testing.assert_array_equal(first_tips, kept[1])
    np.testing.assert_allclose(first_pen, expected, atol=1e-9, rtol=0)
    np.testing.assert_allclose(hand.fk.tip_components(Q[:5])[:, :, 4], reference.tip_positions(Q[4]), atol=1e-9, rtol=0)
