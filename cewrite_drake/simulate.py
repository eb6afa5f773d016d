"""``cewrite simulate SCENARIO.yaml --out DIR``: dispatch a scenario file to its robot's runner.

Every scenario YAML names its robot in a top-level ``robot:`` key (``kuka`` or ``allegro``);
the robot's own module loads the rest with ``yaml_load_typed`` into its scenario dataclass.
Outputs are written into a temporary folder beside ``DIR`` and renamed at the end, so a failed
run leaves no partial output folder.
"""

from __future__ import annotations

import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .artifacts import DIR_MODE
from .errors import UserError

ROBOTS = ("kuka", "allegro")


def scenario_robot(path) -> str:
    """The ``robot`` key of a scenario file (raises :class:`UserError` if missing or unknown)."""
    from pydrake.common.yaml import yaml_load

    path = Path(path)
    if not path.is_file():
        raise UserError(f"scenario file not found: {path}")
    try:
        data = yaml_load(filename=str(path))
    except Exception as e:  # noqa: BLE001 - any YAML syntax error is the user's
        raise UserError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict) or "robot" not in data:
        raise UserError(f"{path}: a scenario needs a top-level 'robot:' key ({' or '.join(ROBOTS)})")
    robot = data["robot"]
    if robot not in ROBOTS:
        raise UserError(f"{path}: unknown robot {robot!r}; valid: {', '.join(ROBOTS)}")
    return robot


def load_typed_scenario(path, schema):
    """``yaml_load_typed`` of ``path`` into the dataclass ``schema``, with one-line user errors.

    Unknown keys and wrong types are Drake's errors; their first line becomes the message.
    """
    from pydrake.common.yaml import yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise UserError(f"scenario file not found: {path}")
    try:
        return yaml_load_typed(schema=schema, filename=str(path))
    except Exception as e:  # noqa: BLE001 - unknown keys, wrong types: the user's YAML
        lines = str(e).strip().splitlines()
        raise UserError(f"{path}: {lines[0] if lines else type(e).__name__}") from None


def check_robot_state(t: float, x, lo, hi, *, robot: str = "robot") -> None:
    """Raise :class:`UserError` naming the simulated time if a robot state has diverged.

    Args:
        t: simulated time [s] of the state.
        x: (n_q + n_v,) robot state q [rad], v [rad/s].
        lo, hi: (n_q,) joint limits [rad], already widened by the allowed overshoot.
        robot: what the message calls the robot ("arm", "hand").
    """
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise UserError(f"simulation diverged at t = {t:.3f} s: the {robot} state is NaN or infinite")
    q = x[: len(lo)]
    if np.any(q < lo) or np.any(q > hi):
        j = int(np.argmax(np.maximum(lo - q, q - hi)))
        raise UserError(f"simulation diverged at t = {t:.3f} s: joint {j + 1} at {q[j]:.3f} rad is past its limit")


def _first_sentence(e: Exception) -> str:
    """The first sentence of an exception's first line (Drake's solver messages run on for a paragraph)."""
    line = (str(e).strip().splitlines() or [type(e).__name__])[0]
    head, dot, _ = line.partition(". ")
    return head + "." if dot else line


def advance_checked(simulator, t_final: float, *, period: float, check) -> None:
    """Advance ``simulator`` to ``t_final`` [s] in ``period`` chunks, calling ``check(t, context)``
    after each; raise :class:`UserError` with the simulated time if Drake stops (e.g. its contact
    solver meets NaN: the run diverged). ``check`` raises its own :class:`UserError`."""
    context = simulator.get_context()
    t = context.get_time()
    while t < t_final - 1e-12:
        t = min(t + period, t_final)
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as e:
            raise UserError(
                f"simulation diverged at t = {context.get_time():.3f} s: Drake stopped: {_first_sentence(e)}"
            ) from None
        check(context.get_time(), context)


def quiet_meshcat():
    """A ``Meshcat`` (used for its recording only) made without Drake's INFO line about its URL.

    The KUKA and Allegro runners open theirs this way, after every user error could have been
    raised, so that an error is the only line on stderr.
    """
    import logging

    from pydrake.geometry import Meshcat

    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat()
    finally:
        logger.setLevel(level)


def run_scenario_file(path, out_dir) -> dict:
    """Simulate the scenario at ``path``, write its outputs into ``out_dir``, return its metrics."""
    path = Path(path).resolve()
    out_dir = Path(out_dir)
    robot = scenario_robot(path)
    if robot == "kuka":
        from .kuka.simulate import run_scenario_file as run
    else:
        from .allegro.simulate import run_scenario_file as run
    with staged_output_dir(out_dir) as tmp:
        metrics = run(path, tmp)
    return metrics


@contextmanager
def staged_output_dir(out_dir):
    """Write an output folder all at once: yields a temporary folder beside ``out_dir``.

    On success the temporary folder replaces ``out_dir`` (an older one is removed); on any
    error it is removed and ``out_dir`` is left as it was, so a failed run leaves no partial
    output folder.
    """
    out_dir = Path(out_dir)
    # Checked before the run, not after it: the rename at the end needs a folder to replace.
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"output folder {out_dir} is an existing file")
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    except OSError as e:  # e.g. a parent is a file, or no permission
        raise UserError(f"cannot create the output folder {out_dir}: {e.strerror or e} ({e.filename})") from None
    tmp.chmod(DIR_MODE)  # mkdtemp makes it private; the output folder is an ordinary one
    try:
        yield tmp
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
