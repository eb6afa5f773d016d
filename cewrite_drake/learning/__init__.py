"""The learning layer: demonstrations, Algorithm 1 (encoding) and Algorithm 2 (decoding).

No robot names, no CLI and no pydrake: the decoder sees a robot only as a kappa callable.
"""
