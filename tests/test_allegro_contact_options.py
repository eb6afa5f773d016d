"""The contact meshes of the pads and the pen's barrel as a scenario option (issue 20, item 4: the
plant's step): the hints reach SceneGraph, coarser ones give Drake's contact surfaces at the grasp
fewer polygons, and values beyond sense are refused before any run."""

import numpy as np
import pytest
from pydrake.geometry import HydroelasticContactRepresentation
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from cewrite_drake.errors import UserError
from cewrite_drake.robots.allegro.grasp import tripod_geometry
from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS, writing_hand
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, PEN_BODY, add_hand, add_pen, set_contact
from cewrite_drake.simulation.scenario import load_scenario


def _grasp_faces(pad_mesh, barrel_mesh):
    """(the pads' hints as SceneGraph has them, polygons of each pad-barrel contact surface) at the grasp."""
    hand = writing_hand()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.002)
    model = add_hand(plant)
    g = tripod_geometry(hand.pen_tip0)
    pen = add_pen(plant, X_WPen=RigidTransform(RotationMatrix(g.R_WPn), g.p_WTip))
    for tip in TRIPOD_TIPS:
        set_contact(scene_graph, plant, plant.GetBodyByName(tip, model), mesh_m=pad_mesh)
    set_contact(scene_graph, plant, plant.GetBodyByName(PEN_BODY, pen), named="barrel", mesh_m=barrel_mesh)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), model, np.asarray(DEFAULT_GRASP))
    inspector = scene_graph.model_inspector()
    hints = {inspector.GetProximityProperties(geometry).GetProperty("hydroelastic", "resolution_hint")
             for tip in TRIPOD_TIPS for geometry in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(tip, model))}
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    surfaces = query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)
    return hints, sorted(s.num_faces() for s in surfaces)


def test_coarser_meshes_reach_scene_graph_and_make_fewer_contact_polygons():
    hints, faces = _grasp_faces(None, None)
    coarse_hints, coarse = _grasp_faces(0.008, 0.004)
    assert hints == {0.004} and coarse_hints == {0.008}
    assert len(faces) == len(coarse) >= 3  # each pad touches the barrel at the grasp (and the tip the paper: not here)
    assert sum(coarse) < 0.75 * sum(faces)


@pytest.mark.parametrize("override", ["robot.pad_mesh_m=-0.001", "robot.barrel_mesh_m=0.5", "robot.pad_mesh_m=nan"])
def test_contact_meshes_beyond_sense_are_one_error_before_the_run(override):
    with pytest.raises(UserError, match=override.split("=")[0].split(".")[1]):
        load_scenario("allegro_write_e_real", [override])
