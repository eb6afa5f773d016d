"""cewrite-drake: learning the cost and trajectory of robotic writing (Yin, Paiva, Billard 2014).

Layers, each importing only the ones before it:

1. :mod:`.numerics` - pure numpy math (RBF, nullspace, CEM, frames, cost, Riccati);
2. :mod:`.artifacts` - every saved file type (cost model, joint trajectory), atomic writes;
3. :mod:`.learning` - demonstrations, Algorithm 1 (encode), Algorithm 2 (decode);
4. :mod:`.robots` - one package per robot (Drake models, LeafSystems, kappa);
5. :mod:`.plots` - figures;
6. :mod:`.simulation` - the scenario, the one builder and runner, metrics, outputs;
7. :mod:`.sweeps` - sweeps of encode / decode / simulate tasks on Dask (``cewrite sweep``);
8. :mod:`.cli` - ``cewrite``.

The entry points for scripts are collected in :mod:`cewrite_drake.api`.
"""

__version__ = "0.1.0"
