"""Shared fixtures: seeded generators, test cost models (no encoding) and short scenarios.

The cost-model factories are fixtures that return functions, so a test asks for the factory
and calls it with the letter it needs; every factory goes through :func:`cost_model`.
"""

import os
from pathlib import Path

import numpy as np
import pytest

from cewrite_drake.artifacts import CostModel
from cewrite_drake.learning.data import load_lasa
from cewrite_drake.learning.letters import LetterSource
from cewrite_drake.numerics.frames import local_to_global, tangent_normal
from cewrite_drake.robots.kuka.config import KukaRobot
from cewrite_drake.simulation.runner import plan_scenario
from cewrite_drake.simulation.scenario import Checks, Recording, Timing, WritingScenario


def cost_model(x_ref, q_local, *, demos=None, nll_history=None, meta=None) -> CostModel:
    """A valid CostModel of ``x_ref`` (T, 2) with local weights ``q_local`` (T, 2)."""
    x_ref = np.asarray(x_ref, dtype=float)
    T = len(x_ref)
    q_local = np.asarray(q_local, dtype=float)
    return CostModel(
        t=np.linspace(0.0, 1.0, T), x_ref=x_ref, Q=local_to_global(q_local, *tangent_normal(x_ref)), q_local=q_local,
        demos=x_ref[None].copy() if demos is None else np.asarray(demos, dtype=float),
        nll_history=np.zeros(1) if nll_history is None else np.asarray(nll_history, dtype=float),
        meta={} if meta is None else dict(meta),
    )


def _lasa_mean_cost(shape: str = "GShape") -> CostModel:
    """The demos' mean as x_ref and a smooth weight pattern along it (a LASA letter without encoding)."""
    demos = load_lasa(shape).positions
    s = np.linspace(0, 1, demos.shape[1])
    q_local = np.stack([0.05 + 0.2 * s, 0.05 + 0.5 * np.sin(np.pi * s) ** 2], axis=1)
    return cost_model(demos.mean(axis=0), q_local, demos=demos, meta={"source": f"test:{shape}"})


def _loop_cost(T: int = 200, height: float = 20.0) -> CostModel:
    """A looping letter-like reference (demo units) with constant local weights, demos 10 ms apart."""
    t = np.linspace(0.0, 1.0, T)
    x_ref = np.stack([2.0 * height * t - 0.4 * height * np.sin(2 * np.pi * t),
                      0.5 * height * (1.0 - np.cos(2 * np.pi * t))], axis=1)
    return cost_model(x_ref, np.tile([0.5, 2.0], (T, 1)), meta={"source": "synthetic", "dt": 0.01})


def _arc_cost(T: int = 50) -> CostModel:
    """A circular arc with two demos and a falling NLL history (artifact round trips)."""
    t = np.linspace(0, 1, T)
    x_ref = np.stack([np.cos(3 * t), np.sin(3 * t)], axis=1) * 20
    q = np.stack([np.full(T, 0.1), 1 + t], axis=1)
    return cost_model(x_ref, q, demos=np.stack([x_ref, x_ref + 1]), nll_history=np.linspace(10, 1, 5), meta={"seed": 1})


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def lasa_mean_cost():
    """Factory: ``lasa_mean_cost(shape="GShape") -> CostModel``."""
    return _lasa_mean_cost


@pytest.fixture(scope="session")
def loop_cost():
    """Factory: ``loop_cost(T=200, height=20.0) -> CostModel``."""
    return _loop_cost


@pytest.fixture(scope="session")
def arc_cost():
    """Factory: ``arc_cost(T=50) -> CostModel``."""
    return _arc_cost


@pytest.fixture(scope="session")
def g_cost_file(tmp_path_factory):
    """A saved GShape test cost model (the demos' mean, no encoding)."""
    path = tmp_path_factory.mktemp("cost") / "g.npz"
    _lasa_mean_cost().save(path)
    return path


@pytest.fixture(scope="session")
def kuka_scenario(g_cost_file):
    """Factory: ``kuka_scenario(settle_s=0.5, writing_s=10.0, hold_s=0.5, *, perturbations=(), checks=None,
    random_seed=0, **robot) -> (WritingScenario, WritingPlan)``: a validated KUKA scenario on the saved
    GShape test cost (``g_cost_file``), no recording, ``robot`` the :class:`KukaRobot` fields, and its plan."""
    def make(settle_s=0.5, writing_s=10.0, hold_s=0.5, *, perturbations=(), checks=None, random_seed=0, **robot):
        scenario = WritingScenario(
            letter=LetterSource(artifact=str(g_cost_file)), timing=Timing(settle_s, writing_s, hold_s),
            random_seed=random_seed, perturbations=list(perturbations), checks=checks or Checks(),
            recording=Recording(enabled=False), robot=KukaRobot(**robot),
        )
        scenario.validate()
        return scenario, plan_scenario(scenario)

    return make


# ----------------------------------------------------------------------------- a user's folder, snapshots

#: A 0.25 s KUKA scenario on the test cost ``cost.npz`` beside it (``workdir``).
SHORT = """letter: {{artifact: {cost}}}
timing: {{settle_s: 0.05, writing_s: 0.2, hold_s: 0.0}}
recording: {{enabled: false}}
robot: !KukaRobot {{letter_height_m: 0.02}}
"""


def snapshot(root: Path) -> dict:
    """Every path under ``root`` -> its bytes (files), its target (links) or None (folders)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            out[rel] = ("link", os.readlink(p)) if p.is_symlink() else (p.read_bytes() if p.is_file() else None)
    return out


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.fixture
def workdir(tmp_path, monkeypatch, g_cost_file):
    """A user's folder as the working folder: a scenario, a cost model, notes, a sub-folder."""
    (tmp_path / "cost.npz").write_bytes(Path(g_cost_file).read_bytes())
    (tmp_path / "s.yaml").write_text(SHORT.format(cost="cost.npz"))
    (tmp_path / "notes.txt").write_text("my notes")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "x.csv").write_text("demo,x,y\n")
    monkeypatch.chdir(tmp_path)
    return tmp_path
