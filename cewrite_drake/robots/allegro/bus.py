"""The Allegro's bus: ``lcmt_allegro_status`` / ``lcmt_allegro_command`` (Drake's Allegro messages),
and the pen tracker's reading as an ``lcmt_scope`` (capture time [s], tip [m] and unit axis, 7 values).

===================== ====================== ==================================================
channel                message                station ports
===================== ====================== ==================================================
``ALLEGRO_STATUS``     lcmt_allegro_status    ``allegro.position_measured``,
                                              ``allegro.velocity_estimated``,
                                              ``allegro.torque_commanded``
``PEN_TRACKER``        lcmt_scope             ``pen_tracker.pose`` (physical pen with a camera)
``ALLEGRO_COMMAND``    lcmt_allegro_command   ``allegro.torque`` (``num_joints`` 0: torques only)
===================== ====================== ==================================================
"""

from __future__ import annotations

from drake import lcmt_allegro_command, lcmt_allegro_status, lcmt_scope

from ..bus import BusSpec, Channel, decoded, stamp, vector
from .hand_errors import TRACKER_SIZE

N = 16
STATUS = "ALLEGRO_STATUS"
TRACKER = "PEN_TRACKER"
COMMAND = "ALLEGRO_COMMAND"
STATUS_FIELDS = {"joint_position_measured": "allegro.position_measured",
                 "joint_velocity_estimated": "allegro.velocity_estimated",
                 "joint_torque_commanded": "allegro.torque_commanded"}


def encode_status(t_us: int, values) -> bytes:
    m = lcmt_allegro_status()
    m.utime = int(t_us)
    m.num_joints = N
    for field, port in STATUS_FIELDS.items():
        setattr(m, field, [float(v) for v in values[port]])
    m.joint_position_commanded = list(m.joint_position_measured)  # torque mode: no position command
    return m.encode()


def decode_status(data: bytes):
    m = decoded(lcmt_allegro_status, data)
    if m.num_joints != N:
        raise ValueError(f"lcmt_allegro_status with {m.num_joints} joints, expected {N}")
    return stamp(m), {port: vector(getattr(m, field), N, field) for field, port in STATUS_FIELDS.items()}


def encode_tracker(t_us: int, values) -> bytes:
    m = lcmt_scope()
    m.utime = int(t_us)
    m.value = [float(v) for v in values["pen_tracker.pose"]]
    m.size = len(m.value)
    return m.encode()


def decode_tracker(data: bytes):
    m = decoded(lcmt_scope, data)
    return stamp(m), {"pen_tracker.pose": vector(m.value, TRACKER_SIZE, "pen tracker")}


def encode_command(t_us: int, values) -> bytes:
    m = lcmt_allegro_command()
    m.utime = int(t_us)
    m.num_joints = 0
    m.joint_position = []
    m.num_torques = N
    m.joint_torque = [float(v) for v in values["allegro.torque"]]
    return m.encode()


def decode_command(data: bytes):
    m = decoded(lcmt_allegro_command, data)
    if m.num_torques != N or m.num_joints not in (0, N):
        raise ValueError(f"lcmt_allegro_command with {m.num_torques} torques, expected {N}")
    return stamp(m), {"allegro.torque": vector(m.joint_torque, N, "joint_torque")}


def bus_spec(section, time_step: float) -> BusSpec:
    """The Allegro's bus at the status period ``time_step`` (the plant's step, at which the
    controller runs), with the pen tracker's channel if the station has one (physical pen, camera on)."""
    status = (Channel(STATUS, tuple(STATUS_FIELDS.values()), encode_status, decode_status),)
    if section.pen == "physical" and section.camera_rate_hz > 0:
        status += (Channel(TRACKER, ("pen_tracker.pose",), encode_tracker, decode_tracker),)
    return BusSpec(status=status, command=Channel(COMMAND, ("allegro.torque",), encode_command, decode_command),
                   period_s=time_step)
