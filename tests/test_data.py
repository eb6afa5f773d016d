import numpy as np
import pytest

from cewrite_drake.learning.data import (
    ParticleSettings, lasa_shapes, load_demo_file, load_lasa, particle_demos, resample,
)
from cewrite_drake.errors import UserError


def test_thirty_lasa_shapes_with_seven_demos_of_1000_samples():
    names = lasa_shapes()
    assert len(names) == 30
    for name in ("GShape", "NShape", "WShape", "heee"):
        assert name in names
    d = load_lasa("GShape")
    assert d.positions.shape == (7, 1000, 2)
    assert 0 < d.dt < 0.1
    # LASA demos all end at the origin.
    np.testing.assert_allclose(d.positions[:, -1], 0.0, atol=1e-9)


def test_unknown_shape_lists_the_valid_names():
    with pytest.raises(UserError, match="valid names: .*GShape.*heee"):
        load_lasa("QShape")


def test_select_demos_and_out_of_range_index():
    d = load_lasa("NShape").select([0, 2, 6])
    assert d.positions.shape == (3, 1000, 2)
    assert d.indices == (0, 2, 6)
    np.testing.assert_array_equal(d.positions[1], load_lasa("NShape").positions[2])
    with pytest.raises(UserError, match="out of range"):
        load_lasa("NShape").select([0, 7])


def test_npy_and_csv_files(tmp_path):
    x = np.random.default_rng(0).standard_normal((3, 40, 2))
    np.save(tmp_path / "d.npy", x)
    np.testing.assert_array_equal(load_demo_file(tmp_path / "d.npy").positions, x)
    rows = ["demo,x,y"]
    for k, n in ((0, 40), (1, 20)):  # demo 1 is shorter: resampled to 40
        for i in range(n):
            rows.append(f"{k},{i / (n - 1)},{2 * i / (n - 1)}")
    (tmp_path / "d.csv").write_text("\n".join(rows) + "\n")
    d = load_demo_file(tmp_path / "d.csv")
    assert d.positions.shape == (2, 40, 2)
    np.testing.assert_allclose(d.positions[1], d.positions[0], atol=1e-12)


def test_resample_keeps_endpoints_and_is_linear():
    tr = np.stack([np.linspace(0, 1, 11), np.linspace(0, 1, 11) ** 2], axis=1)
    r = resample(tr, 21)
    np.testing.assert_allclose(r[[0, -1]], tr[[0, -1]])
    np.testing.assert_allclose(r[:, 0], np.linspace(0, 1, 21))


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: np.save(p / "f.npy", np.zeros((1, 50, 2))), "at least 2 demonstrations"),
        (lambda p: np.save(p / "f.npy", np.zeros((3, 50))), r"shape \(D, T, 2\)"),
        (lambda p: np.save(p / "f.npy", np.full((3, 50, 2), np.nan)), "NaN or inf"),
        (lambda p: np.save(p / "f.npy", np.array([{"a": 1}], dtype=object)), "numeric"),
        (lambda p: np.save(p / "f.npy", np.ones((3, 50, 2), dtype=complex)), "real numbers"),
        (lambda p: np.save(p / "f.npy", np.ones((3, 50, 2), dtype=bool)), "real numbers"),
        (lambda p: (p / "f.npy").write_bytes(b"not an array"), "npy"),
        (lambda p: (p / "f.csv").write_text("a,b\n1,2\n"), "header"),
        (lambda p: (p / "f.csv").write_text("demo,x,y\n0,1,zz\n"), "not numbers"),
        (lambda p: (p / "f.txt").write_text("1 2 3"), "unsupported"),
        (lambda p: np.save(p / "f.npy", np.array([[[1e308, -1e308]] * 20, [[-1e308, 1e308]] * 20])), "too large"),
    ],
)
def test_bad_demo_files(tmp_path, make, message):
    make(tmp_path)
    (path,) = list(tmp_path.iterdir())
    with pytest.raises(UserError, match=message):
        load_demo_file(path)


def test_missing_demo_file(tmp_path):
    with pytest.raises(UserError, match="not found"):
        load_demo_file(tmp_path / "nope.npy")


def test_particle_demos_are_seeded_and_perturbed_only_vertically_in_the_windows():
    s = ParticleSettings()
    a = particle_demos(np.random.default_rng(3), s)
    b = particle_demos(np.random.default_rng(3), s)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.positions.shape == (8, 1000, 2)
    y = a.positions[..., 1]
    np.testing.assert_array_equal(y[:, :301], 0.0)  # no force before the first window
    assert np.abs(y[:, 300:400]).max() > 2 * np.abs(y[:, 700:800]).max() > 0
    # Horizontal motion is the same for every demo: only vertical noise.
    np.testing.assert_allclose(a.positions[..., 0], a.positions[0, :, 0][None].repeat(8, 0))
