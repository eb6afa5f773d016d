"""The Allegro controller's tick in the time a real hand's loop gives it (issue 20, item 4).

The same arithmetic as :class:`~.systems.ObjectImpedanceController` computed with
:class:`~.grasp.ConeProgram` and Drake's kinematics, in fewer and cheaper calls:

* :class:`DirectConeProgram`: :class:`~.grasp.ConeProgram`'s program, its coefficients from one
  numba kernel (:func:`~cewrite_drake.numerics.grasp_kernels.cone_program_data`), handed to
  Clarabel directly (:func:`~cewrite_drake.numerics.clarabel_direct.solve_conic`) in the data Drake's
  ``ClarabelSolver`` makes of it: the same verdicts and the same forces to Clarabel's tolerance,
  in a median 0.16 ms instead of 0.34 ms a solve (866 recorded programs of ``allegro_write_e_real``
  seed 2).
* :class:`TreeKinematics`: the pads' positions, spatial Jacobians and velocities and the gravity
  torques from one compiled call (:func:`~cewrite_drake.numerics.tree_kinematics.tree_kinematics`)
  on tables read off the controller's plant at start-up, instead of 13 pybind calls a tick.
"""

from __future__ import annotations

import clarabel
import numpy as np
from pydrake.multibody.tree import BodyIndex, JointIndex

from ...numerics.clarabel_direct import CSC, solve_conic
from ...numerics.grasp_kernels import cone_program_data
from ...numerics.tree_kinematics import tree_kinematics


class DirectConeProgram:
    """:class:`~.grasp.ConeProgram` (same constructor, same :meth:`solve`, same results) without
    Drake's ``MathematicalProgram``: Clarabel gets the rows Drake's ``ClarabelSolver`` would give
    it, in its order: the share's bounds (one zero-cone row ``a = 0`` without a task, else
    ``a <= 1`` and ``-a <= 0``), the pads' normal-force caps (per pad the lower bound's row, if
    any, then the upper's), then each pad's friction cone (3 rows). A workspace, not state."""

    def __init__(self, k: int = 3, d: int = 3):
        self.k, self.d = int(k), int(d)
        self._share_cones = {False: [clarabel.ZeroConeT(1)],  # a = 0
                              True: [clarabel.NonnegativeConeT(1), clarabel.NonnegativeConeT(1)]}  # a <= 1, -a <= 0
        self._no_task = np.zeros(3 * self.k)
        self._socs = [clarabel.SecondOrderConeT(3) for _ in range(self.k)]

    def solve(self, forces, normals, basis, friction: float, max_normal: float, *, task=None,
              share_weight: float = 1e3, min_normal: float = 0.0) -> tuple[np.ndarray, float] | None:
        """:func:`~.grasp.forces_in_cones` (same arguments, same result)."""
        f, n, B = (np.asarray(a, dtype=float) for a in (forces, normals, basis))
        d = self.d
        if (B.shape, f.shape) != ((3 * self.k, d), (self.k, 3)):
            raise ValueError(f"expected forces ({self.k}, 3) and a basis ({3 * self.k}, {d}), got {f.shape}, {B.shape}")
        has_task = task is not None
        t = np.asarray(task, dtype=float).reshape(-1) if has_task else self._no_task
        Bt, Pd, Pi, Pp, c, Ad, Ai, Ap, b, n_caps = cone_program_data(f, n, B, t, has_task, float(friction),
                                                                     float(max_normal), float(min_normal),
                                                                     float(share_weight))
        cones = [clarabel.ZeroConeT(0), *self._share_cones[has_task], clarabel.NonnegativeConeT(int(n_caps)),
                 *self._socs]
        x = solve_conic(CSC((d + 1, d + 1), Pd, Pi, Pp), c, CSC((len(b), d + 1), Ad, Ai, Ap), b, cones)
        if x is None:
            return None
        return f + (Bt @ x).reshape(f.shape), (float(x[d]) if task is not None else 1.0)


