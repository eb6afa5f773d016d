"""Rebuild the shipped glyph library (``glyphs/``, packaged as ``cewrite_drake.glyphs``) from LASA.

Writes the LASA demo files of :data:`_lasa_glyphs.SHIPPED` (``benchmarks/_lasa_glyphs.py`` says
which shape is which character) into a temporary folder and runs ``cewrite glyphs`` on it with
the default encode settings, so that the shipped glyphs are what a user's ``cewrite glyphs``
makes; then its ``index.json`` and ``*.npz`` replace those in ``--out`` (the package's
``__init__.py`` stays). The same command gives the same bytes (the files' sources are named
relative to that folder, the encoder is seeded).

Usage: ``python benchmarks/build_glyphs.py [--out glyphs] [--workers N]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from _lasa_glyphs import SHIPPED, write_glyph_folder
from cewrite_drake.artifacts import LIBRARY_INDEX
from cewrite_drake.cli import main
from cewrite_drake.files import atomic_open

REPO = Path(__file__).resolve().parent.parent


def build(out: Path, workers: int | None) -> int:
    out = out.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        write_glyph_folder(Path(tmp) / "lasa", SHIPPED)
        here = os.getcwd()
        os.chdir(tmp)  # the glyphs' meta names its files as lasa/W.csv, wherever this runs
        try:
            argv = ["glyphs", "--from", "lasa", "--out", "library", "--quiet"]
            code = main(argv + (["--workers", str(workers)] if workers else []))
        finally:
            os.chdir(here)
        if code:
            return code
        out.mkdir(parents=True, exist_ok=True)
        for old in out.glob("*.npz"):
            old.unlink()
        for new in sorted((Path(tmp) / "library").iterdir()):
            if new.name == LIBRARY_INDEX or new.suffix == ".npz":
                atomic_write_bytes(out / new.name, new.read_bytes())
    return 0


def atomic_write_bytes(path: Path, data: bytes) -> None:
    with atomic_open(path, "wb") as f:
        f.write(data)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "glyphs")
    parser.add_argument("--workers", type=int)
    args = parser.parse_args()
    sys.exit(build(args.out, args.workers))
