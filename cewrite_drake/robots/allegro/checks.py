"""The Allegro's own physical checks of a run (the runner adds the shared ones: finite state,
joint position and velocity limits, pen tip not through nor off the paper).

* ``joint_tracking``: a joint's velocity departs from the trajectory's by more than its velocity
  limit (the model's 7 rad/s) for longer than :data:`TRACKING_WINDOW_S`. The PD tracks a smooth
  spline whose speeds are a few percent of that limit (the shipped "e": 0.16 rad/s); a
  chattering or unstable PD (kp = 1e9: 39 rad/s while the joints stay within 0.01 rad of the
  trajectory and within their limits) is no execution of the letter.

The physical pen adds (the pen through the paper is the shared ``pen_depth``):

* ``pen_dropped``: the pen's tip has moved more than ``checks.pen_drop_m`` in the pads' virtual
  frame since the start (out of the grasp; rolling alone moves it up to ~10 mm over the "e").
* ``fingertip_contact``: a pad (thumb, index, middle) has not touched the pen (Drake's contact
  results, <= 1 mN) for longer than ``checks.contact_loss_s``.
"""

from __future__ import annotations

import numpy as np

from ..base import Monitor, RobotPorts
from .config import AllegroRobot
from .kinematics import TRIPOD_TIPS
from .metrics import TOUCH_N

#: How long the velocity may stay off the trajectory's [s] (a push's transient is shorter).
TRACKING_WINDOW_S = 0.05


def allegro_monitors(ports: RobotPorts, plan, section: AllegroRobot, checks) -> list[Monitor]:
    """The ``joint_tracking`` monitor (see the module doc) on the plant state and ``ports.logs["desired_state"]``."""
    plant = ports.plant
    v_max = plant.GetVelocitiesFromArray(ports.model, plant.GetVelocityUpperLimits())
    n = len(v_max)

    def violation(t, x, x_desired):
        error = np.abs(np.asarray(x)[n:] - np.asarray(x_desired)[n:])
        if not np.any(error > v_max):
            return None
        j = int(np.argmax(error / v_max))
        return (f"joint {j + 1} moves {error[j]:.3g} rad/s off its trajectory (more than its {v_max[j]:.3g} rad/s "
                f"velocity limit) for more than {TRACKING_WINDOW_S:g} s")

    # (A station over a bus has no desired state: the controller's, in the other process.)
    monitors = ([Monitor("joint_tracking", (ports.state, ports.logs["desired_state"]), violation,
                         window_s=TRACKING_WINDOW_S)] if "desired_state" in ports.logs else [])
    if section.pen != "physical":
        return monitors
    start = {}  # the pen's place in the grasp at the first check (the run's initial state)

    def dropped(t, pen_in_grasp):
        p = np.asarray(pen_in_grasp)[:3]
        p0 = start.setdefault("p", p.copy())
        moved = float(np.linalg.norm(p - p0))
        if moved <= checks.pen_drop_m:
            return None
        return f"the pen dropped: its tip moved {1e3 * moved:.1f} mm in the grasp (limit {1e3 * checks.pen_drop_m:g} mm)"

    def lost(t, forces):
        f = np.asarray(forces)[:3]
        if np.all(f > TOUCH_N):
            return None
        k = int(np.argmin(f))
        return f"the {('thumb', 'index', 'middle')[k]} pad ({TRIPOD_TIPS[k]}) lost the pen for more than {checks.contact_loss_s:g} s"

    return monitors + [Monitor("pen_dropped", ports.logs["pen_in_grasp"], dropped),
                       Monitor("fingertip_contact", ports.logs["contact_forces"], lost, window_s=checks.contact_loss_s)]
