"""``cewrite demo``: the main job on built-in defaults.

Encodes GShape (and the Sec. IV-A particle) with seed 0 and draws the encoding figures, then
writes G with the KUKA arm, pushed, as the shipped scenario ``kuka_write_G_real`` says (the LQR
impedance with a Kalman state observer on an arm that is not its model: mass, inertia and
friction errors, delays with jitter, sensor noise), with a Meshcat recording.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed

from ..files import atomic_write_text, staged_output_dir
from ..learning.letters import LetterSource
from ..learning.report_models import report_models
from ..plots.encoding import draw_encoding_figures
from .outputs import simulate_to_folder
from .scenario import load_scenario

DEMO_SCENARIO = "kuka_write_G_real"


def write_encoding(*, out_dir, cost=None, progress: bool = False) -> list[Path]:
    """The demo's ``encoding/``: the models it encodes (``G.npz`` unless ``cost`` is given, and
    the particle's) and the encoding figures drawn from them; returns the written paths."""
    models = report_models(cost=cost, particle=None, seed=0, progress=progress)
    written = [model.save(Path(out_dir) / name) for name, model in models.encoded.items()]
    return written + draw_encoding_figures(out_dir, models.gshape, models.particle)


def run_demo(out_dir, *, cost=None, progress: bool = False, force: bool = False) -> Path:
    """Write everything under ``out_dir`` (staged, the output contract of :mod:`cewrite_drake.files`:
    a failed demo leaves no partial folder, and an older ``out_dir`` as it was; ``force``
    replaces a folder that is not a cewrite output); returns the path of ``kuka_G/recording.html``.

    ``encoding/``: the figures and ``G.npz`` (GShape encoded with seed 0 unless ``cost`` names a
    GShape cost model); ``kuka_write_G_real.yaml``: the shipped scenario with that artifact as its
    letter (the path relative to the copy); ``kuka_G/``: the run's outputs.
    """
    out_dir = Path(out_dir)
    scenario = load_scenario(DEMO_SCENARIO)
    with staged_output_dir(out_dir, inputs=[cost] if cost else [], force=force) as tmp:
        write_encoding(out_dir=tmp / "encoding", cost=cost, progress=progress)
        artifact = str(Path(cost).resolve()) if cost else "encoding/G.npz"  # relative: resolves next to the copy
        scenario = dataclasses.replace(scenario, letter=LetterSource(artifact=artifact))
        path = atomic_write_text(tmp / f"{DEMO_SCENARIO}.yaml", yaml_dump_typed(scenario))
        simulate_to_folder(load_scenario(path), tmp / "kuka_G", progress=progress)
    return out_dir / "kuka_G" / "recording.html"
