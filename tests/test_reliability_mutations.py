"""The contract as a property: scenario YAMLs, demo files and cost files made from valid ones by
mutation (a field set to a hostile value, dropped, or an unknown one added; bytes inserted,
deleted or cut) give, for every case, exit 0 with a valid output, or exit 2 with one ``error:``
line and the file system unchanged. Never a traceback, never a half-written or lost file.

Bounded: a fixed number of derandomized examples per input kind, runs of at most 0.15 s simulated
(``--max-steps 1000`` refuses any mutated run longer than 1 s), 2-iteration searches.
"""

import contextlib
import io
import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cewrite_drake.artifacts import CostModel, JointTrajectory
from cewrite_drake.cli import main
from cewrite_drake.files import MARKER

SETTINGS = settings(max_examples=30, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

#: Values a hostile or careless user puts in a field (YAML text).
HOSTILE = ["-1", "0", "1e9", "1e-9", ".nan", ".inf", "-.inf", '""', "'" + "x" * 300 + "'", "[]", "{}",
           "[1e200, 0, 0]", "true", "null", "1000000000000000000000000000000", "0.5", "2", "[0.0, 0.05]",
           "!AllegroRobot {}", "!Nope {}", "[1, 2, 3]", "{a: 1}", "'../../etc/passwd'", "cost.npz"]
JUNK = [":", "{", "}", "[", "]", "!", "&", "*", "\n", "\t", "\x00", "é", "#", "-", " ", "'", '"', "1"]

SCENARIO = {
    "letter": {"artifact": "cost.npz"},
    "timing": {"settle_s": "0.05", "writing_s": "0.1", "hold_s": "0.0"},
    "random_seed": "0",
    "plant_config": {"time_step": "0.001", "contact_model": "point", "discrete_contact_approximation": "lagged"},
    "log_period_s": "0.005",
    "perturbations": [{"window": "[0.06, 0.1]", "direction": "fixed", "vector": "[0, 1, 0]", "magnitude_N": "1.0"}],
    "checks": {"period_s": "0.01", "max_lift_s": "0.25"},
    "recording": {"enabled": "false"},
    "robot": {"_tag": "!KukaRobot", "letter_height_m": "0.02", "pen_force_N": "2.0", "controller_period": "0.001",
              "center_xy": "[0.6, 0.0]", "gains": "learned"},
}


def _leaves(tree, prefix=()):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, prefix + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _leaves(v, prefix + (i,))
    else:
        yield prefix


def _render(tree) -> str:
    """The flow-style YAML text of a (possibly mutated) scenario tree."""
    def value(v):
        if isinstance(v, dict):
            tag = v.get("_tag", "")
            body = ", ".join(f"{k}: {value(x)}" for k, x in v.items() if k != "_tag")
            return f"{tag} {{{body}}}".strip()
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return v
    return "".join(f"{k}: {value(v)}\n" for k, v in tree.items())


def _copy(tree):
    return json.loads(json.dumps(tree))


@st.composite
def scenario_texts(draw):
    tree = _copy(SCENARIO)
    paths = list(_leaves(tree))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["set", "set", "drop", "add", "bytes"]))
        if kind == "bytes":
            text = _render(tree)
            i = draw(st.integers(0, len(text)))
            cut = draw(st.integers(0, 3))
            text = text[:i] + draw(st.sampled_from(JUNK)) * draw(st.integers(0, 2)) + text[i + cut:]
            return text
        path = draw(st.sampled_from(paths))
        node = tree
        try:
            for p in path[:-1]:
                node = node[p]
            if kind == "set":
                node[path[-1]] = draw(st.sampled_from(HOSTILE))
            elif kind == "drop" and isinstance(node, dict):
                node.pop(path[-1], None)
            elif isinstance(node, dict):
                node["unknown_field"] = "1"
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation replaced a section by a scalar: nothing left to reach
    return _render(tree)


def snapshot(root: Path) -> dict:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            out[str(p.relative_to(root))] = p.read_bytes() if p.is_file() and not p.is_symlink() else None
    return out


