"""Algorithm 2 (learning/decode.py): nullspace pinning, cost decrease, determinism, artifact, CLI errors."""

import json

import numpy as np
import pytest

from cewrite_drake.artifacts import JointTrajectory
from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.learning.decode import DecodeSettings, DecodingProblem, decode, trajectory_metrics
from cewrite_drake.numerics.frames import WritingPlane
from cewrite_drake.studies import PlantPenKinematics
from cewrite_drake.robots.allegro.model import WRITING_JOINTS, hand_plant


class PlanarArm:
    """A toy black box: a 3-link planar arm whose end point is the pen (on the plane z = 0)."""

    def __init__(self):
        self.first_rows = []  # q(t = 0) of every trajectory-shaped call

    def __call__(self, q):
        a = np.cumsum(q, axis=-1)
        pen = np.stack([0.1 * np.cos(a).sum(-1), 0.1 * np.sin(a).sum(-1), np.zeros(q.shape[:-1])], axis=-1)
        if q.ndim == 3 and q.shape[1] > 10:
            self.first_rows.append(q[:, 0].copy())
        return pen


Q0 = np.array([0.3, 0.8, 0.5])
LIMITS = (np.full(3, -2.5), np.full(3, 2.5))


def toy_decode(cost, settings, kappa=None):
    kappa = PlanarArm() if kappa is None else kappa
    plane = WritingPlane(kappa(Q0[None, None])[0, 0], np.eye(3)[:, :2])
    return decode(cost, kappa, q0=Q0, active=[0, 1, 2], lower=LIMITS[0], upper=LIMITS[1],
                  plane=plane, joint_names=["a", "b", "c"], settings=settings)


def test_nullspace_keeps_q0_exact_for_every_sample(loop_cost):
    kappa = PlanarArm()
    result = toy_decode(loop_cost(), DecodeSettings(iterations=30, stage_iterations=10, letter_height=0.02), kappa)
    rows = np.concatenate(kappa.first_rows)
    assert len(rows) > 30 * 15  # every sample of every iteration passed through kappa
    np.testing.assert_allclose(rows, np.broadcast_to(Q0, rows.shape), atol=1e-12, rtol=0)
    np.testing.assert_allclose(result.q[0], Q0, atol=1e-12)
    assert result.cost_history.shape == (30, 15)


def test_a_short_decode_lowers_the_cost_far_below_its_start(loop_cost):
    result = toy_decode(loop_cost(), DecodeSettings(iterations=150, letter_height=0.02))
    start, end = np.median(result.cost_history[0]), np.median(result.cost_history[-1])
    assert end < 0.01 * start
    assert result.meta["final_cost"] < 0.01 * result.meta["initial_cost"]
    # The pen follows the reference: it is the only way to make the letter cost small.
    assert result.meta["metrics"]["pen_rmse_mm"] < 0.05 * 20.0
    # The artifact is one motion: its pen is the arm's pen of its q (which moves), and its metrics are of that pen.
    np.testing.assert_allclose(PlanarArm()(result.q[None])[0], result.pen_tip, atol=1e-12, rtol=0)
    assert np.ptp(result.q, axis=0).min() > 0.01
    plane = WritingPlane(PlanarArm()(Q0[None, None])[0, 0], np.eye(3)[:, :2])
    again = trajectory_metrics(PlanarArm()(result.q[None])[0], result.reference, result.contacts, result.q, *LIMITS,
                               plane, letter_height=0.02)
    assert again["pen_rmse_mm"] == pytest.approx(result.meta["metrics"]["pen_rmse_mm"], rel=1e-9)


def test_same_seed_same_trajectory_and_another_seed_differs(loop_cost):
    cost = loop_cost()
    a = toy_decode(cost, DecodeSettings(iterations=8, seed=3))
    b = toy_decode(cost, DecodeSettings(iterations=8, seed=3))
    c = toy_decode(cost, DecodeSettings(iterations=8, seed=4))
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.cost_history, b.cost_history)
    assert not np.array_equal(a.q, c.q)


def test_joint_limits_are_never_left_and_the_excess_is_penalised(loop_cost):
    narrow = (Q0 - 0.05, Q0 + 0.05)
    kappa = PlanarArm()
    plane = WritingPlane(kappa(Q0[None, None])[0, 0], np.eye(3)[:, :2])
    settings = DecodeSettings(iterations=20, limit_margin=0.01, letter_height=0.02)
    result = decode(loop_cost(), kappa, q0=Q0, active=[0, 1, 2], lower=narrow[0], upper=narrow[1],
                    plane=plane, joint_names=["a", "b", "c"], settings=settings)
    assert np.all(result.q >= narrow[0] + 0.01 - 1e-12) and np.all(result.q <= narrow[1] - 0.01 + 1e-12)
    assert result.meta["metrics"]["joint_limit_violations"] == 0
    problem = DecodingProblem(loop_cost(), kappa, q0=Q0, active=[0, 1, 2], lower=narrow[0], upper=narrow[1],
                              plane=plane, settings=settings)
    beta = problem.initial_beta()
    beta[: settings.n_basis] += 1.0  # joint a far beyond its limit away from t = 0
    q, excess = problem.joint_paths(beta[None])
    assert q[0, :, 0].max() == pytest.approx(narrow[1][0] - 0.01)
    assert problem.terms(beta[None])["limit"].sum() > 0


