"""The KUKA's models: our iiwa14 with its pen and the table, and what is computed on the model alone.

Used by the station (the simulated robot: plant, driver, sensors), by the controller (its own
contact-free copy of the arm, as Drake practice does) and by the plan (the apparent mass of the
LQR's tool model). Nothing here reads a simulation: every function takes a plant or makes one.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.plant import CalcContactFrictionFromSurfaceProperties, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable

from ...errors import UserError
from ..models import add_welded_model
from .plan import SURFACE_Z

ARM_URL = "package://cewrite_drake/kuka/iiwa14_pen.urdf"
TABLE_URL = "package://cewrite_drake/kuka/table.sdf"
#: The pen tip frame and the pen body of the model (models/kuka/iiwa14_pen.urdf).
PEN_TIP_FRAME = "pen_tip"
PEN_BODY = "pen"
#: Pen tip offset in the pen body frame [m].
p_PenTip = np.array([0.0, 0.0, 0.123])
#: Desired pen orientation: pen z axis pointing down (world -z), pen x along world x.
R_WPen_desired = RotationMatrix.MakeXRotation(np.pi)
#: A seed posture with the pen pointing down in front of the robot [rad].
Q_SEED = np.array([0.0, 0.55, 0.0, -1.45, 0.0, 1.15, 0.0])
#: How deep the pen tip starts below the surface [m] (the contact is already made at t = 0).
START_PENETRATION = 1e-4


def add_arm(plant) -> object:
    """Add our iiwa14 + pen to ``plant`` with its base welded at the world origin; returns the model instance."""
    return add_welded_model(plant, ARM_URL, "iiwa_link_0")


def make_controller_plant() -> MultibodyPlant:
    """The arm with its pen and nothing else (no table, no contact), finalized: a model of the arm
    (the controller's, and the driver's for its gravity compensation)."""
    plant = MultibodyPlant(time_step=0.0)
    add_arm(plant)
    plant.Finalize()
    return plant


def solve_pen_pose(plant, p_WP, q_seed=Q_SEED, *, iterations: int = 200, tol: float = 1e-10) -> np.ndarray:
    """Joint positions (7,) putting the pen tip at ``p_WP`` (3,) [m] with the pen pointing down.

    Damped least squares on the 6-D error (orientation axis-angle, position) of the pen tip frame,
    from ``q_seed``, respecting the joint limits. Raises :class:`UserError` if it does not converge.
    """
    ctx = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(PEN_TIP_FRAME)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    q = np.array(q_seed, dtype=float)
    err = np.inf
    for _ in range(iterations):
        plant.SetPositions(ctx, q)
        X_WP = frame.CalcPoseInWorld(ctx)
        aa = R_WPen_desired.multiply(X_WP.rotation().inverse()).ToAngleAxis()
        e = np.concatenate([aa.angle() * aa.axis(), np.asarray(p_WP) - X_WP.translation()])
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        J = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kQDot, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), e)
        dq += 0.05 * (np.eye(7) - np.linalg.pinv(J) @ J) @ (q_seed - q)
        q = np.clip(q + dq, lo + 1e-3, hi - 1e-3)
    if err > 1e-6:
        raise UserError(f"no arm configuration puts the pen at {np.round(p_WP, 3).tolist()} (error {err:.2e})")
    return q


def start_posture(plant, p_ref0, height_m: float = 0.0) -> np.ndarray:
    """(7,) the posture [rad] a run starts from: the pen tip at the reference's first point ``p_ref0``
    (2,) [m], :data:`START_PENETRATION` into the writing surface (or ``height_m`` [m] > 0 above it,
    in the air), pointing down (``plant``: an arm model)."""
    z = SURFACE_Z + height_m if height_m > 0 else SURFACE_Z - START_PENETRATION
    return solve_pen_pose(plant, np.array([p_ref0[0], p_ref0[1], z]))


def pen_paper_friction(plant, scene_graph, pen_body, table_body) -> float:
    """Dynamic friction coefficient Drake uses between the pen tip and the table (from the model files)."""
    inspector = scene_graph.model_inspector()

    def surface(body):
        (geometry,) = plant.GetCollisionGeometriesForBody(body)
        return inspector.GetProximityProperties(geometry).GetProperty("material", "coulomb_friction")

    return float(CalcContactFrictionFromSurfaceProperties(surface(pen_body), surface(table_body)).dynamic_friction())


def joint_damping(plant) -> np.ndarray:
    """(n_v,) the viscous damping of every joint [N m s/rad] (the model files' ``damping``), in velocity order."""
    b = np.zeros(plant.num_velocities())
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        if joint.num_velocities():
            b[joint.velocity_start():joint.velocity_start() + joint.num_velocities()] = joint.default_damping_vector()
    return b


def mass_bodies(arm_model) -> list:
    """The arm model's iiwa bodies with a mass, in index order (the columns of
    :func:`~.sensing.gravity_mass_regressor`; the bodies whose masses a plant's errors change)."""
    return [arm_model.get_body(b) for b in arm_model.GetBodyIndices(arm_model.GetModelInstanceByName("iiwa14"))
            if arm_model.get_body(b).default_mass() > 0]


def model_context(plant, mass_error: float):
    """A context of an arm model ``plant`` whose link masses are (1 + ``mass_error``) times the model's."""
    context = plant.CreateDefaultContext()
    if mass_error:
        for i in range(1, plant.num_bodies()):  # every body but the world
            body = plant.get_body(BodyIndex(i))
            if body.default_mass() > 0:
                body.SetMass(context, body.default_mass() * (1.0 + mass_error))
    return context
