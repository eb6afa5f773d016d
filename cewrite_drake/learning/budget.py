"""Memory of the two searches, estimated before they start (numpy only).

The CEM holds every sample's trajectory over every time step; the peaks below are whole-process
figures for GShape (T = 1000 time steps) at 2 iterations and 32-4000 samples
(``/usr/bin/time -f %M cewrite encode|decode --samples N``): encoding grows by 151 kB per
sample, decoding (12 joints, the hand's kappa, three fingertips) by 949 kB, above a start of
about 0.2 GB. The estimates round those up.
"""

from __future__ import annotations

from ..errors import UserError

#: Bytes per CEM sample per time step of the letter [B] (measured 151 and 949, see the module doc).
ENCODE_BYTES_PER_SAMPLE_STEP = 160
DECODE_BYTES_PER_SAMPLE_STEP = 1000
#: The default limit of :func:`check_memory` [GB]; ``--max-memory-gb`` raises it.
DEFAULT_MAX_MEMORY_GB = 4.0


def check_memory(what: str, samples: int, steps: int, bytes_per_sample_step: float,
                 max_memory_gb: float = DEFAULT_MAX_MEMORY_GB, *,
                 remedy: str = "use fewer samples, or raise the limit with --max-memory-gb") -> float:
    """Raise :class:`UserError` if ``samples`` x ``steps`` x ``bytes_per_sample_step`` is over
    ``max_memory_gb``, saying what to do (``remedy``); returns the estimate [GB]."""
    need = float(samples) * float(steps) * bytes_per_sample_step / 1e9
    if need > max_memory_gb:
        raise UserError(
            f"{what} with {samples} samples x {steps} time steps needs about {need:.3g} GB, over the limit of "
            f"{max_memory_gb:g} GB; {remedy}"
        )
    return need
