import numpy as np
import pytest

from cewrite_drake.artifacts import CostModel, atomic_savez
from cewrite_drake.numerics.frames import local_to_global, tangent_normal
from cewrite_drake.errors import UserError


def make_model(T=50):
    t = np.linspace(0, 1, T)
    x_ref = np.stack([np.cos(3 * t), np.sin(3 * t)], axis=1) * 20
    q = np.stack([np.full(T, 0.1), 1 + t], axis=1)
    tangent, normal = tangent_normal(x_ref)
    return CostModel(
        t=t, x_ref=x_ref, Q=local_to_global(q, tangent, normal), q_local=q,
        demos=np.stack([x_ref, x_ref + 1]), nll_history=np.linspace(10, 1, 5), meta={"seed": 1},
    )


def test_round_trip(tmp_path):
    m = make_model()
    m.save(tmp_path / "c.npz")
    back = CostModel.load(tmp_path / "c.npz")
    for name in ("t", "x_ref", "Q", "q_local", "demos", "nll_history"):
        np.testing.assert_array_equal(getattr(back, name), getattr(m, name))
    assert back.meta == {"seed": 1}
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def _rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    arrays.update(changes)
    np.savez(path, **arrays)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"kind": np.array("joint_trajectory")}, "expected a cost_model artifact"),
        ({"format_version": np.array(99)}, "newer"),
        ({"x_ref": np.full((50, 2), np.nan)}, "NaN"),
        ({"Q": np.zeros((50, 2, 2))}, "positive definite|match"),
        ({"q_local": -np.ones((50, 2))}, "positive"),
        ({"x_ref": np.zeros((49, 2))}, "shape"),
        ({"meta": np.array("{not json")}, "JSON"),
        ({"t": np.array(1.0)}, "'t' has shape"),
        ({"nll_history": np.zeros((2, 2))}, "'nll_history' has shape"),
        ({"snapshot_iterations": np.array(3)}, "'snapshot_iterations' has shape"),
        ({"snapshot_iterations": np.array(["a", "b"])}, "numeric"),
        ({"snapshots": np.array("x")}, "numeric"),
        ({"format_version": np.array("1")}, "one integer"),
        ({"format_version": np.array([1, 2])}, "one integer"),
        # Finite but astronomically large: refused before the frames square it into inf.
        ({"x_ref": make_model().x_ref * 1e300}, "'x_ref' holds values beyond"),
        ({"demos": make_model().demos * 1e300}, "'demos' holds values beyond"),
    ],
)
@pytest.mark.filterwarnings("error::RuntimeWarning")  # an overflow warning = a check that came too late
def test_malformed_artifacts_are_refused(tmp_path, changes, message):
    path = tmp_path / "c.npz"
    make_model().save(path)
    _rewrite(path, **changes)
    with pytest.raises(UserError, match=message):
        CostModel.load(path)


def test_object_arrays_are_never_unpickled(tmp_path):
    path = tmp_path / "c.npz"
    make_model().save(path)
    _rewrite(path, meta=np.array([{"evil": 1}], dtype=object))
    with pytest.raises(UserError, match=r"'meta' is an object array \(pickles are not loaded\)"):
        CostModel.load(path)


def test_missing_and_garbage_files(tmp_path):
    with pytest.raises(UserError, match="not found"):
        CostModel.load(tmp_path / "none.npz")
    (tmp_path / "g.npz").write_bytes(b"garbage")
    with pytest.raises(UserError, match="not a zip file"):
        CostModel.load(tmp_path / "g.npz")
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(UserError, match="not a cewrite artifact"):
        CostModel.load(tmp_path / "plain.npz")


def test_atomic_save_leaves_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "c.npz"
    atomic_savez(path, a=np.zeros(2))

    class Boom:
        def __array__(self, *a, **k):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        atomic_savez(path, a=Boom())
    with np.load(path) as f:
        np.testing.assert_array_equal(f["a"], np.zeros(2))
    assert [p.name for p in tmp_path.iterdir()] == ["c.npz"]


def test_saved_files_get_the_umask_mode_not_a_private_one(tmp_path):
    from cewrite_drake.files import FILE_MODE, atomic_write_text

    path = make_model().save(tmp_path / "c.npz")
    text = atomic_write_text(tmp_path / "m.json", "{}")
    for p in (path, text):
        assert (p.stat().st_mode & 0o777) == FILE_MODE


def test_unwritable_targets_are_user_errors(tmp_path):
    (tmp_path / "folder.npz").mkdir()
    (tmp_path / "file").write_text("")
    for target in (tmp_path / "folder.npz", tmp_path / "file" / "c.npz"):
        with pytest.raises(UserError, match="cannot write"):
            make_model().save(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder.npz"]
