"""A small conic program solved by Clarabel directly, in the form Drake's ``ClarabelSolver`` gives it.

For the Allegro's 4-variable cone program, Drake's ``Solve`` of a ``MathematicalProgram`` (with
the coefficients' updates) took a median 0.34 ms a call on 866 recorded programs, of which
Clarabel's own setup and solve are ~0.15 ms; the rest is turning the program into Clarabel's
data (symbolic variables, maps, a result object). :func:`solve_conic` hands Clarabel that data
directly: ``min 1/2 x^T P x + q^T x`` s.t. ``A x + s = b``, ``s`` in a product of cones, with
Clarabel's default settings (as Drake sets them, printing off). Built the way Drake's
``ClarabelSolver`` builds it (rows in the same order, exact zeros dropped from P's upper triangle
and from A, the same cones), Clarabel takes the same steps, so the solution is Drake's to the
last bit (tested against Drake's ``ClarabelSolver``, ``tests/test_allegro_realtime.py``).

The matrices are passed as plain compressed-column triples (:class:`CSC`): building a
``scipy.sparse.csc_matrix`` costs ~30 us a matrix, as much as a third of the solve.
"""

from __future__ import annotations

import clarabel
import numpy as np

#: Clarabel's statuses Drake reports as a solution found (``kSolutionFound``).
SOLVED = (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)

_SETTINGS = clarabel.DefaultSettings()
_SETTINGS.verbose = False  # (Drake: print_to_console, off by default)


class CSC:
    """A compressed-column matrix as Clarabel's Python binding reads it (scipy's attribute names)."""

    __slots__ = ("shape", "indptr", "indices", "data", "nnz", "has_canonical_format", "has_sorted_indices")

    def __init__(self, shape, data, indices, indptr):
        """From the compressed columns (data, row indices, column pointers), rows ascending in each column."""
        self.shape = shape
        self.data, self.indices, self.indptr = data, indices, indptr
        self.nnz = len(data)
        self.has_canonical_format = self.has_sorted_indices = True

    @classmethod
    def dense(cls, M) -> "CSC":
        """From a dense (m, n) array, dropping exact zeros (as Drake's sparse views do)."""
        M = np.asarray(M, dtype=float)
        mask = M.T != 0.0
        return cls(M.shape, M.T[mask], np.nonzero(mask)[1].astype(np.int64),
                   np.concatenate([[0], np.cumsum(mask.sum(axis=1))]).astype(np.int64))


def solve_conic(P_upper, q, A, b, cones) -> np.ndarray | None:
    """The minimiser x (n,) of ``1/2 x^T P x + q^T x`` s.t. ``A x + s = b``, ``s`` in ``cones``
    (Clarabel cone objects, one after the other down the rows of A), or None unless Clarabel
    reports Solved or AlmostSolved (Drake's success).

    Args:
        P_upper: (n, n) the upper triangle of the (positive semidefinite) P (the lower is ignored),
            or a :class:`CSC` of it.
        q: (n,); A: (m, n) or a :class:`CSC`; b: (m,); cones: e.g.
            ``[clarabel.NonnegativeConeT(3), clarabel.SecondOrderConeT(3)]``.
    """
    P = P_upper if isinstance(P_upper, CSC) else CSC.dense(np.triu(P_upper))
    A = A if isinstance(A, CSC) else CSC.dense(A)
    solution = clarabel.DefaultSolver(P, np.asarray(q, dtype=float), A, np.asarray(b, dtype=float), cones,
                                      _SETTINGS).solve()
    if solution.status not in SOLVED:
        return None
    return np.asarray(solution.x)
