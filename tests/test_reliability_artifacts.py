"""Artifacts of the wrong kind refused before their arrays are read, and byte-identical artifacts:
the same inputs and seed give the same .npz bytes for encode and decode (sweeps and caches compare them).

Oracles: files built by hand (a .npy, text, a foreign zip, a zip whose directory or npy header
claims gigabytes) and the bytes of two independent runs.
"""

import io
import json
import zipfile

import numpy as np
import pytest

from cewrite_drake.artifacts import MAX_ARTIFACT_BYTES, CostModel, JointTrajectory, atomic_savez
from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.learning.data import load_demo_file


def _arrays(path):
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def _zip(path, entries):
    """A zip at ``path`` with the given name -> bytes entries (stored, not compressed)."""
    with zipfile.ZipFile(path, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)


def _npy_bytes(a):
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, a, allow_pickle=False)
    return buffer.getvalue()


@pytest.fixture
def cost_file(tmp_path, arc_cost):
    return arc_cost().save(tmp_path / "c.npz")


@pytest.mark.parametrize("make, message", [
    (lambda p, a: np.save(p.with_suffix(".npy"), a["Q"]) or p.with_suffix(".npy").rename(p),
     "a single .npy array, not a .npz artifact"),
    (lambda p, a: p.write_text("kind: cost_model\n"), "not a zip file"),
    (lambda p, a: p.write_bytes(b""), "not a zip file"),
    (lambda p, a: _zip(p, {"readme.txt": b"hello"}), "other files than .npy arrays"),
    (lambda p, a: _zip(p, {"x.npy": _npy_bytes(np.zeros(3))}), "no 'kind'"),
    (lambda p, a: np.savez(p, **{**a, "format_version": np.array(0)}), "format version 0 is not one this cewrite reads"),
    (lambda p, a: np.savez(p, **{**a, "format_version": np.array(-5)}), "format version -5 is not one"),
    (lambda p, a: np.savez(p, **{**a, "kind": np.array(7)}), "'kind' must be one string"),
    (lambda p, a: np.savez(p, **{**a, "Q": a["Q"].astype(complex)}), "'Q' must be numeric \\(real numbers\\), got complex128"),
    (lambda p, a: np.savez(p, **{**a, "snapshots": a["snapshots"].astype(complex)}), "'snapshots' must be numeric"),
    (lambda p, a: np.savez(p, **{**a, "meta": np.array(3.0)}), "'meta' must be one JSON string"),
    (lambda p, a: np.savez(p, **{**a, "meta": np.array('["a"]')}), "'meta' must be a JSON object"),
])
def test_a_file_of_the_wrong_kind_is_one_line(tmp_path, cost_file, make, message):
    arrays = _arrays(cost_file)
    path = tmp_path / "bad.npz"
    make(path, arrays)
    with pytest.raises(UserError, match=message) as e:
        CostModel.load(path)
    assert "\n" not in str(e.value) and str(path) in str(e.value)


def test_a_zip_bomb_is_refused_from_the_zip_directory(tmp_path):
    # 5 MB of zeros compressed to ~5 kB, 400 times: the directory says 2 GB, over the 1 GiB limit.
    path = tmp_path / "bomb.npz"
    block = _npy_bytes(np.zeros(5_000_000 // 8))
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("kind.npy", _npy_bytes(np.array("cost_model")))
        for i in range(400):
            z.writestr(f"a{i}.npy", block)
    assert path.stat().st_size < 5_000_000
    total = sum(i.file_size for i in zipfile.ZipFile(path).infolist())
    assert total > MAX_ARTIFACT_BYTES
    with pytest.raises(UserError, match=rf"would take {total / 2**20:.0f} MiB, over the 1024 MiB"):
        CostModel.load(path)


def test_an_npy_header_that_claims_more_than_its_data_is_refused(tmp_path, cost_file):
    # A header saying (1e5, 1e5) float64 (80 GB) in front of 16 bytes: refused before allocating.
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False, "shape": (100000, 100000)})
    fake = buffer.getvalue() + np.zeros(2).tobytes()
    arrays = _arrays(cost_file)
    entries = {f"{k}.npy": _npy_bytes(v) for k, v in arrays.items()}
    entries["Q.npy"] = fake
    path = tmp_path / "lying.npz"
    _zip(path, entries)
    with pytest.raises(UserError, match=r"'Q' claims a shape \(100000, 100000\) larger than its data"):
        CostModel.load(path)


