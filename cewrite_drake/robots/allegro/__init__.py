"""The Allegro right hand writing with a three-finger grasp (paper Sec. IV-C).

``model`` (files, mount, grasp), ``kinematics`` (batched numpy kappa, Fig. 10), ``config``
(its scenario section), ``decoding`` (Algorithm 2 with the hand, the plan of a run),
``systems`` (LeafSystems), ``station`` (its models and systems in the diagram), ``metrics``.
"""
