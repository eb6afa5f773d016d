"""What every figure module shares: headless matplotlib, atomic PNG/SVG writes."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures go to files only (headless machines, CI)
import matplotlib.pyplot as plt  # noqa: E402 - after the backend is chosen

from ..artifacts import atomic_open  # noqa: E402
from ..errors import UserError  # noqa: E402


def pyplot():
    """matplotlib.pyplot with the headless Agg backend."""
    return plt


def save_figure(fig, path, *, dpi: int = 120) -> Path:
    """Lay out ``fig``, write it as PNG through a temporary file and a rename, and close it."""
    path = Path(path)
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def graphviz_svg(dot_source: str, path) -> Path:
    """Render a Graphviz source to SVG with the ``dot`` program (written atomically)."""
    if shutil.which("dot") is None:
        raise UserError("the Graphviz 'dot' program is needed to draw diagrams (apt-get install graphviz)")
    svg = subprocess.run(["dot", "-Tsvg"], input=dot_source.encode(), capture_output=True, check=True).stdout
    with atomic_open(path, "wb") as f:
        f.write(svg)
    return Path(path)
