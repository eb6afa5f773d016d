"""The physical pen's tripod grasp on the real hand model, its statics, a short held simulation and bad grasps.

Oracles: Drake's kinematics of the hand model (``CalcPointsPositions``) for where the pads are;
the direct sums of forces and moments for the grasp map and the static balance; Drake's contact
results (through the diagram) for what holds the pen; the CLI for bad input.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from scipy.optimize import minimize

from cewrite_drake.cli import main
from cewrite_drake.errors import DivergenceError, UserError
from cewrite_drake.learning.decode import DecodeSettings
from cewrite_drake.learning.letters import LetterSource
from cewrite_drake.robots.allegro import grasp
from cewrite_drake.robots.allegro.config import AllegroRobot
from cewrite_drake.robots.allegro.decoding import check_physical_grasp, decode_allegro, grasp_torques
from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS, writing_hand
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, hand_plant
from cewrite_drake.robots.allegro.realtime import DirectConeProgram
from cewrite_drake.robots.allegro.systems import (distribute, pad_slip_velocity, rolling_pen_twist,
                                                squeeze_scale, task_scale)
from cewrite_drake.robots.base import find_subsystem, truth_paths
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.runner import plan_scenario, run
from cewrite_drake.studies import push_capacity
from cewrite_drake.simulation.scenario import Push, Recording, Timing, WritingScenario


@pytest.fixture(scope="module")
def hand():
    return writing_hand()


def _pads(q):
    plant = hand_plant()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, np.asarray(q))
    return np.array([plant.CalcPointsPositions(ctx, plant.GetFrameByName(t), np.zeros(3), plant.world_frame())[:, 0]
                     for t in TRIPOD_TIPS]), plant, ctx


def test_the_grasp_is_one_a_body_can_have():
    pads, plant, ctx = _pads(DEFAULT_GRASP)
    g = grasp.tripod_geometry()
    a = g.axis
    # Each pad centre at radius + pad radius - preload from the pen's axis, at its contact height.
    for p, s in zip(pads, grasp.CONTACT_S):
        r = p - g.p_WTip
        assert r @ a == pytest.approx(s, abs=1e-6)
        assert np.linalg.norm(r - (r @ a) * a) == pytest.approx(grasp.PEN_RADIUS + grasp.PAD_RADIUS - grasp.PAD_PRELOAD,
                                                                abs=1e-6)
    np.testing.assert_allclose(pads, g.pad_centres, atol=1e-6)
    # No two pads overlap; the index is on top, nearer the tip; the pen leans 50 deg.
    for i, j in ((0, 1), (0, 2), (1, 2)):
        assert np.linalg.norm(pads[i] - pads[j]) > 2 * grasp.PAD_RADIUS + 0.002
    assert grasp.CONTACT_S[1] < min(grasp.CONTACT_S[0], grasp.CONTACT_S[2])
    assert g.normals[1] @ [0, 0, 1] > max(g.normals[0] @ [0, 0, 1], g.normals[2] @ [0, 0, 1])
    assert np.degrees(np.arcsin(a[2])) == pytest.approx(grasp.PEN_INCLINATION_DEG)
    # The palm is above the paper (its frame origin and the whole hand's bodies).
    palm = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("palm_link")).translation()
    assert palm[2] > 0.04
    assert min(plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(f"link_{k}")).translation()[2]
               for k in range(16)) > grasp.PAD_RADIUS


def test_grasp_map_and_static_balance_against_direct_sums(rng):
    for _ in range(20):
        contacts = rng.normal(size=(3, 3)) * 0.02
        normals = rng.normal(size=(3, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        origin = rng.normal(size=3) * 0.01
        f = rng.normal(size=(3, 3))
        G = grasp.grasp_map(contacts, origin)
        np.testing.assert_allclose(G @ f.reshape(-1), np.concatenate([f.sum(0), np.cross(contacts - origin, f).sum(0)]),
                                   atol=1e-14)
        w_ext = rng.normal(size=6)
        f_bal = grasp.static_forces(contacts, normals, origin, w_ext, 1.5)
        np.testing.assert_allclose(G @ f_bal.reshape(-1), -w_ext, atol=1e-10)
        # Nearest to the squeeze among all balancing forces: the difference lies in G's row space.
        d = f_bal.reshape(-1) - grasp.squeeze_forces(normals, 1.5).reshape(-1)
        np.testing.assert_allclose(d, np.linalg.pinv(G) @ (G @ d), atol=1e-10)
    # The pen's own balance at the grasp: inside a cone of 0.5 with a 1.5 N squeeze and 0.7 N on the paper.
    g = grasp.tripod_geometry()
    f = grasp.static_forces(g.contacts, g.normals, g.p_WCom, grasp.pen_wrench(g, g.p_WCom, paper_force_N=0.7), 1.5)
    assert np.all(grasp.friction_ratio(f, g.normals) < 0.5)
    assert np.all(-np.einsum("kd,kd->k", f, g.normals) > 0.5)


def test_the_index_pads_grip_comes_from_the_paper_not_from_the_squeeze():
    """The report's mechanism of the index pad's sliding under pushes, in the statics: the index pad
    (on top, nearest the tip) gets almost nothing of the squeeze (the lines from it to the other two
    contacts run mostly along the barrel), its normal force rises with the paper's reaction, and a push
    across the pen at its tip loads it 2.3x the push tangentially (the lever: contacts 28 mm and 42 mm
    up the barrel), so its cone is the first to go and a larger paper force keeps it further inside."""
    g = grasp.tripod_geometry()
    o = g.contacts.mean(axis=0)

    def inward(f):
        return -np.einsum("kd,kd->k", f, g.normals)

    def balance(paper, squeeze, push=np.zeros(3)):
        w = grasp.pen_wrench(g, o, paper_force_N=paper) + grasp.tip_push_wrench(g, o, push)
        return grasp.static_forces(g.contacts, g.normals, o, w, squeeze)

    per_squeeze = inward(balance(0.7, 2.5)) - inward(balance(0.7, 1.5))  # per N of squeeze
    assert per_squeeze[1] < 0.15 * min(per_squeeze[0], per_squeeze[2])
    index = [inward(balance(p, 1.5))[1] for p in (0.5, 0.7, 1.0)]
    assert index[0] < index[1] < index[2]
    across = 0.5 * g.R_WPn[:, 1]  # 0.5 N across the pen at its tip
    tangential = np.linalg.norm(np.cross(balance(0.7, 1.5, across)[1] - balance(0.7, 1.5)[1], g.normals[1]))
    assert 2.0 * 0.5 < tangential < 3.5 * 0.5
    worst = [grasp.friction_ratio(balance(p, 1.5, across), g.normals).max() for p in (0.7, 1.0)]
    assert worst[1] < worst[0]


def test_bad_grasps_are_refused_before_any_simulation(hand):
    check_physical_grasp(hand, AllegroRobot(pen="physical"))
    tau, _ = grasp_torques(hand, pen_force_N=0.7, squeeze_N=1.5)
    assert np.abs(tau).max() < 0.7
    for section, words in ((AllegroRobot(pen="physical", pen_radius_m=0.003), "do not touch"),
                           (AllegroRobot(pen="physical", pen_radius_m=0.006), "too thick"),
                           (AllegroRobot(pen="physical", pen_force_N=20.0, pen_force_band_N=[1.0, 30.0]), "limit"),
                           (AllegroRobot(pen="physical", squeeze_N=0.05), "friction cone")):
        with pytest.raises(UserError, match=words):
            check_physical_grasp(hand, section)


@pytest.fixture(scope="module")
def physical_files(hand, loop_cost, tmp_path_factory):
    """A 10 mm test letter (T = 26) and its quick decoding for the grasp, saved."""
    folder = tmp_path_factory.mktemp("held")
    cost = loop_cost(T=26)
    traj = decode_allegro(cost, DecodeSettings(iterations=40, letter_height=0.01), hand=hand)
    return cost.save(folder / "c.npz"), traj.save(folder / "t.npz")


def physical_scenario(files, pushes=()):
    cost_file, traj_file = files
    scenario = WritingScenario(
        letter=LetterSource(artifact=str(cost_file)), timing=Timing(0.15, 2.5, 0.05), recording=Recording(enabled=False),
        perturbations=list(pushes),
        robot=AllegroRobot(pen="physical", trajectory=str(traj_file), letter_height_m=0.01),
    )
    scenario.plant_config.contact_model = "hydroelastic_with_fallback"
    scenario.validate()
    return scenario


@pytest.fixture(scope="module")
def held(physical_files):
    """A short physical run: 0.15 s settle and the first 0.3 s of a decoded 10 mm letter written in
    2.5 s (T = 26), a 0.3 N push along the letter's normal on the pen's tip at 0.25-0.35 s;
    hydroelastic contact."""
    scenario = physical_scenario(physical_files, [Push(window=[0.25, 0.35], direction="normal", magnitude_N=0.3)])
    return run(scenario, end_time=0.45)


def test_the_physical_pen_controller_reads_status_and_tracker_ports_only(physical_files):
    # The port contract (docs/ports.md): encoders, the driver's velocity and the pen tracker; the
    # pen's pose, contacts and slip reach the logs only, under truth.
    built = build_writing_diagram(physical_scenario(physical_files), plan_scenario(physical_scenario(physical_files)))
    station, controller = built.station.diagram, built.controller
    assert {controller.get_input_port(i).get_name() for i in range(controller.num_input_ports())} == {
        "allegro.position_measured", "allegro.velocity_estimated", "pen_tracker.pose"}
    assert station.GetOutputPort("pen_tracker.pose").size() == 7
    assert truth_paths(built.diagram, controller, station) == []
    assert {"truth.pen_in_grasp", "truth.contact_forces", "truth.pad_slip"} <= {
        station.get_output_port(i).get_name() for i in range(station.num_output_ports())}


def test_the_free_pen_is_held_by_contact_alone(held):
    m, t = held.metrics, held.trace
    assert m["pen"] == "physical"
    # The pads and the paper touch the pen (Drake's contact results) through the push; pad forces ~ the squeeze.
    assert min(m["fingertip_contact_fraction"]) > 0.99 and m["contact_fraction"] > 0.95
    assert all(0.5 < f < 3.0 for f in m["fingertip_force_mean_N"])
    assert m["pen_force_in_band_fraction"] > 0.95
    # The pen stays in the grasp (pose in the pads' frame) and writes where the decoded pen does.
    # Slip: how far the pen slid over a pad (rolling excluded); the pen's move in the pads'
    # virtual frame includes the rolling and is larger.
    assert m["pen_slip_mm"] < 1.0  # the target
    assert all(path >= net - 1e-9 for path, net in zip(m["pen_slip_path_mm"], m["pen_slip_per_pad_mm"]))
    assert m["pen_in_virtual_frame_mm"] > m["pen_slip_mm"]
    assert np.linalg.norm(t["pen_tip"] - t["kappa_tip"], axis=1).max() < 2.5e-3
    assert m["max_abs_actuation_Nm"] <= 0.7 and m["joint_limit_violations"] == 0
    push = m["perturbations"][0]
    assert push["stiffness_normal"] > 0 and np.isfinite(push["max_deviation_mm"])
    # The push is along the letter's normal: K_t along the push is K_t along the normal.
    assert push["stiffness_along_push"] == pytest.approx(push["stiffness_normal"], rel=0.05)
    assert push["deviation_along_push_mm"] > 0


def test_cli_refuses_a_pen_the_grasp_cannot_hold(tmp_path, capsys, loop_cost):
    cost = loop_cost(T=26).save(tmp_path / "c.npz")
    path = tmp_path / "s.yaml"
    path.write_text(f"letter: {{artifact: {cost}}}\nrobot: !AllegroRobot {{pen: physical, pen_radius_m: 0.006}}\n")
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "too thick" in err[0]
    assert not out.exists() and sorted(tmp_path.iterdir()) == sorted([cost, path])


def test_a_pen_knocked_out_of_the_grasp_stops_the_run_with_the_time(physical_files):
    """A 15 N blow upwards on the pen's tip at 0.1 s (5 N for 30 ms no longer knocks it out in 0.45 s: the
    impedance saturates in the cone): the pads lose it; the run stops, naming the check."""
    scenario = physical_scenario(physical_files, [Push(window=[0.1, 0.13], direction="fixed", vector=[0.0, 0.0, 1.0],
                                                       magnitude_N=15.0)])
    with pytest.raises(DivergenceError) as e:
        run(scenario, end_time=0.45)
    # The first check to see it: the pen out of the grasp, a pad off it, or the emptied finger racing off its path.
    assert e.value.check in ("pen_dropped", "fingertip_contact", "pen_lift", "joint_tracking") and 0.1 < e.value.t < 0.45
    assert str(e.value).startswith(f"simulation diverged at t = {e.value.t:.3f} s")


def test_rolling_estimate_is_exact_for_rigid_motion_and_squeeze_scale_is_least(rng):
    """Pads moving rigidly with the pen (no slip, no rolling): the estimated twist is the pen's;
    pads that rotate in place (rolling) move the pen by what no-slip demands. squeeze_scale:
    the least factor found by bisection, checked against a fine scan."""
    g = grasp.tripod_geometry()
    for _ in range(10):
        v, w = rng.normal(size=3) * 0.01, rng.normal(size=3)
        v_pads = v + np.cross(w, g.pad_centres - g.p_WTip)
        v_tip, w_est, contacts, normals = rolling_pen_twist(g.pad_centres, np.tile(w, (3, 1)), v_pads, g.p_WTip,
                                                            g.axis, grasp.PAD_RADIUS)
        np.testing.assert_allclose(v_tip, v, atol=1e-12)
        np.testing.assert_allclose(w_est, w, atol=1e-9)
    np.testing.assert_allclose(contacts, g.contacts - grasp.PAD_PRELOAD * g.normals, atol=1e-12)
    for _ in range(10):
        external = rng.normal(size=(3, 3)) * 0.5
        internal = grasp.squeeze_forces(g.normals, 1.0)
        s = squeeze_scale(external, internal, g.normals, 0.5)
        scan = [x for x in np.linspace(1.0, 3.0, 2001)
                if np.all(grasp.friction_ratio(external + x * internal, g.normals) <= 0.5)]
        assert s == pytest.approx(scan[0] if scan else 3.0, abs=2e-3)


def test_task_scale_is_the_largest_share_of_the_task_the_cone_holds(rng):
    """task_scale: the largest a in [0, 1] with base + a task + s internal inside the cone at
    s = 1 or 3, found by bisection, checked against a fine scan; the result is inside the cone
    (the commanded forces a push can demand stay transmittable by friction)."""
    g = grasp.tripod_geometry()
    internal = grasp.squeeze_forces(g.normals, 1.0)
    saturated = 0

    def inside(forces):
        return np.all(grasp.friction_ratio(forces, g.normals) <= 0.8)

    for _ in range(20):
        base, task = rng.normal(size=(3, 3)) * 0.2, rng.normal(size=(3, 3)) * 3.0
        a = task_scale(base, task, internal, g.normals, 0.8)
        ok = [x for x in np.linspace(0.0, 1.0, 2001)
              if inside(base + x * task + internal) or inside(base + x * task + 3.0 * internal)]
        # each squeeze's feasible set is an interval (the cones are convex); from 0 where a = 0 is inside
        assert a == pytest.approx(ok[-1] if ok and ok[0] == 0.0 else 0.0, abs=1e-3)
        if 0.0 < a < 1.0:
            saturated += 1
            assert inside(base + a * task + internal) or inside(base + a * task + 3.0 * internal)
    assert saturated >= 3  # the cases exercise the saturation, not only a = 1


def test_squeeze_scale_takes_the_nearer_end_when_no_squeeze_is_enough(rng):
    """An internal force with tangential parts of its own (a rolled grasp): when no s in [1, 3]
    puts all pads inside, squeeze_scale returns whichever of 1 and 3 leaves the worst pad nearer
    its cone (a fine scan of the ratio at both ends is the oracle)."""
    g = grasp.tripod_geometry()
    tangent = np.cross(g.normals, g.axis)
    checked = 0
    for _ in range(30):
        internal = grasp.squeeze_forces(g.normals, 1.0) + rng.uniform(0.5, 1.5) * tangent
        external = rng.normal(size=(3, 3)) * 0.5
        worst = [float(np.max(grasp.friction_ratio(external + x * internal, g.normals))) for x in (1.0, 3.0)]
        if min(worst) <= 0.8:
            continue
        checked += 1
        assert squeeze_scale(external, internal, g.normals, 0.8) == (3.0 if worst[1] <= worst[0] else 1.0)
    assert checked >= 5


def test_pad_slip_is_zero_for_rolling_and_rigid_motion_and_the_sliding_speed_otherwise(rng):
    """pad_slip_velocity against motions whose slip is known: the pads carried rigidly with the
    pen, and a pad spinning in place under a pen that rolls with it (no slip: zero); the pen
    sliding along its axis through still pads (each slips at that speed along z of the pen)
    and spinning about its axis (r w around it)."""
    g = grasp.tripod_geometry()
    X = RigidTransform(RotationMatrix(g.R_WPn), g.p_WTip)
    r = grasp.PEN_RADIUS
    for _ in range(5):
        v, w = rng.normal(size=3) * 0.01, rng.normal(size=3)
        pads = [(p, w, v + np.cross(w, p - g.p_WTip)) for p in g.pad_centres]
        np.testing.assert_allclose(pad_slip_velocity(X, SpatialVelocity(w, v), pads, r), 0.0, atol=1e-12)
        # one pad spinning about its centre; the pen translates with that pad's material at the contact
        w_pad = rng.normal(size=3)
        c = g.p_WTip + grasp.CONTACT_S[1] * g.axis + r * g.normals[1]
        v_pen = np.cross(w_pad, c - g.pad_centres[1])
        pads = [(g.pad_centres[1], w_pad, np.zeros(3))]
        np.testing.assert_allclose(pad_slip_velocity(X, SpatialVelocity(np.zeros(3), v_pen), pads, r), 0.0, atol=1e-12)
    still = [(p, np.zeros(3), np.zeros(3)) for p in g.pad_centres]
    u = 0.003
    np.testing.assert_allclose(pad_slip_velocity(X, SpatialVelocity(np.zeros(3), u * g.axis), still, r),
                               np.tile([0.0, 0.0, u], (3, 1)), atol=1e-12)
    spin = pad_slip_velocity(X, SpatialVelocity(2.0 * g.axis, np.zeros(3)), still, r)  # about the axis through the tip
    np.testing.assert_allclose(np.linalg.norm(spin, axis=1), 2.0 * r, rtol=1e-12)
    np.testing.assert_allclose(spin[:, 2], 0.0, atol=1e-12)


def test_a_letter_out_of_reach_is_refused_before_any_simulation(hand, loop_cost, tmp_path):
    """A 60 mm letter decoded for 2 iterations misses its reference by more than 10 % of its
    height (measured from kappa of the joints): the physical pen refuses it in the plan."""
    cost = loop_cost(T=26)
    traj = decode_allegro(cost, DecodeSettings(iterations=2, letter_height=0.06), hand=hand)
    pen = hand.kappa.pen(np.asarray(traj.q))
    miss = np.sqrt(np.mean(np.sum(((pen - traj.reference) @ hand.plane.axes) ** 2, axis=1)))
    assert miss > 0.006
    scenario = physical_scenario((cost.save(tmp_path / "c.npz"), traj.save(tmp_path / "t.npz")))
    with pytest.raises(UserError, match="out of the hand's reach"):
        plan_scenario(scenario)


def test_cross_equals_numpy_for_vectors_stacks_and_broadcasts(rng):
    for a_shape, b_shape in (((3,), (3,)), ((5, 3), (5, 3)), ((2, 4, 3), (2, 4, 3)), ((5, 3), (3,))):
        a, b = rng.normal(size=a_shape), rng.normal(size=b_shape)
        np.testing.assert_array_equal(grasp.cross(a, b), np.cross(a, b))


def _random_grasp(rng):
    """Three contacts on a 4 mm barrel at random heights and angles, their normals, G, its null space."""
    s = rng.uniform(0.02, 0.05, size=3)
    phi = np.sort(rng.uniform(0.0, 2.0 * np.pi, size=3)) + rng.uniform(0.0, 0.2, size=3)
    normals = np.column_stack([np.cos(phi), np.sin(phi), np.zeros(3)])
    contacts = np.column_stack([0.004 * np.cos(phi), 0.004 * np.sin(phi), s])
    G = grasp.grasp_map(contacts, contacts.mean(axis=0))
    return contacts, normals, G, grasp.null_space(G)


def test_forces_in_cones_is_the_nearest_feasible_split_by_an_independent_solver(rng):
    """forces_in_cones against scipy's SLSQP on the same problem posed in all 9 pad-force
    coordinates (the wrench G f fixed by equality constraints, the cones as |f_t| <= mu f_n):
    the same nearest forces; the wrench kept; every pad inside its cone and below the normal bound;
    forces already inside the cone come back unchanged."""
    solved = 0
    for _ in range(40):
        _, normals, G, N = _random_grasp(rng)
        assert N.shape == (9, 3) and np.abs(G @ N).max() < 1e-12
        f0 = (-1.5 * normals + rng.normal(size=(3, 3)) * 0.8)
        mu, top = 0.6, 6.0
        got = grasp.forces_in_cones(f0, normals, N, mu, top)

        def cone(x):
            f = x.reshape(3, 3)
            fn = -np.einsum("kd,kd->k", f, normals)
            ft = np.linalg.norm(f + fn[:, None] * normals, axis=1)
            return np.concatenate([mu * fn - ft, top - fn])

        ref = minimize(lambda x: np.sum((x - f0.reshape(-1)) ** 2), f0.reshape(-1), method="SLSQP",
                       constraints=[{"type": "eq", "fun": lambda x: G @ (x - f0.reshape(-1))},
                                    {"type": "ineq", "fun": cone}], options={"ftol": 1e-12, "maxiter": 500})
        if got is None:
            assert not (ref.success and np.all(cone(ref.x) >= -1e-6))
            continue
        f, share = got
        solved += 1
        assert share == 1.0
        np.testing.assert_allclose(G @ f.reshape(-1), G @ f0.reshape(-1), atol=1e-9)
        assert np.all(grasp.friction_ratio(f, normals) <= mu + 1e-5)
        assert np.all(-np.einsum("kd,kd->k", f, normals) <= top + 1e-5)
        if ref.success:
            np.testing.assert_allclose(f.reshape(-1), ref.x, atol=2e-4)
        if np.all(grasp.friction_ratio(f0, normals) <= mu):
            np.testing.assert_allclose(f, f0, atol=1e-6)
    assert solved >= 20


def test_one_cone_program_reused_gives_what_a_fresh_one_gives(rng):
    """The controller's preallocated ConeProgram, re-used over random grasps, cones and tasks in
    any order, returns what a program built for each call returns (no call leaks into the next)."""
    program = grasp.ConeProgram(3, 3)
    for _ in range(30):
        _, normals, G, N = _random_grasp(rng)
        f0 = -1.5 * normals + rng.normal(size=(3, 3)) * 0.8
        task = rng.normal(size=(3, 3)) * 0.5 if rng.uniform() < 0.5 else None
        mu = rng.uniform(0.3, 1.0)
        got, fresh = program.solve(f0, normals, N, mu, 5.0, task=task), grasp.ConeProgram(3, 3).solve(
            f0, normals, N, mu, 5.0, task=task)
        assert (got is None) == (fresh is None)
        if got is not None:
            np.testing.assert_allclose(got[0], fresh[0], atol=1e-7)
            assert abs(got[1] - fresh[1]) < 1e-7


def test_forces_in_cones_finds_the_largest_share_of_a_task(rng):
    """With a task, the share a is the largest the cones allow: the plain problem (no task
    variable) is feasible at a and not at a + 0.02 (a fine check by the same solver)."""
    saturated = 0
    for _ in range(20):
        _, normals, _, N = _random_grasp(rng)
        base = -1.5 * normals
        task = rng.normal(size=(3, 3)) * 4.0
        got = grasp.forces_in_cones(base, normals, N, 0.8, 5.0, task=task)
        assert got is not None  # a = 0: the equal squeeze, inside any cone
        f, a = got
        assert 0.0 <= a <= 1.0 and np.all(grasp.friction_ratio(f, normals) <= 0.8 + 1e-5)
        assert grasp.forces_in_cones(base + (a - 1e-4) * task, normals, N, 0.8, 5.0 + 1e-4) is not None
        if a < 0.98:
            saturated += 1
            assert grasp.forces_in_cones(base + (a + 0.02) * task, normals, N, 0.8, 5.0) is None
    assert saturated >= 5


def test_a_chosen_internal_force_takes_the_cross_push_off_the_index_pad():
    """The grasp's statics under 0.5 N across the pen at its tip: the equal squeeze leaves the
    worst pad at |f_t| / f_n ~0.79 (the index pad and thumb, next to the pads' 1.0); the nearest
    internal force keeping all inside 0.5 exists, carries the same wrench and presses the thumb and
    middle pads harder instead (the index pad's normal force cannot be raised by a squeeze)."""
    g = grasp.tripod_geometry()
    o = g.contacts.mean(axis=0)
    across = 0.5 * g.R_WPn[:, 1]
    w = grasp.pen_wrench(g, o, paper_force_N=0.7) + grasp.tip_push_wrench(g, o, across)
    f0 = grasp.static_forces(g.contacts, g.normals, o, w, 1.5)
    G = grasp.grasp_map(g.contacts, o)
    f, _ = grasp.forces_in_cones(f0, g.normals, grasp.null_space(G), 0.5, 5.0)
    assert grasp.friction_ratio(f0, g.normals).max() > 0.75
    assert grasp.friction_ratio(f, g.normals).max() <= 0.5 + 1e-6
    np.testing.assert_allclose(G @ f.reshape(-1), G @ f0.reshape(-1), atol=1e-9)
    fn0, fn = (-np.einsum("kd,kd->k", x, g.normals) for x in (f0, f))
    assert fn[1] == pytest.approx(fn0[1], abs=0.1) and fn[0] > fn0[0] + 1.0 and fn[2] > fn0[2] + 1.0


def test_distribute_keeps_the_pads_in_the_target_cone_saturates_otherwise_and_is_the_old_split_at_target_0(rng):
    """The controller's force split over generated pushes on the grasp (0-1.5 N across the pen,
    at its tip): the same wrench as G^+ (F - w_ext) wherever it keeps the pads inside a cone
    (the chosen internal force is in null(G)); inside friction_target where the equal squeeze
    was not and the SOCP can, else inside `friction`, else a share of the task inside `friction`;
    with friction_target 0 exactly the squeeze_scale / task_scale split."""
    g = grasp.tripod_geometry()
    o = g.contacts.mean(axis=0)
    G = grasp.grasp_map(g.contacts, o)
    G_pinv = np.linalg.pinv(G)
    internal = ((np.eye(9) - G_pinv @ G) @ grasp.squeeze_forces(g.normals, 1.5).reshape(-1)).reshape(3, 3)
    base = -(G_pinv @ grasp.pen_wrench(g, o, paper_force_N=0.7)).reshape(3, 3)
    gains, old = AllegroRobot(friction_target=0.5), AllegroRobot(friction_target=0.0)
    kinds = {"target": 0, "friction": 0, "share": 0}
    for _ in range(40):
        push = rng.uniform(0.0, 1.5) * np.append(rng.normal(size=2), 0.0) / np.sqrt(2.0)
        task = -(G_pinv @ grasp.tip_push_wrench(g, o, push)).reshape(3, 3)
        f = distribute(base, task, internal, g.normals, G, gains)
        ratio = grasp.friction_ratio(f, g.normals).max()
        whole = np.allclose(G @ f.reshape(-1), G @ (base + task).reshape(-1), atol=1e-7)
        if whole and ratio <= 0.5 + 1e-5:
            kinds["target"] += 1
        elif whole:
            assert ratio <= 0.8 + 1e-5 and grasp.forces_in_cones(base + task + internal, g.normals,
                                                                 grasp.null_space(G), 0.5, 5.0) is None
            kinds["friction"] += 1
        else:
            assert ratio <= 0.8 + 1e-5 and grasp.forces_in_cones(base + task + internal, g.normals,
                                                                 grasp.null_space(G), 0.8, 5.0) is None
            kinds["share"] += 1
        external = base + task_scale(base, task, internal, g.normals, 0.9) * task
        np.testing.assert_array_equal(distribute(base, task, internal, g.normals, G, old),
                                      external + squeeze_scale(external, internal, g.normals, 0.8) * internal)
    assert min(kinds.values()) >= 2, kinds  # the cases reach all three branches


def test_push_capacity_is_where_no_pad_forces_balance_the_push_by_a_direct_search():
    """push_capacity in the grasp's weakest direction (back along the paper's x, the way the pen
    leans) against a direct search: the best friction margin min_i (mu f_n - |f_t|) over the
    internal forces (Nelder-Mead from several starts, no bound on the normal forces) is positive
    a little below the capacity and negative a little above it; and the capacity exceeds the
    issue's 0.5 N pushes in every direction of the paper's plane."""
    g = grasp.tripod_geometry()
    o = g.contacts.mean(axis=0)
    G = grasp.grasp_map(g.contacts, o)
    N, G_pinv = grasp.null_space(G), np.linalg.pinv(G)
    back = np.array([-1.0, 0.0, 0.0])
    cap = push_capacity(g, back, paper_force_N=0.7, friction=1.0, max_normal=50.0)

    def best_margin(magnitude):
        push = magnitude * back
        f0 = -(G_pinv @ (grasp.pen_wrench(g, o, paper_force_N=0.7) + grasp.tip_push_wrench(g, o, push))).reshape(-1)

        def margin(z):
            f = (f0 + N @ z).reshape(3, 3)
            fn = -np.einsum("kd,kd->k", f, g.normals)
            return np.min(fn - np.linalg.norm(f + fn[:, None] * g.normals, axis=1))

        starts = np.random.default_rng(0).normal(size=(6, 3)) * 2.0
        return max(-minimize(lambda z: -margin(z), x0, method="Nelder-Mead",
                             options={"maxiter": 4000, "xatol": 1e-10, "fatol": 1e-12}).fun for x0 in starts)

    assert 0.5 < cap < 1.0
    assert best_margin(cap - 0.02) > 0 > best_margin(cap + 0.02)
    for angle in np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False):
        d = np.array([np.cos(angle), np.sin(angle), 0.0])
        assert push_capacity(g, d, paper_force_N=0.7, friction=1.0, max_normal=5.0) > 0.5


def test_a_push_that_engages_the_cone_program_gives_the_same_bytes_twice(physical_files, monkeypatch):
    """Reproducible with the cone program in the loop: a 0.5 N push across the letter at 0.2 s
    makes the controller choose internal forces (forces_in_cones is called), and two runs give
    identical trace bytes."""
    calls = []
    real = DirectConeProgram.solve  # (the controller's: Clarabel on the program's data directly)
    monkeypatch.setattr(DirectConeProgram, "solve", lambda *a, **k: calls.append(1) or real(*a, **k))
    scenario = physical_scenario(physical_files, [Push(window=[0.2, 0.3], direction="fixed", vector=[0.0, 1.0, 0.0],
                                                       magnitude_N=0.5)])
    traces = [run(scenario, end_time=0.3).trace for _ in range(2)]
    assert len(calls) > 0
    for key in traces[0]:
        assert np.asarray(traces[0][key]).tobytes() == np.asarray(traces[1][key]).tobytes(), key


def test_closed_form_internal_forces_and_tangents_match_the_svd_and_give_the_same_nearest_forces(rng):
    """internal_force_basis: the edge forces span exactly the null space of the grasp map (G B = 0,
    rank 3, the SVD's null space inside their span); the cone program's nearest forces are the same
    with either basis; tangent_bases: orthonormal and orthogonal to the normals (Duff et al.)."""
    for _ in range(20):
        contacts, normals, G, N = _random_grasp(rng)
        B = grasp.internal_force_basis(contacts)
        assert np.abs(G @ B).max() < 1e-12 and np.linalg.matrix_rank(B) == 3
        np.testing.assert_allclose(B @ np.linalg.lstsq(B, N, rcond=None)[0], N, atol=1e-12)
        T = grasp.tangent_bases(normals)
        np.testing.assert_allclose(np.einsum("kai,ki->ka", T, normals), 0.0, atol=1e-14)
        np.testing.assert_allclose(np.einsum("kai,kbi->kab", T, T), np.broadcast_to(np.eye(2), (3, 2, 2)), atol=1e-14)
        f0 = -1.5 * normals + rng.normal(size=(3, 3)) * 0.8
        a, b = grasp.forces_in_cones(f0, normals, N, 0.6, 6.0), grasp.forces_in_cones(f0, normals, B, 0.6, 6.0)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(a[0], b[0], atol=2e-5)


def test_the_kalman_pen_estimate_pulls_the_axis_onto_the_pads_and_the_tip_onto_a_tracker_frame(physical_files):
    """robot.pen_fusion=kalman (the physical pen's controller): from an estimate 1 mm off across the
    pen's axis, the pads' constraint (each pad centre the pen's radius plus the pad's radius, less
    the preload, from the axis: true at the grasp by its construction) brings the pads' distances
    back towards it and leaves the unobservable shift along the axis; a tracker frame at the truth
    then moves the tip towards it by the Kalman gain's share, and the covariance shrinks."""
    s = physical_scenario(physical_files)
    s = dataclasses.replace(s, robot=dataclasses.replace(s.robot, pen_fusion="kalman"))
    s.validate()
    c = find_subsystem(build_writing_diagram(s, plan_scenario(s)).controller, "object_impedance")
    context = c.CreateDefaultContext()
    x0 = context.get_discrete_state(c._estimate).get_value().copy()
    history = context.get_discrete_state(c._history).get_value().copy()
    P, offset = c._unpack_filter(context.get_discrete_state(c._filter).get_value())
    plant = c._plant
    pads = c._kinematics.pads(plan_scenario(s).hand.q0, np.zeros(plant.num_velocities()))[0]
    tip0, R0 = x0[:3], x0[3:].reshape(3, 3)
    across, along = R0[:, 0], R0[:, 2]

    def residual(x):
        tip, z = x[:3], x[3:].reshape(3, 3)[:, 2]
        r = pads - tip
        return np.linalg.norm(r - np.outer(r @ z, z), axis=1) - c._pad_distance

    assert np.abs(residual(x0)).max() < 1e-6  # the grasp's own geometry
    x = x0.copy()
    x[:3] += 1e-3 * across + 1e-3 * along
    history[1:].reshape(c._L, 6)[:, :3] += 1e-3 * across + 1e-3 * along  # the estimate's past, as wrong
    before = np.abs(residual(x)).max()
    x1, history1, P1, _ = c.pads_fused(x, history, P, offset, pads)
    x2, history2, P2, _ = c.pads_fused(x1, history1, P1, offset, pads)
    assert before > 5e-4 and np.abs(residual(x1)).max() < 0.5 * before and np.abs(residual(x2)).max() < 0.3 * before
    assert abs((x2[:3] - tip0) @ along - 1e-3) < 3e-4  # along the axis: the pads cannot tell
    assert np.trace(P2) < np.trace(P)
    frame = np.concatenate([[0.0], tip0, along])
    x3, _, P3, _ = c.frame_fused(x2, history2, P2, offset, frame, c._period)
    gain = np.linalg.norm(x3[:3] - tip0) / np.linalg.norm(x2[:3] - tip0)
    assert 0.0 < gain < 0.9 and np.trace(P3) < np.trace(P2)
