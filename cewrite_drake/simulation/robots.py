"""The registry of robots: the scenario's typed ``robot:`` section -> the robot package's functions.

This is the one place that knows both robots; the diagram builder, the runner and the CLI
dispatch through it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..robots.allegro import checks as allegro_checks
from ..robots.allegro import metrics as allegro_metrics
from ..robots.allegro import station as allegro_station
from ..robots.allegro.config import AllegroRobot
from ..robots.allegro.decoding import decode_allegro, plan_allegro
from ..robots.base import no_monitors
from ..robots.kuka import checks as kuka_checks
from ..robots.kuka import metrics as kuka_metrics
from ..robots.kuka import station as kuka_station
from ..robots.kuka.config import KukaRobot
from ..robots.kuka.design import plan_kuka


@dataclass(frozen=True)
class RobotDriver:
    """What the simulation layer calls for one robot type.

    Attributes:
        name: the robot's name (``metrics.json``'s ``robot``, ``cewrite decode --robot``).
        section: its scenario section type (the YAML tag ``!<type name>``).
        plan: ``plan(section, letter, *, seed, settle_s, writing_s, progress) -> plan`` (the plan
            has a ``letter`` :class:`~cewrite_drake.robots.base.LetterPlan`).
        add_models: ``add_models(plant, plan) -> models`` before ``Finalize``.
        add_systems: ``add_systems(builder, plant, scene_graph, models, plan, section) -> (RobotPorts, info)``.
        metrics: ``metrics(plan, section, trace, info) -> dict`` of the robot's own metrics.
        window_metrics: ``window_metrics(plan, t_mid) -> dict`` added to each push's metrics.
        decode: Algorithm 2 for this robot, ``decode(cost, settings, progress=...)``, or None.
        monitors: ``monitors(ports, plan, section, checks) -> list[Monitor]``: the robot's own
            physical checks (:class:`~cewrite_drake.robots.base.Monitor`), with ``ports`` its
            :class:`~cewrite_drake.robots.base.RobotPorts` and ``checks`` the scenario's
            :class:`~.scenario.Checks`; the runner adds the shared ones.
    """

    name: str
    section: type
    plan: Callable
    add_models: Callable
    add_systems: Callable
    metrics: Callable
    window_metrics: Callable
    decode: Callable | None = None
    monitors: Callable = no_monitors


DRIVERS = (
    RobotDriver("kuka", KukaRobot, plan_kuka, kuka_station.add_models, kuka_station.add_systems,
                kuka_metrics.kuka_metrics, kuka_metrics.window_metrics, monitors=kuka_checks.kuka_monitors),
    RobotDriver("allegro", AllegroRobot, plan_allegro, allegro_station.add_models, allegro_station.add_systems,
                allegro_metrics.allegro_metrics, allegro_metrics.window_metrics, decode=decode_allegro,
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
