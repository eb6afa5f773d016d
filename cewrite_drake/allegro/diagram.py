"""The Allegro writing scene and its one diagram builder.

Scene: our Allegro right hand (``models/allegro/allegro_hand_right.urdf``) welded upside down
over a writing table (``models/allegro/writing_table.sdf``); the thumb, index and middle
fingertips hold a virtual pen whose tip touches the paper at the initial grasp.
"""

from __future__ import annotations

import numpy as np

HAND_URL = "package://cewrite_drake/allegro/allegro_hand_right.urdf"
TABLE_URL = "package://cewrite_drake/allegro/writing_table.sdf"
MODEL_NAME = "allegro"

# hand_root in the world: fingers pointing down (roll pi), palm 0.205 m above the world origin.
HAND_MOUNT_XYZ = (0.0, 0.0, 0.30)
HAND_MOUNT_RPY = (np.pi, 0.0, 0.0)
# The tripod grasp (rad), joint_0..joint_15: found once by least squares on the fingertip
# distances (thumb-index and thumb-middle 30 mm, index-middle 22 mm), a near-vertical
# triangle normal and joints near mid-range; the ring finger is curled out of the way.
DEFAULT_GRASP = (
    -0.086, 1.017, 0.864, 0.690,   # index  (joint_0..3)
    0.160, 0.989, 0.949, 0.749,    # middle (joint_4..7)
    0.000, 1.000, 1.000, 1.000,    # ring   (joint_8..11), not used for writing
    0.929, 0.493, 1.016, 0.803,    # thumb  (joint_12..15)
)
WRITING_JOINTS = tuple(range(0, 8)) + tuple(range(12, 16))  # index, middle, thumb: 12 DOF
PEN_LENGTH = 0.06  # m from the virtual frame's origin to the pen tip, straight down at the grasp


def hand_mount():
    """X_WH: the pose of ``hand_root`` in the world."""
    from pydrake.math import RigidTransform, RollPitchYaw

    return RigidTransform(RollPitchYaw(*HAND_MOUNT_RPY), np.asarray(HAND_MOUNT_XYZ, dtype=float))


def _add_welded(plant, url: str, frame: str, X_WF):
    """Parse the one model at ``url`` into ``plant`` and weld its ``frame`` at X_WF; returns the model instance."""
    from pydrake.multibody.parsing import Parser

    from ..resources import add_package

    parser = Parser(plant)
    add_package(parser)
    (model,) = parser.AddModelsFromUrl(url)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(frame, model), X_WF)
    return model


def add_hand(plant, *, X_WH=None):
    """Parse the hand into ``plant`` and weld ``hand_root`` at X_WH; returns its model instance."""
    model = _add_welded(plant, HAND_URL, "hand_root", hand_mount() if X_WH is None else X_WH)
    plant.RenameModelInstance(model, MODEL_NAME)
    return model


def hand_plant(*, X_WH=None):
    """A finalised continuous MultibodyPlant of the hand alone (kinematics, figures, tests)."""
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    add_hand(plant, X_WH=X_WH)
    plant.Finalize()
    return plant


def add_table(plant, *, X_WT):
    """Parse the writing table into ``plant``, its paper's top face at X_WT; returns its model instance."""
    return _add_welded(plant, TABLE_URL, "table_top", X_WT)


