"""The Allegro writing scene: model files, mount, the tripod grasp and the model loaders.

Scene: our Allegro right hand (``models/allegro/allegro_hand_right.urdf``) welded upside down
over a writing table (``models/allegro/writing_table.sdf``); the thumb, index and middle
fingertips hold a virtual pen whose tip touches the paper at the initial grasp.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant

from ..models import add_welded_model

HAND_URL = "package://cewrite_drake/allegro/allegro_hand_right.urdf"
TABLE_URL = "package://cewrite_drake/allegro/writing_table.sdf"
MODEL_NAME = "allegro"

# hand_root in the world: fingers pointing down (roll pi), palm 0.205 m above the world origin.
HAND_MOUNT_XYZ = (0.0, 0.0, 0.30)
HAND_MOUNT_RPY = (np.pi, 0.0, 0.0)
# The tripod grasp (rad), joint_0..joint_15: found once by least squares on the fingertip
# distances (thumb-index and thumb-middle 30 mm, index-middle 22 mm), a near-vertical
# triangle normal and joints near mid-range; the ring finger is curled out of the way.
DEFAULT_GRASP = (
    -0.086, 1.017, 0.864, 0.690,   # index  (joint_0..3)
    0.160, 0.989, 0.949, 0.749,    # middle (joint_4..7)
    0.000, 1.000, 1.000, 1.000,    # ring   (joint_8..11), not used for writing
    0.929, 0.493, 1.016, 0.803,    # thumb  (joint_12..15)
)
WRITING_JOINTS = tuple(range(0, 8)) + tuple(range(12, 16))  # index, middle, thumb: 12 DOF
PEN_LENGTH = 0.06  # m from the virtual frame's origin to the pen tip, straight down at the grasp


def hand_mount():
    """X_WH: the pose of ``hand_root`` in the world."""
    return RigidTransform(RollPitchYaw(*HAND_MOUNT_RPY), np.asarray(HAND_MOUNT_XYZ, dtype=float))


def add_hand(plant, *, X_WH=None):
    """Parse the hand into ``plant`` and weld ``hand_root`` at X_WH; returns its model instance."""
    model = add_welded_model(plant, HAND_URL, "hand_root", hand_mount() if X_WH is None else X_WH)
    plant.RenameModelInstance(model, MODEL_NAME)
    return model


def hand_plant(*, X_WH=None):
    """A finalised continuous MultibodyPlant of the hand alone (kinematics, figures, tests)."""
    plant = MultibodyPlant(0.0)
    add_hand(plant, X_WH=X_WH)
    plant.Finalize()
    return plant


def add_table(plant, *, X_WT):
    """Parse the writing table into ``plant``, its paper's top face at X_WT; returns its model instance."""
    return add_welded_model(plant, TABLE_URL, "table_top", X_WT)
