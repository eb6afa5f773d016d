"""The controller and the station in two processes, over an LCM bus, as on a real robot.

* :func:`serve_station` (``cewrite station``): the station alone (plant, driver, sensors, pushes,
  logs, checks) at real-time pace. Every status period it publishes its driver's status
  messages and applies the newest command it has received; a command older than
  :data:`COMMAND_EXPIRY_S` is dropped, as the real driver's command expiry does (the arm then gets
  zero torque beyond its gravity compensation). It waits for the first command before its clock
  starts (publishing the status at t = 0 meanwhile) and stops, non-zero, once no command has come
  for ``command_timeout_s``.
* :func:`run_controller` (``cewrite simulate --set robot.interface=lcm``): the controller alone,
  driven by the status messages of whatever answers on the bus (that station, or a real iiwa
  behind ``drake-iiwa-driver`` in torque-only mode): each status is fed to the controller
  Diagram's input ports, the Diagram advanced to that status's time, its command published with
  the status's time stamp. With no status for :data:`STATUS_SILENCE_S` it holds its last command
  (a status or two may be late), then commands zero torque and stops, non-zero, naming the silence
  and the time.

A message that does not decode, or has the wrong size, is counted and ignored. Everything else
a run does (metrics, checks, trace) is the in-process runner's: the station's process measures
the truth, the controller's process its own signals and the bus (ticks, missed statuses, late
answers, jitter).

A ``DrakeLcm`` subscription holds one unhandled message: one that arrives while another waits
is dropped unseen, so each loop handles the bus at every plant step (the station) or as soon as
it has answered (the controller), and counts what it missed.

The two loops own their LCM inbox (:class:`Inbox`), the one mutable object outside a Context:
it is the bus's mailbox, filled by ``DrakeLcm`` callbacks as Drake's own ``LcmSubscriberSystem``
keeps its received message; each loop copies the newest message into the Diagram's inputs at a
tick.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from ..errors import DivergenceError, UserError
from ..numerics.threads import one_blas_thread
from ..robots.bus import BusSpec, utime
from .diagram import build_writing_diagram, graphviz
from .robots import driver_for
from .runner import (
    SimulationResult,
    check_bounds,
    check_plan,
    divergence_check,
    first_sentence,
    measure,
    start_simulator,
)
from .scenario import WritingScenario

#: A command older than this (its time stamp against the station's clock) is dropped [s].
COMMAND_EXPIRY_S = 0.05
#: A controller that has heard no status for this long stops commanding [s].
STATUS_SILENCE_S = 0.05
#: How long each side waits for the other to appear [s] (``--wait-s``).
DEFAULT_START_TIMEOUT_S = 30.0
#: How long the station runs on without any command before it stops [s].
DEFAULT_COMMAND_TIMEOUT_S = 1.0
#: How long the station repeats its last status after its end [s].
LINGER_S = 0.1
#: The longest a loop sleeps at once [s]: it stays responsive to the bus and to signals.
SLICE_S = 0.002


class BusSilence(DivergenceError):
    """The other side of the bus went quiet: the simulated time, the channel and how long."""

    def __init__(self, t: float, channel: str, seconds: float, what: str):
        super().__init__(t, "bus_silence", f"no {what} on {channel} for {1e3 * seconds:.0f} ms")
        self.channel = channel


#: How many recent messages of a channel the inbox keeps (a command answers a status by its stamp).
HISTORY = 64


@dataclass
class Inbox:
    """The recent valid messages of each subscribed channel.

    Attributes:
        latest: channel -> (utime [us], values: port name -> array) of its newest valid message.
        recent: channel -> {utime: values} of its last :data:`HISTORY` valid messages.
        malformed: messages that did not decode or had the wrong size (ignored).
        count: valid messages received.
    """

    latest: dict = field(default_factory=dict)
    recent: dict = field(default_factory=dict)
    malformed: int = 0
    count: int = 0

    def subscribe(self, lcm: DrakeLcm, channels) -> None:
        """Subscribe ``lcm`` to each :class:`~cewrite_drake.robots.bus.Channel` of ``channels``."""
        for channel in channels:
            self.recent[channel.name] = {}
            lcm.Subscribe(channel.name, lambda data, c=channel: self.receive(c, data))

    def receive(self, channel, data: bytes) -> None:
        """Decode one message of ``channel`` (a malformed one is counted and ignored)."""
        try:
            stamp, values = channel.decode(data)
        except ValueError:
            self.malformed += 1
            return
        self.latest[channel.name] = (stamp, values)
        recent = self.recent[channel.name]
        recent[stamp] = values
        if len(recent) > HISTORY:
            del recent[min(recent)]
        self.count += 1

    def at_or_before(self, name: str, stamp: int):
        """``(utime, values)`` of the newest message of ``name`` stamped at or before ``stamp`` [us],
        or None."""
        older = [s for s in self.recent.get(name, ()) if s <= stamp]
        return (max(older), self.recent[name][max(older)]) if older else None


def open_bus(scenario: WritingScenario, *, allow_network: bool) -> DrakeLcm:
    """The robot's LCM bus of ``scenario`` (refused before anything starts if it may leave the
    machine without ``allow_network``)."""
    params = scenario.lcm_params(allow_network=allow_network)
    try:
        return DrakeLcm(params)
    except RuntimeError as e:
        raise UserError(f"cannot open the LCM bus {scenario.robot.lcm_bus!r} ({params.lcm_url}): "
                        f"{str(e).strip().splitlines()[0]}") from None


def check_period(spec: BusSpec, scenario: WritingScenario) -> None:
    """Raise :class:`UserError` for a status period the loops cannot meet or that is no multiple of
    the plant's step."""
    h = scenario.plant_config.time_step
    steps = spec.period_s / h
    if spec.period_s < 5e-4:
        raise UserError(f"robot status period {1e3 * spec.period_s:g} ms is shorter than a controller over "
                        "LCM can meet here (at least 0.5 ms; FRI's is 1 ms)")
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        raise UserError(f"robot status period {1e3 * spec.period_s:g} ms must be a multiple of the plant's "
                        f"time step ({1e3 * h:g} ms)")


