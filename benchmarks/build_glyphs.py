"""Rebuild the shipped glyph library (``glyphs/``, packaged as ``cewrite_drake.glyphs``) from LASA.

Writes the LASA demo files of :data:`_lasa_glyphs.SHIPPED` (``benchmarks/_lasa_glyphs.py`` says
which shape is which character) into a temporary folder and runs ``cewrite glyphs`` on it with
the default encode settings, so that the shipped glyphs are what a user's ``cewrite glyphs``
makes. The same command gives the same bytes (the files' sources are named relative to that
folder, the encoder is seeded).

Usage: ``python benchmarks/build_glyphs.py [--out glyphs] [--workers N]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from _lasa_glyphs import SHIPPED, write_glyph_folder
from cewrite_drake.cli import main

REPO = Path(__file__).resolve().parent.parent


def build(out: Path, workers: int | None) -> int:
    out = out.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        write_glyph_folder(Path(tmp) / "lasa", SHIPPED)
        here = os.getcwd()
        os.chdir(tmp)  # the glyphs' meta names its files as lasa/W.csv, wherever this runs
        try:
            argv = ["glyphs", "--from", "lasa", "--out", str(out), "--quiet"]
            return main(argv + (["--workers", str(workers)] if workers else []))
        finally:
            os.chdir(here)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "glyphs")
    parser.add_argument("--workers", type=int)
    args = parser.parse_args()
    sys.exit(build(args.out, args.workers))
