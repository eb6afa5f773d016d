"""Demonstrations -> glyphs -> a text on the paper -> one run of the KUKA writing it.

1. Demonstration files in the multi-stroke format (header ``demo,stroke,x,y``, one file per
   character, named by it): "W" and "e" from the LASA shapes WShape and heee (one stroke each),
   and a "T" drawn as two strokes (the bar, then the stem), copied seven times with smooth noise
   as seven people would write it. Put your own files there instead (``cewrite record`` draws
   them in a browser).
2. Each file becomes a glyph (``build_glyph``: every stroke encoded by Algorithm 1 on its own,
   in one glyph frame); the glyphs are saved as a library (``glyphs/``, what ``cewrite write
   --glyphs`` reads).
3. The text is laid out (``layout_text``: the cap height, the advance widths, the spacing) and
   written in one run of the scenario ``kuka_write_G_lqg`` (``write_text_to_folder``): each
   stroke under its own LQR impedance, the pen lifted, carried and set down again between
   strokes; the run's outputs go to ``run/``.

Run it with::

    python examples/write_a_word.py --out runs/write_a_word            # "We" 5 cm tall, the pushes
    python examples/write_a_word.py --text TeW --out runs/write_a_word
    python examples/write_a_word.py --short                             # seconds: "T" 1 cm, 10 iterations

It prints each glyph's contour error and coverage and the ink left in the transits.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import cewrite_drake.api as cw
from cewrite_drake.artifacts import glyph_file_stem, library_index_text

#: The hand-drawn "T" (glyph units: x right, y up, cap height 1): the bar, then the stem.
T_STROKES = (np.array([[0.05, 1.0], [0.7, 1.0]]), np.array([[0.375, 1.0], [0.375, 0.0]]))

#: --short: small glyphs written fast, short transits, no pushes, no recording.
SHORT_OVERRIDES = [
    "perturbations=[]", "recording.enabled=false", "robot.pen_up.writing_speed_m_per_s=0.05",
    "robot.pen_up.lift_s=0.1", "robot.pen_up.settle_s=0.15", "robot.pen_up.lift_height_m=0.004",
]


def write_demo_file(path: Path, demos) -> Path:
    """``demos`` a list over demonstrations of lists over strokes of (T, 2) arrays -> ``demo,stroke,x,y``."""
    with open(path, "w") as f:
        f.write("demo,stroke,x,y\n")
        for d, strokes in enumerate(demos):
            for s, points in enumerate(strokes):
                for x, y in np.asarray(points, dtype=float):
                    f.write(f"{d},{s},{float(x)!r},{float(y)!r}\n")
    return path


def hand_drawn(strokes, n_demos: int, rng, samples: int = 120):
    """``n_demos`` noisy copies of the polylines ``strokes``: each resampled to ``samples`` points,
    bent by a smooth random offset of a few hundredths of the cap height."""
    out = []
    s = np.linspace(0.0, 1.0, samples)[:, None]
    for _ in range(n_demos):
        copy = []
        for p in strokes:
            line = p[0] + s * (p[-1] - p[0])
            bend = rng.normal(0.0, 0.02, 2) * np.sin(np.pi * s) + rng.normal(0.0, 0.01, 2)
            copy.append(line + bend)
        out.append(copy)
    return out


def make_demos(folder: Path, chars: str, rng) -> dict[str, Path]:
    """The demonstration file of each of ``chars`` in ``folder``."""
    files = {}
    for char in sorted(set(chars)):
        if char == "T":
            demos = hand_drawn(T_STROKES, 7, rng)
        elif char in ("W", "e"):
            demos = [[d] for d in cw.load_lasa({"W": "WShape", "e": "heee"}[char]).positions]
        else:
            raise SystemExit(f"no demonstrations for {char!r} in this example (W, e, T)")
        files[char] = write_demo_file(folder / f"{glyph_file_stem(char)}.csv", demos)
    return files


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--text", default=None, help="the text (default We; --short: T)")
    p.add_argument("--out", default=None, help="output folder (default: a temporary folder)")
    p.add_argument("--height-m", type=float, default=None, help="cap height on the paper [m] (default 0.05; --short 0.01)")
    p.add_argument("--short", action="store_true", help="a small text in seconds")
    args = p.parse_args(argv)
    text = args.text or ("T" if args.short else "We")
    height = args.height_m or (0.01 if args.short else 0.05)
    out = Path(args.out or tempfile.mkdtemp(prefix="write_a_word_"))
    (out / "demos").mkdir(parents=True, exist_ok=True)
    (out / "glyphs").mkdir(exist_ok=True)

    settings = cw.EncodeSettings(seed=0, iterations=10 if args.short else cw.EncodeSettings().iterations)
    library = {}
    for char, path in make_demos(out / "demos", text, np.random.default_rng(0)).items():
        library[char] = cw.build_glyph(char, path, settings)
        library[char].save(out / "glyphs" / f"{glyph_file_stem(char)}.npz")
    (out / "glyphs" / "index.json").write_text(library_index_text(library))

    layout = cw.layout_text(text, library, height_m=height, width_m=0.3)
    scenario = cw.load_scenario("kuka_write_G_lqg", SHORT_OVERRIDES if args.short else [])
    metrics = cw.write_text_to_folder(scenario, layout, out / "run", text=text, inputs=[out / "glyphs"])
    for g in metrics["text_glyphs"]:
        print(f"{g['char']}: contour RMSE {g['contour_rmse_mm']:.3f} mm, coverage {100 * g['coverage']:.1f} %")
    print(json.dumps({k: v for k, v in metrics.items() if k.startswith("text_") and not isinstance(v, list)}, indent=1))
    print(f"outputs in {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
