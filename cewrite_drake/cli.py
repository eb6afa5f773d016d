"""``cewrite``: the command line. Thin: parse, call the library, print, map errors to exit codes.

A :class:`~cewrite_drake.errors.UserError` becomes ``error: <message>`` on stderr and exit
status 2, never a traceback; running out of memory or an OS error (a full disk, no permission,
a closed pipe) is one ``error:`` line and status 1; SIGINT and SIGTERM are one line and 130 or
143. Every command writes through the output contract of :mod:`cewrite_drake.files`. The robots
come from the registry :data:`cewrite_drake.simulation.robots.DRIVERS`.

Start-up: importing this module loads the standard library, :mod:`cewrite_drake.errors` and
:mod:`cewrite_drake.files` only. Each command is a row of :data:`COMMANDS` and two functions,
``_args_<name>(parser)`` (its options) and ``_cmd_<name>(args)`` (what it does), and each imports
what it uses when it runs: ``cewrite --help`` and ``cewrite shapes`` load neither Drake nor Dask
nor matplotlib, ``cewrite encode`` no Drake and no Dask. Only the chosen command's options are
built, so a command's option defaults may come from the heavy module that owns them.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import signal
import sys
import threading
from pathlib import Path

from .errors import UserError
from .files import quote

#: ``(name, one-line help)`` of every subcommand, in the order ``--help`` lists them; the
#: functions ``_args_<name>`` and ``_cmd_<name>`` of this module make each one.
COMMANDS = (
    ("shapes", "list the 30 LASA shapes"),
    ("encode", "learn x_ref and Q_t from demonstrations (Algorithm 1)"),
    ("glyphs", "learn a glyph library: every demo file of a folder (W.csv, e.csv, ...), each stroke on its own"),
    ("report", "write the encoding figures (Figs. 6-8, NLL curve) into a folder"),
    ("scenarios", "list the scenarios that ship with the package"),
    ("simulate", "run a writing scenario (shipped name or YAML file) and record it"),
    ("station", "run only a scenario's simulated robot (its station) at real-time pace, for a controller over LCM"),
    ("decode", "derive joint motion that writes a learned letter (Algorithm 2)"),
    ("sweep", "run a sweep (grid / random draws of encode, decode or simulate tasks) on Dask"),
    ("demo", "the main job: encode G, write it with the KUKA arm (pushed), record it for Meshcat"),
    ("record", "draw demonstrations of a glyph in a browser (a page on 127.0.0.1) and save them as a CSV"),
    ("write", "write a text with the KUKA arm: its glyphs laid out on the paper, the pen lifted between strokes"),
)


# ------------------------------------------------------------------------- shared options


def _parse_indices(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",") if s.strip() != ""]
    except ValueError:
        raise UserError(f"--demos expects comma-separated integers such as 0,1,2, got {quote(text)}") from None


def load_training_demos(args):
    """The demonstrations that ``--shape``, ``--demo-file`` or ``--synthetic`` name, selected by ``--demos``."""
    import numpy as np

    from .learning.data import load_demo_file, load_lasa, particle_demos

    given = [name for name in ("shape", "demo_file", "synthetic") if getattr(args, name) is not None]
    if len(given) > 1:
        flags = " and ".join("--" + g.replace("_", "-") for g in given)
        raise UserError(f"{flags} conflict: give one source of demonstrations")
    if not given:
        raise UserError("give one of --shape NAME, --demo-file FILE or --synthetic particle")
    if args.shape is not None:
        demos = load_lasa(args.shape)
    elif args.demo_file is not None:
        demos = load_demo_file(args.demo_file)
    else:
        if args.synthetic != "particle":
            raise UserError(f"unknown synthetic set {quote(args.synthetic)}; valid: particle")
        demos = particle_demos(np.random.default_rng(args.seed))
    if args.demos is not None:
        demos = demos.select(_parse_indices(args.demos))
    return demos


def _add_demo_source(p) -> None:
    p.add_argument("--shape", help="LASA shape name (see 'cewrite shapes'), e.g. GShape")
    p.add_argument("--demo-file", help="your demonstrations: .npy (D, T, 2) or .csv with header demo,x,y")
    p.add_argument("--synthetic", help="a synthetic set: 'particle' (paper Sec. IV-A)")
    p.add_argument("--demos", help="comma-separated demo indices to train on, e.g. 0,1,2,3,4,5")


def _add_budget_options(p) -> None:
    from .learning.budget import DEFAULT_MAX_EVALUATIONS, DEFAULT_MAX_MEMORY_GB

    p.add_argument("--max-memory-gb", type=float, default=DEFAULT_MAX_MEMORY_GB,
                   help="refuse a search estimated to need more memory (default %(default)s GB)")
    p.add_argument("--max-evaluations", type=int, default=DEFAULT_MAX_EVALUATIONS,
                   help="refuse a search of more than this many trajectory evaluations, iterations x samples "
                        "(default %(default)s)")


def encode_settings(args):
    from .learning.encode import EncodeSettings

    return EncodeSettings(
        seed=args.seed, iterations=args.iterations, samples=args.samples, precision=args.precision, partition=args.partition,
        partition_samples=args.partition_samples, optimizer=args.optimizer,
    )


# ------------------------------------------------------------------------------ commands


def _args_shapes(p) -> None:
    pass


def _cmd_shapes(args) -> int:
    from .learning.data import lasa_shapes, load_lasa

    print(f"{'shape':<18} {'demos':>5} {'samples':>7} {'dt [s]':>9}")
    for name in lasa_shapes():
        d = load_lasa(name)
        print(f"{name:<18} {d.n_demos:>5} {d.n_samples:>7} {d.dt:>9.5f}")
    return 0


def _add_encode_options(p) -> None:
    """The options of Algorithm 1 (:func:`encode_settings`), for ``encode`` and ``glyphs``."""
    from .learning.encode import OPTIMIZERS, PARTITIONS, PRECISION_MODELS, EncodeSettings

    d = EncodeSettings()
    p.add_argument("--seed", type=int, default=d.seed, help="random seed (default %(default)s)")
    p.add_argument("--iterations", type=int, default=d.iterations, help="CEM iterations (default %(default)s)")
    p.add_argument("--samples", type=int, default=d.samples, help="CEM samples per iteration (default %(default)s)")
    p.add_argument("--precision", choices=PRECISION_MODELS, default=d.precision,
                   help="Q_t's form: local-diagonal (the paper) or local-full (axes at a learned angle; default %(default)s)")
    p.add_argument("--partition", choices=PARTITIONS, default=d.partition, help="log Z estimator (default %(default)s)")
    p.add_argument("--partition-samples", type=int, default=d.partition_samples, help="K for --partition sampled (default %(default)s)")
    p.add_argument("--optimizer", choices=OPTIMIZERS, default=d.optimizer, help="cem (default) or cma (pycma, in the bench and test extras)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_budget_options(p)


def _args_encode(p) -> None:
    _add_demo_source(p)
    _add_encode_options(p)
    p.add_argument("--out", required=True, help="output .npz cost model")


#: What ``cewrite encode`` prints for the CEM's start (``meta["start"]``).
_START_LABELS = {"line": "straight line", "closed-form": "closed form"}


def _cmd_encode(args) -> int:
    from .files import check_not_input
    from .learning.budget import ENCODE_BYTES_PER_SAMPLE_STEP, check_evaluations, check_memory
    from .learning.encode import encode
    from .learning.report_models import FIG7_ITERATIONS

    out = Path(args.out)
    if out.suffix != ".npz":
        raise UserError(f"--out must end in .npz, got {quote(out)}")
    settings = encode_settings(args)  # first: a bad option is refused before any file is read
    check_evaluations("encoding", settings.iterations, settings.samples, args.max_evaluations)
    check_not_input(out, [args.demo_file])
    demos = load_training_demos(args)
    samples = settings.samples + (settings.partition_samples if settings.partition == "sampled" else 0)
    check_memory("encoding", samples, demos.n_samples, ENCODE_BYTES_PER_SAMPLE_STEP, args.max_memory_gb)
    model = encode(demos, settings, progress=not args.quiet, snapshot_iterations=FIG7_ITERATIONS)
    model.save(out)
    m = model.meta
    start = _START_LABELS.get(m["start"], m["start"])
    print(
        f"encoded {m['source']} demos {','.join(map(str, m['demo_indices']))} ({m['precision_model']}): "
        f"NLL {m['initial_nll']:.1f} ({start}) -> {m['final_nll']:.1f} in {settings.iterations} iterations, "
        f"{m['elapsed_seconds']:.1f} s; wrote {out}"
    )
    return 0


def _args_glyphs(p) -> None:
    p.add_argument("--from", dest="from_dir", required=True,
                   help="folder of demo files, one per glyph, named by its character: W.csv, e.csv, U+002F.csv for '/' "
                        "(demo,stroke,x,y or demo,x,y; .npy: one stroke)")
    p.add_argument("--out", required=True, help="output folder: the glyph library (index.json, U+0057.npz, ...)")
    _add_encode_options(p)
    p.add_argument("--workers", type=int,
                   help="encode the strokes on this many worker processes of an embedded Dask cluster (default: as "
                        "many as cores and strokes; 1: in this process)")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder that is not a cewrite output")


def _cmd_glyphs(args) -> int:
    from .artifacts import write_library
    from .files import check_output_folder, staged_output_dir
    from .learning.budget import ENCODE_BYTES_PER_SAMPLE_STEP, check_evaluations, check_memory
    from .learning.data import load_strokes
    from .learning.glyphs import encode_glyphs, glyph_demos, glyph_files, stroke_samples

    settings = encode_settings(args)  # first: a bad option is refused before any file is read
    check_evaluations("encoding", settings.iterations, settings.samples, args.max_evaluations)
    cores = os.cpu_count() or 1
    if args.workers is not None and not 1 <= args.workers <= cores:
        raise UserError(f"--workers must be from 1 to {cores} (this machine's cores), got {args.workers}")
    source = Path(args.from_dir)
    files = glyph_files(source)
    check_output_folder(args.out, inputs=[source], force=args.force)
    real_out, real_source = Path(os.path.realpath(args.out)), Path(os.path.realpath(source))
    if real_source in real_out.parents:
        raise UserError(f"--out {quote(args.out)} is inside --from {quote(source)}; give a folder outside it")
    strokes = {c: load_strokes(path) for c, path in files.items()}
    prepared = {c: glyph_demos(c, s) for c, s in strokes.items()}
    samples = settings.samples + (settings.partition_samples if settings.partition == "sampled" else 0)
    check_memory("encoding", samples, max(stroke_samples(s) for s in strokes.values()), ENCODE_BYTES_PER_SAMPLE_STEP,
                 args.max_memory_gb)
    n_strokes = sum(s.n_strokes for s in strokes.values())
    workers = args.workers or min(cores, n_strokes)

    sources = {c: s.source for c, s in strokes.items()}
    with staged_output_dir(args.out, inputs=[source], force=args.force, kind="glyphs") as tmp:
        if min(workers, n_strokes) > 1:
            from .sweeps.glyphs import encode_glyphs_parallel  # (Dask only for a cluster, every input checked)

            glyphs = encode_glyphs_parallel(prepared, settings, sources=sources, workers=workers,
                                            progress=not args.quiet)
        else:
            glyphs = encode_glyphs(prepared, settings, sources=sources, progress=not args.quiet)
        write_library(glyphs, tmp)
    for c, g in glyphs.items():
        nll = ", ".join(f"{s.meta['final_nll']:.1f}" for s in g.strokes)
        print(f"{c!r}: {g.n_strokes} stroke{'s' * (g.n_strokes != 1)} (final NLL {nll}), advance {g.advance:.3f}, "
              f"box {', '.join(f'{v:.3f}' for v in g.bbox)} [cap heights]")
    mode = f"on {min(workers, n_strokes)} workers" if min(workers, n_strokes) > 1 else "in this process"
    print(f"wrote {len(glyphs)} glyphs ({n_strokes} strokes, encoded {mode}) to {args.out}")
    return 0


def _args_report(p) -> None:
    p.add_argument("--out", default="reports", help="folder (default %(default)s)")
    p.add_argument("--cost", help="a GShape cost model to plot (default: encode GShape now)")
    p.add_argument("--particle", help="a particle cost model to plot (default: encode it now)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true")


def _cmd_report(args) -> int:
    from .files import staged_files
    from .learning.report_models import report_models
    from .plots.encoding import draw_encoding_figures

    out = Path(args.out)
    models = report_models(cost=args.cost, particle=args.particle, seed=args.seed, progress=not args.quiet)
    with staged_files(out) as tmp:  # the figure set as a whole: an interrupt leaves the old one
        paths = draw_encoding_figures(tmp, models.gshape, models.particle)
    for p in paths:
        print(out / Path(p).name)
    return 0


def _args_demo(p) -> None:
    p.add_argument("--out", default="runs/demo", help="folder (default %(default)s)")
    p.add_argument("--cost", help="a GShape cost model to use (default: encode GShape now)")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder that is not a cewrite output")


def _cmd_demo(args) -> int:
    from .simulation.demo import run_demo

    print(run_demo(Path(args.out), cost=args.cost, progress=True, force=args.force))
    return 0


def _args_scenarios(p) -> None:
    pass


def _cmd_scenarios(args) -> int:
    from .simulation.scenario import load_scenario, shipped_scenarios

    for name, path in shipped_scenarios().items():
        scenario = load_scenario(path)
        print(f"{name:<34} {scenario.robot_name:<8} {scenario.end_time:>6.2f} s  {path}")
    return 0


def _args_run(p, out_help: str) -> None:
    """The options ``simulate`` and ``station`` share."""
    from .simulation.bus import DEFAULT_START_TIMEOUT_S
    from .simulation.runner import DEFAULT_MAX_STEPS

    p.add_argument("scenario", help="a shipped scenario's name (see 'cewrite scenarios') or a YAML file")
    p.add_argument("--out", required=True, help=out_help)
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a field, e.g. --set timing.writing_s=5 --set robot.pen_force_N=3 (YAML values)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder that is not a cewrite output")
    p.add_argument("--max-steps", type=int, default=DEFAULT_MAX_STEPS,
                   help="most plant steps, log samples, checks or frames a run may take (default %(default)s)")
    p.add_argument("--end-s", type=float, default=None,
                   help="stop at this simulated time [s] (default: the scenario's end); metrics cover the run so far")
    p.add_argument("--allow-network", action="store_true",
                   help="allow an LCM bus that may leave this machine (ttl > 0): a real robot's network")
    p.add_argument("--wait-s", type=float, default=DEFAULT_START_TIMEOUT_S,
                   help="over LCM: how long to wait for the other side (default %(default)s s)")


def _args_simulate(p) -> None:
    _args_run(p, "output folder (metrics.json, trace.npz, recording.html, ...)")
    p.add_argument("--live", action="store_true", help="serve Meshcat (URL printed) and simulate at real-time pace")


def _args_station(p) -> None:
    _args_run(p, "output folder of the run's truth (metrics.json, trace.npz, recording.html, ...)")


def _cmd_simulate(args, *, station: bool = False) -> int:
    from .simulation.outputs import simulate_to_folder
    from .simulation.scenario import load_scenario

    for flag, value in (("--wait-s", args.wait_s), ("--end-s", args.end_s)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UserError(f"{flag} must be a positive number of seconds, got {value}")
    if args.max_steps < 1:
        raise UserError(f"--max-steps must be at least 1, got {args.max_steps}")
    scenario = load_scenario(args.scenario, args.set or ())
    source = Path(args.scenario)
    metrics = simulate_to_folder(scenario, args.out, live=getattr(args, "live", False), progress=not args.quiet,
                                 force=args.force, inputs=[source] if source.is_file() else [],
                                 max_steps=args.max_steps, station=station, allow_network=args.allow_network,
                                 wait_s=args.wait_s, end_time=args.end_s)
    print(json.dumps(metrics, indent=1))
    return 0


def _cmd_station(args) -> int:
    return _cmd_simulate(args, station=True)


#: The scenario ``cewrite write`` writes on unless ``--scenario`` names another.
WRITE_SCENARIO = "kuka_write_G_lqg"


def _args_write(p) -> None:
    from .simulation.runner import DEFAULT_MAX_STEPS

    p.add_argument("text", help="the text to write (a line break: a new line)")
    p.add_argument("--out", required=True, help="output folder (metrics.json, trace.npz, recording.html, ...)")
    p.add_argument("--glyphs", default=None, help="a glyph library folder ('cewrite glyphs'; default: the shipped glyphs)")
    p.add_argument("--height-m", type=float, default=0.05, help="the glyphs' cap height on the paper in m (default %(default)s)")
    p.add_argument("--width-m", type=float, default=0.3, help="the longest line on the paper in m (default %(default)s)")
    p.add_argument("--robot", default="kuka", help="the robot (kuka; default %(default)s)")
    p.add_argument("--scenario", default=WRITE_SCENARIO,
                   help="the scenario whose robot, plant, sensing, pushes and checks write the text "
                        "(a shipped name or a YAML file; its letter and writing time are the text's; default %(default)s)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario field, e.g. --set robot.pen_up.lift_height_m=0.01 (YAML values)")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder that is not a cewrite output")
    p.add_argument("--max-steps", type=int, default=DEFAULT_MAX_STEPS,
                   help="most plant steps, log samples, checks or frames a run may take (default %(default)s)")
    p.add_argument("--end-s", type=float, default=None, help="stop at this simulated time [s] (default: the text's end)")


def _cmd_write(args) -> int:
    from .artifacts import load_library, shipped_library
    from .learning.layout import layout_text
    from .simulation.robots import DRIVERS, driver_named
    from .simulation.scenario import load_scenario
    from .simulation.text import write_text_to_folder

    driver = driver_named(args.robot)
    if driver is None or driver.plan_text is None:
        valid = ", ".join(d.name for d in DRIVERS if d.plan_text is not None)
        known = "does not write texts" if driver is not None else "is no robot"
        raise UserError(f"--robot {quote(args.robot)} {known}; valid: {valid}")
    for flag, value in (("--height-m", args.height_m), ("--width-m", args.width_m), ("--end-s", args.end_s)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UserError(f"{flag} must be a positive number, got {value}")
    if args.max_steps < 1:
        raise UserError(f"--max-steps must be at least 1, got {args.max_steps}")
    base = load_scenario(args.scenario, args.set or ())
    if base.robot_name != driver.name:
        raise UserError(f"--scenario {quote(args.scenario)} is a scenario of the {base.robot_name}, not the {driver.name}")
    library = shipped_library() if args.glyphs is None else load_library(args.glyphs)
    layout = layout_text(args.text, library, height_m=args.height_m, width_m=args.width_m)
    inputs = [Path(p) for p in (args.scenario, args.glyphs) if p is not None and Path(p).exists()]
    metrics = write_text_to_folder(base, layout, args.out, text=args.text, inputs=inputs, force=args.force,
                                   max_steps=args.max_steps, end_time=args.end_s)
    print(json.dumps(metrics, indent=1))
    return 0


def _args_decode(p) -> None:
    from .learning.decode import DecodeSettings
    from .simulation.robots import DRIVERS

    d = DecodeSettings()
    decoders = [drv.name for drv in DRIVERS if drv.decode is not None]
    p.add_argument("--cost", required=True, help="cost model .npz (from 'cewrite encode')")
    p.add_argument("--robot", default=decoders[0], help=f"robot ({', '.join(decoders)}; default %(default)s)")
    p.add_argument("--seed", type=int, default=d.seed, help="random seed (default %(default)s)")
    p.add_argument("--iterations", type=int, default=d.iterations, help="CEM iterations (default %(default)s)")
    p.add_argument("--samples", type=int, default=d.samples, help="CEM samples per iteration (default %(default)s)")
    p.add_argument("--letter-height", type=float, default=d.letter_height, help="letter height in m (default %(default)s)")
    p.add_argument("--out", required=True, help="output .npz joint trajectory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_budget_options(p)


def _cmd_decode(args) -> int:
    from .artifacts import CostModel
    from .files import check_not_input
    from .learning.budget import DECODE_BYTES_PER_SAMPLE_STEP, check_evaluations, check_memory
    from .learning.decode import DecodeSettings
    from .simulation.robots import DRIVERS, driver_named

    driver = driver_named(args.robot)
    if driver is None or driver.decode is None:
        valid = ", ".join(d.name for d in DRIVERS if d.decode is not None)
        raise UserError(f"unknown robot {quote(args.robot)} for decoding; valid: {valid}")
    out = Path(args.out)
    if out.suffix != ".npz":
        raise UserError(f"--out must end in .npz, got {quote(out)}")
    settings = DecodeSettings(seed=args.seed, iterations=args.iterations, samples=args.samples,
                              letter_height=args.letter_height)
    check_evaluations("decoding", settings.iterations, settings.samples, args.max_evaluations)
    check_not_input(out, [args.cost])
    cost = CostModel.load(args.cost)
    check_memory("decoding", settings.samples, cost.n_steps, DECODE_BYTES_PER_SAMPLE_STEP, args.max_memory_gb)
    result = driver.decode(cost, settings, progress=not args.quiet)
    result.save(out)
    m = result.meta["metrics"]
    print(
        f"decoded {result.meta.get('cost_source') or args.cost} on {args.robot}: cost "
        f"{result.meta['initial_cost']:.4g} -> {result.meta['final_cost']:.4g} in {settings.iterations} iterations, "
        f"{result.meta['elapsed_seconds']:.1f} s; pen RMSE {m['pen_rmse_mm']:.3f} mm "
        f"({100 * m['pen_rmse_fraction']:.2f} % of {settings.letter_height * 1e3:.0f} mm), grasp distances within "
        f"{m['grasp_distance_error_mm']:.3f} mm, {m['joint_limit_violations']} joint-limit violations; wrote {out}"
    )
    return 0


def _args_sweep(p) -> None:
    from .sweeps.spec import shipped_sweeps

    p.add_argument("spec", help=f"a sweep YAML file or a shipped sweep's name ({', '.join(shipped_sweeps())})")
    p.add_argument("--out", required=True, help="output folder (results.csv, runs/<id>/...)")
    p.add_argument("--workers", type=int, help="worker processes of the embedded cluster (default: as many as cores)")
    p.add_argument("--address", help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786, instead of the embedded cluster")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out: finished tasks are not run again")
    p.add_argument("--retries", type=int, default=2, help="runs again of a task whose worker died (default %(default)s)")
    p.add_argument("--max-tasks", type=int, help="allow more tasks than the default limit of 5000")
    p.add_argument("--limit", type=int, help="run only the first N unfinished tasks (the rest later with --resume)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _cmd_sweep(args) -> int:
    """Run a sweep spec; exit 0 if every task is ok, 1 if some ended error or crashed (see DIR/results.csv)."""
    from .sweeps.engine import run_sweep
    from .sweeps.spec import load_spec

    summary = run_sweep(load_spec(args.spec), Path(args.out), workers=args.workers, address=args.address,
                        resume=args.resume, retries=args.retries, max_tasks=args.max_tasks, limit=args.limit,
                        progress=not args.quiet)
    print(summary.line())
    return 0 if summary.error == 0 and summary.crashed == 0 else 1


def _args_record(p) -> None:
    from .record import MAX_DEMOS, MAX_STROKES

    p.add_argument("--glyph", required=True, help="the character the demonstrations are of, e.g. t")
    p.add_argument("--strokes", type=int, default=1, help=f"strokes of each demonstration, 1 to {MAX_STROKES} "
                   "(default %(default)s)")
    p.add_argument("--demos", type=int, default=7, help=f"demonstrations to draw, 2 to {MAX_DEMOS} (default %(default)s)")
    p.add_argument("--out", required=True, help="the CSV to save: demo,stroke,x,y (canvas CSS px, y up)")
    p.add_argument("--port", type=int, default=0, help="the port on 127.0.0.1 (default 0: any free one)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file when the drawing is saved")
    p.add_argument("--open", action="store_true", help="open the page in this machine's web browser")
    p.add_argument("--verbose", action="store_true", help="print each request the page makes")


def _cmd_record(args) -> int:
    from .record import check_settings, record

    settings = check_settings(args.glyph, args.strokes, args.demos, args.out, force=args.force)

    def announce(url):
        strokes = f"{settings.strokes} {'stroke' if settings.strokes == 1 else 'strokes'}"
        print(f"draw {settings.demos} demonstrations of {settings.glyph!r} ({strokes} each) in a browser at\n{url}\n"
              f"then press Save there; Ctrl-C here stops without saving", flush=True)

    done = record(settings, args.port, announce=announce, open_browser=args.open, quiet=not args.verbose)
    print(f"wrote {done.out} ({settings.demos} demonstrations x {settings.strokes} strokes, {done.points} points)")
    return 0


# ------------------------------------------------------------------------------ the parser


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line, like every other user error."""

    def error(self, message):
        self.exit(2, f"error: {message} (see '{self.prog} --help')\n")


