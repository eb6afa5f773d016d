"""The Allegro's station and controller as the writing diagram uses them: the ports it logs."""

from __future__ import annotations

from ..base import RobotPorts, Station


def writing_ports(station: Station, controller=None) -> RobotPorts:
    """The :class:`~cewrite_drake.robots.base.RobotPorts` of an Allegro ``station`` and its
    ``controller`` Diagram (both already in the writing diagram). Logs: ``desired_state`` (32)
    [q_ref; qdot_ref], ``actuation`` (16) [N m] after the torque limit, ``grasp_distances`` (3) [m];
    with the physical pen also ``pad_forces`` (9) commanded [N], ``contact_forces`` (4) [N],
    ``pen_in_grasp`` (6), ``kappa_tip`` (3) [m], ``pen_estimate`` (6), ``pad_slip`` (12) [m].
    Without a ``controller`` (the station alone) the controller's own logs are absent."""
    s = station.diagram
    logs = {"actuation": s.GetOutputPort("allegro.torque_commanded"),
            "grasp_distances": s.GetOutputPort("truth.grasp_distances")}
    physical = s.HasOutputPort("truth.pen_in_grasp")
    if physical:
        logs.update({"contact_forces": s.GetOutputPort("truth.contact_forces"),
                     "pen_in_grasp": s.GetOutputPort("truth.pen_in_grasp"),
                     "kappa_tip": s.GetOutputPort("truth.kappa_tip"),
                     "pad_slip": s.GetOutputPort("truth.pad_slip")})
    if controller is not None:
        logs["desired_state"] = controller.GetOutputPort("desired_state")
        if physical:
            logs.update({"pad_forces": controller.GetOutputPort("pad_forces"),
                         "pen_estimate": controller.GetOutputPort("pen_estimate")})
    return RobotPorts(
        model=station.model, state=s.GetOutputPort("truth.state"), pen_tip=s.GetOutputPort("truth.pen_tip"),
        q_initial=station.q_initial, push_points=station.push_points, logs=logs,
        pen_base=None if physical else s.GetOutputPort("truth.pen_base"), plant=station.plant,
    )
