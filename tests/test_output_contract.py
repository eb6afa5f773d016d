"""The output contract (cewrite_drake/files.py) and the CLI's handling of OS errors and signals:
every --out that would destroy a user's files is refused with one line and nothing changed, an
existing output is replaced atomically (also when interrupted during the swap), SIGTERM is handled
like SIGINT, a closed pipe and a full disk are one line, and impossible work is refused up front.

Oracle: a snapshot of the file system (every path, with its bytes) before and after.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import cewrite_drake.cli as cli
from cewrite_drake import files
from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.files import MARKER, atomic_write_text, check_output_folder, staged_files, staged_output_dir
from conftest import SHORT, one_error_line, snapshot


# ----------------------------------------------------------------------------- refused targets


@pytest.mark.parametrize("out, message", [
    (".", "the working folder"), ("..", "the working folder"), ("", "empty"), ("./", "the working folder"),
    ("data", "is not a cewrite output"), ("s.yaml", "is or holds the input"), ("notes.txt", "is an existing file"),
    ("/", "root folder"), ("~", "home folder"), ("/dev/full", "existing file"),
])
def test_dangerous_out_is_refused_and_nothing_changes(workdir, capsys, out, message):
    out = os.path.expanduser(out)
    before = snapshot(workdir)
    assert main(["simulate", "s.yaml", "--out", out, "--quiet"]) == 2
    assert message in one_error_line(capsys)
    assert snapshot(workdir) == before


def test_out_holding_an_input_elsewhere_is_refused(workdir, capsys, tmp_path_factory):
    other = tmp_path_factory.mktemp("other")
    (other / "in").mkdir()
    (other / "in" / "cost.npz").write_bytes((workdir / "cost.npz").read_bytes())
    (workdir / "t.yaml").write_text(SHORT.format(cost=other / "in" / "cost.npz"))
    before = snapshot(other)
    for out in (other, other / "in"):
        assert main(["simulate", "t.yaml", "--out", str(out), "--quiet"]) == 2
        assert "is or holds the input" in one_error_line(capsys)
    assert snapshot(other) == before


def test_check_output_folder_allows_a_new_an_empty_and_a_manifested_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "marked").mkdir()
    (tmp_path / "marked" / "old.txt").write_text("")
    files.write_manifest(tmp_path / "marked", "run")  # every file in it listed: cewrite's
    for name in ("new", "empty", "marked"):
        assert check_output_folder(tmp_path / name) == (tmp_path / name).resolve()
    (tmp_path / "user").mkdir()
    (tmp_path / "user" / "mine.txt").write_text("")
    with pytest.raises(UserError, match="--force"):
        check_output_folder(tmp_path / "user")
    assert check_output_folder(tmp_path / "user", force=True) == (tmp_path / "user").resolve()
    (tmp_path / "legacy").mkdir()
    (tmp_path / "legacy" / MARKER).write_text("cewrite\n")  # an older marker: no manifest to trust
    (tmp_path / "legacy" / "old.txt").write_text("")
    with pytest.raises(UserError, match="holds no manifest.*--force"):
        check_output_folder(tmp_path / "legacy")


# ----------------------------------------------------------------------------- replacement


def test_a_previous_output_is_replaced_and_a_symlinked_out_keeps_its_link(workdir, capsys):
    assert main(["simulate", "s.yaml", "--out", "runs/a", "--quiet"]) == 0
    first = snapshot(workdir / "runs" / "a")
    assert MARKER in first and "metrics.json" in first
    (workdir / "runs" / "a" / "stale.txt").write_text("from before")  # a file the user added: kept
    os.symlink("runs/a", "link")
    assert main(["simulate", "s.yaml", "--out", "link", "--quiet"]) == 2
    assert "(stale.txt); move them out" in one_error_line(capsys)
    (workdir / "runs" / "a" / "stale.txt").unlink()
    assert main(["simulate", "s.yaml", "--out", "link", "--quiet"]) == 0
    assert (workdir / "link").is_symlink() and os.readlink("link") == "runs/a"
    after = snapshot(workdir / "runs" / "a")
    assert after.keys() == first.keys()
    assert sorted(os.listdir(workdir / "runs")) == ["a"]  # no staged or old folder left beside it
    capsys.readouterr()


def test_force_replaces_a_user_folder(workdir, capsys):
    assert main(["simulate", "s.yaml", "--out", "data", "--force", "--quiet"]) == 0
    assert not (workdir / "data" / "x.csv").exists() and (workdir / "data" / MARKER).is_file()
    capsys.readouterr()


@pytest.fixture
def sigint_raises():
    """SIGINT raises KeyboardInterrupt during the test, as in a foreground shell: a background job
    (``cmd &`` in a non-interactive shell, as some CI runners start the suite) inherits SIGINT
    ignored, and the signal sent below would then do nothing."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("exchange", [True, False])
