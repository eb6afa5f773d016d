"""The robot layer: one package per robot (constants, model loading, LeafSystems, its part of the
diagram, its kappa), and :mod:`.base`, what every robot hands to the simulation layer.
"""
