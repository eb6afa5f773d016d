"""The Allegro controller's compiled tick (issue 20, item 4) against independent oracles.

* The compiled kinematics against Drake's ``CalcPointsPositions``, ``CalcJacobianSpatialVelocity``
  and ``CalcGravityGeneralizedForces`` on the hand model.
* Clarabel called directly against Drake's ``ClarabelSolver``: the same bits for the same data,
  and :class:`DirectConeProgram` against :class:`~.grasp.ConeProgram` (the same verdicts, the same
  forces to Clarabel's tolerance) on generated feasible and infeasible programs.
* Each numba kernel against the numpy/float code it replaces and against its definition.
* The whole command (tau, pad forces) against the same controller with Drake's kinematics, Drake's
  Clarabel and the numpy arithmetic it had before, on generated states around the grasp.
"""

from __future__ import annotations

import dataclasses
import types

import clarabel
import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from scipy.spatial.transform import Rotation

from cewrite_drake.numerics import grasp_kernels as kernels
from cewrite_drake.numerics.clarabel_direct import solve_conic
from cewrite_drake.numerics.tree_kinematics import tree_kinematics
from cewrite_drake.robots.allegro import grasp, systems
from cewrite_drake.robots.allegro.config import AllegroRobot
from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS, virtual_frame, writing_hand
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, RING_JOINTS, hand_plant
from cewrite_drake.robots.allegro.realtime import DirectConeProgram, TreeKinematics, tree_tables


def _random_grasp(rng):
    """Three contacts on a 4 mm barrel at random heights and angles, their normals, the edge basis."""
    s = rng.uniform(0.02, 0.05, size=3)
    phi = np.sort(rng.uniform(0.0, 2.0 * np.pi, size=3)) + rng.uniform(0.0, 0.2, size=3)
    normals = np.column_stack([np.cos(phi), np.sin(phi), np.zeros(3)])
    contacts = np.column_stack([0.004 * np.cos(phi), 0.004 * np.sin(phi), s])
    return contacts, normals, grasp.internal_force_basis(contacts)


def test_tree_kinematics_is_drakes(rng):
    plant = hand_plant()
    frames = [plant.GetFrameByName(t) for t in TRIPOD_TIPS]
    tables = tree_tables(plant, frames)
    ctx, W = plant.CreateDefaultContext(), plant.world_frame()
    for _ in range(30):
        q, v = DEFAULT_GRASP + rng.uniform(-0.6, 0.6, 16), rng.normal(size=16)
        plant.SetPositions(ctx, q)
        p, J, V, tau = tree_kinematics(q, v, **tables)
        J_drake = np.array([plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, f, np.zeros(3), W, W)
                            for f in frames])
        np.testing.assert_allclose(p, [plant.CalcPointsPositions(ctx, f, np.zeros(3), W)[:, 0] for f in frames],
                                   atol=1e-14)
        np.testing.assert_allclose(J, J_drake, atol=1e-14)
        np.testing.assert_allclose(V, J_drake @ v, atol=1e-13)
        np.testing.assert_allclose(tau, plant.CalcGravityGeneralizedForces(ctx), atol=1e-14)
        kin = TreeKinematics(plant, frames)
        np.testing.assert_allclose(kin.gravity(q), tau, atol=0)


def _programs(rng, n):
    """Generated cone programs: (forces, normals, basis, friction, max_normal, keywords), feasible and not."""
    for i in range(n):
        _, normals, B = _random_grasp(rng)
        f0 = -rng.uniform(0.3, 2.0) * normals + rng.normal(size=(3, 3)) * 0.8
        task = rng.normal(size=(3, 3)) * 0.5 if i % 2 else None
        kw = {"task": task, "min_normal": (0.0, 0.3, 4.0)[i % 3]}  # 4 N: often no z holds every pad
        yield f0, normals, B, rng.uniform(0.3, 1.0), rng.uniform(3.0, 6.0), kw