def build_writing_diagram(
    *,
    trajectory,
    hand,
    time_step: float = 1e-3,
    kp: float = 400.0,
    kd: float = 40.0,
    effort_limit: float = 0.7,
    start_time: float = 0.2,
    meshcat=None,
    ink_period: float = 0.02,
    log_period: float = 0.005,
):
    """The Allegro hand writing the decoded letter: one Diagram.

    Systems (every one named): ``plant`` (MultibodyPlant, discrete ``time_step`` s) and
    ``scene_graph``; ``trajectory`` (:class:`~.systems.JointTrajectorySource`, the decoded q(t)
    as a cubic spline, starting at ``start_time`` s after a hold at the grasp); ``pd_control``
    (Drake's InverseDynamicsController: joint PD with gains ``kp`` (1/s^2) and ``kd`` (1/s),
    mass-matrix scaled, with gravity compensation and the spline's acceleration as feed
    forward); ``effort_limit`` (Saturation at +-``effort_limit`` N m, the Allegro's 0.7 N m);
    ``pen`` (:class:`~.systems.VirtualFramePen`); loggers ``state_logger``, ``pen_logger``,
    ``desired_logger``, ``grasp_logger``, ``actuation_logger`` (every ``log_period`` s); with ``meshcat``: the
    ``meshcat_visualizer`` and ``ink`` (:class:`~.systems.InkTrace`).

    Args:
        trajectory: a :class:`~cewrite_drake.decode.JointTrajectory` (t (T,), q (T, 16)).
        hand: the :class:`~.kinematics.WritingHand` it was decoded for.

    Exported ports: inputs none; outputs ``allegro.state`` (32), ``allegro.desired_state``
    (32), ``allegro.actuation`` (16, N m), ``pen.tip`` (3, m), ``pen.base`` (3, m),
    ``pen.grasp_distances`` (3, m).

    Returns:
        the built Diagram (the plant is ``diagram.GetSubsystemByName("plant")``).
    """
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.controllers import InverseDynamicsController
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Saturation, VectorLogSink

    from .systems import InkTrace, JointTrajectorySource, VirtualFramePen

    if not time_step > 0:
        raise ValueError("time_step must be positive")
    if list(trajectory.joint_names) != list(hand.joint_names):
        raise ValueError("the trajectory's joints do not match the hand model's")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    model = add_hand(plant)
    add_table(plant, X_WT=RigidTransform([*hand.pen_tip0[:2], hand.table_height]))
    plant.Finalize()
    n = plant.num_positions()

    source = builder.AddNamedSystem("trajectory", JointTrajectorySource(trajectory.t, trajectory.q, start_time=start_time))
    control = builder.AddNamedSystem(
        "pd_control", InverseDynamicsController(plant, np.full(n, kp), np.zeros(n), np.full(n, kd), True)
    )
    limit = builder.AddNamedSystem("effort_limit", Saturation(np.full(n, -effort_limit), np.full(n, effort_limit)))
    pen = builder.AddNamedSystem("pen", VirtualFramePen(hand.kappa))
    builder.Connect(plant.get_state_output_port(model), control.get_input_port_estimated_state())
    builder.Connect(source.state_port, control.get_input_port_desired_state())
    builder.Connect(source.acceleration_port, control.get_input_port_desired_acceleration())
    builder.Connect(control.GetOutputPort("actuation"), limit.get_input_port())
    builder.Connect(limit.get_output_port(), plant.get_actuation_input_port(model))
    builder.Connect(plant.get_state_output_port(model), pen.state_port)

    for name, port, size in (
        ("state_logger", plant.get_state_output_port(model), 2 * n),
        ("desired_logger", source.state_port, 2 * n),
        ("pen_logger", pen.pen_tip_port, 3),
        ("grasp_logger", pen.grasp_port, 3),
        ("actuation_logger", limit.get_output_port(), n),
    ):
        logger = builder.AddNamedSystem(name, VectorLogSink(size, log_period))
        builder.Connect(port, logger.get_input_port())

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        viz = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=ink_period))
        viz.set_name("meshcat_visualizer")
        ink = builder.AddNamedSystem(
            "ink", InkTrace(meshcat, pen_length=hand.pen_length, plane_height=hand.table_height, period=ink_period)
        )
        builder.Connect(pen.pen_tip_port, ink.pen_tip_port)
        builder.Connect(pen.pen_base_port, ink.pen_base_port)

    builder.ExportOutput(plant.get_state_output_port(model), f"{MODEL_NAME}.state")
    builder.ExportOutput(source.state_port, f"{MODEL_NAME}.desired_state")
    builder.ExportOutput(limit.get_output_port(), f"{MODEL_NAME}.actuation")
    builder.ExportOutput(pen.pen_tip_port, "pen.tip")
    builder.ExportOutput(pen.pen_base_port, "pen.base")
    builder.ExportOutput(pen.grasp_port, "pen.grasp_distances")
    diagram = builder.Build()
    diagram.set_name("allegro_writing")
    return diagram
