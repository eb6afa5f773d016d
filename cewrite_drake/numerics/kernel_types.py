"""Argument types of the numba kernels called from Python (:mod:`.grasp_kernels`, :mod:`.tree_kinematics`).

Arrays readonly and of any layout, so that one compiled variant, given when the module is
imported, takes every float array, a view or a Drake Context's readonly value alike: a variant
per layout would be compiled lazily, in the first controller tick that passes one.
"""

import numba

F1, F2, F3 = (numba.types.Array(numba.float64, d, "A", readonly=True) for d in (1, 2, 3))
I1, I2 = (numba.types.Array(numba.int64, d, "A", readonly=True) for d in (1, 2))
B2 = numba.types.Array(numba.boolean, 2, "A", readonly=True)
f8, i8, b1 = numba.float64, numba.int64, numba.boolean
