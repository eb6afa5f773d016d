"""The KUKA iiwa writing diagram (issue 3): LQR impedance from Q_t, pen on a table, pushes, Meshcat.

Modules: ``scenario`` (typed YAML), ``plan`` (the letter on the table and its gains, numpy),
``systems`` (LeafSystems), ``diagram`` (the builder), ``simulate`` (run, metrics, outputs),
``report`` (figures).
"""
