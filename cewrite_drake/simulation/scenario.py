"""The one writing scenario: a typed dataclass of Drake's config structs and ours.

A scenario is YAML loaded with Drake's ``yaml_load_typed`` (unknown keys and wrong types are
errors). The ``robot:`` field is a typed union chosen by the YAML tag, ``!KukaRobot`` or
``!AllegroRobot``; every other field means the same for both robots. Times are simulated
seconds: the robot settles for ``timing.settle_s``, writes for ``timing.writing_s`` and holds
the end point for ``timing.hold_s``. Paths inside a scenario resolve relative to its file.

Scenarios that ship with the package are found by name (``cewrite scenarios`` lists them);
``--set key.sub=value`` overrides are YAML values merged into the file's tree before the typed
load, so they are checked like the file.
"""

# (No "from __future__ import annotations": yaml_load_typed reads the dataclass field types.)

import dataclasses
import functools
import math
import typing
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Union

from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.lcm import DrakeLcmParams
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder

from ..errors import UserError
from ..files import quote
from ..learning.letters import MAX_SEED, LetterSource
from ..robots.allegro.config import AllegroRobot
from ..robots.interface import LOOPBACK_URL, check_bus
from ..robots.kuka.config import KukaRobot
from ..yamltext import check_unique_keys, read_yaml_text

DIRECTIONS = ("normal", "tangent", "fixed")
PROFILES = ("constant", "gaussian")
#: The package holding the shipped scenario files (the repository's ``diagrams/``).
SCENARIO_PACKAGE = "cewrite_drake.scenarios"
#: The slowest pacing a run may ask for (``simulator_config.target_realtime_rate``; 0: none):
#: 100 times slower than real time (1e-6 made an 11 s run take four months).
MIN_REALTIME_RATE = 0.01


@dataclass
class Timing:
    """The run's clock [s]: settle at the start point, write the letter, hold the end point."""

    settle_s: float = 0.5
    writing_s: float = 10.0
    hold_s: float = 0.5

    @property
    def end_s(self) -> float:
        return self.settle_s + self.writing_s + self.hold_s


@dataclass
class Push:
    """A push on the pen during a time window.

    Attributes:
        window: [t0, t1] simulated seconds.
        direction: ``normal`` / ``tangent`` (of the reference at the current time, in the writing
            plane) or ``fixed`` (``vector``, world frame).
        vector: (3,) world direction for ``fixed`` (normalised).
        magnitude_N: force [N] (constant profile) or its standard deviation (gaussian profile).
        profile: ``constant`` or ``gaussian`` (N(0, magnitude^2) drawn per Context from the
            scenario's seed, held for ``hold_s``).
        hold_s: sample-and-hold period of the gaussian profile [s].
    """

    window: list[float] = field(default_factory=lambda: [0.0, 0.0])
    direction: str = "normal"
    vector: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    magnitude_N: float = 5.0
    profile: str = "constant"
    hold_s: float = 0.01


