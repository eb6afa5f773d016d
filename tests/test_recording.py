"""The Meshcat recording's scene (issue 20, item 6): the ink on the paper, the solids front-sided.

The ink's ribbons are checked against the closed form (a pen tip's contact point is its
projection onto the writing plane), the culling against the recording's own commands (every
closed solid the visualizer drew gets ``material.side`` = front, nothing else), and both in
headless Chromium (skipped without one): the page's meshes as three.js holds them.
"""

from __future__ import annotations

import base64
import re

import msgpack
import numpy as np
import pytest
from pydrake.geometry import (Box, Capsule, Cylinder, Ellipsoid, Meshcat, MeshcatVisualizer, MeshcatVisualizerParams,
                              Sphere)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from cdp import Browser, find_chromium
from cewrite_drake.numerics.frames import WritingPlane
from cewrite_drake.simulation.outputs import FRONT_SIDE, cull_back_faces
from cewrite_drake.simulation.systems import INK_LIFT_M, InkTrace

#: three.js's names of the geometries Meshcat makes for Drake's closed shapes.
CLOSED_GEOMETRIES = {"BoxGeometry", "SphereGeometry", "CylinderGeometry", "CapsuleGeometry"}


def commands(html: str) -> list[dict]:
    """The Meshcat commands of a recording (each a base64 msgpack data URI that the page fetches)."""
    found = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)', html)
    return [msgpack.unpackb(base64.b64decode(b), raw=False, strict_map_key=False) for b in found]


def tilted_plane(rng) -> WritingPlane:
    R = RollPitchYaw(*rng.uniform(-0.6, 0.6, 3)).ToRotationMatrix().matrix()
    return WritingPlane(rng.uniform(-0.5, 0.5, 3), R[:, :2])


@pytest.mark.parametrize("seed", range(5))
def test_the_ink_is_a_ribbon_through_the_tips_contact_points_lifted_over_the_paper(seed):
    rng = np.random.default_rng(seed)
    plane = tilted_plane(rng)
    ink = InkTrace(Meshcat(), plane=plane, period=0.02, dot_radius=0.0006)
    # tips along a curve in the plane, pressed into the paper or just above it (within the tolerance)
    s = np.linspace(0.0, 1.0, 12)
    uv = np.column_stack([0.02 * np.cos(3 * s), 0.01 * np.sin(5 * s)])
    height = rng.uniform(-3e-4, 1.5e-3, len(s))
    tips = plane.origin + uv @ plane.axes.T + np.outer(height, plane.normal)
    vertices, faces = ink.ribbon(tips)
    v = vertices.T
    assert v.shape == (2 * len(s), 3) and faces.shape == (3, 2 * (len(s) - 1))
    # every vertex INK_LIFT_M over the plane, whatever the tip's height
    np.testing.assert_allclose((v - plane.origin) @ plane.normal, INK_LIFT_M, atol=1e-12)
    # each pair centred on the tip's contact point (its projection onto the plane), the ink's width apart
    contact = plane.origin + uv @ plane.axes.T
    np.testing.assert_allclose(0.5 * (v[0::2] + v[1::2]), contact + INK_LIFT_M * plane.normal, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(v[1::2] - v[0::2], axis=1), 2 * 0.0006, rtol=1e-9)
    # across the path: perpendicular to the path's direction and to the normal
    across = v[1::2] - v[0::2]
    np.testing.assert_allclose(across @ plane.normal, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(across * np.gradient(contact, axis=0), axis=1), 0.0, atol=1e-12)


