"""Draw the Graphviz picture of every shipped scenario's diagram next to its YAML (needs ``dot``).

    python benchmarks/draw_diagrams.py            # diagrams/<scenario>.svg for every shipped scenario

The diagram's structure does not depend on the plan's numbers, so the Allegro's letter is decoded
with a few CEM iterations here to keep this quick.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cewrite_drake.plots.common import graphviz_svg
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.outputs import quiet_meshcat
from cewrite_drake.simulation.runner import plan_scenario
from cewrite_drake.simulation.scenario import load_scenario, shipped_scenarios

QUICK = {"kuka": [], "allegro": ["robot.iterations=2"]}


def draw(name: str, path: Path, out_dir: Path | None) -> Path:
    shipped = load_scenario(path)
    quick = QUICK[shipped.robot_name]
    if getattr(shipped.robot, "pen", "") == "physical":
        quick = ["robot.iterations=150"]  # the physical pen refuses a letter decoded too coarsely to reach
    scenario = load_scenario(path, quick)
    built = build_writing_diagram(scenario, plan_scenario(scenario), meshcat=quiet_meshcat())
    target = (out_dir or path.parent) / f"{name}.svg"
    return graphviz_svg(built.diagram.GetGraphvizString(max_depth=1), target)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="folder for the SVG files (default: next to each scenario)")
    args = parser.parse_args(argv)
    out_dir = Path(args.out) if args.out else None
    written = [str(draw(name, path, out_dir)) for name, path in shipped_scenarios().items()]
    print(json.dumps({"written": written}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
