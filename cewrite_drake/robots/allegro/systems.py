"""LeafSystems of the Allegro writing diagram.

* :class:`VirtualFramePen`: the pen tip (and the virtual frame's origin and the fingertip
  distances) from the plant's state, by the batched kinematics of :mod:`.kinematics`.

The decoded q(t) comes from Drake's ``TrajectorySource`` (see :mod:`.station`); the ink is the
simulation layer's, shared with the other robot.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from .kinematics import PenKappa, pen_from_components


class VirtualFramePen(LeafSystem):
    """The pen tip rigidly attached to the virtual frame of the three fingertips (Fig. 10).

    Input port ``state``: the plant's state [q; v] (2 n_q).
    Output ports: ``pen_tip`` (3) p_WP (m); ``pen_base`` (3) p_WV, the virtual frame's origin
    (m); ``grasp_distances`` (3) thumb-index, thumb-middle, index-middle fingertip distances (m).
    The fingertips are computed once per state, in a cache entry of the Context that all
    three outputs read.
    """

    def __init__(self, kappa: PenKappa):
        super().__init__()
        self._kappa = kappa
        n_q = kappa.fk.n_q
        self._n_q = n_q
        self.state_port = self.DeclareVectorInputPort("state", 2 * n_q)
        self._tips_entry = self.DeclareCacheEntry(
            description="fingertip components (3 tips, 3, 1) at the input state (m)",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros((3, 3, 1))), calc=self._CalcTips),
            prerequisites_of_calc={self.input_port_ticket(self.state_port.get_index())},
        )
        self.pen_tip_port = self.DeclareVectorOutputPort("pen_tip", 3, self.CalcPenTip)
        self.pen_base_port = self.DeclareVectorOutputPort("pen_base", 3, self.CalcPenBase)
        self.grasp_port = self.DeclareVectorOutputPort("grasp_distances", 3, self.CalcGraspDistances)

    def _CalcTips(self, context, value):
        q = self.state_port.Eval(context)[: self._n_q]
        value.set_value(self._kappa.fk.tip_components(q[None, :]))

    def _tips(self, context):
        return self._tips_entry.Eval(context)  # (3 tips, 3, 1)

    def CalcPenTip(self, context, output: BasicVector):
        output.SetFromVector(pen_from_components(self._tips(context), self._kappa.p_VP)[:, 0])

    def CalcPenBase(self, context, output: BasicVector):
        output.SetFromVector(self._tips(context)[:, :, 0].mean(axis=0))

    def CalcGraspDistances(self, context, output: BasicVector):
        p = self._tips(context)[:, :, 0]
        output.SetFromVector([np.linalg.norm(p[a] - p[b]) for a, b in ((0, 1), (0, 2), (1, 2))])
