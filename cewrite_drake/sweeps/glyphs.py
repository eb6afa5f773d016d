"""A glyph library's strokes encoded in parallel: one task per stroke on the sweep engine.

Each stroke of each glyph is one task (:func:`encode_stroke_task`: Algorithm 1 on that stroke's
demos in glyph units, :func:`~cewrite_drake.learning.glyphs.encode_stroke`), run on an embedded
Dask cluster (:func:`~.engine.map_tasks`) when more than one worker is asked for and there is more
than one stroke, else in this process, one after the other: the same function and settings, so
the same glyphs either way (the encoder is seeded and runs with one BLAS thread).
"""

from __future__ import annotations

import math
from dataclasses import asdict

from tqdm import tqdm

from ..artifacts import Glyph, char_label, glyph_file_stem
from ..errors import UserError
from ..learning.data import Demos
from ..learning.encode import EncodeSettings
from ..learning.glyphs import assemble_glyph, encode_stroke
from .engine import map_tasks
from .tasks import dask_worker_address, exception_line


def encode_stroke_task(task: dict) -> dict:
    """One stroke's encoding (on a worker or here); never raises for its own errors:
    ``{"id", "status", "error", "cost", "dask_worker"}``."""
    result = {"id": task["id"], "status": "ok", "error": "", "cost": None, "dask_worker": dask_worker_address()}
    try:
        result["cost"] = _encode(task)
    except KeyboardInterrupt:
        result.update(status="crashed", error="interrupted (KeyboardInterrupt)")
    except BaseException as e:  # noqa: BLE001 - the stroke's error, reported with its glyph by the caller
        result.update(status="error", error=exception_line(e))
    return result


def _encode(task: dict):
    demos = Demos(task["positions"], math.nan, task["source"], tuple(task["indices"]))
    return encode_stroke(demos, EncodeSettings(**task["settings"]))


def _in_process(task: dict) -> dict:
    try:
        return {"status": "ok", "cost": _encode(task)}
    except UserError as e:
        return {"status": "error", "error": exception_line(e)}


def stroke_tasks(prepared: dict, settings: EncodeSettings) -> list[dict]:
    """The tasks of ``prepared`` (char -> (strokes' :class:`Demos` in glyph units, meta), from
    :func:`~cewrite_drake.learning.glyphs.glyph_demos`), the longest strokes first (the last
    tasks to start are the short ones: the workers finish together)."""
    tasks = [{"id": f"{glyph_file_stem(c)}-{k}", "char": c, "stroke": k, "positions": d.positions, "source": d.source,
              "indices": list(d.indices), "settings": asdict(settings), "samples": d.n_samples}
             for c, (demos, _) in prepared.items() for k, d in enumerate(demos)]
    return sorted(tasks, key=lambda t: -t["samples"])


def encode_glyphs(prepared: dict, settings: EncodeSettings, *, sources: dict | None = None, workers: int = 1,
                  progress: bool = False) -> dict[str, Glyph]:
    """The glyphs of ``prepared`` (char -> (demos, meta), :func:`stroke_tasks`), by character.

    ``workers`` > 1 and more than one stroke: on an embedded cluster of ``min(workers, strokes)``
    processes; else in this process. ``sources``: char -> source text for the glyphs' meta.
    Raises :class:`UserError` naming the glyph and stroke whose encoding failed.
    """
    tasks = stroke_tasks(prepared, settings)
    n = min(workers, len(tasks))
    if n > 1:
        results = map_tasks(encode_stroke_task, tasks, workers=n, progress=progress, desc="glyph strokes")
    else:
        results = {t["id"]: _in_process(t) for t in tqdm(tasks, desc="glyph strokes", disable=not progress,
                                                                leave=False)}
    for task in tasks:
        result = results[task["id"]]
        if result["status"] != "ok":
            raise UserError(f"glyph {char_label(task['char'])} stroke {task['stroke']}: {result['error']}")
    glyphs = {}
    for c, (demos, meta) in prepared.items():
        costs = [results[f"{glyph_file_stem(c)}-{k}"]["cost"] for k in range(len(demos))]
        glyphs[c] = assemble_glyph(c, costs, source=(sources or {}).get(c, ""), settings=settings, meta=meta)
    return glyphs
