"""KUKA writing scenarios: typed dataclasses loaded with ``yaml_load_typed`` from ``diagrams/*.yaml``.

Times are simulated seconds from the start of the simulation; writing starts after
``settle_s`` and lasts ``writing_duration_s``. Positions are metres in the world frame (robot base
at the origin, z up). Paths inside a scenario resolve relative to the scenario file.
"""


import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import UserError

DIRECTIONS = ("normal", "tangent", "fixed")
PROFILES = ("constant", "gaussian")
GAINS = ("learned", "constant")


@dataclass
class LetterSource:
    """Where a cost model comes from: an artifact file, or a LASA shape encoded on the fly.

    Attributes:
        artifact: path of a ``cewrite encode`` .npz (relative to the scenario file), or "".
        shape: LASA shape name (e.g. ``GShape``) encoded with default settings when no artifact.
        encode_iterations: CEM iterations of the on-the-fly encoding (0: the encoder's default).
    """

    artifact: str = ""
    shape: str = ""
    encode_iterations: int = 0


@dataclass
class Perturbation:
    """A push on the pen tip during a time window.

    Attributes:
        window: [t0, t1] simulated seconds.
        direction: ``normal`` / ``tangent`` (of x_ref at the current time, in the writing plane)
            or ``fixed`` (``vector``, world frame).
        vector: (3,) world direction for ``fixed`` (normalised).
        magnitude_N: force [N] (constant profile) or its standard deviation (gaussian profile).
        profile: ``constant`` or ``gaussian`` (seeded N(0, magnitude^2) held for ``hold_s``).
        hold_s: sample-and-hold period of the gaussian profile [s].
    """

    window: list[float] = field(default_factory=lambda: [0.0, 0.0])
    direction: str = "normal"
    vector: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    magnitude_N: float = 5.0
    profile: str = "constant"
    hold_s: float = 0.01