def pace(wall0: float, t: float, rate: float, lcm: DrakeLcm) -> None:
    """Wait until the wall clock reaches ``wall0 + t / rate`` [s], handling the bus meanwhile
    (in slices of at most :data:`SLICE_S`)."""
    target = wall0 + t / rate
    while (left := target - time.perf_counter()) > 0:
        lcm.HandleSubscriptions(max(0, int(1e3 * min(left, SLICE_S))))


@dataclass
class StationRun:
    """What :func:`serve_station` measured of the bus (its ``metrics["bus"]``): commands received,
    ticks whose command was not the answer to the previous status (``late``: an older one applied)
    or had expired (zero torque applied), malformed messages, how long it waited for the controller."""

    commands: int = 0
    late_ticks: int = 0
    expired_ticks: int = 0
    malformed: int = 0
    waited_s: float = 0.0

    def as_dict(self, spec: BusSpec) -> dict:
        return {"interface": "lcm", "role": "station", "status_period_s": spec.period_s,
                "commands_received": self.commands, "ticks_with_late_command": self.late_ticks,
                "ticks_with_expired_command": self.expired_ticks, "malformed_messages": self.malformed,
                "waited_for_controller_s": self.waited_s}


def serve_station(scenario: WritingScenario, plan, *, meshcat=None, on_built=None, allow_network: bool = False,
                  start_timeout_s: float = DEFAULT_START_TIMEOUT_S,
                  command_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S, end_time: float | None = None,
                  max_steps: int | None = None) -> SimulationResult:
    """Run ``scenario``'s station alone over its LCM bus (see the module doc) and measure it as
    :func:`~.runner.run` does; ``metrics["bus"]`` holds the :class:`StationRun` counts.

    Raises:
        UserError: a bus that may leave the machine without ``allow_network``, a status period it
            cannot meet, no controller within ``start_timeout_s``.
        BusSilence: no command for ``command_timeout_s`` once it had started.
        DivergenceError: a physical check fired (or Drake stopped), with the simulated time.
    """
    if max_steps is not None:
        check_bounds(scenario, max_steps=max_steps)
    check_plan(scenario, plan)
    driver = driver_for(scenario.robot)
    spec = driver.bus(scenario.robot, scenario.plant_config.time_step)
    check_period(spec, scenario)
    lcm = open_bus(scenario, allow_network=allow_network)
    built = build_writing_diagram(scenario, plan, meshcat=meshcat, with_controller=False)
    if on_built is not None:
        on_built(built)
    commands = {name: built.diagram.GetInputPort(name) for name in spec.command.ports}
    zero = {name: np.zeros(port.size()) for name, port in commands.items()}
    simulator = start_simulator(built, scenario, inputs=zero)
    context = simulator.get_mutable_context()
    station = built.station.diagram
    station_context = station.GetMyContextFromRoot(context)
    status_ports = {p: station.GetOutputPort(p) for channel in spec.status for p in channel.ports}
    inbox = Inbox()
    inbox.subscribe(lcm, [spec.command])
    stats = StationRun()

    def apply(values):
        for name, port in commands.items():
            port.FixValue(context, values[name])

    def publish(t):
        values = {p: port.Eval(station_context) for p, port in status_ports.items()}
        for channel in reversed(spec.status):  # the main status last: it implies the others of its tick
            lcm.Publish(channel.name, channel.encode(utime(t), values))

    apply(zero)
    period = spec.period_s
    waited0 = time.perf_counter()
    while not inbox.latest:  # the controller answers the first status: then the clock starts
        if time.perf_counter() - waited0 > start_timeout_s:
            raise UserError(f"no command on {spec.command.name} within {start_timeout_s:g} s: start the controller "
                            f"('cewrite simulate ... --set robot.interface=lcm') on the bus {scenario.robot.lcm_bus!r}")
        publish(context.get_time())
        lcm.HandleSubscriptions(max(1, int(1e3 * period)))
    stats.waited_s = time.perf_counter() - waited0

    rate = scenario.simulator_config.target_realtime_rate or 1.0
    check = divergence_check(scenario, built, plan)
    t_final = scenario.end_time if end_time is None else min(float(end_time), scenario.end_time)
    t = t0 = context.get_time()
    next_check = t0 + scenario.checks.period_s
    wall0, cpu0 = time.perf_counter(), time.process_time()
    heard, seen = wall0, inbox.count
    h = scenario.plant_config.time_step
    with one_blas_thread():
        while t < t_final - 1e-12:
            # The command for the plant's step [t, t + h) is the answer to the newest status sent
            # at or before t - h (at the first step, the one at t): the controller has the plant
            # step after its status to answer, and its command acts one step after the state it
            # read. Where that status was sent at t - h, wait for its answer until this step's end
            # in wall time; then take the newest older one (a late step).
            wanted = utime(max(t - h, t0))
            due = round((1e-6 * wanted - t0) / period, 6).is_integer()
            deadline = wall0 + (t - t0 + h) / rate
            lcm.HandleSubscriptions(0)  # (also when behind real time: then the deadline has passed)
            while due and ((answer := inbox.at_or_before(spec.command.name, wanted)) is None or answer[0] < wanted):
                if time.perf_counter() >= deadline:
                    break
                lcm.HandleSubscriptions(max(0, int(1e3 * min(deadline - time.perf_counter(), SLICE_S))))
            answer = inbox.at_or_before(spec.command.name, wanted) or inbox.latest[spec.command.name]
            now = time.perf_counter()
            if inbox.count != seen:
                heard, seen = now, inbox.count
            elif now - heard > command_timeout_s:
                raise BusSilence(t, spec.command.name, now - heard, "command")
            stamp, values = answer
            if due and stamp < wanted:
                stats.late_ticks += 1
            if t - 1e-6 * stamp > COMMAND_EXPIRY_S:  # the driver's command expiry: gravity only
                apply(zero)
                stats.expired_ticks += 1
            else:
                apply(values)
            try:
                simulator.AdvanceTo(min(t + h, t_final))
            except RuntimeError as e:
                raise DivergenceError(context.get_time(), "drake", f"Drake stopped: {first_sentence(e)}") from None
            t = context.get_time()
            if t >= next_check - 1e-12:
                next_check += scenario.checks.period_s
                try:
                    check(t, context)
                except DivergenceError:
                    # A check that fires while the commands have expired names their silence:
                    # with no controller the arm only holds its weight (the pen may leave the paper).
                    if t - 1e-6 * stamp > COMMAND_EXPIRY_S:
                        raise BusSilence(t, spec.command.name, t - 1e-6 * stamp, "fresh command") from None
                    raise
            if round((t - t0) / period, 6).is_integer():
                publish(t)
            pace(wall0, t - t0, rate, lcm)
    # The last status again for a while: a controller that lost it (a DrakeLcm subscription keeps
    # one unhandled message) still reaches the end instead of waiting into its silence.
    linger_end = time.perf_counter() + LINGER_S
    while time.perf_counter() < linger_end:
        publish(t)
        lcm.HandleSubscriptions(max(1, int(1e3 * min(period, SLICE_S))))
    stats.commands, stats.malformed = inbox.count, inbox.malformed
    return measure(built, scenario, plan, context, wall=time.perf_counter() - wall0, cpu=time.process_time() - cpu0,
                   extra={"bus": stats.as_dict(spec)})


