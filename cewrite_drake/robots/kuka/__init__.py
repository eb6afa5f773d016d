"""The KUKA iiwa14 writing with a pen on a table under the LQR impedance of the letter's Q_t.

``config`` (its scenario section), ``plan`` (the letter on the table and its gains),
``systems`` (LeafSystems), ``station`` (its models and systems in the diagram), ``metrics``.
"""
