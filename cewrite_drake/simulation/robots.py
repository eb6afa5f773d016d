"""The registry of robots: the scenario's typed ``robot:`` section -> the robot package's functions.

This is the one place that knows both robots; the diagram builder, the runner and the CLI
dispatch through it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..robots.allegro import checks as allegro_checks
from ..robots.allegro import metrics as allegro_metrics
from ..robots.allegro.bus import bus_spec as allegro_bus
from ..robots.allegro.config import AllegroRobot
from ..robots.allegro.controller import make_controller as make_allegro_controller
from ..robots.allegro.decoding import decode_allegro, plan_allegro
from ..robots.allegro.station import make_station as make_allegro_station
from ..robots.allegro.wiring import writing_ports as allegro_ports
from ..robots.base import no_monitors
from ..robots.kuka import checks as kuka_checks
from ..robots.kuka.bus import bus_spec as kuka_bus
from ..robots.kuka import metrics as kuka_metrics
from ..robots.kuka.config import KukaRobot
from ..robots.kuka.controller import make_controller as make_kuka_controller
from ..robots.kuka.design import plan_kuka, plan_kuka_text
from ..robots.kuka.station import make_station as make_kuka_station
from ..robots.kuka.wiring import writing_ports as kuka_ports


@dataclass(frozen=True)
class RobotDriver:
    """What the simulation layer calls for one robot type.

    Attributes:
        name: the robot's name (``metrics.json``'s ``robot``, ``cewrite decode --robot``).
        section: its scenario section type (the YAML tag ``!<type name>``).
        plan: ``plan(section, letter, *, seed, settle_s, writing_s, progress) -> plan`` (the plan
            has a ``letter`` :class:`~cewrite_drake.robots.base.LetterPlan`).
        make_station: ``make_station(plant_config, plan, section, *, seed) -> Station`` (the simulated
            robot with its driver's ports, :class:`~cewrite_drake.robots.base.Station`; ``seed``
            the run's simulation seed, for the station's own draws).
        make_controller: ``make_controller(plan, section, *, delay_step_s) -> Diagram`` whose
            inputs are station ports of the same names (``delay_step_s``: the plant's step).
        ports: ``ports(station, controller) -> RobotPorts``: what the simulation layer logs.
        metrics: ``metrics(plan, section, trace, info) -> dict`` of the robot's own metrics.
        window_metrics: ``window_metrics(plan, t_mid) -> dict`` added to each push's metrics.
        bus: ``bus(section, time_step) -> BusSpec``: its driver's LCM channels
            (:class:`~cewrite_drake.robots.bus.BusSpec`; ``time_step`` the plant's step).
        decode: Algorithm 2 for this robot, ``decode(cost, settings, progress=...)``, or None.
        monitors: ``monitors(ports, plan, section, checks) -> list[Monitor]``: the robot's own
            physical checks (:class:`~cewrite_drake.robots.base.Monitor`), with ``ports`` its
            :class:`~cewrite_drake.robots.base.RobotPorts` and ``checks`` the scenario's
            :class:`~.scenario.Checks`; the runner adds the shared ones.
        plan_text: ``plan_text(section, layout, *, settle_s, text) -> plan`` of a laid-out text
            (strokes and pen-up transits, ``cewrite write``), or None: the robot writes no texts.
    """

    name: str
    section: type
    plan: Callable
    make_station: Callable
    make_controller: Callable
    ports: Callable
    metrics: Callable
    window_metrics: Callable
    bus: Callable
    decode: Callable | None = None
    monitors: Callable = no_monitors
    plan_text: Callable | None = None


DRIVERS = (
    RobotDriver("kuka", KukaRobot, plan_kuka, make_kuka_station, make_kuka_controller, kuka_ports,
                kuka_metrics.kuka_metrics, kuka_metrics.window_metrics, kuka_bus, monitors=kuka_checks.kuka_monitors,
                plan_text=plan_kuka_text),
    RobotDriver("allegro", AllegroRobot, plan_allegro, make_allegro_station, make_allegro_controller, allegro_ports,
                allegro_metrics.allegro_metrics, allegro_metrics.window_metrics, allegro_bus, decode=decode_allegro,
                monitors=allegro_checks.allegro_monitors),
)


def driver_for(section) -> RobotDriver:
    """The driver of a scenario's ``robot`` section (by its type)."""
    for driver in DRIVERS:
        if isinstance(section, driver.section):
            return driver
    raise TypeError(f"no robot driver for {type(section).__name__}")


def driver_named(name: str) -> RobotDriver | None:
    """The driver called ``name``, or None."""
    return next((d for d in DRIVERS if d.name == name), None)
