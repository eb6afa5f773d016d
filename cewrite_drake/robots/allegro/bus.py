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

from ..bus import BusSpec, Channel, decode_joints, decode_torques, decoded, encode_joints, encode_torques, stamp, vector
from .hand_errors import TRACKER_SIZE

N = 16
STATUS = "ALLEGRO_STATUS"
TRACKER = "PEN_TRACKER"
COMMAND = "ALLEGRO_COMMAND"
STATUS_FIELDS = {"joint_position_measured": "allegro.position_measured",
                 "joint_velocity_estimated": "allegro.velocity_estimated",
                 "joint_torque_commanded": "allegro.torque_commanded"}


def encode_status(t_us: int, values) -> bytes:
    # Torque mode: no position command, the "commanded" position is the measured one.
    return encode_joints(lcmt_allegro_status, t_us, N, STATUS_FIELDS, values,
                         copies=(("joint_position_commanded", "joint_position_measured"),))


def decode_status(data: bytes):
    return decode_joints(lcmt_allegro_status, data, N, STATUS_FIELDS)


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
    return encode_torques(lcmt_allegro_command, t_us, N, "allegro.torque", values)


def decode_command(data: bytes):
    return decode_torques(lcmt_allegro_command, data, N, "allegro.torque")


def bus_spec(section, time_step: float) -> BusSpec:
    """The Allegro's bus at the status period ``time_step`` (the plant's step, at which the
    controller runs), with the pen tracker's channel if the station has one (physical pen, camera on)."""
    status = (Channel(STATUS, tuple(STATUS_FIELDS.values()), encode_status, decode_status),)
    if section.pen == "physical" and section.camera_rate_hz > 0:
        status += (Channel(TRACKER, ("pen_tracker.pose",), encode_tracker, decode_tracker),)
    return BusSpec(status=status, command=Channel(COMMAND, ("allegro.torque",), encode_command, decode_command),
                   period_s=time_step)