def test_clarabel_direct_gives_drakes_clarabel_bits(rng):
    """solve_conic on the rows ConeProgram's Drake program turns into (the coefficients computed as
    ConeProgram computes them) returns Drake's ClarabelSolver's solution bit for bit, and the same
    verdict (None where Drake reports no solution)."""
    verdicts = set()
    for f, normals, B, mu, top, kw in _programs(rng, 60):
        task = kw["task"]
        got_drake = grasp.ConeProgram(3, 3).solve(f, normals, B, mu, top, **kw)
        Bt = np.column_stack([B, np.zeros(9) if task is None else task.reshape(-1)])
        NT = np.concatenate([normals[:, None, :], grasp.tangent_bases(normals)], axis=1)
        A = NT @ Bt.reshape(3, 3, 4)
        b = (NT @ f[:, :, None])[:, :, 0]
        nB, nf = A[:, 0].copy(), b[:, 0].copy()
        A[:, 0] *= -mu
        b[:, 0] *= -mu
        share = ([[0, 0, 0, 1.0]], [0.0], [clarabel.ZeroConeT(1)]) if task is None else (
            [[0, 0, 0, 1.0], [0, 0, 0, -1.0]], [1.0, 0.0], [clarabel.NonnegativeConeT(1)] * 2)
        low = kw["min_normal"]
        if low > 0:  # per pad the lower bound's row, then the upper's
            caps = ([r for i in range(3) for r in (nB[i], -nB[i])],
                    [c for i in range(3) for c in (-(low + nf[i]), top + nf[i])])
        else:
            caps = (list(-nB), list(top + nf))
        rows = np.array(share[0] + caps[0] + list(-A.reshape(9, 4)))
        rhs = np.array(share[1] + caps[1] + list(b.reshape(-1)))
        cones = [clarabel.ZeroConeT(0), *share[2], clarabel.NonnegativeConeT(len(caps[1]))] + \
            [clarabel.SecondOrderConeT(3)] * 3
        Q = np.zeros((4, 4))
        Q[:3, :3] = 2.0 * B.T @ B
        Q[3, 3] = 1e-9
        x = solve_conic(Q, [0, 0, 0, 0 if task is None else -1e3], rows, rhs, cones)
        assert (x is None) == (got_drake is None)
        verdicts.add(x is None)
        if x is not None:
            np.testing.assert_array_equal(f + (Bt @ x).reshape(3, 3), got_drake[0])
    assert verdicts == {True, False}


def test_direct_cone_program_is_the_cone_program(rng):
    """DirectConeProgram (its coefficients compiled) against Drake's ConeProgram: the same verdict
    on every program, the forces and the share within 1e-5 (Clarabel stops at its tolerance, and
    its point moves with the last bits of the data along a flat optimum); the forces keep the
    wrench (G f) and stay in their cones."""
    program, infeasible = DirectConeProgram(3, 3), 0
    for f, normals, B, mu, top, kw in _programs(rng, 150):
        want = grasp.ConeProgram(3, 3).solve(f, normals, B, mu, top, **kw)
        got = program.solve(f, normals, B, mu, top, **kw)
        assert (got is None) == (want is None)
        if got is None:
            infeasible += 1
            continue
        np.testing.assert_allclose(got[0], want[0], atol=1e-5)
        assert got[1] == pytest.approx(want[1], abs=1e-5)
        moved = (got[0] - f).reshape(-1) - (0 if kw["task"] is None else got[1] * kw["task"].reshape(-1))
        np.testing.assert_allclose(B @ np.linalg.lstsq(B, moved, rcond=None)[0], moved, atol=1e-9)  # internal only
        assert np.all(grasp.friction_ratio(got[0], normals) <= mu + 1e-6)
    assert 10 < infeasible < 140


def _old_pad_torques(J, f, columns, posture):
    """The numpy arithmetic the controller had (sum J^T f, the batched null-space solve)."""
    Jt = np.stack([Ji[3:] for Ji in J])
    tau = np.einsum("kdn,kd->n", Jt, f)
    Jc = np.take_along_axis(Jt, columns[:, None, :], axis=2)
    pc = posture[columns]
    y = np.linalg.solve(Jc @ Jc.transpose(0, 2, 1), np.einsum("kdj,kj->kd", Jc, pc)[..., None])[..., 0]
    tau[columns] += pc - np.einsum("kdj,kd->kj", Jc, y)
    return tau


