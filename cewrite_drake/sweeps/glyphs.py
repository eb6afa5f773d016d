"""A glyph library's strokes encoded in parallel: one task per stroke on the engine's cluster.

Each stroke of each glyph is one task (:func:`encode_stroke_task`, the job of
:func:`~cewrite_drake.learning.glyphs.stroke_jobs`), run on an embedded Dask cluster of forked
workers (:func:`~.cluster.map_tasks`: a sweep's care for lost workers); with one worker or one
stroke, in this process (:func:`~cewrite_drake.learning.glyphs.encode_glyphs`). The same jobs,
function and settings either way: the same glyphs, byte for byte (the encoder is seeded and runs
with one BLAS thread).
"""

from __future__ import annotations

from ..artifacts import Glyph, char_label
from ..errors import UserError
from ..learning.encode import EncodeSettings
from ..learning.glyphs import encode_glyphs, glyphs_of, run_stroke_job, stroke_jobs
from .cluster import dask_worker_address, exception_line, map_tasks


def encode_stroke_task(task: dict) -> dict:
    """One stroke's encoding on a worker; never raises for its own errors:
    ``{"id", "status", "error", "cost", "dask_worker"}``."""
    result = {"id": task["id"], "status": "ok", "error": "", "cost": None, "dask_worker": dask_worker_address()}
    try:
        result["cost"] = run_stroke_job(task)
    except KeyboardInterrupt:
        result.update(status="crashed", error="interrupted (KeyboardInterrupt)")
    except BaseException as e:  # noqa: BLE001 - the stroke's error, reported with its glyph by the caller
        result.update(status="error", error=exception_line(e))
    return result


def encode_glyphs_parallel(prepared: dict, settings: EncodeSettings, *, sources: dict | None = None,
                           workers: int = 2, progress: bool = False) -> dict[str, Glyph]:
    """The glyphs of ``prepared`` (char -> (demos, meta), :func:`~cewrite_drake.learning.glyphs.glyph_demos`),
    their strokes encoded on ``min(workers, strokes)`` worker processes (1: in this process).
    Raises :class:`UserError` naming the glyph and stroke whose encoding failed."""
    jobs = stroke_jobs(prepared, settings)
    n = min(workers, len(jobs))
    if n <= 1:
        return encode_glyphs(prepared, settings, sources=sources, progress=progress)
    results = map_tasks(encode_stroke_task, jobs, workers=n, progress=progress, desc="glyph strokes")
    for job in jobs:
        result = results[job["id"]]
        if result["status"] != "ok":
            raise UserError(f"glyph {char_label(job['char'])} stroke {job['stroke']}: {result['error']}")
    return glyphs_of(prepared, {j["id"]: results[j["id"]]["cost"] for j in jobs}, settings, sources)
