"""The KUKA's own physical checks of a run (the runner adds the shared ones: finite state, joint
position and velocity limits, pen tip not through nor off the paper).

* ``pen_force``: the normal force between the pen tip and the paper (the simulated contact
  result, as a monitor of the simulation may read it; the controller reads its sensor) outside
  ``pen_force_N +- checks.pen_force_band_N`` for longer than ``checks.pen_force_window_s``. A
  pen pressed far harder than asked for (a runaway force regulator, a push into the table) is
  not a writing run, even when the arm stays within its limits. In a text's planned pen-up
  intervals only a force above the band counts (the pen is meant to be off the paper there).
"""

from __future__ import annotations

import numpy as np

from ..base import Monitor, RobotPorts
from .config import KukaRobot
from .plan import WritingPlan


def kuka_monitors(ports: RobotPorts, plan: WritingPlan, section: KukaRobot, checks) -> list[Monitor]:
    """The ``pen_force`` monitor (see the module doc) on ``ports.logs["contact_force"]`` (3) [N]."""
    normal = np.asarray(plan.letter.plane.normal, dtype=float)
    target, band = float(section.pen_force_N), float(checks.pen_force_band_N)
    pen_up = plan.letter.pen_up

    def violation(t, force):
        f = float(np.asarray(force) @ normal)
        if abs(f - target) <= band or (f < target and any(t0 <= t <= t1 for t0, t1 in pen_up)):
            return None
        return (f"the pen pressed on the paper with {f:.4g} N, outside {target:g} +- {band:g} N "
                f"for more than {checks.pen_force_window_s:g} s")

    return [Monitor("pen_force", ports.logs["contact_force"], violation, window_s=float(checks.pen_force_window_s))]