_ALL = object()


def build_parser(command=_ALL) -> argparse.ArgumentParser:
    """The parser of every command (the default), or with only ``command``'s options built
    (``None``: none; what :func:`main` does, so that it imports only what that command needs)."""
    parser = _Parser(
        prog="cewrite",
        description="Learn the cost of handwriting from demonstrations and write with Drake robots.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    this = sys.modules[__name__]
    for name, help_text in COMMANDS:
        p = sub.add_parser(name, help=help_text)
        if command is _ALL or command == name:
            getattr(this, f"_args_{name}")(p)
    return parser


def _chosen_command(argv) -> str | None:
    """The subcommand ``argv`` names (its first word that is not an option), or None."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in {name for name, _ in COMMANDS} else None


class _Terminated(KeyboardInterrupt):
    """SIGTERM, delivered like SIGINT so that every staged output is cleaned up."""


def _terminate(signum, frame):
    raise _Terminated


def _quiet_stdout() -> None:
    """Point stdout at /dev/null after it failed (a closed pipe, a full disk), so that the
    interpreter's final flush does not print a second error."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    handle = _in_main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if handle else None
    try:
        args = build_parser(_chosen_command(argv)).parse_args(argv)
        # Looked up when it runs (not when the parser is built), so that a test can replace it.
        code = int(getattr(sys.modules[__name__], f"_cmd_{args.command}")(args) or 0)
        sys.stdout.flush()
        return code
    except UserError as e:
        print(f"error: {quote(e, 1000)}", file=sys.stderr)  # one line, never a page of a user's value
        return 2
    except _Terminated:
        print("error: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print("error: out of memory (use fewer samples or a shorter run)", file=sys.stderr)
        return 1
    except OSError as e:
        where = f": {quote(e.filename)}" if e.filename else ""
        if e.errno == errno.EPIPE or isinstance(e, BrokenPipeError):
            _quiet_stdout()
            print("error: the output pipe was closed", file=sys.stderr)
        else:
            if e.errno == errno.ENOSPC:
                _quiet_stdout()
            print(f"error: {e.strerror or e}{where}", file=sys.stderr)
        return 1
    finally:
        if handle:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
