"""A robot's LCM messages: which station ports travel on which channel, and their codecs.

Each robot package describes its driver's bus as a :class:`BusSpec`: the status channels its
station publishes (each carrying some of the station's output ports, named as in the port
contract) and the command channel its controller publishes (carrying the station's command
input). The messages are Drake's own (``drake.lcmt_iiwa_status``, ``lcmt_iiwa_command``,
``lcmt_allegro_status``, ...), so a real robot's driver speaks them too.

A decoder raises ``ValueError`` for a message that is malformed, of another size or not finite
(the bus loops count and ignore it, never a traceback).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Channel:
    """One LCM channel of a robot's bus.

    Attributes:
        name: the channel (the bus's ``channel_suffix`` is appended by ``DrakeLcm``).
        ports: the station ports the message carries (output ports for a status, input ports
            for the command).
        encode: ``encode(utime, values) -> bytes``: ``utime`` [us] the message's time stamp,
            ``values`` port name -> array.
        decode: ``decode(bytes) -> (utime [us], values)``; raises ``ValueError`` if malformed.
    """

    name: str
    ports: tuple
    encode: Callable
    decode: Callable


@dataclass(frozen=True)
class BusSpec:
    """A robot's bus: the status channels (station -> controller, every ``period_s``) and the
    command channel (controller -> station, one message per status it answers)."""

    status: tuple
    command: Channel
    period_s: float


def utime(t: float) -> int:
    """Seconds -> an LCM time stamp [us] (rounded, as Drake's senders do)."""
    return int(round(t * 1e6))


def decoded(message_type, data: bytes):
    """``message_type.decode(data)``, any failure as ``ValueError`` naming the type."""
    try:
        return message_type.decode(data)
    except Exception as e:  # noqa: BLE001 - a malformed message of any kind
        raise ValueError(f"not a {message_type.__name__} ({type(e).__name__})") from None


def vector(values, n: int, what: str) -> np.ndarray:
    """``values`` as a finite (n,) array, else ``ValueError``."""
    a = np.asarray(values, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: expected {n} finite values, got {a.size}")
    return a


def stamp(message) -> int:
    """A message's time stamp [us], checked to be a non-negative int."""
    t = message.utime if hasattr(message, "utime") else message.timestamp
    if not (isinstance(t, int) and 0 <= t < 2**62 and math.isfinite(t)):
        raise ValueError(f"bad time stamp {t!r}")
    return t


def encode_joints(message_type, t_us: int, n: int, fields: dict, values, *, copies=()) -> bytes:
    """A joint status message (``lcmt_iiwa_status``, ``lcmt_allegro_status``): ``utime``,
    ``num_joints`` = n, each message field of ``fields`` (field -> station port) from ``values``,
    and each ``(field, source)`` of ``copies`` set to the field ``source`` (e.g. a position
    command that is the measured position in torque mode)."""
    m = message_type()
    m.utime = int(t_us)
    m.num_joints = n
    for name, port in fields.items():
        setattr(m, name, [float(v) for v in values[port]])
    for name, source in copies:
        setattr(m, name, list(getattr(m, source)))
    return m.encode()


def decode_joints(message_type, data: bytes, n: int, fields: dict):
    """``(utime, values)`` of a joint status message of ``n`` joints (``ValueError`` otherwise)."""
    m = decoded(message_type, data)
    if m.num_joints != n:
        raise ValueError(f"{message_type.__name__} with {m.num_joints} joints, expected {n}")
    return stamp(m), {port: vector(getattr(m, name), n, name) for name, port in fields.items()}


def encode_torques(message_type, t_us: int, n: int, port: str, values) -> bytes:
    """A torque-only command (``lcmt_iiwa_command``, ``lcmt_allegro_command``): ``num_joints`` 0
    (no positions), the ``n`` torques of ``values[port]``; ``utime`` the status it answers."""
    m = message_type()
    m.utime = int(t_us)
    m.num_joints = 0
    m.joint_position = []
    m.num_torques = n
    m.joint_torque = [float(v) for v in values[port]]
    return m.encode()


def decode_torques(message_type, data: bytes, n: int, port: str):
    """``(utime, {port: torques})`` of a command of ``n`` torques (positions 0 or n), else ``ValueError``."""
    m = decoded(message_type, data)
    if m.num_torques != n or m.num_joints not in (0, n):
        raise ValueError(f"{message_type.__name__} with {m.num_joints} joints and {m.num_torques} torques, "
                         f"expected {n} torques")
    return stamp(m), {port: vector(m.joint_torque, n, "joint_torque")}
