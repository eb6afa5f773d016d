import subprocess
import sys

import numpy as np
import pytest

from cewrite_drake.artifacts import CostModel
from cewrite_drake.cli import main


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as e:  # argparse usage errors
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def test_shapes_lists_all_thirty(capsys):
    code, out, _ = run(capsys, "shapes")
    assert code == 0
    lines = out.strip().splitlines()
    assert len(lines) == 31 and "GShape" in out and "heee" in out
    assert lines[1].split()[1:3] == ["7", "1000"]


def test_encode_writes_a_loadable_artifact_and_a_summary(tmp_path, capsys):
    out = tmp_path / "runs" / "G.npz"
    code, stdout, _ = run(capsys, "encode", "--shape", "GShape", "--demos", "0,1,2,3,4,5",
                          "--iterations", "5", "--seed", "3", "--quiet", "--out", str(out))
    assert code == 0, stdout
    m = CostModel.load(out)
    assert m.meta["demo_indices"] == [0, 1, 2, 3, 4, 5] and m.meta["seed"] == 3
    assert m.demos.shape == (6, 1000, 2) and len(m.nll_history) == 5
    assert stdout.count("\n") == 1 and "wrote" in stdout


def test_encode_synthetic_and_report_figures(tmp_path, capsys):
    g, p = tmp_path / "G.npz", tmp_path / "p.npz"
    assert run(capsys, "encode", "--shape", "GShape", "--iterations", "12", "--quiet", "--out", str(g))[0] == 0
    assert run(capsys, "encode", "--synthetic", "particle", "--iterations", "5", "--quiet", "--out", str(p))[0] == 0
    code, out, _ = run(capsys, "report", "--cost", str(g), "--particle", str(p), "--out", str(tmp_path / "rep"))
    assert code == 0
    names = sorted(x.name for x in (tmp_path / "rep").iterdir())
    assert names == ["fig6_particle.png", "fig7_G_iterations.png", "fig8_G_ellipses.png", "nll_curve.png"]


def test_report_of_a_model_encoded_with_zero_iterations(tmp_path, capsys):
    g = tmp_path / "G0.npz"
    assert run(capsys, "encode", "--shape", "GShape", "--iterations", "0", "--quiet", "--out", str(g))[0] == 0
    code, _, err = run(capsys, "report", "--cost", str(g), "--particle", str(g), "--quiet", "--out", str(tmp_path / "rep"))
    assert code == 0, err
    assert (tmp_path / "rep" / "nll_curve.png").is_file()


def _bad_files(tmp_path):
    np.save(tmp_path / "nan.npy", np.full((3, 20, 2), np.nan))
    np.save(tmp_path / "one.npy", np.zeros((1, 20, 2)))
    np.save(tmp_path / "shape.npy", np.zeros((3, 20, 3)))
    np.save(tmp_path / "obj.npy", np.array([None, 1], dtype=object))
    (tmp_path / "junk.npy").write_bytes(b"\x93NUMPY junk")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--shape", "QShape"], "valid names"),
        (["--shape", "GShape", "--synthetic", "particle"], "conflict"),
        (["--demo-file", "{tmp}/missing.npy"], "not found"),
        (["--demo-file", "{tmp}/nan.npy"], "NaN"),
        (["--demo-file", "{tmp}/one.npy"], "at least 2"),
        (["--demo-file", "{tmp}/shape.npy"], "shape"),
        (["--demo-file", "{tmp}/obj.npy"], "numeric"),
        (["--demo-file", "{tmp}/junk.npy"], "npy"),
        (["--shape", "GShape", "--demos", "0,7"], "out of range"),
        (["--shape", "GShape", "--demos", "a,b"], "integers"),
        (["--shape", "GShape", "--iterations", "-3"], "iterations"),
        (["--shape", "GShape", "--samples", "0"], "samples"),
        (["--shape", "GShape", "--partition", "exact"], "invalid choice"),
        (["--synthetic", "pendulum"], "unknown synthetic"),
        (["--shape", "GShape", "--seed", "-1"], "seed"),
        (["--synthetic", "particle", "--seed", "-1"], "seed"),
        ([], "give one of"),
    ],
)
def test_bad_input_gives_one_line_and_no_output(tmp_path, capsys, args, message):
    _bad_files(tmp_path)
    out = tmp_path / "out.npz"
    argv = ["encode", *[a.format(tmp=tmp_path) for a in args], "--quiet", "--out", str(out)]
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    assert not out.exists()


