"""A run's output folder and its recording: the one writer for both robots.

:func:`simulate_to_folder` plans the scenario (a user error is raised before any Meshcat opens),
opens a Meshcat (quiet, or ``live`` with its URL printed and the simulation paced to real time),
frames the letter with the camera, runs, and writes into a staged folder that replaces
``out_dir`` at the end under the output contract of :mod:`cewrite_drake.files` (a failed or
interrupted run leaves no partial folder; an existing folder is replaced only if it is a
previous cewrite output; ``--out`` never holds an input):

* ``metrics.json`` (the schema of :mod:`.metrics`), ``trace.npz`` (the logged arrays of
  :class:`~.runner.SimulationResult`), ``scenario.yaml`` (the scenario as run, paths resolved),
  ``diagram.dot`` (Graphviz source of the diagram), ``trace.png``;
* ``recording.html`` (the Meshcat recording, self-contained) when recording is on, its closed
  solids drawn front faces only (:func:`cull_back_faces`);
* ``decoded.npz`` (the joint trajectory that was executed) for a robot that decodes.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import logging
import sys
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Meshcat, MeshcatVisualizerParams, Role, Sphere

from ..artifacts import atomic_savez
from ..files import atomic_write_text, staged_output_dir
from ..plots.writing import trace_figure
from .bus import DEFAULT_START_TIMEOUT_S, run_controller, serve_station
from .metrics import json_safe
from .runner import DEFAULT_MAX_STEPS, SimulationResult, check_bounds, plan_scenario, run
from .scenario import WritingScenario

#: The camera looks at the letter's centre from this direction in the paper's frame (letter x,
#: letter y, paper normal; unit after normalising): from where a reader sits, a little to the
#: right, above the paper, so the letter reads upright for either robot.
CAMERA_DIRECTION = np.array([0.25, -0.7, 0.67])


def quiet_meshcat() -> Meshcat:
    """A ``Meshcat`` made without Drake's INFO line about its URL (for recordings only), so that
    a user error is the only line on stderr."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat()
    finally:
        logger.setLevel(level)


def frame_letter(meshcat: Meshcat, plan, distance: float = 0.0) -> None:
    """Aim the camera at the letter's centre from ``distance`` [m] (0: four times the letter's size)."""
    ref = np.asarray(plan.letter.reference, dtype=float)
    center = 0.5 * (ref.min(axis=0) + ref.max(axis=0))
    size = float(np.max(np.ptp(ref, axis=0)))
    d = distance if distance > 0 else 4.0 * size
    plane = plan.letter.plane
    direction = np.column_stack([plane.axes, plane.normal]) @ CAMERA_DIRECTION
    eye = center + d * direction / np.linalg.norm(direction)
    meshcat.SetCameraPose(camera_in_world=eye, target_in_world=center)


#: Drake's shapes that Meshcat draws as closed three.js solids (BoxGeometry, SphereGeometry, ...):
#: their inside is never seen, so their back faces need not be drawn.
CLOSED_SHAPES = (Box, Capsule, Cylinder, Ellipsoid, Sphere)

#: three.js's ``THREE.FrontSide`` (``material.side``; Drake's MeshcatVisualizer gives every
#: material ``THREE.DoubleSide``, 2).
FRONT_SIDE = 0.0


def visualizer_path(inspector, geometry_id, prefix: str = MeshcatVisualizerParams().prefix) -> str:
    """The Meshcat path where Drake's ``MeshcatVisualizer`` (its ``prefix``) draws ``geometry_id``:
    ``/drake/<prefix>/<frame>/<geometry>``, the scoped names' ``::`` as ``/`` (the world frame
    adds no part)."""
    frame = inspector.GetFrameId(geometry_id)
    parts = [f"/drake/{prefix}"]
    if frame != inspector.world_frame_id():
        parts.append(inspector.GetName(frame))
    parts.append(inspector.GetName(geometry_id))
    return "/".join(parts).replace("::", "/")


def cull_back_faces(meshcat: Meshcat, scene_graph, prefix: str = MeshcatVisualizerParams().prefix) -> list[str]:
    """Draw only the front faces of the illustration's closed solids (:data:`CLOSED_SHAPES`) that
    ``meshcat`` shows (``material.side`` of the mesh at ``<path>/<object>`` set to
    :data:`FRONT_SIDE`); returns their paths.

    Why: Drake draws every material double-sided, so a browser without a GPU (SwiftShader, the
    software WebGL of headless Chromium) shades each solid's hidden back faces too, about half of
    a frame's cost when the hand and the table fill the view (``reports/allegro_speed.md``). The
    picture is the same: a closed solid's back faces are behind its front ones. Call it once the
    visualizer has drawn the scene (after a run); a recording made after keeps the setting."""
    inspector = scene_graph.model_inspector()
    paths = []
    for geometry_id in inspector.GetAllGeometryIds(Role.kIllustration):
        path = visualizer_path(inspector, geometry_id, prefix)
        if isinstance(inspector.GetShape(geometry_id), CLOSED_SHAPES) and meshcat.HasPath(path):
            meshcat.SetProperty(f"{path}/<object>", "material.side", FRONT_SIDE)  # the mesh, not its group
            paths.append(path)
    return paths