@dataclass
class Checks:
    """When a run counts as diverged (it then stops with the simulated time).

    Every check has a name (in the error message): ``finite_state``, ``joint_limits``,
    ``joint_velocity``, ``pen_depth``, ``pen_lift``, ``coverage`` (at the end) for both robots, and the robot's own
    (KUKA: ``pen_force``; Allegro: ``joint_tracking``, and with the physical pen
    ``pen_dropped``, ``fingertip_contact``); see :func:`cewrite_drake.simulation.runner.divergence_check`.

    Attributes:
        period_s: how often the checks run [s].
        limit_margin_rad: how far a joint may go past its position limit [rad] (``joint_limits``).
        velocity_limit_scale: a joint may move up to this times its model's velocity limit
            (``joint_velocity``; the iiwa's rated 1.3-2.4 rad/s, the Allegro's 7 rad/s). The
            shipped runs stay below 0.14 of the limits (G: 0.13, e: 0.02), but short test runs
            write a 10 cm G in 0.6, 0.3 or 0.1 s (2.0, 2.5, 3.8 times the limit); an unstable
            controller goes far past (an Allegro PD at kp = 1e9: 23 times). So 10: no robot
            moves like that, and any writing that a test compresses still runs.
        max_lift_s: longest time the pen may be off the paper [s] (``pen_lift``); the pen is
            meant to touch it the whole run (settle, writing and hold alike).
        lift_height_m: pen-tip height over the paper that counts as off it [m].
        max_depth_m: deepest the pen tip may be below the paper's surface [m] (``pen_depth``;
            the KUKA's 2 N pen sits 0.1-0.3 mm deep, a 20 N one 2 mm).
        pen_force_band_N: largest departure of the pen's normal force from the robot's set point
            [N] (``pen_force``, robots that press a physical pen).
        pen_force_window_s: how long the force may stay outside that band [s].
        pen_drop_m: how far the Allegro's physical pen may move in the grasp (its tip in the pads'
            virtual frame) before it counts as dropped [m] (``pen_dropped``; rolling moves it up
            to ~10 mm over the shipped "e").
        contact_loss_s: how long a pad of the Allegro's physical grasp may lose the pen [s]
            (``fingertip_contact``).
        coverage_tolerance_m: in-plane distance within which a point of the reference counts as
            written [m] (the ``coverage`` metric).
        min_coverage: the least ``coverage`` a run that reached the end of the writing may have
            (``coverage``, checked once at the end: a pen that stood still or wrote less than this
            part of the letter stops the run there; the shipped G, pushed, covers 98 % within
            2 mm, the e 100 %; a 10 mm letter under a 0.2 N gaussian push 71 %); 0 switches it off.
    """

    period_s: float = 0.01
    limit_margin_rad: float = 0.05
    velocity_limit_scale: float = 10.0
    max_lift_s: float = 0.25
    lift_height_m: float = 0.002
    max_depth_m: float = 0.005
    pen_force_band_N: float = 5.0
    pen_force_window_s: float = 0.1
    pen_drop_m: float = 0.02
    contact_loss_s: float = 0.1
    coverage_tolerance_m: float = 0.002
    min_coverage: float = 0.5


@dataclass
class Recording:
    """The Meshcat recording (``recording.html``) and its camera.

    Attributes:
        enabled: record the run.
        publish_period_s: how often poses and ink are drawn [s].
        camera_distance_m: distance of the camera from the letter's centre [m]; 0: four times
            the letter's size, so the letter fills the view for either robot.
    """

    enabled: bool = True
    publish_period_s: float = 0.02
    camera_distance_m: float = 0.0


@dataclass
class Seeds:
    """The seeds of a run by purpose; -1: the scenario's ``random_seed``. (The letter's encoding
    seed is ``letter.seed``, beside its other encoding settings.)

    Attributes:
        decoding: the on-the-fly decoding's CEM (Algorithm 2) of a robot that decodes.
        simulation: every random draw in the diagram (gaussian pushes, sensor noise, biases):
            Drake's ``SetRandomContext`` with ``RandomGenerator(seed)``.
    """

    decoding: int = -1
    simulation: int = -1


