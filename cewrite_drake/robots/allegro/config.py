"""The Allegro section of a writing scenario (``robot: !AllegroRobot {...}``)."""

# (No "from __future__ import annotations": yaml_load_typed reads the dataclass field types.)

import math
from dataclasses import dataclass, replace
from pathlib import Path

from ...errors import UserError
from ...learning.decode import DecodeSettings


@dataclass
class AllegroRobot:
    """The Allegro right hand writing with a virtual pen held by thumb, index and middle finger.

    Attributes:
        trajectory: a decoded joint trajectory (.npz from ``cewrite decode``, relative to the
            scenario file); empty: decode the letter now (Algorithm 2) with the settings below.
        samples, iterations: CEM samples per iteration and iterations of that decoding.
        letter_height_m: the letter's height on the paper [m] (decoding).
        kp, kd: PD gains of the inverse-dynamics controller [1/s^2, 1/s].
        effort_limit: joint torque bound [N m] (the Allegro's 0.7 N m).
    """

    trajectory: str = ""
    samples: int = 15
    iterations: int = 1000
    letter_height_m: float = 0.02
    kp: float = 400.0
    kd: float = 40.0
    effort_limit: float = 0.7

    def validate(self, where: str = "robot") -> None:
        """Raise :class:`UserError` naming the first bad value."""
        for name in ("kp", "kd", "effort_limit", "letter_height_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise UserError(f"{where}.{name} must be positive, got {v!r}")
        try:
            self.decode_settings(seed=0)  # samples, iterations (named alike here and there)
        except UserError as e:  # with the scenario and the section, as the other keys' errors
            raise UserError(f"{where}.{e}") from None

    def decode_settings(self, *, seed: int) -> DecodeSettings:
        """The decode settings of this section (raises :class:`UserError` for bad ones)."""
        return DecodeSettings(samples=self.samples, iterations=self.iterations, seed=seed,
                              letter_height=self.letter_height_m)

    def resolved(self, base_dir) -> "AllegroRobot":
        """A copy whose relative trajectory path is taken from ``base_dir``."""
        if self.trajectory and not Path(self.trajectory).is_absolute():
            return replace(self, trajectory=str((Path(base_dir) / self.trajectory).resolve()))
        return self