def _lstsq_rolling_twist(pads, w_pads, v_pads, p_WTip, axis, pad_radius):
    """rolling_pen_twist by numpy's least squares of its 9 contact equations (see its doc)."""
    r = pads - p_WTip
    radial = r - np.outer(r @ axis, axis)
    normals = radial / np.linalg.norm(radial, axis=1, keepdims=True)
    contacts = pads - pad_radius * normals
    A = np.vstack([np.hstack([np.eye(3), -grasp.skew(c - p_WTip)]) for c in contacts])
    b = (v_pads + np.cross(w_pads, contacts - pads)).reshape(-1)
    x = np.linalg.lstsq(A, b, rcond=None)[0]
    return x[:3], x[3:], contacts, normals


def _old_object_wrenches(tip, R, pads, contacts, normals, v_tip, w, ref_pads, v_ref_pads, K, D, p_VTip, R_V0T_R0,
                         weight, paper, told, z_paper, normal_damping, lift_stiffness, task_force_limit,
                         rotation_error_limit, rotation_stiffness, rotation_damping, com_s, squeeze_N):
    """The numpy lines ObjectImpedanceController.command had before its wrenches were compiled."""
    p_Vr, R_Vr = (a[0] for a in virtual_frame(*(t[None] for t in ref_pads)))
    tip_ref = p_Vr + R_Vr @ p_VTip
    v_tip_ref = (v_ref_pads[0] + v_ref_pads[1] + v_ref_pads[2]) / 3.0
    R_ref = R_Vr @ R_V0T_R0
    e, edot = tip_ref - tip, v_tip_ref - v_tip
    K2, D2 = np.asarray(K).reshape(2, 2), np.asarray(D).reshape(2, 2)
    z = R[:, 2]
    force = np.array([*(K2 @ e[:2] + D2 @ edot[:2]), normal_damping * edot[2]])
    if lift_stiffness > 0 and tip[2] > z_paper:
        force[2] -= lift_stiffness * (tip[2] - z_paper)
    if task_force_limit > 0 and np.linalg.norm(force) > task_force_limit:
        force = force * (task_force_limit / np.linalg.norm(force))
    tilt = systems._rotation_vector(R_ref @ R.T)
    if rotation_error_limit > 0 and np.linalg.norm(tilt) > rotation_error_limit:
        tilt = tilt * (rotation_error_limit / np.linalg.norm(tilt))
    F = np.zeros((6, 4))
    F[:3, 0] = force
    m = rotation_stiffness * tilt - rotation_damping * w
    F[3:, 1] = m - (m @ z) * z
    o = pads.mean(axis=0)
    F[:3, 2] = -(weight + paper)
    F[3:, 2] = -(grasp.cross(tip + com_s * z - o, weight) + grasp.cross(tip - o, paper))
    F[:, 2] -= told
    G = grasp.grasp_map(contacts, o)
    f_sq = grasp.squeeze_forces(normals, squeeze_N).reshape(-1)
    F[:, 3] = G @ f_sq
    split = np.linalg.pinv(G) @ F
    return np.vstack([split[:, 2], split[:, 0], split[:, 1], f_sq - split[:, 3], grasp.internal_force_basis(contacts).T])


def _old_command_torques(J, f, columns, tau_g, q, v, q_ref, v_ref, kp, kd, friction_ff, friction_speed, ring, k_ring,
                         d_ring):
    """The numpy lines the command's torques were."""
    tau = -tau_g + _old_pad_torques(J, f, columns, kp * (q_ref - q) + kd * (v_ref - v))
    if friction_ff > 0:
        tau += friction_ff * np.tanh(np.asarray(v_ref) / friction_speed)
    tau[ring] += k_ring * (q_ref[ring] - q[ring]) - d_ring * v[ring]
    return tau


def _old_orthonormal(R):
    """Gram-Schmidt from the third column by its definition, in numpy vectors: z, then x less its z part, y = z x x."""
    z = R[:, 2] / np.linalg.norm(R[:, 2])
    x = R[:, 0] - (R[:, 0] @ z) * z
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _old_estimate_step(x, v_tip, w, period):
    """The estimate's step in numpy and floats (the rotation's exp by scipy)."""
    R = x[3:].reshape(3, 3)
    return np.concatenate([x[:3] + v_tip * period,
                           _old_orthonormal(Rotation.from_rotvec(w * period).as_matrix() @ R).reshape(-1)])