def bus_timing(arrivals, responses, stamps, period: float) -> dict:
    """The controller's view of the bus: ``arrivals`` (N,) wall-clock times a new status came [s],
    ``responses`` (N,) seconds from its arrival to the command sent, ``stamps`` (N,) its time [s].

    Returns ``statuses`` N, ``missed_statuses`` (status periods with none: gaps in the stamps),
    ``late_ticks`` (a command sent more than a period after its status), ``jitter_ms`` (standard
    deviation of the arrival intervals), ``max_interval_ms``, ``response_ms_p50`` / ``_p99`` /
    ``_max``."""
    arrivals, responses, stamps = (np.asarray(a, dtype=float) for a in (arrivals, responses, stamps))
    gaps = np.round(np.diff(stamps) / period) - 1 if len(stamps) > 1 else np.zeros(0)
    intervals = np.diff(arrivals) * 1e3
    return {
        "statuses": int(len(stamps)),
        "missed_statuses": int(np.maximum(gaps, 0).sum()),
        "late_ticks": int(np.sum(responses > period)),
        "jitter_ms": float(intervals.std()) if len(intervals) > 1 else 0.0,
        "max_interval_ms": float(intervals.max()) if len(intervals) else 0.0,
        "response_ms_p50": float(np.percentile(responses, 50) * 1e3) if len(responses) else 0.0,
        "response_ms_p99": float(np.percentile(responses, 99) * 1e3) if len(responses) else 0.0,
        "response_ms_max": float(responses.max() * 1e3) if len(responses) else 0.0,
    }