def write_outputs(result: SimulationResult, out_dir, *, html: str | None = None) -> list[Path]:
    """Write every output of ``result`` into ``out_dir`` (see the module doc); returns the paths."""
    out_dir = Path(out_dir)
    metrics = json_safe(result.metrics)
    paths = [
        atomic_write_text(out_dir / "metrics.json", json.dumps(metrics, indent=1) + "\n"),
        atomic_savez(out_dir / "trace.npz", **result.trace),
        atomic_write_text(out_dir / "scenario.yaml", yaml_dump_typed(result.scenario)),
        atomic_write_text(out_dir / "diagram.dot", result.diagram_dot),
    ]
    if "pen_tip" in result.trace:  # (a controller over a bus knows no pen tip: the station does)
        paths.append(trace_figure(result.trace, result.plan.letter, metrics, out_dir / "trace.png"))
    trajectory = getattr(result.plan, "trajectory", None)
    if trajectory is not None:
        paths.append(trajectory.save(out_dir / "decoded.npz"))
    if html is not None:
        paths.append(atomic_write_text(out_dir / "recording.html", html))
    return paths


def scenario_inputs(scenario: WritingScenario) -> list[str]:
    """The files a scenario reads (cost models, a decoded trajectory): what ``--out`` must not hold."""
    robot = scenario.robot
    paths = [scenario.letter.artifact, getattr(getattr(robot, "weights_from", None), "artifact", ""),
             getattr(robot, "trajectory", "")]
    return [p for p in paths if p]


def simulate_to_folder(scenario: WritingScenario, out_dir, *, live: bool = False, end_time: float | None = None,
                       progress: bool = False, on_url=None, inputs=(), force: bool = False,
                       max_steps: int = DEFAULT_MAX_STEPS, station: bool = False, allow_network: bool = False,
                       wait_s: float = DEFAULT_START_TIMEOUT_S, plan=None, add_metrics=None) -> dict:
    """Plan, simulate (recorded, or ``live`` at real-time pace) and write ``scenario``'s outputs
    into ``out_dir`` (staged); returns the JSON-able metrics. ``live`` reports Meshcat's URL
    through ``on_url(text)`` (default: a line on stderr, so stdout stays the metrics).

    ``inputs`` (e.g. the scenario file) and the scenario's own files may not lie inside
    ``out_dir``; ``force`` replaces an existing folder that is not a cewrite output; the run's
    size is checked against ``max_steps`` (:func:`~.runner.check_bounds`) before any work.

    With ``robot.interface: lcm`` the controller runs alone against the bus
    (:func:`~.bus.run_controller`: no recording, its own signals and the bus's timing); with
    ``station`` the station runs alone at real-time pace (:func:`~.bus.serve_station`, ``cewrite
    station``), recorded as a run is. ``allow_network`` permits a bus that may leave the machine;
    ``wait_s`` is how long either waits for the other.

    ``plan``: the scenario's plan if already made (a text's, :mod:`.text`); ``add_metrics(result)
    -> dict``: further metrics of the finished run, merged before anything is written."""
    check_bounds(scenario, max_steps=max_steps)
    over_bus = scenario.robot.interface == "lcm" and not station
    if station or over_bus:
        scenario.lcm_params(allow_network=allow_network)  # a refused bus: before any work
    with staged_output_dir(out_dir, inputs=[*inputs, *scenario_inputs(scenario)], force=force) as tmp:
        plan = plan_scenario(scenario, progress=progress) if plan is None else plan
        if over_bus:
            result = run_controller(scenario, plan, allow_network=allow_network, start_timeout_s=wait_s,
                                    end_time=end_time)
            write_outputs(result, tmp)
            return json_safe(result.metrics)
        record = scenario.recording.enabled
        meshcat = None
        if live:
            meshcat = Meshcat()
            (on_url or (lambda text: print(text, file=sys.stderr, flush=True)))(f"meshcat: {meshcat.web_url()}")
            config = copy.deepcopy(scenario.simulator_config)
            config.target_realtime_rate = 1.0
            scenario = dataclasses.replace(scenario, simulator_config=config)
        elif record:
            meshcat = quiet_meshcat()
        if meshcat is not None:
            frame_letter(meshcat, plan, scenario.recording.camera_distance_m)

        scene = []  # the built diagram's SceneGraph, for the recording's culling

        def start(built):
            scene.append(built.scene_graph)
            if record and built.visualizer is not None:
                built.visualizer.StartRecording(set_transforms_while_recording=not live)

        if station:
            result = serve_station(scenario, plan, meshcat=meshcat, on_built=start, allow_network=allow_network,
                                   start_timeout_s=wait_s, end_time=end_time)
        else:
            result = run(scenario, plan=plan, meshcat=meshcat, end_time=end_time, on_built=start, max_steps=max_steps)
        if add_metrics is not None:
            result.metrics.update(add_metrics(result))
        html = None
        if record and meshcat is not None:
            cull_back_faces(meshcat, scene[0])
            meshcat.StopRecording()
            meshcat.PublishRecording()
            html = meshcat.StaticHtml()
        write_outputs(result, tmp, html=html)
    return json_safe(result.metrics)
