"""Sensors both robots' stations build (robot-independent).

- :class:`JointEncoders`: joint positions with seeded white noise and quantisation, read at the
  controller's tick (an encoder measures no velocity: each controller or driver differentiates).

Randomness comes from a Drake ``RandomSource`` wired into the ``noise`` input, seeded per Context
by ``SetRandomContext``. Units: rad.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


class JointEncoders(LeafSystem):
    """Joint encoders: ``q_measured = step_rad * round((q + noise_rad w) / step_rad)`` (no rounding
    for a step of 0), ``w`` unit white noise.

    Args:
        n: the number of joints; noise_rad: the noise's standard deviation [rad] (>= 0);
        step_rad: the encoder's step [rad] (0: none).

    Input ports: ``state`` (2n) the plant's [q; v] [rad, rad/s]; ``noise`` (n) unit white noise (a
    ``RandomSource`` held over the sensor period).
    Output port: ``q_measured`` (n) [rad] (direct feedthrough: the encoders are read at the
    controller's tick, before the plant steps).
    """

    def __init__(self, n: int, *, noise_rad: float, step_rad: float):
        super().__init__()
        self._n = int(n)
        self._noise = float(noise_rad)
        self._step = float(step_rad)
        self.state_port = self.DeclareVectorInputPort("state", 2 * self._n)
        self.noise_port = self.DeclareVectorInputPort("noise", self._n)
        self.position_port = self.DeclareVectorOutputPort("q_measured", self._n, self.CalcMeasurement)

    def measure(self, q, noise) -> np.ndarray:
        """The reading (n,) [rad] of the true positions ``q`` (n,) with unit noise ``noise`` (n,)."""
        y = np.asarray(q, dtype=float) + self._noise * np.asarray(noise, dtype=float)
        return self._step * np.round(y / self._step) if self._step > 0 else y

    def CalcMeasurement(self, context, output):
        x = self.state_port.Eval(context)
        output.SetFromVector(self.measure(x[: self._n], self.noise_port.Eval(context)))