def test_the_cli_names_a_wrong_file_in_one_line(tmp_path, capsys, cost_file):
    np.save(tmp_path / "q.npy", np.zeros((3, 2)))
    (tmp_path / "q.npz").write_bytes((tmp_path / "q.npy").read_bytes())
    for argv in (["decode", "--cost", str(tmp_path / "q.npz"), "--out", str(tmp_path / "d.npz")],
                 ["report", "--cost", str(tmp_path / "q.npz"), "--particle", str(cost_file), "--out", str(tmp_path / "r")],
                 ["demo", "--cost", str(tmp_path / "q.npz"), "--out", str(tmp_path / "demo")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err == f"error: {tmp_path / 'q.npz'}: a single .npy array, not a .npz artifact (from cewrite encode or decode)\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.npz", "q.npy", "q.npz"]


# ----------------------------------------------------------------------------- the same bytes


def test_atomic_savez_is_deterministic_and_loads_like_np_savez(tmp_path):
    arrays = {"b": np.arange(5.0), "a": np.array("text"), "c": np.zeros((2, 3), dtype=np.int32)}
    one, two = atomic_savez(tmp_path / "1.npz", **arrays), atomic_savez(tmp_path / "2.npz", **arrays)
    assert one.read_bytes() == two.read_bytes()
    back = _arrays(one)
    assert list(back) == ["b", "a", "c"]
    for k, v in arrays.items():
        np.testing.assert_array_equal(back[k], v)
        assert back[k].dtype == v.dtype


def test_encode_and_decode_give_byte_identical_artifacts(tmp_path, capsys):
    def encode(name):
        assert main(["encode", "--shape", "heee", "--iterations", "3", "--samples", "8", "--seed", "4", "--quiet",
                     "--out", str(tmp_path / name)]) == 0
        return (tmp_path / name).read_bytes()

    first = encode("a.npz")
    assert encode("b.npz") == first
    meta = json.loads(str(_arrays(tmp_path / "a.npz")["meta"]))
    assert "elapsed_seconds" not in meta and meta["settings"]["seed"] == 4  # no wall time in the artifact

    def decode(name):
        assert main(["decode", "--cost", str(tmp_path / "a.npz"), "--iterations", "3", "--seed", "2", "--quiet",
                     "--out", str(tmp_path / name)]) == 0
        return (tmp_path / name).read_bytes()

    assert decode("d1.npz") == decode("d2.npz")
    assert "elapsed_seconds" not in JointTrajectory.load(tmp_path / "d1.npz").meta
    printed = capsys.readouterr().out
    assert printed.count(" s; wrote ") == 2 and printed.count(" s; pen RMSE") == 2  # the time is still printed


def test_a_demo_file_of_the_wrong_kind_is_refused_before_reading(tmp_path, cost_file):
    buffer = io.BytesIO()  # a header claiming (1e5, 1e5, 2) float64 (160 GB) in front of 16 bytes
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False, "shape": (100000, 100000, 2)})
    (tmp_path / "lie.npy").write_bytes(buffer.getvalue() + bytes(16))
    (tmp_path / "zip.npy").write_bytes(cost_file.read_bytes())
    (tmp_path / "text.npy").write_text("demo,x,y\n")
    for name, message in (("lie.npy", r"claims a shape \(100000, 100000, 2\) larger than the file"),
                          ("zip.npy", r"a \.npz \(zip\) file; --demo-file takes a \.npy array"),
                          ("text.npy", "not a .npy array")):
        with pytest.raises(UserError, match=message):
            load_demo_file(tmp_path / name)