def test_grasp_term_scores_changes_of_contact_distances(loop_cost):
    def kappa(q):
        pen = PlanarArm()(q)
        contacts = np.stack([pen, pen * 0.0, pen * 0.0 + [0.0, 0.05, 0.0]], axis=-2)
        return pen, contacts

    plane = WritingPlane(kappa(Q0[None, None])[0][0, 0], np.eye(3)[:, :2])
    problem = DecodingProblem(loop_cost(), kappa, q0=Q0, active=[0, 1, 2], lower=LIMITS[0], upper=LIMITS[1],
                              plane=plane, settings=DecodeSettings())
    assert len(problem.pairs) == 3
    terms = problem.terms(problem.initial_beta()[None])
    np.testing.assert_allclose(terms["grasp"], 0.0, atol=1e-9)  # the grasp itself keeps its distances
    moved = problem.initial_beta()
    moved[: problem.settings.n_basis] += 0.1
    assert problem.terms(moved[None])["grasp"][0, -1] > 1.0
    # The sampling basis is invertible and unit-length in the free directions.
    A = problem.sampling_basis()
    assert A.shape == (1, 3, 3) and abs(np.linalg.det(A[0])) > 1e-6


@pytest.mark.parametrize("tilted", [False, True])
def test_the_letter_term_is_eq3_of_the_pen_in_demo_units(loop_cost, rng, tilted):
    """Oracle: numerics.cost.local_costs of the pen tips mapped back into the letter's units
    (x = x_ref[0] + axes^T (p - origin) / s), for random weights, any batch size, any plane."""
    from cewrite_drake.numerics.cost import local_costs

    cost = loop_cost(T=80)
    kappa = PlanarArm()
    origin = kappa(Q0[None, None])[0, 0]
    axes = np.eye(3)[:, :2]
    if tilted:  # a plane turned about x by 0.3 rad and about z by 0.5 rad
        c, s_ = np.cos(0.3), np.sin(0.3)
        Rx = np.array([[1, 0, 0], [0, c, -s_], [0, s_, c]])
        c, s_ = np.cos(0.5), np.sin(0.5)
        Rz = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
        axes = Rz @ Rx @ axes
    problem = DecodingProblem(cost, kappa, q0=Q0, active=[0, 1, 2], lower=LIMITS[0], upper=LIMITS[1],
                              plane=WritingPlane(origin, axes), settings=DecodeSettings(letter_height=0.02))
    for n in (1, 4, 15, 4):  # batch sizes, one of them again (kept buffers)
        beta = problem.initial_beta() + 0.05 * rng.standard_normal((n, problem.n_params))
        terms = problem.terms(beta)
        x = cost.x_ref[0] + (terms["pen"] - origin) @ axes / problem.scale
        np.testing.assert_allclose(terms["letter"], local_costs(x, cost.x_ref, cost.q_local), rtol=1e-9, atol=1e-9)
        height_mm = (terms["pen"] - origin) @ np.cross(axes[:, 0], axes[:, 1]) * 1e3
        np.testing.assert_allclose(terms["plane"], 10.0 * height_mm**2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(problem.local_cost(beta), sum(terms[k] for k in ("letter", "plane", "grasp", "limit")),
                                   rtol=1e-12)


def test_metrics_measure_in_plane_error_and_height():
    T = 10
    plane = WritingPlane(np.zeros(3), np.eye(3)[:, :2])
    reference = np.zeros((T, 3))
    pen = np.tile([0.003, 0.004, 0.002], (T, 1))
    m = trajectory_metrics(pen, reference, np.zeros((T, 0, 3)), np.zeros((T, 1)), [-1], [1], plane, letter_height=0.05)
    assert m["pen_rmse_mm"] == pytest.approx(5.0)
    assert m["pen_rmse_fraction"] == pytest.approx(0.1)
    assert m["plane_error_max_mm"] == pytest.approx(2.0)
    assert m["joint_limit_violations"] == 0


@pytest.mark.parametrize("kwargs", [dict(samples=0), dict(samples=1), dict(iterations=0), dict(iterations=-3),
                                    dict(letter_height=0.0), dict(letter_height=float("nan")), dict(n_basis=1),
                                    dict(sigma_floor=-1e-3), dict(stage_iterations=-1), dict(stage_iterations=2.5),
                                    dict(seed=-1), dict(seed=1.5)])
def test_bad_settings_are_user_errors(kwargs):
    with pytest.raises(UserError):
        DecodeSettings(**kwargs)


# ------------------------------------------------------------------ artifact and CLI


@pytest.fixture(scope="module")
def cost_file(tmp_path_factory, loop_cost):
    path = tmp_path_factory.mktemp("cost") / "letter.npz"
    loop_cost().save(path)
    return path


@pytest.fixture(scope="module")
def decoded_file(cost_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("decoded") / "e_allegro.npz"
    assert main(["decode", "--cost", str(cost_file), "--iterations", "3", "--quiet", "--out", str(out)]) == 0
    return out


def test_cli_decode_writes_the_documented_artifact(decoded_file):
    with np.load(decoded_file, allow_pickle=False) as npz:
        assert str(npz["kind"]) == "joint_trajectory"
        T = npz["t"].shape[0]
        assert npz["q"].shape == (T, 16)
        assert list(npz["joint_names"]) == [f"joint_{i}" for i in range(16)]
        assert npz["pen_tip"].shape == (T, 3) and npz["reference"].shape == (T, 3)
        assert npz["cost_history"].shape == (3, 15)
        meta = json.loads(str(npz["meta"]))
    assert meta["robot"] == "allegro" and meta["letter_height_m"] == pytest.approx(0.02)
    traj = JointTrajectory.load(decoded_file)
    # Fingers that do not write stay at their grasp values; the start is the grasp.
    np.testing.assert_allclose(traj.q[:, 8:12], np.broadcast_to(traj.q[0, 8:12], (T, 4)))
    np.testing.assert_allclose(traj.pen_tip[0], traj.reference[0], atol=1e-9)
    assert traj.t[-1] == pytest.approx(0.01 * (T - 1))
    # Its pen tips and fingertips are Drake's (CalcPointsPositions) at its own q, which moves.
    assert np.ptp(traj.q[:, list(WRITING_JOINTS)], axis=0).max() > 1e-4
    reference = PlantPenKinematics(hand_plant(), np.asarray(meta["p_VP"]))
    for i in (0, T // 3, T - 1):
        np.testing.assert_allclose(traj.pen_tip[i], reference.pen(traj.q[i]), atol=1e-9, rtol=0)
        np.testing.assert_allclose(traj.contacts[i], reference.tip_positions(traj.q[i]), atol=1e-9, rtol=0)


def write_npz(path, **arrays):
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def bad_cost_files(tmp_path, cost_file, decoded_file):
    good = dict(np.load(cost_file, allow_pickle=False))
    nan = dict(good)
    x = nan["x_ref"].copy()
    x[5, 0] = np.nan
    nan["x_ref"] = x
    newer = dict(good, format_version=np.array(99))
    (tmp_path / "garbage.npz").write_bytes(b"this is not a zip file")
    return {
        "missing": tmp_path / "nope.npz",
        "malformed": tmp_path / "garbage.npz",
        "another kind": decoded_file,
        "newer format": write_npz(tmp_path / "newer.npz", **newer),
        "NaN": write_npz(tmp_path / "nan.npz", **nan),
    }


@pytest.mark.parametrize("case", ["missing", "malformed", "another kind", "newer format", "NaN",
                                  "unknown robot", "robot without a decoder", "zero samples", "zero iterations",
                                  "negative iterations", "negative seed"])
def test_cli_bad_input_is_one_line_no_traceback_no_file(case, tmp_path, cost_file, decoded_file, capsys):
    files = bad_cost_files(tmp_path, cost_file, decoded_file)
    out = tmp_path / "out.npz"
    argv = ["decode", "--cost", str(files.get(case, cost_file)), "--quiet", "--out", str(out)]
    argv += {"unknown robot": ["--robot", "kuka3000"], "robot without a decoder": ["--robot", "kuka"],
             "zero samples": ["--samples", "0"], "zero iterations": ["--iterations", "0"],
             "negative iterations": ["--iterations", "-2"], "negative seed": ["--seed", "-1"]}.get(case, [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    assert not out.exists()
    assert not list(tmp_path.glob(".out.*"))


def test_trajectory_loader_refuses_a_cost_model_and_newer_versions(cost_file, decoded_file, tmp_path):
    with pytest.raises(UserError, match="expected a joint_trajectory artifact"):
        JointTrajectory.load(cost_file)
    newer = dict(np.load(decoded_file, allow_pickle=False), format_version=np.array(2))
    with pytest.raises(UserError, match="newer"):
        JointTrajectory.load(write_npz(tmp_path / "newer.npz", **newer))
    broken = dict(np.load(decoded_file, allow_pickle=False))
    broken["q"] = broken["q"][:, :3][:-1]
    with pytest.raises(UserError, match="'q'"):
        JointTrajectory.load(write_npz(tmp_path / "broken.npz", **broken))
