"""The entry points for simulation scripts, in one place.

    import cewrite_drake.api as cw

    demos = cw.load_lasa("GShape")                       # or cw.load_demo_file("mine.csv")
    cost = cw.encode(demos, cw.EncodeSettings(seed=0))    # Algorithm 1 -> CostModel
    cost.save("G.npz"); cost = cw.CostModel.load("G.npz")
    scenario = cw.load_scenario("kuka_write_G", ["timing.writing_s=5"])  # shipped name or YAML file
    result = cw.run(scenario)                             # -> SimulationResult (trace, metrics)
    trajectory = cw.decode_allegro(cost)                  # Algorithm 2 on the Allegro hand
    summary = cw.run_sweep(cw.load_spec("lasa_loo"), "runs/loo", workers=2)  # a sweep on Dask
    cw.cost_model_gaussian(cost).scores(held_out_demo)    # held-out log-likelihood per step, RMSE
    glyph = cw.build_glyph("T", "T.csv")                  # a demo,stroke,x,y file -> Glyph (docs/glyphs.md)
    layout = cw.layout_text("We", cw.shipped_library(), height_m=0.05, width_m=0.3)  # -> TextLayout
    result = cw.run_text(cw.load_scenario("kuka_write_G_lqg"), layout, text="We")
                                                          # the text in one run (examples/write_a_word.py)

To add your own LeafSystem to the writing diagram (a disturbance, a sensor, a logger), pass
``extend=f`` to :func:`run` (or :func:`build_writing_diagram`): ``f(builder, station, ports)`` is
called just before the diagram is built (``examples/custom_disturbance.py``). Each robot is a
station and a controller apart (``docs/ports.md``): :func:`serve_station` runs the station alone
over LCM, :func:`run_controller` the controller alone against whatever answers on the bus. A robot's own
physical check is a :class:`Monitor` returned by its driver's ``monitors``; a run that one stops
raises :class:`DivergenceError` (``.check``, ``.t``).
"""

from .artifacts import CostModel, Glyph, JointTrajectory, load_library, shipped_library
from .errors import DivergenceError, UserError
from .learning.data import Demos, StrokeDemos, lasa_shapes, load_demo_file, load_lasa, load_strokes, particle_demos
from .learning.glyphs import build_glyph
from .learning.layout import PlacedGlyph, PlacedStroke, TextLayout, layout_text
from .learning.decode import DecodeSettings, decode
from .learning.encode import EncodeSettings, encode
from .learning.heldout import (
    PerTimeGaussian, cost_model_gaussian, leave_one_out, mean_covariance_model, tangent_normal_model,
)
from .learning.letters import LetterSource, load_cost
from .robots.allegro.config import AllegroRobot
from .robots.allegro.decoding import decode_allegro
from .robots.base import Monitor, Station, find_subsystem, truth_paths
from .robots.kuka.config import KukaRobot
from .simulation.bus import run_controller, serve_station
from .simulation.diagram import WritingDiagram, build_writing_diagram
from .simulation.outputs import simulate_to_folder, write_outputs
from .simulation.runner import SimulationResult, plan_scenario, run
from .simulation.scenario import Push, Timing, WritingScenario, load_scenario, shipped_scenarios
from .simulation.text import run_text, text_metrics, write_text_to_folder
from .sweeps.engine import SweepSummary, run_sweep
from .sweeps.spec import SweepSpec, load_spec, shipped_sweeps

__all__ = [
    "AllegroRobot", "CostModel", "DecodeSettings", "Demos", "DivergenceError", "EncodeSettings", "JointTrajectory",
    "KukaRobot", "LetterSource", "Monitor", "PerTimeGaussian", "Push", "SimulationResult", "SweepSpec", "SweepSummary",
    "Timing", "UserError", "WritingDiagram", "WritingScenario", "cost_model_gaussian", "leave_one_out", "load_spec",
    "mean_covariance_model", "run_sweep", "shipped_sweeps", "tangent_normal_model",
    "build_writing_diagram", "decode", "decode_allegro", "encode", "lasa_shapes", "load_cost", "load_demo_file",
    "load_lasa", "load_scenario", "particle_demos", "plan_scenario", "run", "shipped_scenarios",
    "simulate_to_folder", "write_outputs", "Station", "find_subsystem", "truth_paths", "run_controller",
    "serve_station", "Glyph", "StrokeDemos", "PlacedGlyph", "PlacedStroke", "TextLayout", "build_glyph", "layout_text",
    "load_library", "load_strokes", "shipped_library", "run_text", "text_metrics", "write_text_to_folder",
]
