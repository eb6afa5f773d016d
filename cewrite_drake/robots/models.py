"""The project's own robot models, as a Drake package, and the helpers that add them to a plant.

The model files live in the repository's top-level ``models/`` folder, which the build maps
into the installed package as ``cewrite_drake.models`` (see ``pyproject.toml``), so a plain
``pip install .`` carries them: nothing is looked up beside the source tree and nothing is
downloaded. ``package://cewrite_drake/...`` URLs resolve to that folder.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from pydrake.multibody.parsing import Parser

from ..errors import UserError

PACKAGE_NAME = "cewrite_drake"


def models_dir() -> Path:
    """The folder holding ``package.xml`` for ``package://cewrite_drake/...`` URLs."""
    path = Path(str(files("cewrite_drake.models")))
    if not (path / "package.xml").is_file():
        raise UserError(f"model folder not found at {path}; reinstall cewrite-drake")
    return path


def add_package(parser: Parser) -> None:
    """Register ``cewrite_drake`` with a pydrake ``Parser``'s package map (idempotent)."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))


def add_welded_model(plant, url: str, frame: str, X_WF=None):
    """Parse the one model at ``url`` into ``plant``, weld its ``frame`` to the world at ``X_WF``
    (identity by default); returns the model instance."""
    parser = Parser(plant)
    add_package(parser)
    (model,) = parser.AddModels(url=url)
    if X_WF is None:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(frame, model))
    else:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(frame, model), X_WF)
    return model
