"""The bounds of the two searches (encode, decode), checked before they start (no numpy).

Two limits, each raised by a flag: the work, counted in trajectory evaluations
(iterations x samples, :func:`check_evaluations`, ``--max-evaluations``), and the memory
(:func:`check_memory`, ``--max-memory-gb``). A search that would break one is refused with one
line that says how much it asked for and how to proceed, as ``simulate --max-steps`` does.

The CEM holds every sample's trajectory over every time step, so its memory grows with
samples x time steps; the bytes per sample-step below round up the growth of the whole
process's peak measured over 32-4000 samples (docs/method.md, "Memory of the searches").
"""

from __future__ import annotations

from ..errors import UserError

#: Bytes per CEM sample per time step of the letter [B]: encoding, decoding (12 joints, the hand's
#: kappa, three fingertips).
ENCODE_BYTES_PER_SAMPLE_STEP = 160
DECODE_BYTES_PER_SAMPLE_STEP = 1000
#: The default limit of :func:`check_memory` [GB]; ``--max-memory-gb`` raises it.
DEFAULT_MAX_MEMORY_GB = 4.0
#: The default limit of :func:`check_evaluations` [trajectory evaluations]; ``--max-evaluations``
#: raises it. 156 x encode's default budget (200 x 32) and 67 x decode's (1000 x 15): minutes, not
#: days, for a LASA letter (the time of the defaults: ``reports/encode_results.md``,
#: ``reports/allegro_results.md``).
DEFAULT_MAX_EVALUATIONS = 1_000_000


def check_evaluations(what: str, iterations: int, samples: int, max_evaluations: int = DEFAULT_MAX_EVALUATIONS, *,
                      remedy: str = "use fewer iterations or samples, or raise the limit with --max-evaluations") -> int:
    """Raise :class:`UserError` if ``iterations`` x ``samples`` trajectory evaluations are over
    ``max_evaluations``, saying what to do (``remedy``); returns the count."""
    need = int(iterations) * int(samples)
    if need > max_evaluations:
        raise UserError(
            f"{what} with {iterations} iterations x {samples} samples is {need:.3g} trajectory evaluations, over the "
            f"limit of {max_evaluations:g}; {remedy}"
        )
    return need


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
