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