@dataclass
class KukaScenario:
    """One KUKA writing run.

    Attributes:
        robot: always ``kuka`` (the dispatcher's key).
        letter: the letter to write (its x_ref).
        weights_from: if given, the local weights q_local of this cost model are applied along
            the letter's own tangent/normal frame (Fig. 14); else the letter's own Q_t.
        letter_height_m: the letter's height on the table [m].
        center_xy: [x, y] world position of the letter's bounding-box centre [m].
        writing_duration_s: time to write the whole letter [s].
        settle_s: time at the start point before writing starts [s].
        hold_s: time at the end point after writing [s].
        gains: ``learned`` (LQR of Q_t) or ``constant`` (isotropic, same mean stiffness).
        control_cost_R: R = control_cost_R * I of the LQR [1/N^2].
        tool_mass_kg: mass of the tool model (eq. 10) [kg].
        velocity_weight: velocity weight of Qbar_t [s^2/m^2].
        pen_force_N: normal force the pen presses with [N] (the force regulator's set point).
        pen_force_kp: proportional gain of the force regulator on the measured normal force [N/N].
        pen_force_ki: its integral gain [1/s] (0 and 0: feedforward only, no force feedback).
        pen_force_i_max_N: anti-windup clamp of the integral [N].
        perturbations: pushes on the pen tip.
        time_step: MultibodyPlant time step [s].
        controller_period: period of the impedance controller [s].
        log_period: period of the pen trace [s].
        max_lift_s: the run stops if the pen is off the paper this long [s]. The pen is meant to
            be on the paper the whole run (it starts pressed at the start point, writes in one
            stroke and stays at the end point), so this holds from t = 0 to the end.
        seed: seed of every random draw (gaussian pushes; the on-the-fly encodings).
    """

    robot: str = "kuka"
    letter: LetterSource = field(default_factory=LetterSource)
    weights_from: LetterSource = field(default_factory=LetterSource)
    letter_height_m: float = 0.10
    center_xy: list[float] = field(default_factory=lambda: [0.6, 0.0])
    writing_duration_s: float = 10.0
    settle_s: float = 0.5
    hold_s: float = 0.5
    gains: str = "learned"
    control_cost_R: float = 0.01
    tool_mass_kg: float = 3.0
    velocity_weight: float = 1e-4
    pen_force_N: float = 2.0
    pen_force_kp: float = 1.0
    pen_force_ki: float = 20.0
    pen_force_i_max_N: float = 1.0
    perturbations: list[Perturbation] = field(default_factory=list)
    time_step: float = 0.001
    controller_period: float = 0.001
    log_period: float = 0.005
    max_lift_s: float = 0.25
    seed: int = 0

    @property
    def end_time(self) -> float:
        """Simulated seconds of the whole run."""
        return self.settle_s + self.writing_duration_s + self.hold_s

    def validate(self, where: str = "scenario") -> None:
        """Raise :class:`UserError` naming the first bad value."""
        if self.robot != "kuka":
            raise UserError(f"{where}: robot must be 'kuka', got {self.robot!r}")
        for src, name in ((self.letter, "letter"), (self.weights_from, "weights_from")):
            if src.artifact and src.shape:
                raise UserError(f"{where}: {name}: give 'artifact' or 'shape', not both")
            if src.encode_iterations < 0:
                raise UserError(f"{where}: {name}.encode_iterations must be non-negative")
        if not (self.letter.artifact or self.letter.shape):
            raise UserError(f"{where}: letter needs an 'artifact' path or a 'shape' name")
        numbers = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                   if isinstance(getattr(self, f.name), (float, list)) and f.name != "perturbations"}
        for i, p in enumerate(self.perturbations):
            for name in ("window", "vector", "magnitude_N", "hold_s"):
                numbers[f"perturbations[{i}].{name}"] = getattr(p, name)
        for name, value in numbers.items():  # YAML's .nan / .inf are floats: refuse them here
            if not all(math.isfinite(v) for v in (value if isinstance(value, list) else [value])):
                raise UserError(f"{where}: {name} must be finite, got {value}")
        positive = {
            "letter_height_m": self.letter_height_m, "writing_duration_s": self.writing_duration_s,
            "control_cost_R": self.control_cost_R, "tool_mass_kg": self.tool_mass_kg,
            "time_step": self.time_step, "controller_period": self.controller_period,
            "log_period": self.log_period, "max_lift_s": self.max_lift_s,
        }
        for name, value in positive.items():
            if not value > 0:
                raise UserError(f"{where}: {name} must be positive, got {value}")
        for name in ("settle_s", "hold_s", "velocity_weight", "pen_force_N", "pen_force_kp", "pen_force_ki",
                     "pen_force_i_max_N"):
            if not getattr(self, name) >= 0:
                raise UserError(f"{where}: {name} must be non-negative, got {getattr(self, name)}")
        if len(self.center_xy) != 2:
            raise UserError(f"{where}: center_xy must be [x, y], got {self.center_xy}")
        if self.gains not in GAINS:
            raise UserError(f"{where}: gains must be one of {', '.join(GAINS)}, got {self.gains!r}")
        for i, p in enumerate(self.perturbations):
            w = p.window
            tag = f"{where}: perturbations[{i}]"
            if len(w) != 2 or not w[0] < w[1]:
                raise UserError(f"{tag}: window must be [t0, t1] with t0 < t1, got {w}")
            if w[0] < 0 or w[1] > self.end_time:
                raise UserError(f"{tag}: window {w} lies outside the horizon [0, {self.end_time:g}] s")
            if p.direction not in DIRECTIONS:
                raise UserError(f"{tag}: direction must be one of {', '.join(DIRECTIONS)}, got {p.direction!r}")
            if p.direction == "fixed" and (len(p.vector) != 3 or sum(v * v for v in p.vector) == 0):
                raise UserError(f"{tag}: vector must be a non-zero [x, y, z]")
            if p.profile not in PROFILES:
                raise UserError(f"{tag}: profile must be one of {', '.join(PROFILES)}, got {p.profile!r}")
            if p.magnitude_N < 0 or p.hold_s <= 0:
                raise UserError(f"{tag}: need magnitude_N >= 0 and hold_s > 0")


def load_scenario(path) -> KukaScenario:
    """Load and validate a KUKA scenario YAML (raises :class:`UserError` with one line)."""
    from ..simulate import load_typed_scenario

    scenario = load_typed_scenario(path, KukaScenario)
    scenario.validate(where=str(path))
    return scenario


def resolve(scenario: KukaScenario, base_dir) -> KukaScenario:
    """A copy of ``scenario`` whose artifact paths are absolute (relative ones from ``base_dir``)."""
    base_dir = Path(base_dir)

    def fix(src: LetterSource) -> LetterSource:
        if src.artifact and not Path(src.artifact).is_absolute():
            return dataclasses.replace(src, artifact=str((base_dir / src.artifact).resolve()))
        return src

    return dataclasses.replace(scenario, letter=fix(scenario.letter), weights_from=fix(scenario.weights_from))