#: The kernels' numpy and float predecessors (the controller's arithmetic before it was compiled).
OLD = types.SimpleNamespace(
    worst_ratio=lambda f, n: float(np.max(grasp.friction_ratio(f, n))),
    task_scale=lambda b, t, i, n, mu, largest, steps: systems.task_scale(b, t, i, n, mu, largest=largest, steps=steps),
    squeeze_scale=lambda e, i, n, mu, largest, steps: systems.squeeze_scale(e, i, n, mu, largest=largest, steps=steps),
    pinv_split=lambda G, F: G.T @ np.linalg.solve(G @ G.T, F),
    rolling_twist=_lstsq_rolling_twist,
    virtual_frame=lambda tips: virtual_frame(*tips),
    rotation_vector=systems._rotation_vector,
    grasp_map=grasp.grasp_map,
    internal_force_basis=grasp.internal_force_basis,
    pad_torques=_old_pad_torques,
    object_wrenches=_old_object_wrenches,
    command_torques=_old_command_torques,
    estimate_step=_old_estimate_step,
    in_cones=lambda *a: False,  # (distribute had no shortcut: the first program always solved)
)


def test_each_kernel_is_the_code_it_replaces(rng):
    columns = np.array([[12, 13, 14, 15], [0, 1, 2, 3], [4, 5, 6, 7]])
    for _ in range(100):
        contacts, normals, B = _random_grasp(rng)
        f = -rng.uniform(0.2, 2.0, size=(3, 1)) * normals + rng.normal(size=(3, 3)) * 0.6
        f[rng.integers(3)] *= rng.choice([1.0, -1.0])  # a pad that may pull
        np.testing.assert_array_equal(kernels.friction_ratios(f, normals), grasp.friction_ratio(f, normals))
        task, internal = rng.normal(size=(3, 3)) * 0.5, -0.5 * normals
        for mu in (0.3, 0.6, 0.9):
            assert kernels.task_scale(f, task, internal, normals, mu, 3.0, 12) == OLD.task_scale(
                f, task, internal, normals, mu, 3.0, 12)
            assert kernels.squeeze_scale(f, internal, normals, mu, 3.0, 12) == OLD.squeeze_scale(
                f, internal, normals, mu, 3.0, 12)
        o = contacts.mean(axis=0)
        np.testing.assert_array_equal(kernels.grasp_map(contacts, o), grasp.grasp_map(contacts, o))
        np.testing.assert_array_equal(kernels.internal_force_basis(contacts), grasp.internal_force_basis(contacts))
        np.testing.assert_array_equal(kernels.tangent_bases(normals), grasp.tangent_bases(normals))
        G, F = grasp.grasp_map(contacts, o), rng.normal(size=(6, 4))
        split = kernels.pinv_split(G, F)
        np.testing.assert_allclose(split, np.linalg.pinv(G) @ F, atol=1e-9 * np.abs(F).max())
        np.testing.assert_allclose(G @ split, F, atol=1e-12)
        tips = rng.normal(size=(3, 3)) * 0.03
        # the oracle is the batched numpy branch ((1, 3) inputs), not the (3,) path that calls the kernel
        for got, want in zip(kernels.virtual_frame(tips), virtual_frame(*(t[None] for t in tips))):
            np.testing.assert_allclose(got, want[0], atol=1e-15)
        R = Rotation.from_rotvec(rng.normal(size=3) * rng.uniform(0.0, 2.5) / 3.0).as_matrix()
        np.testing.assert_allclose(kernels.rotation_vector(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-12)
        np.testing.assert_array_equal(kernels.rotation_vector(R), systems._rotation_vector(R))
        J, posture = rng.normal(size=(3, 6, 16)), rng.normal(size=16)
        for i, c in enumerate(columns):  # each pad moved by its finger's joints only
            J[i][:, np.setdiff1d(np.arange(16), c)] = 0.0
        tau = kernels.pad_torques(J, f, columns, posture)
        np.testing.assert_allclose(tau, _old_pad_torques(J, f, columns, posture), atol=1e-12)
        for i, c in enumerate(columns):  # the posture part moves no pad: J_i (tau - J^T f) = 0 on the finger
            np.testing.assert_allclose(J[i][3:, c] @ (tau - sum(Jk[3:].T @ fk for Jk, fk in zip(J, f)))[c], 0.0,
                                       atol=1e-11)


def test_the_tick_kernels_are_the_lines_they_replace(rng):
    """object_wrenches, command_torques and estimate_step against the numpy lines the controller had
    (their branches taken: the lift spring, the task's and the tilt's limits on and off), and
    in_cones against its definition."""
    columns = np.array([[12, 13, 14, 15], [0, 1, 2, 3], [4, 5, 6, 7]])
    ring = np.array([8, 9, 10, 11])
    for i in range(200):
        contacts, normals, _ = _random_grasp(rng)
        pads = contacts + grasp.PAD_RADIUS * normals
        R = Rotation.from_rotvec(rng.normal(size=3) * 0.05).as_matrix()
        tip = rng.normal(size=3) * 1e-3
        ref = pads + rng.normal(size=(3, 3)) * 1e-3
        R_V0T_R0 = Rotation.from_rotvec(rng.normal(size=3) * 0.3).as_matrix()
        K = np.diag(rng.uniform(100.0, 800.0, size=2)).reshape(-1) + rng.normal(size=4) * 10.0
        limits = (30.0, 0.5, 0.02) if i % 2 else (0.0, 0.0, 0.0)  # lift stiffness, task force, tilt
        args = (tip, R, pads, contacts, normals, rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.1, ref,
                rng.normal(size=(3, 3)) * 0.01, K, 0.05 * np.abs(K), rng.normal(size=3) * 0.03, R_V0T_R0,
                np.array([0.0, 0.0, -0.15]), np.array([0.0, 0.0, 0.7]),
                np.zeros(6) if i % 3 else np.concatenate([rng.normal(size=3) * 0.1, rng.normal(size=3) * 1e-3]),
                float(rng.normal() * 1e-3), 2.0, *limits,
                0.2, 0.004, 0.07, 1.5)
        want = _old_object_wrenches(*args)  # (the pseudo-inverse by Cholesky there, by SVD here: G's condition ~1e3-1e4)
        np.testing.assert_allclose(kernels.object_wrenches(*args), want, rtol=0, atol=1e-10 * np.abs(want).max())
        J, f = rng.normal(size=(3, 6, 16)), rng.normal(size=(3, 3))
        for k, c in enumerate(columns):
            J[k][:, np.setdiff1d(np.arange(16), c)] = 0.0
        q, v, q_ref, v_ref, tau_g = (rng.normal(size=16) for _ in range(5))
        for ff in (0.0, 0.01):
            t_args = (J, f, columns, tau_g, q, v, q_ref, v_ref, 0.5, 0.01, ff, 0.02, ring, 1.0, 0.01)
            np.testing.assert_allclose(kernels.command_torques(*t_args), _old_command_torques(*t_args), atol=1e-12)
        x = np.concatenate([tip, R.reshape(-1)])
        for w in (rng.normal(size=3), np.zeros(3), rng.normal(size=3) * 1e-14):  # (the exp's small-angle branch too)
            np.testing.assert_allclose(kernels.estimate_step(x, args[5], w, 0.004), _old_estimate_step(x, args[5], w, 0.004),
                                       rtol=0, atol=1e-15)
            np.testing.assert_allclose(kernels.exp_so3(*(w * 300.0)), Rotation.from_rotvec(w * 300.0).as_matrix(),
                                       rtol=0, atol=1e-14)
        M = R + rng.normal(size=(3, 3)) * 1e-6
        np.testing.assert_allclose(kernels.orthonormal(M), _old_orthonormal(M), rtol=0, atol=1e-15)
        fp = -rng.uniform(0.1, 3.0, size=(3, 1)) * normals + rng.normal(size=(3, 3)) * 0.3
        for mu, top, low in ((0.3, 5.0, 0.0), (0.6, 2.0, 0.0), (0.9, 5.0, 0.5)):
            fn = -(fp * normals).sum(axis=1)
            want = bool(np.all(grasp.friction_ratio(fp, normals) <= mu) and np.all(fn <= top) and np.all(fn >= low))
            assert kernels.in_cones(fp, normals, mu, top, low) == want


def test_the_compiled_blend_update_is_the_python_one(rng):
    """blend_update against the update's Python steps (the estimate's step, the history pushed,
    ObjectImpedanceController.fused on it) with frames that are new, already fused, older than the
    history, and none."""
    L, h = 18, 0.004
    me = types.SimpleNamespace(_period=h, _L=L, _blend=0.3, _unpack=systems.ObjectImpedanceController._unpack)
    fusions = 0
    for i in range(300):
        R = Rotation.from_rotvec(rng.normal(size=3) * 0.3).as_matrix()
        x = np.concatenate([rng.normal(size=3) * 0.01, R.reshape(-1)])
        entries = np.column_stack([rng.normal(size=(L, 3)) * 0.01, Rotation.random(L, random_state=i).as_matrix()[:, :, 2]])
        t_next = 1.0 + h * rng.integers(0, 50)
        history = np.concatenate([[t_next - h * rng.integers(2, 30)], entries.reshape(-1)])
        s = t_next - h * rng.integers(0, L + 3)  # a capture time within the history, or older than it
        frame = np.concatenate([[s], rng.normal(size=3) * 0.01, rng.normal(size=3)])
        v_tip, w = rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.2
        want_x = _old_estimate_step(x, v_tip, w, h)
        want_h = history.copy()
        want_h[7:] = history[1:-6]
        want_h[1:4], want_h[4:7] = want_x[:3], want_x[3:].reshape(3, 3)[:, 2]
        has = i % 5 != 0
        if has:
            fusions += s > history[0] and round((t_next - s) / h) < L
            want_x, want_h = systems.ObjectImpedanceController.fused(me, want_x, want_h, frame, t_next)
        got = kernels.blend_update(x, v_tip, w, history, frame, has, t_next, h, 0.3)
        np.testing.assert_allclose(got[:12], want_x, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got[12:], want_h, rtol=0, atol=1e-15)
    assert fusions > 50


def test_distribute_skips_the_program_whose_answer_it_knows(rng):
    """Where the whole task already fits the design cones, distribute solves only the target
    program, and returns what the two programs in turn gave (the first's point where the second is
    infeasible): the same bits, one program fewer where the target program is feasible; and the
    first program's share there is 1 (Drake's ConeProgram: its optimum is z = 0, a = 1)."""
    section = dataclasses.replace(AllegroRobot(), friction_design=0.4, friction_target=0.3, friction_limit=0.45)
    program, calls, one = DirectConeProgram(3, 3), [0], 0
    solve = program.solve

    def counted(*a, **k):
        calls[0] += 1
        return solve(*a, **k)

    program.solve = counted
    for i in range(80):
        contacts, normals, B = _random_grasp(rng)
        T = grasp.tangent_bases(normals)
        ratio = rng.uniform(0.0, 0.29, size=3)
        ratio[i % 3] = rng.uniform(0.31, 0.39)  # one pad outside the target cone, all inside the design one
        phi = rng.uniform(0.0, 2.0 * np.pi, size=3)
        fn = rng.uniform(0.5, 3.0, size=3)
        f = (-fn[:, None] * normals + (fn * ratio)[:, None] * (np.cos(phi)[:, None] * T[:, 0] + np.sin(phi)[:, None] * T[:, 1]))
        task = rng.normal(size=(3, 3)) * 0.3
        internal = (B @ rng.normal(size=3) * 0.2).reshape(3, 3)
        base = f - task - internal
        f = base + task + internal  # (as distribute sums it)
        assert kernels.in_cones(f, normals, 0.4, section.max_pad_force_N, 0.0) and kernels.worst_ratio(f, normals) > 0.3
        calls[0] = 0
        got = systems.distribute(base, task, internal, normals, None, section, program, B)
        shared = solve(base + internal, normals, B, 0.4, section.max_pad_force_N, task=task)
        chosen = solve(f, normals, B, 0.3, section.max_pad_force_N)
        np.testing.assert_array_equal(got, chosen[0] if chosen is not None else shared[0])
        assert calls[0] == (1 if chosen is not None else 2)
        one += chosen is not None
        drake = grasp.ConeProgram(3, 3).solve(base + internal, normals, B, 0.4, section.max_pad_force_N, task=task)
        assert drake[1] == pytest.approx(1.0, abs=1e-6)
        np.testing.assert_allclose(drake[0], f, atol=1e-4)
    assert 10 < one < 80


class _DrakeKinematics:
    """TreeKinematics' interface on Drake's own calls (the controller's kinematics before)."""

    def __init__(self, plant, frames):
        self._plant, self._frames, self._ctx = plant, frames, plant.CreateDefaultContext()

    def pads(self, q, v):
        plant, ctx, W = self._plant, self._ctx, self._plant.world_frame()
        plant.SetPositions(ctx, q)
        p = np.array([plant.CalcPointsPositions(ctx, f, np.zeros(3), W)[:, 0] for f in self._frames])
        J = [plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, f, np.zeros(3), W, W) for f in self._frames]
        V = np.array([Ji @ v for Ji in J])
        return p, J, V[:, :3], V[:, 3:], plant.CalcGravityGeneralizedForces(ctx)

    def reference_pads(self, q, v):
        p, _, _, v_p, _ = self.pads(q, v)
        return p, v_p

    def gravity(self, q):
        self._plant.SetPositions(self._ctx, q)
        return self._plant.CalcGravityGeneralizedForces(self._ctx)


