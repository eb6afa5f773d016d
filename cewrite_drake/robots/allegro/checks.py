"""The Allegro's own physical checks of a run (the runner adds the shared ones: finite state,
joint position and velocity limits, pen tip not through nor off the paper).

* ``joint_tracking``: a joint's velocity departs from the trajectory's by more than its velocity
  limit (the model's 7 rad/s) for longer than :data:`TRACKING_WINDOW_S`. The PD tracks a smooth
  spline whose speeds are a few percent of that limit (the shipped "e": 0.16 rad/s); a
  chattering or unstable PD (kp = 1e9: 39 rad/s while the joints stay within 0.01 rad of the
  trajectory and within their limits) is no execution of the letter.

The virtual pen cannot be dropped; a physical pen adds its own checks here.
"""

from __future__ import annotations

import numpy as np

from ..base import Monitor, RobotPorts
from .config import AllegroRobot

#: How long the velocity may stay off the trajectory's [s] (a push's transient is shorter).
TRACKING_WINDOW_S = 0.05


def allegro_monitors(ports: RobotPorts, plan, section: AllegroRobot, checks) -> list[Monitor]:
    """The ``joint_tracking`` monitor (see the module doc) on the plant state and ``ports.logs["desired_state"]``."""
    plant = ports.state.get_system()
    v_max = plant.GetVelocitiesFromArray(ports.model, plant.GetVelocityUpperLimits())
    n = len(v_max)

    def violation(t, x, x_desired):
        error = np.abs(np.asarray(x)[n:] - np.asarray(x_desired)[n:])
        if not np.any(error > v_max):
            return None
        j = int(np.argmax(error / v_max))
        return (f"joint {j + 1} moves {error[j]:.3g} rad/s off its trajectory (more than its {v_max[j]:.3g} rad/s "
                f"velocity limit) for more than {TRACKING_WINDOW_S:g} s")

    return [Monitor("joint_tracking", (ports.state, ports.logs["desired_state"]), violation, window_s=TRACKING_WINDOW_S)]
