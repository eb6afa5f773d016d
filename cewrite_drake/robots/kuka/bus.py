"""The KUKA's bus: ``lcmt_iiwa_status`` / ``lcmt_iiwa_command`` as ``drake-iiwa-driver`` speaks them in
torque-only mode, and the wrist force/torque sensor's ``lcmt_force_torque``.

=================== ===================== ====================================================
channel              message               station ports
=================== ===================== ====================================================
``IIWA_STATUS``      lcmt_iiwa_status      ``iiwa.position_commanded``, ``position_measured``,
                                           ``velocity_estimated``, ``torque_commanded``,
                                           ``torque_measured``, ``torque_external``
``IIWA_WRIST_FT``    lcmt_force_torque     ``wrist_ft.force`` (fx, fy, fz; no torque measured)
``IIWA_COMMAND``     lcmt_iiwa_command     ``iiwa.torque`` (``num_joints`` 0: torque only; its
                                           ``utime`` echoes the status it answers)
=================== ===================== ====================================================
"""

from __future__ import annotations

from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status

from ..bus import BusSpec, Channel, decode_joints, decode_torques, decoded, encode_joints, encode_torques, stamp, vector
from .config import KukaRobot

N = 7
STATUS = "IIWA_STATUS"
WRIST = "IIWA_WRIST_FT"
COMMAND = "IIWA_COMMAND"
#: lcmt_iiwa_status field -> station port.
STATUS_FIELDS = {
    "joint_position_commanded": "iiwa.position_commanded", "joint_position_measured": "iiwa.position_measured",
    "joint_velocity_estimated": "iiwa.velocity_estimated", "joint_torque_commanded": "iiwa.torque_commanded",
    "joint_torque_measured": "iiwa.torque_measured", "joint_torque_external": "iiwa.torque_external",
}


def encode_status(t_us: int, values) -> bytes:
    # Torque-only: no interpolator, the "commanded" position is the measured one.
    return encode_joints(lcmt_iiwa_status, t_us, N, STATUS_FIELDS, values,
                         copies=(("joint_position_ipo", "joint_position_commanded"),))


def decode_status(data: bytes):
    return decode_joints(lcmt_iiwa_status, data, N, STATUS_FIELDS)


def encode_wrist(t_us: int, values) -> bytes:
    m = lcmt_force_torque()
    m.timestamp = int(t_us)
    m.fx, m.fy, m.fz = (float(v) for v in values["wrist_ft.force"])
    m.tx = m.ty = m.tz = 0.0
    return m.encode()


def decode_wrist(data: bytes):
    m = decoded(lcmt_force_torque, data)
    return stamp(m), {"wrist_ft.force": vector([m.fx, m.fy, m.fz], 3, "force")}


def encode_command(t_us: int, values) -> bytes:
    return encode_torques(lcmt_iiwa_command, t_us, N, "iiwa.torque", values)


def decode_command(data: bytes):
    return decode_torques(lcmt_iiwa_command, data, N, "iiwa.torque")


def bus_spec(section: KukaRobot, time_step: float = 0.0) -> BusSpec:
    """The KUKA's bus at the driver's period (``section.controller_period``; ``time_step``, the
    plant's, is not used: the iiwa's driver has its own period)."""
    return BusSpec(
        status=(Channel(STATUS, tuple(STATUS_FIELDS.values()), encode_status, decode_status),
                Channel(WRIST, ("wrist_ft.force",), encode_wrist, decode_wrist)),
        command=Channel(COMMAND, ("iiwa.torque",), encode_command, decode_command),
        period_s=section.controller_period,
    )
