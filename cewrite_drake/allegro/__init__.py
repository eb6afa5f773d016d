"""The Allegro right hand writing with a three-finger grasp (paper Sec. IV-C).

* :mod:`.kinematics`: batched numpy forward kinematics built from the plant, the virtual
  frame and the pen-tip function kappa (Fig. 10);
* :mod:`.diagram`: the one diagram builder (plant, trajectory source, PD control, pen tip, ink);
* :mod:`.systems`: the LeafSystems of that diagram;
* :mod:`.simulate`: scenario dataclass, decode-on-the-fly, simulate and record;
* :mod:`.report`: Figs. 11 and 12.
"""
