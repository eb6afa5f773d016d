"""Encode your own demonstrations into a cost, then write them with the KUKA arm.

The whole pipeline on data you make yourself:

1. A letter "S" is drawn by hand as a few vertices [mm], smoothed into a curve, and copied
   five times with smooth noise in shape and speed (as five people would write it). The copies
   are saved as a demonstration file ``demos.csv`` (header ``demo,x,y``, one row per sample):
   the format ``cewrite encode --demo-file`` reads, so you can put your own data there instead.
2. The file is loaded with ``load_demo_file`` and encoded by Algorithm 1 (``encode``) into a
   cost model ``S.npz``: the reference x_ref and the weights Q_t, small where the copies
   disagree.
3. The shipped scenario ``kuka_write_G`` is loaded with overrides that point its letter at
   ``S.npz``; the KUKA writes it under the LQR impedance of Q_t (and the scenario's two
   pushes), and the run's outputs go to ``run/``.

Run it with::

    python examples/encode_and_write.py --out runs/encode_and_write
    python examples/encode_and_write.py --short   # seconds: 20 CEM iterations, 0.5 s of writing

It prints the tracking error (pen tip to the reference at the same time) and the contour error
(pen tip to the nearest point of the letter) [mm], and writes into ``--out``: ``demos.csv``,
``S.npz`` and ``run/`` (``metrics.json``, ``trace.npz``, ``trace.png``, ``scenario.yaml``,
``diagram.dot``, and ``recording.html`` unless ``--short``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

import cewrite_drake.api as cw

#: The hand-drawn "S": vertices (x right, y up) [mm], from the top right end to the bottom left
#: end, about 100 mm tall like a LASA letter.
S_VERTICES_MM = np.array([
    [28.0, 38.0], [12.0, 49.0], [-10.0, 50.0], [-27.0, 38.0], [-24.0, 16.0], [-4.0, 5.0],
    [18.0, -6.0], [30.0, -26.0], [20.0, -44.0], [-2.0, -50.0], [-22.0, -45.0], [-32.0, -32.0],
])

#: Overrides of --short: a 0.6 s horizon, no pushes (their windows, at 7.4 s and 9.4 s, lie past
#: it and are refused) and no Meshcat recording.
SHORT_OVERRIDES = [
    "timing.settle_s=0.1", "timing.writing_s=0.5", "timing.hold_s=0", "perturbations=[]", "recording.enabled=false",
]


def smooth_letter(vertices, n_samples: int) -> np.ndarray:
    """(n_samples, 2) points of the smooth curve through ``vertices`` (K, 2), evenly spaced in arc
    length: a cubic spline parameterised by the chord lengths, as a pen would round the corners."""
    vertices = np.asarray(vertices, dtype=float)
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(vertices, axis=0), axis=1))])
    spline = CubicSpline(chord, vertices, bc_type="natural")
    dense = spline(np.linspace(0.0, chord[-1], 20 * n_samples))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    return np.stack([np.interp(np.linspace(0.0, arc[-1], n_samples), arc, dense[:, k]) for k in range(2)], axis=1)


def noisy_copies(curve, n_demos: int, rng: np.random.Generator, *, shape_noise_mm: float = 2.0,
                 speed_noise: float = 0.04) -> np.ndarray:
    """(n_demos, T, 2) copies of ``curve`` (T, 2) [mm], each bent and re-timed smoothly.

    Shape: a sum of three half-sine modes along the letter with N(0, (shape_noise_mm / k)^2)
    coefficients per coordinate and a small offset, so that the copies differ most mid-letter.
    Speed: the phase s in [0, 1] becomes ``s + w sin(pi s)``, w ~ N(0, speed_noise^2) (clipped
    so that it stays monotone): one writer is ahead of the other mid-letter, all start and end
    together, as in the time-normalised LASA set.
    """
    curve = np.asarray(curve, dtype=float)
    T = len(curve)
    s = np.linspace(0.0, 1.0, T)
    copies = np.empty((n_demos, T, 2))
    for d in range(n_demos):
        w = float(np.clip(speed_noise * rng.standard_normal(), -0.25, 0.25))  # |w| < 1/pi: monotone
        warped = s + w * np.sin(np.pi * s)
        copy = np.stack([np.interp(warped, s, curve[:, k]) for k in range(2)], axis=1)
        for k in (1, 2, 3):
            copy += np.sin(np.pi * k * s)[:, None] * rng.normal(0.0, shape_noise_mm / k, size=2)
        copies[d] = copy + rng.normal(0.0, 0.3 * shape_noise_mm, size=2)
    return copies


def save_demo_csv(path: Path, demos: np.ndarray) -> Path:
    """Write (D, T, 2) ``demos`` as ``demo,x,y`` rows (each demo's samples in time order)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["demo", "x", "y"])
        for d, demo in enumerate(demos):
            writer.writerows([d, f"{x:.4f}", f"{y:.4f}"] for x, y in demo)
    return path


def encode_and_write(out_dir: Path, *, short: bool = False, seed: int = 0, n_demos: int = 5,
                     n_samples: int = 200) -> dict:
    """Make, encode and write the demonstrations; returns the run's metrics (JSON-able dict).

    Files: ``out_dir/demos.csv``, ``out_dir/S.npz`` (the cost model) and ``out_dir/run/``.
    """
    out_dir = Path(out_dir)
    settings = cw.EncodeSettings(iterations=20 if short else 200, seed=seed)  # first: refuses a bad seed
    rng = np.random.default_rng(seed)
    csv_path = save_demo_csv(out_dir / "demos.csv", noisy_copies(smooth_letter(S_VERTICES_MM, n_samples), n_demos, rng))

    demos = cw.load_demo_file(csv_path)
    cost = cw.encode(demos, settings)
    cost_path = cost.save(out_dir / "S.npz")

    # The path is made absolute, because a scenario resolves relative paths against its own folder
    # (here the installed diagrams/), not the current directory; and quoted as a YAML string.
    overrides = ['letter.shape=""', f"letter.artifact={json.dumps(str(cost_path.resolve()))}", f"random_seed={seed}"]
    scenario = cw.load_scenario("kuka_write_G", overrides + (SHORT_OVERRIDES if short else []))
    # Its own subfolder: simulate_to_folder replaces the whole folder it is given.
    return cw.simulate_to_folder(scenario, out_dir / "run")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/encode_and_write"), help="output folder (default %(default)s)")
    parser.add_argument("--short", action="store_true", help="few CEM iterations and a 0.6 s horizon (a smoke test)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the demonstrations, the encoding and the run")
    args = parser.parse_args(argv)
    try:
        metrics = encode_and_write(args.out, short=args.short, seed=args.seed)
    except cw.UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"letter: {metrics['source']}, {1000 * metrics['letter_height_m']:.0f} mm tall")
    print(f"tracking_rmse_mm: {metrics['tracking_rmse_mm']:.3f}")
    print(f"contour_rmse_mm: {metrics['contour_rmse_mm']:.3f}")
    print(f"wrote {args.out}/demos.csv, {args.out}/S.npz and {args.out}/run/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