def solids_scene(meshcat):
    """A diagram whose plant has visuals of each closed shape (on free bodies of two model
    instances, on the world) and a MeshcatVisualizer; (diagram, scene_graph, how many visuals)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    first, other = plant.AddModelInstance("first"), plant.AddModelInstance("other")
    a = plant.AddRigidBody("a", first, SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    b = plant.AddRigidBody("b", other, SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    shapes = [(a, Box(0.1, 0.2, 0.3), "box"), (a, Sphere(0.05), "ball"), (b, Cylinder(0.02, 0.1), "rod"),
              (b, Capsule(0.02, 0.1), "pill"), (plant.world_body(), Ellipsoid(0.1, 0.2, 0.05), "egg"),
              (plant.world_body(), Box(1.0, 1.0, 0.01), "floor")]
    for body, shape, name in shapes:
        plant.RegisterVisualGeometry(body, RigidTransform([0.0, 0.0, 0.1]), shape, name, np.array([0.5, 0.5, 0.5, 1.0]))
    plant.Finalize()
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams())
    return builder.Build(), scene_graph, len(shapes)


def test_every_closed_solid_the_visualizer_drew_is_front_sided_and_nothing_else():
    meshcat = Meshcat()
    diagram, scene_graph, n = solids_scene(meshcat)
    context = diagram.CreateDefaultContext()
    diagram.ForcedPublish(context)  # the visualizer draws the scene
    paths = cull_back_faces(meshcat, scene_graph)
    assert len(paths) == n and all(meshcat.HasPath(p) for p in paths)
    recorded = commands(meshcat.StaticHtml())
    drawn = {c["path"] for c in recorded if c["type"] == "set_object"
             and c["object"]["geometries"][0]["type"] in CLOSED_GEOMETRIES}
    sides = {c["path"]: c["value"] for c in recorded if c["type"] == "set_property" and c["property"] == "material.side"}
    assert len(drawn) == n and set(sides) == {f"{p}/<object>" for p in drawn} == {f"{p}/<object>" for p in paths}
    assert set(sides.values()) == {FRONT_SIDE}


@pytest.fixture(scope="module")
def chromium():
    binary = find_chromium()
    if binary is None:
        pytest.skip("no Chromium on PATH (Debian: apt-get install chromium); the browser tests need one")
    browser = Browser(binary, timeout_s=120, flags=("--use-gl=swiftshader", "--enable-unsafe-swiftshader"))
    yield browser
    browser.close()


def test_in_the_browser_the_solids_are_front_sided_and_the_ink_lies_on_the_paper(chromium, tmp_path):
    """A recorded scene (the solids and an ink trace of a tip pressed into a horizontal paper),
    opened in headless Chromium: its three.js meshes, at the animation's end."""
    meshcat = Meshcat()
    diagram_scene, scene_graph, n = solids_scene(meshcat)
    plane = WritingPlane(np.array([0.0, 0.0, 0.1]), np.eye(3)[:, :2])
    times = np.arange(0.0, 0.401, 0.01)
    tip = np.vstack([0.1 * times, 0.05 * times ** 2, np.full_like(times, 0.1 - 2e-4)])  # 0.2 mm into the paper
    builder = DiagramBuilder()
    builder.AddSystem(diagram_scene)
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, tip)))
    ink = builder.AddSystem(InkTrace(meshcat, plane=plane, period=0.05))
    builder.Connect(source.get_output_port(), ink.pen_tip_port)
    diagram = builder.Build()
    visualizer = next(s for s in diagram_scene.GetSystems() if isinstance(s, MeshcatVisualizer))
    simulator = Simulator(diagram)
    visualizer.StartRecording(set_transforms_while_recording=False)
    simulator.AdvanceTo(0.41)  # past the sample (and piece) at 0.4 s
    cull_back_faces(meshcat, scene_graph)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    page_path = tmp_path / "recording.html"
    page_path.write_text(meshcat.StaticHtml())
    page = chromium.new_page(page_path.as_uri(), width=320, height=240)
    page.wait_for("typeof viewer !== 'undefined' && viewer.animator.duration > 0", timeout_s=60)
    seen = page.evaluate("""(() => {
        const a = viewer.animator; a.pause(); a.seek(a.duration);
        const solids = [], ink = [];
        viewer.scene.traverse(o => {
          if (!o.isMesh) return;
          if (/^(Box|Sphere|Cylinder|Capsule)Geometry$/.test(o.geometry.type)) solids.push(o.material.side);
          let shown = true;
          for (let p = o; p; p = p.parent) shown = shown && p.visible;
          if (o.geometry.type == "BufferGeometry") ink.push([shown, o.material.side, Array.from(o.geometry.attributes.position.array)]);
        });
        return {solids: solids, ink: ink};
    })()""")
    assert sorted(seen["solids"]) == [0] * n  # every solid front-sided, none else counted
    assert len(seen["ink"]) == 4  # pieces at 0.1, 0.2, 0.3, 0.4 s
    for shown, side, flat in seen["ink"]:
        v = np.reshape(flat, (-1, 3))
        assert shown and side == 2  # the flat ribbon seen from either side, drawn by the end
        np.testing.assert_allclose(v[:, 2], 0.1 + INK_LIFT_M, atol=1e-7)  # over the paper, not at the pressed tip
        mid = 0.5 * (v[0::2] + v[1::2])
        x = mid[:, 0]
        np.testing.assert_allclose(mid[:, 1], 0.05 * (x / 0.1) ** 2, atol=1e-6)  # on the tip's path