def test_out_must_be_npz(tmp_path, capsys):
    code, _, err = run(capsys, "encode", "--shape", "GShape", "--out", str(tmp_path / "G.txt"))
    assert code == 2 and ".npz" in err


def test_console_script_exits_cleanly_without_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "cewrite_drake.cli", "encode", "--shape", "Nope", "--out",
                        str(tmp_path / "x.npz")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stderr.startswith("error: unknown LASA shape")


@pytest.mark.parametrize("out", ["file", "file/run"])
def test_simulate_into_a_file_is_refused_before_the_run(tmp_path, capsys, out):
    (tmp_path / "file").write_text("keep")
    code, _, err = run(capsys, "simulate", "kuka_write_G", "--out", str(tmp_path / out))
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: ") and "output folder" in err, err
    assert [p.name for p in tmp_path.iterdir()] == ["file"] and (tmp_path / "file").read_text() == "keep"


@pytest.mark.slow
def test_live_serves_meshcat_and_paces_the_run_to_real_time(tmp_path, g_cost_file):
    """``--live``: a Meshcat URL on stderr, and the short run takes at least its simulated time."""
    import json
    import time

    argv = [sys.executable, "-m", "cewrite_drake.cli", "simulate", "kuka_write_G", "--live", "--quiet",
            "--out", str(tmp_path / "live"), "--set", f"letter.artifact={g_cost_file}", "--set", 'letter.shape=""',
            "--set", "perturbations=[]", "--set", "timing={settle_s: 0.1, writing_s: 0.6, hold_s: 0.0}"]
    start = time.perf_counter()
    r = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path)
    wall = time.perf_counter() - start
    assert r.returncode == 0, r.stderr
    assert "meshcat: http://" in r.stderr
    metrics = json.loads(r.stdout)
    assert metrics["sim_seconds"] == pytest.approx(0.7) and metrics["wall_seconds"] >= 0.7 * 0.95
    assert wall > 0.7 and (tmp_path / "live" / "recording.html").is_file()


#: What the CLI must not load before a command needs it (each is most of a second of start-up).
HEAVY = ("pydrake", "distributed", "dask", "matplotlib", "scipy.spatial")


def _loaded_heavy(code: str) -> list[str]:
    """The modules of HEAVY that ``code`` leaves loaded, in a fresh interpreter."""
    code += f"\nimport sys\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return eval(out.strip().splitlines()[-1])


def test_importing_the_cli_loads_no_drake_dask_matplotlib_or_scipy_spatial():
    assert _loaded_heavy("import cewrite_drake.cli") == []


def test_encode_loads_no_drake_dask_or_matplotlib(tmp_path):
    """Encoding needs none of them; drawing (``report``) is what loads matplotlib."""
    out = tmp_path / "G.npz"
    loaded = _loaded_heavy(f"from cewrite_drake.cli import main\nassert main(['encode', '--shape', 'GShape', "
                           f"'--iterations', '1', '--quiet', '--out', {str(out)!r}]) == 0")
    assert loaded == [] and out.is_file()


def test_help_lists_every_command_and_each_command_builds_its_options(capsys):
    from cewrite_drake.cli import COMMANDS, build_parser

    code, out, _ = run(capsys, "--help")
    assert code == 0 and all(f"\n    {name}" in out for name, _ in COMMANDS)
    parser = build_parser()  # every command's options: each _args_<name> runs
    for name, _ in COMMANDS:
        with pytest.raises(SystemExit) as e:
            parser.parse_args([name, "--help"])
        assert e.value.code == 0 and f"usage: cewrite {name}" in capsys.readouterr().out


@pytest.mark.parametrize("precision, start", [("local-full", "closed form"), ("local-diagonal", "straight line")])
def test_encode_names_the_start_its_initial_nll_came_from(tmp_path, capsys, precision, start):
    out = tmp_path / "G.npz"
    code, stdout, _ = run(capsys, "encode", "--shape", "GShape", "--iterations", "1", "--precision", precision,
                          "--quiet", "--out", str(out))
    assert code == 0 and f"({start}) ->" in stdout
    assert CostModel.load(out).meta["start"] == start.replace("straight line", "line").replace(" ", "-")
