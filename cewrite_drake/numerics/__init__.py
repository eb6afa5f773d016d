"""Math that needs no Drake: RBF features, nullspace sampling, CEM, local frames, the cost (3),
the time-varying Riccati recursion (eqs. 10-14).

Nothing in this package imports pydrake, so it is tested and benchmarked on its own.
"""
