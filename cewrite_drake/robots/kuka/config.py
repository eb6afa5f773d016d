"""The KUKA section of a writing scenario (``robot: !KukaRobot {...}``)."""

# (No "from __future__ import annotations": yaml_load_typed reads the dataclass field types.)

import math
from dataclasses import dataclass, field, fields, replace

from ...errors import UserError
from ...learning.letters import LetterSource

GAINS = ("learned", "constant")


@dataclass
class KukaRobot:
    """A KUKA iiwa14 writing with a pen on a table, under the LQR impedance of the letter's Q_t.

    Positions are metres in the world frame (robot base at the origin, z up).

    Attributes:
        weights_from: if given, the local weights q_local of this cost model are applied along
            the letter's own tangent/normal frame (Fig. 14); else the letter's own Q_t.
        letter_height_m: the letter's height on the table [m].
        center_xy: [x, y] world position of the letter's bounding-box centre [m].
        gains: ``learned`` (LQR of Q_t) or ``constant`` (isotropic, same mean stiffness).
        control_cost_R: R = control_cost_R * I of the LQR [1/N^2].
        tool_mass_kg: mass of the tool model (eq. 10) [kg].
        velocity_weight: velocity weight of Qbar_t [s^2/m^2].
        pen_force_N: normal force the pen presses with [N] (the force regulator's set point).
        pen_force_kp: proportional gain of the force regulator on the measured normal force [N/N].
        pen_force_ki: its integral gain [1/s] (0 and 0: feedforward only, no force feedback).
        pen_force_i_max_N: anti-windup clamp of the integral [N].
        controller_period: period of the impedance controller [s].
    """

    weights_from: LetterSource = field(default_factory=LetterSource)
    letter_height_m: float = 0.10
    center_xy: list[float] = field(default_factory=lambda: [0.6, 0.0])
    gains: str = "learned"
    control_cost_R: float = 0.01
    tool_mass_kg: float = 3.0
    velocity_weight: float = 1e-4
    pen_force_N: float = 2.0
    pen_force_kp: float = 1.0
    pen_force_ki: float = 20.0
    pen_force_i_max_N: float = 1.0
    controller_period: float = 0.001

    def validate(self, where: str = "robot") -> None:
        """Raise :class:`UserError` naming the first bad value."""
        self.weights_from.validate(f"{where}.weights_from")
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, (float, list)):  # YAML's .nan / .inf are floats: refuse them here
                if not all(math.isfinite(v) for v in (value if isinstance(value, list) else [value])):
                    raise UserError(f"{where}.{f.name} must be finite, got {value}")
        for name in ("letter_height_m", "control_cost_R", "tool_mass_kg", "controller_period"):
            if not getattr(self, name) > 0:
                raise UserError(f"{where}.{name} must be positive, got {getattr(self, name)}")
        for name in ("velocity_weight", "pen_force_N", "pen_force_kp", "pen_force_ki", "pen_force_i_max_N"):
            if not getattr(self, name) >= 0:
                raise UserError(f"{where}.{name} must be non-negative, got {getattr(self, name)}")
        if len(self.center_xy) != 2:
            raise UserError(f"{where}.center_xy must be [x, y], got {self.center_xy}")
        if self.gains not in GAINS:
            raise UserError(f"{where}.gains must be one of {', '.join(GAINS)}, got {self.gains!r}")

    def resolved(self, base_dir) -> "KukaRobot":
        """A copy whose relative artifact paths are taken from ``base_dir``."""
        return replace(self, weights_from=self.weights_from.resolved(base_dir))
