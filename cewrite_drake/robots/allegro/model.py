"""The Allegro writing scene: model files, mount, the tripod grasp and the model loaders.

Scene: our Allegro right hand (``models/allegro/allegro_hand_right.urdf``) welded with its palm
above a writing table (``models/allegro/writing_table.sdf``, paper top at z = 0); the thumb,
index and middle fingertips hold a pen (``models/allegro/pen.sdf``, a free body) whose tip
touches the paper at the world origin at the initial grasp (geometry in :mod:`.grasp`).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.geometry import ProximityProperties, RoleAssign
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant

from pydrake.multibody.parsing import Parser

from ..models import add_package, add_welded_model, models_dir
from .grasp import PEN_MASS, PEN_RADIUS

HAND_URL = "package://cewrite_drake/allegro/allegro_hand_right.urdf"
TABLE_URL = "package://cewrite_drake/allegro/writing_table.sdf"
PEN_BODY = "pen"
MODEL_NAME = "allegro"

# hand_root in the world: the palm above the paper, fingers reaching forward and down to a pen
# leaning back at 50 deg whose tip is at the world origin (the paper's top face is z = 0).
# Found together with DEFAULT_GRASP and grasp.CONTACT_PHI by least squares (see grasp.py):
# every pad centre where the pen's barrel needs it (to 1e-6 mm), joints away from their limits,
# the palm's lowest corner >= 25 mm above the paper, pad centres >= 26.5 mm apart (no overlap).
HAND_MOUNT_XYZ = (-0.13296326384999554, 0.08123039138991908, 0.0568779781938004)
HAND_MOUNT_RPY = (0.08671954489791855, 1.060506314526142, -0.7703742707771732)
# The tripod grasp (rad), joint_0..joint_15; the ring finger is curled out of the way.
DEFAULT_GRASP = (
    -0.055255706158738684, 0.8926085688676031, 0.9072505090146806, 0.7448126166327698,  # index
    0.1290657322497417, 0.9448333427267404, 0.9351638500965246, 0.7501826617031829,  # middle
    0.0, 1.0, 1.0, 1.0,  # ring (joint_8..11), not used for writing
    0.9586433114815602, 0.5713307301809749, 0.8803469329661703, 0.7529832045885432,  # thumb
)
WRITING_JOINTS = tuple(range(0, 8)) + tuple(range(12, 16))  # index, middle, thumb: 12 DOF
RING_JOINTS = tuple(range(8, 12))


def hand_mount():
    """X_WH: the pose of ``hand_root`` in the world."""
    return RigidTransform(RollPitchYaw(*HAND_MOUNT_RPY), np.asarray(HAND_MOUNT_XYZ, dtype=float))


def add_hand(plant, *, X_WH=None):
    """Parse the hand into ``plant`` and weld ``hand_root`` at X_WH; returns its model instance."""
    model = add_welded_model(plant, HAND_URL, "hand_root", hand_mount() if X_WH is None else X_WH)
    plant.RenameModelInstance(model, MODEL_NAME)
    return model


def set_contact(scene_graph, plant, body, *, friction: float | None = None, modulus_Pa: float | None = None,
                named: str = "", mesh_m: float | None = None):
    """Replace the friction coefficient (static = dynamic), the hydroelastic modulus [Pa] and/or
    the hydroelastic mesh's resolution hint ``mesh_m`` [m] of the collision geometries of ``body``
    (those whose name ends with ``named``) in ``scene_graph`` (before the diagram is built)."""
    inspector = scene_graph.model_inspector()
    for geometry in plant.GetCollisionGeometriesForBody(body):
        if not inspector.GetName(geometry).endswith(named):
            continue
        props = ProximityProperties(inspector.GetProximityProperties(geometry))
        if friction is not None:
            props.UpdateProperty("material", "coulomb_friction", CoulombFriction(friction, friction))
        if modulus_Pa is not None:
            props.UpdateProperty("hydroelastic", "hydroelastic_modulus", float(modulus_Pa))
        if mesh_m is not None:
            props.UpdateProperty("hydroelastic", "resolution_hint", float(mesh_m))
        scene_graph.AssignRole(plant.get_source_id(), geometry, props, RoleAssign.kReplace)


def hand_plant(*, X_WH=None):
    """A finalised continuous MultibodyPlant of the hand alone (kinematics, figures, tests)."""
    plant = MultibodyPlant(0.0)
    add_hand(plant, X_WH=X_WH)
    plant.Finalize()
    return plant


def add_table(plant, *, X_WT):
    """Parse the writing table into ``plant``, its paper's top face at X_WT; returns its model instance."""
    return add_welded_model(plant, TABLE_URL, "table_top", X_WT)


def add_pen(plant, *, radius: float = PEN_RADIUS, X_WPen=None, mass: float = PEN_MASS):
    """Parse the pen into ``plant`` as a free body (no weld, no joint), its barrel ``radius`` [m]
    (the file's 4 mm replaced), its ``mass`` [kg] (the file's 15 g and its inertia scaled alike),
    its default pose X_WPen; returns its model instance."""
    parser = Parser(plant)
    add_package(parser)
    text = (models_dir() / "allegro" / "pen.sdf").read_text()
    barrel = f"<radius>{PEN_RADIUS:g}</radius>"
    if text.count(barrel) != 2:
        raise ValueError("pen.sdf: expected the barrel radius in its visual and its collision")
    text = text.replace(barrel, f"<radius>{float(radius)!r}</radius>")
    if mass != PEN_MASS:
        s = float(mass) / PEN_MASS
        inertia = "<ixx>2.456e-5</ixx><iyy>2.456e-5</iyy><izz>1.2e-7</izz>"
        if text.count(inertia) != 1 or text.count(f"<mass>{PEN_MASS:g}</mass>") != 1:
            raise ValueError("pen.sdf: expected its mass and inertia as written")
        text = text.replace(inertia, f"<ixx>{2.456e-5 * s!r}</ixx><iyy>{2.456e-5 * s!r}</iyy><izz>{1.2e-7 * s!r}</izz>")
        text = text.replace(f"<mass>{PEN_MASS:g}</mass>", f"<mass>{float(mass)!r}</mass>")
    (pen,) = parser.AddModelsFromString(text, "sdf")
    if X_WPen is not None:
        plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName(PEN_BODY, pen), X_WPen)
    return pen