@dataclass
class WritingScenario:
    """One writing run, for either robot.

    Attributes:
        letter: the letter's cost model (file or LASA shape encoded on the fly).
        timing: settle, writing and hold durations [s].
        random_seed: the default of every seed (``letter.seed``, ``seeds.decoding``,
            ``seeds.simulation``) that is -1; 0 to :data:`~cewrite_drake.learning.letters.MAX_SEED`.
        seeds: the seeds by purpose (:class:`Seeds`); read them as :attr:`encoding_seed`,
            :attr:`decoding_seed`, :attr:`simulation_seed`.
        plant_config: Drake's ``MultibodyPlantConfig`` (time step, contact model).
        simulator_config: Drake's ``SimulatorConfig`` (target real-time rate, ...).
        log_period_s: period of the logged signals [s].
        perturbations: pushes on the pen.
        checks: divergence checks.
        recording: the Meshcat recording.
        lcm_buses: the LCM buses by name (Drake's ``DrakeLcmParams``: ``lcm_url``,
            ``channel_suffix``); ``default`` is loopback multicast with ``ttl=0``. A robot with
            ``interface: lcm`` talks on its ``lcm_bus``.
        robot: the robot and its own settings (``!KukaRobot`` or ``!AllegroRobot``).
    """

    letter: LetterSource = field(default_factory=LetterSource)
    timing: Timing = field(default_factory=Timing)
    random_seed: int = 0
    seeds: Seeds = field(default_factory=Seeds)
    plant_config: MultibodyPlantConfig = field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.001, contact_model="point", discrete_contact_approximation="lagged"
        )
    )
    simulator_config: SimulatorConfig = field(default_factory=SimulatorConfig)
    log_period_s: float = 0.005
    perturbations: list[Push] = field(default_factory=list)
    checks: Checks = field(default_factory=Checks)
    recording: Recording = field(default_factory=Recording)
    lcm_buses: typing.Mapping[str, DrakeLcmParams] = field(
        default_factory=lambda: {"default": DrakeLcmParams(lcm_url=LOOPBACK_URL)})
    robot: Union[KukaRobot, AllegroRobot] = field(default_factory=KukaRobot)

    @property
    def robot_name(self) -> str:
        return "kuka" if isinstance(self.robot, KukaRobot) else "allegro"

    @property
    def end_time(self) -> float:
        """Simulated seconds of the whole run."""
        return self.timing.end_s

    def _seed(self, value: int) -> int:
        return self.random_seed if value < 0 else value

    @property
    def encoding_seed(self) -> int:
        """The seed of the letter's on-the-fly encoding (``letter.seed``, else ``random_seed``)."""
        return self._seed(self.letter.seed)

    @property
    def decoding_seed(self) -> int:
        """The seed of an on-the-fly decoding (``seeds.decoding``, else ``random_seed``)."""
        return self._seed(self.seeds.decoding)

    @property
    def simulation_seed(self) -> int:
        """The seed of the diagram's random draws (``seeds.simulation``, else ``random_seed``):
        pushes, sensor noise, biases. Robot packages seed their draws from this one."""
        return self._seed(self.seeds.simulation)

    def seeded_letters(self) -> "WritingScenario":
        """A copy whose letters (``letter`` and any :class:`LetterSource` of the robot's, e.g. the
        KUKA's ``weights_from``) carry their encoding seed explicitly (-1 resolved)."""
        def seeded(src):
            return dataclasses.replace(src, seed=self._seed(src.seed))

        robot = self.robot
        changes = {f.name: seeded(getattr(robot, f.name)) for f in dataclasses.fields(robot)
                   if isinstance(getattr(robot, f.name), LetterSource)}
        return dataclasses.replace(self, letter=seeded(self.letter), robot=dataclasses.replace(robot, **changes))

    def validate(self, where: str = "scenario") -> None:
        """Raise :class:`UserError` naming the first bad value."""
        self.letter.validate(f"{where}: letter")
        if not self.letter.given and not (isinstance(self.robot, AllegroRobot) and self.robot.trajectory):
            raise UserError(f"{where}: letter needs an 'artifact' path or a 'shape' name")
        if not isinstance(self.random_seed, int) or not 0 <= self.random_seed <= MAX_SEED:
            raise UserError(f"{where}: random_seed must be an integer from 0 to {MAX_SEED} (2^32 - 1: Drake's "
                            f"RandomGenerator), got {quote(self.random_seed)}")
        for name in ("decoding", "simulation"):
            value = getattr(self.seeds, name)
            if not isinstance(value, int) or not -1 <= value <= MAX_SEED:
                raise UserError(f"{where}: seeds.{name} must be -1 (random_seed) or an integer from 0 to {MAX_SEED}, "
                                f"got {quote(value)}")
        numbers = {
            "timing.settle_s": (self.timing.settle_s, False), "timing.writing_s": (self.timing.writing_s, True),
            "timing.hold_s": (self.timing.hold_s, False), "log_period_s": (self.log_period_s, True),
            "plant_config.time_step": (self.plant_config.time_step, True),
            "checks.period_s": (self.checks.period_s, True), "checks.limit_margin_rad": (self.checks.limit_margin_rad, False),
            "checks.max_lift_s": (self.checks.max_lift_s, True), "checks.lift_height_m": (self.checks.lift_height_m, True),
            "checks.velocity_limit_scale": (self.checks.velocity_limit_scale, True),
            "checks.max_depth_m": (self.checks.max_depth_m, True),
            "checks.pen_force_band_N": (self.checks.pen_force_band_N, True),
            "checks.pen_force_window_s": (self.checks.pen_force_window_s, False),
            "checks.pen_drop_m": (self.checks.pen_drop_m, True), "checks.contact_loss_s": (self.checks.contact_loss_s, False),
            "checks.coverage_tolerance_m": (self.checks.coverage_tolerance_m, True),
            "checks.min_coverage": (self.checks.min_coverage, False),
            "recording.publish_period_s": (self.recording.publish_period_s, True),
            "recording.camera_distance_m": (self.recording.camera_distance_m, False),
        }
        for name, (value, strict) in numbers.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and (value > 0 if strict else value >= 0)):
                kind = "positive" if strict else "non-negative"
                raise UserError(f"{where}: {name} must be a finite {kind} number, got {value}")
        self._validate_run(where)
        if self.checks.min_coverage > 1:
            raise UserError(f"{where}: checks.min_coverage is a fraction in [0, 1], got {self.checks.min_coverage}")
        if self.recording.publish_period_s < self.plant_config.time_step:
            raise UserError(
                f"{where}: recording.publish_period_s ({self.recording.publish_period_s:g} s) must be at least "
                f"plant_config.time_step ({self.plant_config.time_step:g} s)"
            )
        for i, p in enumerate(self.perturbations):
            tag = f"{where}: perturbations[{i}]"
            for name in ("window", "vector", "magnitude_N", "hold_s"):
                value = getattr(p, name)
                if not all(math.isfinite(v) for v in (value if isinstance(value, list) else [value])):
                    raise UserError(f"{tag}.{name} must be finite, got {value}")
            w = p.window
            if len(w) != 2 or not w[0] < w[1]:
                raise UserError(f"{tag}: window must be [t0, t1] with t0 < t1, got {w}")
            if w[0] < 0 or w[1] > self.end_time:
                raise UserError(f"{tag}: window {w} lies outside the horizon [0, {self.end_time:g}] s")
            if p.direction not in DIRECTIONS:
                raise UserError(f"{tag}: direction must be one of {', '.join(DIRECTIONS)}, got {p.direction!r}")
            if p.direction == "fixed":
                if len(p.vector) != 3:
                    raise UserError(f"{tag}: vector must be a non-zero [x, y, z]")
                # Normalised as v / |v|: |v|^2 must be a finite, non-zero double, else the push
                # would silently become zero or NaN.
                squared = sum(v * v for v in p.vector)
                if not (0 < squared < math.inf):
                    raise UserError(f"{tag}: vector {p.vector} cannot be normalised: give a non-zero direction "
                                    f"with entries between 1e-150 and 1e150, e.g. [0, 0, -1]")
            if p.profile not in PROFILES:
                raise UserError(f"{tag}: profile must be one of {', '.join(PROFILES)}, got {p.profile!r}")
            if p.magnitude_N < 0 or p.hold_s <= 0:
                raise UserError(f"{tag}: need magnitude_N >= 0 and hold_s > 0")
        self.robot.validate(f"{where}: robot")
        if isinstance(self.robot, AllegroRobot):  # its sensing against the run's step and length
            self.robot.check_run(time_step=self.plant_config.time_step, end_time=self.end_time, where=f"{where}: robot")
        for name, params in self.lcm_buses.items():
            check_bus(name, params, allow_network=True, where=where)  # the network: by the command line's flag
        if self.robot.lcm_bus not in self.lcm_buses:
            raise UserError(f"{where}: robot.lcm_bus {self.robot.lcm_bus!r} is none of the lcm_buses "
                            f"({', '.join(self.lcm_buses) or 'none'})")

    def _validate_run(self, where: str) -> None:
        """The clock, the checks' period and Drake's two config structs (after the numbers are
        known finite and positive)."""
        t, log = self.timing, self.log_period_s
        if t.writing_s < 2 * log or t.writing_s < self.plant_config.time_step:
            raise UserError(f"{where}: timing.writing_s ({t.writing_s:g} s) must hold at least two log samples "
                            f"(log_period_s {log:g} s) and one plant step ({self.plant_config.time_step:g} s): the "
                            "writing-time metrics need them")
        windows = {"checks.max_lift_s": self.checks.max_lift_s, "checks.pen_force_window_s": self.checks.pen_force_window_s,
                   "checks.contact_loss_s": self.checks.contact_loss_s}
        name, window = min(((k, v) for k, v in windows.items() if v > 0), key=lambda kv: kv[1],
                           default=("timing.writing_s", t.writing_s))
        if self.checks.period_s > min(window, t.writing_s):
            limit, limit_name = (window, name) if window <= t.writing_s else (t.writing_s, "timing.writing_s")
            raise UserError(f"{where}: checks.period_s ({self.checks.period_s:g} s) must be at most {limit_name} "
                            f"({limit:g} s): checked less often, the checks would miss what they watch")
        problem = _plant_config_problem(yaml_dump_typed(self.plant_config))
        if problem:
            raise UserError(f"{where}: plant_config: {problem}")
        sim = self.simulator_config
        schemes = GetIntegrationSchemes()
        if sim.integration_scheme not in schemes:
            raise UserError(f"{where}: simulator_config.integration_scheme must be one of {', '.join(schemes)}, "
                            f"got {quote(repr(sim.integration_scheme))}")
        for name in ("max_step_size", "accuracy"):
            value = getattr(sim, name)
            if not (math.isfinite(value) and value > 0):
                raise UserError(f"{where}: simulator_config.{name} must be a finite positive number, got {value}")
        if not (math.isfinite(sim.start_time) and sim.start_time == 0):
            raise UserError(f"{where}: simulator_config.start_time must be 0 (the scenario's clock starts there), "
                            f"got {sim.start_time}")
        rate = sim.target_realtime_rate
        if not (math.isfinite(rate) and (rate == 0 or rate >= MIN_REALTIME_RATE)):
            raise UserError(f"{where}: simulator_config.target_realtime_rate must be 0 (as fast as possible) or at "
                            f"least {MIN_REALTIME_RATE:g} (100 x slower than real time), got {rate}")

    def lcm_params(self, *, allow_network: bool = False) -> DrakeLcmParams:
        """The robot's bus (raises :class:`UserError` for one that may leave the machine without
        ``allow_network``)."""
        params = self.lcm_buses[self.robot.lcm_bus]
        check_bus(self.robot.lcm_bus, params, allow_network=allow_network)
        return params

    def resolved(self, base_dir) -> "WritingScenario":
        """A copy whose relative paths (artifacts, trajectory) are taken from ``base_dir``."""
        return dataclasses.replace(self, letter=self.letter.resolved(base_dir), robot=self.robot.resolved(base_dir))