def test_the_command_is_the_one_before_it_was_compiled(rng, monkeypatch):
    """The controller's command (tau, pad forces) on generated states around the grasp (estimate,
    joints, references, gains, with the real scenario's cones so that the cone program is solved,
    and is infeasible, on many of them) against the same controller with Drake's kinematics, Drake's
    Clarabel and the numpy arithmetic it had: tau within 1e-6 N m, the forces within 1e-5 N (Clarabel's
    tolerance on its flat optima; the median difference is ~1e-11 N m)."""
    hand = writing_hand()
    section = dataclasses.replace(AllegroRobot(), friction_design=0.4, friction_target=0.3, friction_limit=0.45,
                                  squeeze_N=1.5)
    geometry = grasp.tripod_geometry(hand.pen_tip0)
    _, R_V0 = virtual_frame(*hand.fk.tip_positions(hand.q0))
    plant = hand_plant()
    controller = systems.ObjectImpedanceController(
        plant, TRIPOD_TIPS, X_WPen0=RigidTransform(RotationMatrix(geometry.R_WPn), geometry.p_WTip), p_VTip=hand.p_VP,
        R_V0=R_V0, pad_radius=grasp.PAD_RADIUS, pen_mass=grasp.PEN_MASS, com_s=grasp.PEN_COM_S, q_ring=RING_JOINTS,
        period=0.004, section=section)
    x0 = np.concatenate([geometry.p_WTip, geometry.R_WPn.reshape(-1)])
    cases, results = [], []
    for _ in range(120):
        q = hand.q0 + rng.normal(size=16) * 0.01
        R = Rotation.from_rotvec(rng.normal(size=3) * 0.03).as_matrix() @ geometry.R_WPn
        x = np.concatenate([geometry.p_WTip + rng.normal(size=3) * 1e-3, R.reshape(-1)])
        K = np.diag(rng.uniform(100.0, 800.0, size=2)).reshape(-1)
        cases.append((x if rng.random() < 0.8 else x0, q, rng.normal(size=16) * 0.1, q + rng.normal(size=16) * 0.003,
                      rng.normal(size=16) * 0.05, K, 0.05 * np.sqrt(K)))
    new = [controller.command(*c) for c in cases]
    counted = grasp.ConeProgram.solve
    monkeypatch.setattr(grasp.ConeProgram, "solve", lambda *a, **k: results.append(counted(*a, **k)) or results[-1])
    frames = [plant.GetFrameByName(t) for t in TRIPOD_TIPS]
    monkeypatch.setattr(controller, "_kinematics", _DrakeKinematics(plant, frames))
    monkeypatch.setattr(controller, "_program", grasp.ConeProgram(3, 3))
    monkeypatch.setattr(systems, "kernels", OLD)
    old = [controller.command(*c) for c in cases]
    d_tau = np.array([np.abs(a[0] - b[0]).max() for a, b in zip(new, old)])
    d_f = np.array([np.abs(a[1] - b[1]).max() for a, b in zip(new, old)])
    assert len(results) > 30 and sum(r is None for r in results) >= 3  # (measured: 143 programs, 5 infeasible)
    assert d_tau.max() < 1e-6 and d_f.max() < 1e-5  # (measured: 5.7e-8 N m, 9.5e-7 N)
    assert np.median(d_tau) < 1e-10
