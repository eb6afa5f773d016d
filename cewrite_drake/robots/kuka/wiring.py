"""The KUKA's station and controller as the writing diagram uses them: the ports it logs.

:func:`writing_ports` names, for the simulation layer, the station's truth ports (state, pen
tip, contact force) and the controller's and sensors' signals that ``trace.npz`` carries.
"""

from __future__ import annotations

from ..base import RobotPorts, Station


def writing_ports(station: Station, controller=None) -> RobotPorts:
    """The :class:`~cewrite_drake.robots.base.RobotPorts` of a KUKA ``station`` and its ``controller``
    Diagram (both already in the writing diagram). Logs: ``contact_force`` (3) [N], ``in_contact``
    (1), ``f_W`` (3) the wrist sensor's reading of the last tick [N], ``torque`` (7) the command
    beyond gravity [N m], ``impedance_force`` (2) [N], ``state_estimate`` (14); ``impedance_force``
    also at the controller's rate. Without a ``controller`` (the station alone) the command as the
    station received it is ``torque`` and the controller's own logs are absent."""
    s = station.diagram
    logs = {"contact_force": s.GetOutputPort("truth.contact_force"), "in_contact": s.GetOutputPort("truth.in_contact"),
            "f_W": s.GetOutputPort("wrist_ft.force"), "torque": s.GetOutputPort("iiwa.torque_commanded")}
    log_periods = {}
    if controller is not None:
        logs.update({"torque": controller.GetOutputPort("iiwa.torque"),
                     "impedance_force": controller.GetOutputPort("impedance_force"),
                     "state_estimate": controller.GetOutputPort("state_estimate")})
        if controller.HasOutputPort("pen_force_estimate"):  # force_sensor: joint_torque
            logs["pen_force_estimate"] = controller.GetOutputPort("pen_force_estimate")
        log_periods = {"impedance_force": station.info["controller_period"]}
    return RobotPorts(
        model=station.model, state=s.GetOutputPort("truth.state"), pen_tip=s.GetOutputPort("truth.pen_tip"),
        q_initial=station.q_initial, push_points=station.push_points, logs=logs, log_periods=log_periods,
        plant=station.plant,
    )