@functools.lru_cache(maxsize=64)
def _plant_config_problem(config_yaml: str) -> str:
    """What Drake says of a ``MultibodyPlantConfig`` (as YAML) when it makes a plant of it (an
    unknown contact model, approximation, ...), or "". Once per distinct config: each plant made
    keeps memory (a sweep's driver checks every task's scenario)."""
    try:
        AddMultibodyPlant(yaml_load_typed(schema=MultibodyPlantConfig, data=config_yaml), DiagramBuilder())
    except Exception as e:  # noqa: BLE001 - Drake's own check of its strings
        return _first_line(e)
    return ""


# ----------------------------------------------------------------------------- loading


def shipped_scenarios() -> dict[str, Path]:
    """Name -> file of every scenario that ships with the package (``cewrite scenarios``)."""
    folder = Path(str(files(SCENARIO_PACKAGE)))
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def scenario_path(name_or_path) -> Path:
    """The file of a shipped scenario's name, or ``name_or_path`` itself if it is a file."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_scenarios()
    if str(name_or_path) in shipped:
        return shipped[str(name_or_path)]
    raise UserError(
        f"no scenario file or shipped scenario named {quote(repr(str(name_or_path)))}; shipped: {', '.join(shipped)}"
    )


#: Most values a scenario's YAML may expand to (aliases included): the shipped ones hold ~60.
MAX_YAML_VALUES = 100_000


def _first_line(e: Exception) -> str:
    lines = str(e).strip().splitlines()
    return quote(lines[0] if lines else type(e).__name__)


def _expanded_size(tree, memo=None) -> int:
    """How many values ``tree`` holds once its YAML aliases are expanded (shared nodes counted
    once per use, each computed once)."""
    memo = {} if memo is None else memo
    if not isinstance(tree, (dict, list)):
        return 1
    key = id(tree)
    if key not in memo:
        memo[key] = 0  # a node that contains itself counts once
        items = tree.values() if isinstance(tree, dict) else tree
        memo[key] = 1 + sum(_expanded_size(v, memo) for v in items)
    return memo[key]


def check_yaml_size(tree, where: str) -> None:
    """Raise :class:`UserError` if ``tree`` expands to more than :data:`MAX_YAML_VALUES` values
    (a YAML alias bomb: a few lines that expand to gigabytes)."""
    n = _expanded_size(tree)
    if n > MAX_YAML_VALUES:
        raise UserError(f"{where}: the YAML expands to {n:.3g} values (through aliases?), over the "
                        f"{MAX_YAML_VALUES} a scenario may hold")


def parse_override(text: str) -> tuple[list[str], object]:
    """``"a.b.c=value"`` -> (["a", "b", "c"], value parsed as YAML)."""
    key, eq, value = text.partition("=")
    parts = key.strip().split(".")
    if not eq or not all(parts):
        raise UserError(f"--set expects key.sub=value, got {quote(repr(text))}")
    try:
        parsed = yaml_load(data=f"value: {value}")["value"]
    except Exception as e:  # noqa: BLE001 - the user's YAML
        raise UserError(f"--set {quote(key)}: not a YAML value ({_first_line(e)})") from None
    check_unique_keys(f"value: {value}", f"--set {quote(key)}")
    check_yaml_size(parsed, f"--set {quote(key)}")
    return parts, parsed


def apply_overrides(tree: dict, overrides) -> dict:
    """``tree`` (a YAML mapping) with every ``key.sub=value`` of ``overrides`` set (new keys allowed:
    the typed load refuses the unknown ones)."""
    for text in overrides:
        parts, value = parse_override(text)
        node = tree
        for part in parts[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise UserError(f"--set {quote('.'.join(parts))}: {quote(repr(part))} is not a mapping")
            node = child
        node[parts[-1]] = value
    return tree


def _is_struct(schema) -> bool:
    return dataclasses.is_dataclass(schema) or hasattr(schema, "__fields__")


def check_structure(tree, schema=None, where: str = "scenario", prefix: str = "") -> None:
    """Raise :class:`UserError` where ``tree`` holds a scalar or a list for a section that is a
    mapping (Drake's typed load would read ``robot: allegro`` as a misplaced field).

    Follows the dataclass fields of ``schema`` (default: :class:`WritingScenario`), the robot union
    and lists of sections.
    """
    schema = WritingScenario if schema is None else schema
    if not isinstance(tree, dict):
        return
    hints = typing.get_type_hints(schema) if dataclasses.is_dataclass(schema) else {}
    for name, value in tree.items():
        kind = hints.get(name)
        key = f"{prefix}{name}"
        if kind is None:
            continue
        origin, args = typing.get_origin(kind), typing.get_args(kind)
        if value is None:
            if origin is Union or _is_struct(kind) or origin in (list, dict, typing.Mapping) \
                    or typing.get_origin(kind) is not None:
                raise UserError(f"{where}: '{key}' is null; give its section (or leave the key out for the default)")
            continue
        if origin is Union:
            if not isinstance(value, dict):
                tags = " or ".join(f"!{a.__name__}" for a in args)
                raise UserError(f"{where}: '{key}' must be a tagged section, e.g. '{key}: {tags.split(' or ')[-1]} {{...}}' ({tags})")
            chosen = next((a for a in args if f"!{a.__name__}" == value.get("_tag")), args[0])
            check_structure(value, chosen, where, f"{key}.")
        elif origin is list and args and _is_struct(args[0]):
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise UserError(f"{where}: '{key}' must be a list of mappings")
            for i, v in enumerate(value):
                check_structure(v, args[0], where, f"{key}[{i}].")
        elif _is_struct(kind):
            if not isinstance(value, dict):
                raise UserError(f"{where}: '{key}' must be a mapping of its fields, got {quote(repr(value))}")
            check_structure(value, kind, where, f"{key}.")


def _typed(tree: dict, where: str) -> WritingScenario:
    check_structure(tree, where=where)
    try:
        return yaml_load_typed(schema=WritingScenario, data=yaml_dump(tree))
    except Exception as e:  # noqa: BLE001 - unknown keys, wrong types: the user's YAML
        raise UserError(f"{where}: {_first_line(e)}") from None


def load_scenario(name_or_path, overrides=()) -> WritingScenario:
    """Load, override, validate and resolve a scenario (raises :class:`UserError` with one line).

    Relative paths in the file resolve from the file's folder; relative paths given as
    overrides resolve from the current folder (where the user typed them).
    """
    path = scenario_path(name_or_path)
    where = str(path)
    text = read_yaml_text(path, where)  # bounded before it is read; a key given twice is refused
    try:
        tree = yaml_load(data=text)
    except Exception as e:  # noqa: BLE001 - any YAML syntax error is the user's
        raise UserError(f"{where}: not valid YAML ({_first_line(e)})") from None
    if not isinstance(tree, dict):
        raise UserError(f"{where}: a scenario is a YAML mapping")
    check_yaml_size(tree, where)
    scenario = _typed(tree, where).resolved(path.resolve().parent)
    if overrides:
        base = yaml_dump_typed(scenario)
        try:
            scenario = _typed(apply_overrides(yaml_load(data=base), overrides), where).resolved(Path.cwd())
        except UserError:
            for text in overrides:  # name the override that breaks the file (Drake's message may not)
                try:
                    _typed(apply_overrides(yaml_load(data=base), [text]), where)
                except UserError as e:
                    raise UserError(f"--set {quote(text)}: {str(e).removeprefix(where + ': ')}") from None
            raise
    scenario.validate(where)
    return scenario