def run_controller(scenario: WritingScenario, plan, *, allow_network: bool = False,
                   start_timeout_s: float = DEFAULT_START_TIMEOUT_S, end_time: float | None = None) -> SimulationResult:
    """Run ``scenario``'s controller alone against whatever answers on its LCM bus (see the
    module doc). Its trace holds the controller's own outputs at ``log_period_s`` (``time`` and
    each output port, ``.`` in its name as ``_``: ``iiwa_torque``, ``impedance_force``, ...); its
    metrics the bus's timing (:func:`bus_timing`) and counts under ``bus``.

    Raises:
        UserError: a bus that may leave the machine without ``allow_network``, a status period it
            cannot meet, no status within ``start_timeout_s``.
        BusSilence: no status for :data:`STATUS_SILENCE_S` once it had started (after holding the
            last command that long and then commanding zero torque).
    """
    check_plan(scenario, plan)
    driver = driver_for(scenario.robot)
    spec = driver.bus(scenario.robot, scenario.plant_config.time_step)
    check_period(spec, scenario)
    lcm = open_bus(scenario, allow_network=allow_network)
    builder = DiagramBuilder()
    controller = builder.AddSystem(driver.make_controller(plan, scenario.robot,
                                                          delay_step_s=scenario.plant_config.time_step))
    inputs = {}
    for i in range(controller.num_input_ports()):
        name = controller.get_input_port(i).get_name()
        inputs[name] = builder.ExportInput(controller.get_input_port(i), name)
    loggers = {}
    for i in range(controller.num_output_ports()):
        port = controller.get_output_port(i)
        logger = builder.AddNamedSystem(f"{port.get_name()}_log", VectorLogSink(port.size(), scenario.log_period_s))
        builder.Connect(port, logger.get_input_port())
        loggers[port.get_name().replace(".", "_")] = logger
    (command_name,) = spec.command.ports
    builder.ExportOutput(controller.GetOutputPort(command_name), command_name)
    diagram = builder.Build()
    diagram.set_name(f"{driver.name}_controller")
    channels = [c for c in spec.status if any(p in inputs for p in c.ports)]
    main = spec.status[0].name
    inbox = Inbox()
    inbox.subscribe(lcm, channels)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    command_port = diagram.GetOutputPort(command_name)

    def feed():
        for channel in channels:
            _, values = inbox.latest[channel.name]
            for p in channel.ports:
                if p in inputs:
                    diagram.GetInputPort(p).FixValue(context, values[p])

    def send(stamp, values):
        lcm.Publish(spec.command.name, spec.command.encode(stamp, values))

    waited0 = time.perf_counter()
    while len(inbox.latest) < len(channels):
        if time.perf_counter() - waited0 > start_timeout_s:
            missing = ", ".join(c.name for c in channels if c.name not in inbox.latest)
            raise UserError(f"no status on {missing} within {start_timeout_s:g} s: start the station "
                            f"('cewrite station ...') or the robot's driver on the bus {scenario.robot.lcm_bus!r}")
        lcm.HandleSubscriptions(int(1e3 * SLICE_S))
    waited = time.perf_counter() - waited0
    first = inbox.latest[main][0]
    feed()
    context.SetTime(0.0)
    simulator.Initialize()
    period = spec.period_s
    t_final = scenario.end_time if end_time is None else min(float(end_time), scenario.end_time)
    arrivals, responses, stamps = [], [], []
    last_stamp, held = None, None
    wall0, cpu0 = time.perf_counter(), time.process_time()
    heard = sent = wall0
    t = 0.0
    with one_blas_thread():
        while True:
            stamp = inbox.latest[main][0]
            now = time.perf_counter()
            if stamp != last_stamp:
                heard = now
                t = 1e-6 * (stamp - first)
                feed()
                # The tick at t (its events run as the simulator leaves t): the controller's
                # update reads this status; its command is the output after it.
                simulator.AdvanceTo(t + 0.5 * period)
                held = {command_name: command_port.Eval(context)}
                send(stamp, held)
                sent = time.perf_counter()
                arrivals.append(now)
                responses.append(time.perf_counter() - now)
                stamps.append(t)
                last_stamp = stamp
                if t >= t_final - 1e-9:
                    break
            elif now - heard > STATUS_SILENCE_S:
                send(last_stamp, {command_name: np.zeros(command_port.size())})  # zero torque: the driver keeps gravity
                raise BusSilence(t, main, now - heard, "status")
            elif now - sent >= period:  # a late status: hold the last command (its stamp, so it expires)
                send(last_stamp, held)
                sent = now
            lcm.HandleSubscriptions(int(1e3 * SLICE_S))
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    trace = {}
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        trace.setdefault("time", log.sample_times().copy())
        trace[name] = log.data().T.copy()
    metrics = {"robot": driver.name, "sim_seconds": t, "wall_seconds": wall, "cpu_seconds": cpu,
               "realtime_factor": t / wall if wall > 0 else float("nan"),
               "bus": {"interface": "lcm", "role": "controller", "status_period_s": period,
                       "waited_for_station_s": waited, "malformed_messages": inbox.malformed,
                       **bus_timing(arrivals, responses, stamps, period)}}
    return SimulationResult(scenario=scenario, plan=plan, trace=trace, metrics=metrics,
                            diagram_dot=graphviz(diagram))