def run_cli(argv):
    """``main(argv)`` with its stdout and stderr captured: (code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, err.getvalue()


def check_outcome(workdir: Path, argv, out: str, validate) -> str:
    """Run ``argv`` in ``workdir``; exit 0 with ``validate(out)`` passing, or exit 2 with one error
    line and nothing changed. Returns "ok" or "error"."""
    before = snapshot(workdir)
    code, err = run_cli(argv)
    if code == 0:
        validate(workdir / out)
        after = snapshot(workdir)
        changed = {k for k in set(before) | set(after) if before.get(k, 0) != after.get(k, 0)}
        assert all(k == out or k.startswith(out + "/") or out.startswith(k + "/") for k in changed), sorted(changed)[:5]
        return "ok"
    assert code == 2, (code, err)
    assert err.startswith("error: ") and err.count("\n") == 1 and len(err) < 1500, err[:500]
    assert snapshot(workdir) == before
    return "error"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory, g_cost_file):
    folder = tmp_path_factory.mktemp("mutations")
    (folder / "cost.npz").write_bytes(Path(g_cost_file).read_bytes())
    t = np.linspace(0.0, 1.0, 30)
    rows = ["demo,x,y"] + [f"{k},{10 * s:.6g},{5 * s * s + k:.6g}" for k in (0, 1) for s in t]
    (folder / "demos.csv").write_text("\n".join(rows) + "\n")
    return folder


def _valid_run(out: Path):
    assert (out / MARKER).is_file()
    metrics = json.loads((out / "metrics.json").read_text())
    assert np.isfinite(metrics["tracking_rmse_mm"]) and metrics["sim_seconds"] > 0


@SETTINGS
@given(text=scenario_texts())
def test_mutated_scenarios(workdir, monkeypatch, text):
    monkeypatch.chdir(workdir)
    (workdir / "s.yaml").write_text(text)
    check_outcome(workdir, ["simulate", "s.yaml", "--out", "runs/out", "--quiet", "--max-steps", "1000"], "runs/out",
                  _valid_run)


def test_the_unmutated_scenario_runs(workdir, monkeypatch):
    # The base of the mutations is valid: the property above sees both outcomes.
    monkeypatch.chdir(workdir)
    (workdir / "s.yaml").write_text(_render(SCENARIO))
    assert check_outcome(workdir, ["simulate", "s.yaml", "--out", "runs/base", "--quiet", "--max-steps", "1000"],
                         "runs/base", _valid_run) == "ok"


@st.composite
def csv_texts(draw):
    lines = ["demo,x,y"] + [f"{k},{10 * s:.6g},{5 * s * s + k:.6g}" for k in (0, 1) for s in np.linspace(0, 1, 30)]
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["cell", "drop", "dup", "bytes"]))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "cell":
            cells = lines[i].split(",")
            j = draw(st.integers(0, len(cells) - 1))
            cells[j] = draw(st.sampled_from(["nan", "inf", "1e308", "-1e308", "", "x", "1e-320", "-0", "2.5", "99",
                                             "1,2", '"', "0x10"]))
            lines[i] = ",".join(cells)
        elif kind == "drop":
            del lines[i]
        elif kind == "dup":
            lines.insert(i, lines[i])
        else:
            text = "\n".join(lines)
            k = draw(st.integers(0, len(text)))
            lines = (text[:k] + draw(st.sampled_from(JUNK)) + text[k + draw(st.integers(0, 3)):]).split("\n")
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


@SETTINGS
@given(text=csv_texts())
def test_mutated_demo_files(workdir, monkeypatch, text):
    monkeypatch.chdir(workdir)
    (workdir / "d.csv").write_text(text)
    check_outcome(workdir, ["encode", "--demo-file", "d.csv", "--iterations", "2", "--samples", "4", "--quiet",
                            "--out", "enc.npz"], "enc.npz", lambda p: CostModel.load(p))


ARRAY_MUTATIONS = ["nan", "complex", "short", "text", "scalar", "huge", "negative", "drop", "object_kind",
                   "version0", "version_neg"]


@st.composite
def cost_mutations(draw):
    return [(draw(st.sampled_from(ARRAY_MUTATIONS + ["truncate", "flip"])), draw(st.integers(0, 10**6)))
            for _ in range(draw(st.integers(1, 2)))]


def _mutate_cost(src: Path, dst: Path, mutations) -> None:
    with np.load(src, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    data = None
    for kind, r in mutations:
        keys = sorted(arrays)
        key = keys[r % len(keys)] if keys else "t"
        a = arrays.get(key, np.zeros(1))
        numeric = a.dtype.kind in "fiu"
        if kind == "nan" and numeric and a.size:
            b = a.astype(float)
            b.flat[r % b.size] = np.nan
            arrays[key] = b
        elif kind == "complex" and numeric:
            arrays[key] = a.astype(complex)
        elif kind == "short" and a.ndim:
            arrays[key] = a[:-1]
        elif kind == "text":
            arrays[key] = np.array("text")
        elif kind == "scalar":
            arrays[key] = np.array(1.0)
        elif kind == "huge" and numeric:
            with np.errstate(over="ignore"):
                arrays[key] = a * 1e300
        elif kind == "negative" and numeric:
            arrays[key] = -a
        elif kind == "drop":
            arrays.pop(key, None)
        elif kind == "object_kind":
            arrays["kind"] = np.array("joint_trajectory")
        elif kind == "version0":
            arrays["format_version"] = np.array(0)
        elif kind == "version_neg":
            arrays["format_version"] = np.array(-5)
        elif kind in ("truncate", "flip"):
            buffer = io.BytesIO()
            np.savez(buffer, **arrays)
            data = bytearray(buffer.getvalue())
            i = r % len(data)
            if kind == "truncate":
                data = data[:i]
            else:
                data[i] ^= 0xFF
    if data is None:
        np.savez(dst, **arrays)
    else:
        dst.write_bytes(bytes(data))


@SETTINGS
@given(mutations=cost_mutations())
def test_mutated_cost_files(workdir, monkeypatch, mutations):
    monkeypatch.chdir(workdir)
    _mutate_cost(workdir / "cost.npz", workdir / "bad.npz", mutations)
    check_outcome(workdir, ["decode", "--cost", "bad.npz", "--iterations", "2", "--samples", "4", "--quiet",
                            "--out", "dec.npz"], "dec.npz", lambda p: JointTrajectory.load(p))