@pytest.mark.parametrize("at", ["before", "during"])
def test_an_interrupt_during_the_replacement_leaves_the_old_or_the_new_output(tmp_path, monkeypatch, exchange, at,
                                                                               sigint_raises):
    # A SIGINT sent from inside the swap (the atomic exchange, or the fallback's first rename) is
    # held back until the new output is complete in place; one sent before it (while writing the
    # staged content) leaves the old output untouched. Never a mix, never a leftover.
    out = tmp_path / "out"
    with staged_output_dir(out) as tmp:
        atomic_write_text(tmp / "a.txt", "old")
    old = snapshot(out)
    if not exchange:
        monkeypatch.setattr(files, "_exchange", lambda a, b: False)
    rename = os.rename

    def rename_with_signal(a, b):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)  # the handler would run here if it were not held back
        rename(a, b)

    with pytest.raises(KeyboardInterrupt):
        with staged_output_dir(out) as tmp:
            atomic_write_text(tmp / "a.txt", "new")
            atomic_write_text(tmp / "b.txt", "new")
            if at == "before":
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)
            monkeypatch.setattr(files.os, "rename", rename_with_signal)
            if exchange:  # the exchange is one system call: interrupt around it instead
                real = files._exchange
                monkeypatch.setattr(files, "_exchange", lambda a, b: (os.kill(os.getpid(), signal.SIGINT),
                                                                       time.sleep(0.01), real(a, b))[2])
    monkeypatch.setattr(files.os, "rename", rename)
    now = snapshot(out)
    if at == "before":
        assert now == old
    else:
        assert now[("a.txt")] == b"new" and now["b.txt"] == b"new" and MARKER in now
    assert os.listdir(tmp_path) == ["out"]


def test_a_figure_set_is_written_as_a_whole(tmp_path):
    (tmp_path / "mine.md").write_text("keep")
    (tmp_path / "fig1.png").write_text("old 1")
    with pytest.raises(RuntimeError):
        with staged_files(tmp_path) as tmp:
            (tmp / "fig1.png").write_text("new 1")
            raise RuntimeError("the second figure failed")
    assert snapshot(tmp_path) == {"mine.md": b"keep", "fig1.png": b"old 1"}
    with staged_files(tmp_path) as tmp:
        (tmp / "fig1.png").write_text("new 1")
        (tmp / "fig2.png").write_text("new 2")
    assert snapshot(tmp_path) == {"mine.md": b"keep", "fig1.png": b"new 1", "fig2.png": b"new 2"}


# ----------------------------------------------------------------------------- files


def test_an_output_file_that_is_an_input_is_refused(workdir, capsys):
    os.symlink("cost.npz", "alias.npz")
    before = snapshot(workdir)
    for out in ("cost.npz", "./cost.npz", "alias.npz"):
        assert main(["decode", "--cost", "cost.npz", "--out", out, "--iterations", "2", "--quiet"]) == 2
        assert "is also an input" in one_error_line(capsys)
    t = np.linspace(0, 1, 20)
    np.save("d.npy", np.stack([np.stack([10 * t, 5 * t**2 + k], axis=1) for k in (0.0, 0.5)]))
    before = snapshot(workdir)
    assert main(["encode", "--demo-file", "d.npy", "--out", "d.npy.npz", "--iterations", "2", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["encode", "--demo-file", "cost.npz", "--out", "cost.npz", "--quiet"]) == 2
    assert "is also an input" in one_error_line(capsys)
    assert set(snapshot(workdir)) == set(before) | {"d.npy.npz"}


# ----------------------------------------------------------------------------- OS errors, signals


def _cli(*argv, **kw):
    return subprocess.run([sys.executable, "-m", "cewrite_drake.cli", *argv], capture_output=True, text=True, **kw)


def test_a_closed_pipe_and_a_full_disk_are_one_line():
    r = subprocess.run(f"{sys.executable} -m cewrite_drake.cli shapes | head -1", shell=True, capture_output=True,
                       text=True)
    assert r.stdout.startswith("shape") and r.stdout.count("\n") == 1
    assert r.stderr in ("", "error: the output pipe was closed\n"), r.stderr  # (the pipe may take all 31 lines)
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "cewrite_drake.cli", "shapes"], stdout=full, stderr=subprocess.PIPE,
                           text=True)
    assert r.returncode == 1 and r.stderr == "error: No space left on device\n", r.stderr


