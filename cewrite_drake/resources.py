"""Where the project's own files are: the ``models/`` package and the ``diagrams/`` scenarios.

The models live at the top of the repository (the design card's layout), next to the
``cewrite_drake`` package; the project is installed in editable mode (``pip install -e``) so
that they are found from any working directory.
"""

from __future__ import annotations

from pathlib import Path

from .errors import UserError

REPO_ROOT = Path(__file__).resolve().parent.parent
MODELS_DIR = REPO_ROOT / "models"
DIAGRAMS_DIR = REPO_ROOT / "diagrams"
PACKAGE_NAME = "cewrite_drake"


def models_dir() -> Path:
    """The folder holding ``package.xml`` for ``package://cewrite_drake/...`` URLs."""
    if not (MODELS_DIR / "package.xml").is_file():
        raise UserError(
            f"model folder not found at {MODELS_DIR}; install the project with 'pip install -e .' from its clone"
        )
    return MODELS_DIR


def add_package(parser) -> None:
    """Register ``cewrite_drake`` with a pydrake ``Parser``'s package map (idempotent)."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))
