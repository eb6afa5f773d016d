"""How a robot's controller reaches its station: in one process, or over an LCM bus.

The scenario's ``lcm_buses`` (name -> Drake's ``DrakeLcmParams``, Drake's vocabulary as in
``hardware_sim``) name the buses; each robot section says ``interface: in_process | lcm`` and,
for ``lcm``, which ``lcm_bus`` its driver's messages travel on. The default bus is loopback
multicast with ``ttl=0``: nothing leaves the machine. A bus that could reach the network needs
``--allow-network`` on the command line (a real robot's cell network).
"""

from __future__ import annotations

import re
from urllib.parse import parse_qs, urlparse

from ..errors import UserError

INTERFACES = ("in_process", "lcm")
#: The default bus: LCM's own default group and port, with ttl=0 (the packets stay on this machine).
LOOPBACK_URL = "udpm://239.241.129.92:20185?ttl=0"
#: A channel name (and a bus's channel suffix): letters, digits, ``_``, ``-``, ``.``, ``/`` (no spaces).
CHANNEL_PATTERN = re.compile(r"^[A-Za-z0-9_./-]*$")


def is_loopback(url: str) -> bool:
    """Whether LCM messages on ``url`` stay on this machine: ``memq://`` (in-process), or UDP
    multicast with ``ttl=0``."""
    parsed = urlparse(url)
    if parsed.scheme == "memq":
        return True
    if parsed.scheme != "udpm":
        return False
    ttl = parse_qs(parsed.query).get("ttl", ["0"])[-1]  # LCM's default ttl is 0
    return ttl.strip() == "0"


def check_bus(name: str, params, *, allow_network: bool = False, where: str = "scenario") -> None:
    """Raise :class:`UserError` for a bus (``DrakeLcmParams``) this program will not open: an URL
    that is neither ``memq://`` nor ``udpm://``, a channel suffix with spaces, or (without
    ``allow_network``) one that could leave the machine."""
    url = params.lcm_url
    scheme = urlparse(url).scheme
    if scheme not in ("udpm", "memq"):
        raise UserError(f"{where}: lcm_buses.{name}.lcm_url must be a udpm:// or memq:// URL, got {url!r}")
    if not CHANNEL_PATTERN.match(params.channel_suffix):
        raise UserError(f"{where}: lcm_buses.{name}.channel_suffix {params.channel_suffix!r} is no channel name "
                        "(letters, digits, _ - . /; no spaces)")
    if not allow_network and not is_loopback(url):
        raise UserError(f"{where}: lcm_buses.{name}.lcm_url {url!r} may leave this machine (ttl > 0); "
                        "use ttl=0, or pass --allow-network to talk to a robot on the network")


def check_interface(section, where: str) -> None:
    """Raise :class:`UserError` unless ``section.interface`` is one of :data:`INTERFACES` and its
    ``lcm_bus`` a bus name."""
    if section.interface not in INTERFACES:
        raise UserError(f"{where}.interface must be one of {', '.join(INTERFACES)}, got {section.interface!r}")
    if not (isinstance(section.lcm_bus, str) and section.lcm_bus and CHANNEL_PATTERN.match(section.lcm_bus)):
        raise UserError(f"{where}.lcm_bus must be the name of one of the scenario's lcm_buses, got {section.lcm_bus!r}")
