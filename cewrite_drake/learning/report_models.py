"""The cost models that the encoding figures show (Figs. 6-8, the NLL curve), loaded or encoded.

The figures (:mod:`cewrite_drake.plots.encoding`) draw models they are given; this is where
the ones not given are made: GShape (the LASA demos 0-6) and the Sec. IV-A particle, each
encoded with the default :class:`~cewrite_drake.learning.encode.EncodeSettings` and one seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..artifacts import CostModel
from .data import load_lasa, particle_demos
from .encode import EncodeSettings, encode

#: The iterations (1-based) whose x_ref samples a GShape model keeps for Fig. 7.
FIG7_ITERATIONS = tuple(range(1, 11))


@dataclass
class ReportModels:
    """The two models of the encoding figures.

    Attributes:
        gshape: the letter G (with Fig. 7's snapshots when it was encoded here).
        particle: the synthetic particle.
        encoded: the ones encoded here (not loaded), by file name: ``G.npz``, ``particle.npz``.
    """

    gshape: CostModel
    particle: CostModel
    encoded: dict[str, CostModel] = field(default_factory=dict)


def report_models(*, cost=None, particle=None, seed: int = 0, progress: bool = False) -> ReportModels:
    """Load ``cost`` (a GShape cost model file) and ``particle`` (a particle one), encoding
    whichever is None now with ``seed``."""
    settings = EncodeSettings(seed=seed)
    encoded = {}
    if cost is None:
        g = encoded["G.npz"] = encode(load_lasa("GShape"), settings, progress=progress,
                                      snapshot_iterations=FIG7_ITERATIONS)
    else:
        g = CostModel.load(cost)
    if particle is None:
        p = encoded["particle.npz"] = encode(particle_demos(np.random.default_rng(seed)), settings, progress=progress)
    else:
        p = CostModel.load(particle)
    return ReportModels(g, p, encoded)
