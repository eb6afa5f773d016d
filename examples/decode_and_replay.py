"""Decode a learned letter into Allegro joint motion, save it, and replay it in simulation.

Algorithm 2 (``decode_allegro``) searches the 12 writing joints of the Allegro hand (thumb,
index and middle finger holding a virtual pen) for a trajectory whose pen tip kappa(q_t)
minimises the letter's learned cost, without leaving the paper or breaking the grasp. It only
evaluates kappa, never simulates. The decoded trajectory is saved (the file ``cewrite decode``
writes) and then replayed: the shipped scenario ``allegro_write_e`` is loaded with overrides
that point ``robot.trajectory`` at the file, give the writing the trajectory's own duration and
choose its virtual pen (``VIRTUAL_REPLAY``: ``robot.pen=virtual``, no pushes; the shipped
default is the physical pen), and the hand's inverse-dynamics PD tracks it in Drake. The tracking error of the decoded pen
path (kinematics only) is compared with the executed one (dynamics, torque limits): their ratio
is what the controller loses.

Run it with::

    python examples/decode_and_replay.py --out runs/decode_and_replay           # heee encoded now
    python examples/decode_and_replay.py --cost runs/e.npz --out runs/decode_and_replay
    python examples/decode_and_replay.py --short  # seconds: 20 encoding and 50 decoding iterations

It prints the decoded and the executed tracking RMSE [mm] and writes into ``--out``: ``e.npz``
(the cost model, unless ``--cost``), ``e_allegro.npz`` (the joint trajectory) and ``replay/``
(``metrics.json``, ``trace.npz``, ``trace.png``, ``decoded.npz``, ..., ``recording.html`` unless
``--short``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cewrite_drake.api as cw
from cewrite_drake.robots.allegro.config import VIRTUAL_REPLAY

#: --short: a 0.1 s settle, no hold and no Meshcat recording (the writing keeps its duration).
SHORT_OVERRIDES = ["timing.settle_s=0.1", "timing.hold_s=0", "recording.enabled=false"]


def decode_and_replay(out_dir: Path, *, cost_path: Path | None = None, short: bool = False, seed: int = 0) -> dict:
    """Encode LASA heee (or load ``cost_path``), decode it for the Allegro, save and replay it.

    Returns the replay's metrics (JSON-able dict, with ``decoded_tracking_rmse_mm`` and
    ``tracking_rmse_mm``); files go to ``out_dir`` (see the module doc).
    """
    out_dir = Path(out_dir)
    decode_settings = cw.DecodeSettings(iterations=50 if short else 1000, seed=seed)  # first: refuses a bad seed
    if cost_path is not None:
        cost = cw.CostModel.load(cost_path)
    else:
        cost = cw.encode(cw.load_lasa("heee"), cw.EncodeSettings(iterations=20 if short else 200, seed=seed))
        cost.save(out_dir / "e.npz")
    trajectory = cw.decode_allegro(cost, decode_settings)
    trajectory_path = trajectory.save(out_dir / "e_allegro.npz")

    # repr() keeps every digit: the writing lasts exactly as long as the decoded trajectory, so
    # the PD tracks the velocities it was decoded with. The path is absolute (a scenario resolves
    # relative paths against its own folder, the installed diagrams/) and quoted as a YAML string.
    overrides = [
        f"robot.trajectory={json.dumps(str(trajectory_path.resolve()))}",
        f"timing.writing_s={trajectory.duration!r}",
        *VIRTUAL_REPLAY,
    ]
    if cost_path is not None:  # the scenario's letter is the decoded one (another letter's file is refused)
        overrides += [f"letter.artifact={json.dumps(str(Path(cost_path).resolve()))}", 'letter.shape=""']
    scenario = cw.load_scenario("allegro_write_e", overrides + (SHORT_OVERRIDES if short else []))
    # Its own subfolder: simulate_to_folder replaces the whole folder it is given.
    return cw.simulate_to_folder(scenario, out_dir / "replay")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/decode_and_replay"), help="output folder (default %(default)s)")
    parser.add_argument("--cost", type=Path, help="a cost model .npz to decode (default: encode LASA heee now)")
    parser.add_argument("--short", action="store_true", help="few CEM iterations, a 0.1 s settle and no hold (a smoke test)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the encoding and the decoding")
    args = parser.parse_args(argv)
    try:
        metrics = decode_and_replay(args.out, cost_path=args.cost, short=args.short, seed=args.seed)
    except cw.UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"letter: {metrics['source']}, {1000 * metrics['letter_height_m']:.0f} mm tall")
    print(f"decoded tracking_rmse_mm: {metrics['decoded_tracking_rmse_mm']:.3f}")
    print(f"executed tracking_rmse_mm: {metrics['tracking_rmse_mm']:.3f} (ratio {metrics['tracking_rmse_ratio']:.3f})")
    print(f"grasp distances within {metrics['grasp_distance_error_mm']:.3f} mm, "
          f"joint tracking RMSE {metrics['joint_tracking_rmse_rad']:.4f} rad")
    print(f"wrote {args.out}/e_allegro.npz and {args.out}/replay/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
