"""One BLAS thread around a population's many small matrix products.

The CEM evaluates a population of trajectories with numpy products of a few hundred elements
each: OpenBLAS threads only add synchronisation to those, and where another process holds the
other core they wait for it, each product many times slower. Every search and run that
evaluates a population takes its limit from here.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def one_blas_thread():
    """A context manager that limits BLAS to one thread inside it (threadpoolctl's
    ``threadpool_limits(limits=1, user_api="blas")``), restoring the previous limit on exit."""
    return threadpool_limits(limits=1, user_api="blas")