def test_sigterm_during_a_run_leaves_the_old_output_and_no_temporaries(workdir):
    assert main(["simulate", "s.yaml", "--out", "runs/a", "--quiet"]) == 0
    old = snapshot(workdir / "runs")
    (workdir / "long.yaml").write_text(SHORT.format(cost="cost.npz").replace("writing_s: 0.2", "writing_s: 30.0"))
    p = subprocess.Popen([sys.executable, "-m", "cewrite_drake.cli", "simulate", "long.yaml", "--out", "runs/a",
                          "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not any(n.startswith(".a.") for n in os.listdir(workdir / "runs")) and time.time() < deadline:
        time.sleep(0.05)  # until it has staged its folder: it is running
    time.sleep(0.3)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143 and err == "error: terminated\n", err
    assert snapshot(workdir / "runs") == old


# ----------------------------------------------------------------------------- bounds


@pytest.mark.parametrize("override, message", [
    ("timing.settle_s=1e9", "plant steps"), ("plant_config.time_step=1e-9", "plant steps"),
    ("log_period_s=1e-7", "log samples"), ("checks.period_s=1e-7", "checks"),
])
def test_impossible_runs_are_refused_before_any_work(workdir, capsys, override, message):
    # This process's CPU time, which other jobs on the machine do not stretch: a refusal is a
    # YAML load and a count (about a second with Drake's import), a run would be far more.
    start = time.process_time()
    assert main(["simulate", "s.yaml", "--out", "runs/x", "--set", override, "--quiet"]) == 2
    err = one_error_line(capsys)
    assert message in err and "--max-steps" in err
    assert time.process_time() - start < 5 and not (workdir / "runs").exists()


def test_a_search_too_large_for_memory_is_refused_naming_the_flag(workdir, capsys):
    assert main(["encode", "--shape", "GShape", "--samples", "200000", "--iterations", "1", "--out", "g.npz"]) == 2
    err = one_error_line(capsys)
    assert "200000 samples x 1000 time steps needs about 32 GB" in err and "--max-memory-gb" in err
    assert main(["decode", "--cost", "cost.npz", "--samples", "100000", "--iterations", "1", "--out", "d.npz"]) == 2
    assert "--max-memory-gb" in one_error_line(capsys)
    assert not Path("g.npz").exists() and not Path("d.npz").exists()


def test_a_search_of_too_many_evaluations_is_refused_before_any_file_is_read(workdir, capsys):
    """iterations x samples over ``--max-evaluations`` is refused at once, naming the count and
    the flag; the input need not even exist (it is not read). The flag raises the limit."""
    assert main(["decode", "--cost", "missing.npz", "--iterations", "100000000", "--out", "d.npz"]) == 2
    err = one_error_line(capsys)
    assert "100000000 iterations x 15 samples is 1.5e+09 trajectory evaluations" in err and "--max-evaluations" in err
    assert main(["encode", "--demo-file", "missing.npy", "--iterations", "40000", "--out", "g.npz"]) == 2
    assert "1.28e+06 trajectory evaluations" in one_error_line(capsys)
    # Raised, the same command goes on to the input (and stops there: the file is missing).
    assert main(["encode", "--demo-file", "missing.npy", "--iterations", "40000", "--max-evaluations", "2000000",
                 "--out", "g.npz"]) == 2
    assert "not found" in one_error_line(capsys)
    assert not Path("g.npz").exists() and not Path("d.npz").exists()


def test_a_yaml_alias_bomb_is_one_short_line(workdir, capsys):
    levels = ["a: &a [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]"]
    for i, name in enumerate("bcdefgh"):
        prev = "abcdefgh"[i]
        levels.append(f"{name}: &{name} [{', '.join([f'*{prev}'] * 10)}]")
    (workdir / "bomb.yaml").write_text("letter: {shape: GShape}\ntiming: {settle_s: 0.1}\nx:\n  "
                                       + "\n  ".join(levels) + "\n")
    assert main(["simulate", "bomb.yaml", "--out", "runs/x"]) == 2
    err = one_error_line(capsys)
    nodes = [11]  # a: a list of 10 numbers; each next level: a list of 10 of the one before
    for _ in range(7):
        nodes.append(1 + 10 * nodes[-1])
    expanded = 1 + 2 + 2 + (1 + sum(nodes))  # the mapping, letter, timing, x
    assert f"expands to {expanded:.3g} values" in err and len(err) < 300


@pytest.mark.parametrize("error, code, line", [
    (MemoryError(), 1, "error: out of memory (use fewer samples or a shorter run)\n"),
    (PermissionError(13, "Permission denied", "/somewhere/x.npz"), 1, "error: Permission denied: /somewhere/x.npz\n"),
    (OSError(28, "No space left on device"), 1, "error: No space left on device\n"),
    (BrokenPipeError(32, "Broken pipe"), 1, "error: the output pipe was closed\n"),
    (UserError("x" * 5000), 2, None),
])
def test_memory_and_os_errors_anywhere_are_one_line(monkeypatch, capsys, error, code, line):
    def fail(args):
        raise error

    monkeypatch.setattr(cli, "_cmd_scenarios", fail)
    monkeypatch.setattr(cli, "_quiet_stdout", lambda: None)  # pytest's captured stdout has no file descriptor
    assert main(["scenarios"]) == code
    err = one_error_line(capsys)
    if line is not None:
        assert err == line
    else:
        assert len(err) < 1100  # a user's value is cut


def test_a_full_disk_while_writing_an_artifact_leaves_the_old_file_and_no_temporary(workdir, capsys, monkeypatch):
    old = (workdir / "cost.npz").read_bytes()
    (workdir / "out.npz").write_bytes(old)
    before = snapshot(workdir)

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np.lib.format, "write_array", full)
    assert main(["decode", "--cost", "cost.npz", "--out", "out.npz", "--iterations", "2", "--quiet"]) == 1
    assert one_error_line(capsys) == "error: No space left on device\n"
    assert snapshot(workdir) == before  # the old out.npz as it was, no .out.npz.* left