def tree_tables(plant, frames) -> dict:
    """The tables of :func:`~cewrite_drake.numerics.tree_kinematics.tree_kinematics` for a
    finalised ``plant`` of revolute and weld joints (no floating base) and the origins of
    ``frames`` (Drake Frames), read once (start-up): keyword arguments of that function, without
    q, v. Bodies are renumbered parents first (the world is 0)."""
    joint_of_child = {}
    for i in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(i))
        if joint.type_name() not in ("revolute", "weld"):
            raise ValueError(f"joint {joint.name()} is {joint.type_name()}; only revolute and weld are supported")
        joint_of_child[int(joint.child_body().index())] = joint
    order, children = [int(plant.world_body().index())], {}
    for child, joint in joint_of_child.items():
        children.setdefault(int(joint.parent_body().index()), []).append(child)
    for b in order:  # breadth first: every parent before its children
        order.extend(sorted(children.get(b, [])))
    if len(order) != plant.num_bodies():
        raise ValueError("the plant's bodies do not form one tree from the world")
    slot = {b: i for i, b in enumerate(order)}
    nb = len(order)
    parent, joint_index = np.zeros(nb, dtype=np.int64), np.full(nb, -1, dtype=np.int64)
    R_PF, p_PF = np.tile(np.eye(3), (nb, 1, 1)), np.zeros((nb, 3))
    R_MC, p_MC = np.tile(np.eye(3), (nb, 1, 1)), np.zeros((nb, 3))
    axis, mass, p_BCm = np.zeros((nb, 3)), np.zeros(nb), np.zeros((nb, 3))
    for i, b in enumerate(order[1:], start=1):
        joint = joint_of_child[b]
        body = plant.get_body(BodyIndex(b))
        parent[i] = slot[int(joint.parent_body().index())]
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_MC = joint.frame_on_child().GetFixedPoseInBodyFrame().inverse()
        if joint.type_name() == "weld":
            X_PF = X_PF @ joint.X_FM()
        else:
            joint_index[i] = joint.position_start()
            axis[i] = joint.revolute_axis()
        R_PF[i], p_PF[i] = X_PF.rotation().matrix(), X_PF.translation()
        R_MC[i], p_MC[i] = X_MC.rotation().matrix(), X_MC.translation()
        mass[i], p_BCm[i] = body.default_mass(), body.default_com()
    ancestors = np.zeros((nb, nb), dtype=np.bool_)
    for i in range(1, nb):
        a = i
        while a != 0:
            ancestors[i, a] = True
            a = parent[a]
    return {"parent": parent, "joint": joint_index, "R_PF": R_PF, "p_PF": p_PF, "axis_F": axis, "R_MC": R_MC,
            "p_MC": p_MC, "ancestors": ancestors,
            "frame_body": np.array([slot[int(f.body().index())] for f in frames], dtype=np.int64),
            "p_BT": np.array([f.GetFixedPoseInBodyFrame().translation() for f in frames]),
            "mass": mass, "p_BCm": p_BCm, "gravity": np.asarray(plant.gravity_field().gravity_vector(), dtype=float)}


class TreeKinematics:
    """What the controller asks of its plant's kinematics each tick, compiled
    (:func:`~cewrite_drake.numerics.tree_kinematics.tree_kinematics` on :func:`tree_tables`):
    Drake's numbers to rounding, one call instead of one pybind call per frame and quantity."""

    def __init__(self, plant, frames):
        tables = tree_tables(plant, frames)
        self._args = tuple(tables[k] for k in ("parent", "joint", "R_PF", "p_PF", "axis_F", "R_MC", "p_MC", "ancestors",
                                               "frame_body", "p_BT", "mass", "p_BCm", "gravity"))
        self._zero = np.zeros(plant.num_velocities())

    def pads(self, q, v):
        """(p (k, 3) [m], J (k, 6, n) spatial Jacobians, w (k, 3) [rad/s], v (k, 3) [m/s], tau_g (n,)
        [N m]) of the frames at (q, v) and gravity's generalized force at q (:meth:`gravity`, from the
        same call: the tick asked for it a second time at the same q): what the controller reads each tick."""
        p, J, V, tau_g = tree_kinematics(np.asarray(q, dtype=float), np.asarray(v, dtype=float), *self._args)
        return p, J, V[:, :3], V[:, 3:], tau_g

    def reference_pads(self, q, v):
        """(p (k, 3) [m], v (k, 3) [m/s]) the frames' origins and their velocities at (q, v)."""
        p, _, V, _ = tree_kinematics(np.asarray(q, dtype=float), np.asarray(v, dtype=float), *self._args)
        return p, V[:, 3:]

    def gravity(self, q):
        """(n,) [N m] Drake's ``CalcGravityGeneralizedForces`` at q."""
        return tree_kinematics(np.asarray(q, dtype=float), self._zero, *self._args)[3]
