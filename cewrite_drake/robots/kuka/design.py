"""The tool model of the KUKA's LQR (eq. 10) from the arm itself, and the KUKA's plan.

The impedance controller applies ``F = Lambda (a_ff - Jdot v) + [0; F_xy; F_z]`` with the task
inertia ``Lambda = (J M^-1 J^T)^-1`` of the pen tip (see :class:`.systems.ImpedanceController`),
so the closed loop's task acceleration is ``a_task + Lambda^-1 F_ext``: the pen tip answers an
in-plane force with the mobility ``Lambda^-1`` of the arm, not with a designer's point mass.
With the orientation held in acceleration units and z held by the contact with the paper (the
contact force takes whatever z needs to stay), the in-plane mobility is the Schur complement of
the z row in the translational block of ``Lambda^-1``; its inverse is the pen tip's apparent
mass (2 x 2, about 0.3-0.55 kg along G's plan, where a 3 kg point mass was assumed before).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from ...learning.letters import LetterSource
from .config import KukaRobot
from .plan import SURFACE_Z, WritingPlan, load_costs, make_plan
from .model import PEN_TIP_FRAME, START_PENETRATION, make_controller_plant, solve_pen_pose
from .text import check_approach, plan_text

#: The apparent mass is computed at every this many letter samples and interpolated between
#: (it changes over centimetres of the letter, not over samples).
MASS_STRIDE = 10


def apparent_mass(plant, context, frame_P) -> np.ndarray:
    """(2, 2) apparent mass [kg] of the pen tip in the world's xy plane at the context's positions:
    ``[Lambda^-1_xy - Lambda^-1_xz Lambda^-1_zz^-1 Lambda^-1_zx]^-1`` with ``Lambda^-1 = J M^-1 J^T``
    (J the 6 x n spatial Jacobian of ``frame_P``; z held by the contact, orientation free)."""
    W = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame_P, np.zeros(3), W, W)
    M = plant.CalcMassMatrix(context)
    Li = (J @ np.linalg.solve(M, J.T))[3:, 3:]
    mobility = Li[:2, :2] - np.outer(Li[:2, 2], Li[2, :2]) / Li[2, 2]
    mass = np.linalg.inv(mobility)
    return 0.5 * (mass + mass.T)


def apparent_mass_along(p_ref, *, plant=None) -> np.ndarray:
    """(T, 2, 2) apparent mass [kg] of the pen tip at the planned pen positions ``p_ref`` (T, 2) [m]
    on the writing surface.

    The configurations are the pen-down inverse kinematics from the start posture (the posture
    the controller's null space holds), at every :data:`MASS_STRIDE`-th sample, linear in between.
    """
    p_ref = np.asarray(p_ref, dtype=float)
    plant = make_controller_plant() if plant is None else plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(PEN_TIP_FRAME)
    q0 = solve_pen_pose(plant, np.array([p_ref[0, 0], p_ref[0, 1], SURFACE_Z - START_PENETRATION]))
    T = len(p_ref)
    idx = np.unique(np.r_[np.arange(0, T, MASS_STRIDE), T - 1])
    masses = []
    for i in idx:
        q = solve_pen_pose(plant, np.array([p_ref[i, 0], p_ref[i, 1], SURFACE_Z]), q_seed=q0)
        plant.SetPositions(context, q)
        masses.append(apparent_mass(plant, context, frame))
    masses = np.array(masses).reshape(len(idx), 4)
    out = np.stack([np.interp(np.arange(T), idx, masses[:, j]) for j in range(4)], axis=1)
    return out.reshape(T, 2, 2)


def plan_kuka(section: KukaRobot, letter: LetterSource, *, seed: int, settle_s: float, writing_s: float,
              progress: bool = False) -> WritingPlan:
    """The writing plan of a KUKA run: load or encode its cost models (seeded), place the letter,
    design the gains on the scenario's tool model (an approach that does not fit: UserError first)."""
    check_approach(section, settle_s)
    cost, weights = load_costs(section, letter, seed=seed, progress=progress)
    mass_of = apparent_mass_along if section.tool_model == "apparent_mass" else None
    return make_plan(section, cost, weights, settle_s=settle_s, writing_s=writing_s, mass_of=mass_of)


def plan_kuka_text(section: KukaRobot, layout, *, settle_s: float, text: str = "") -> WritingPlan:
    """The writing plan of a laid-out text (:func:`.text.plan_text`), each stroke's gains designed
    on the scenario's tool model."""
    mass_of = apparent_mass_along if section.tool_model == "apparent_mass" else None
    return plan_text(section, layout, settle_s=settle_s, mass_of=mass_of, text=text)
