"""SparseExpansion: online regression accuracy, sparsity, determinism, save/load, errors."""

import numpy as np
import pytest

from kernelnav import SparseExpansion


def data(n, d=1, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3, 3, size=(n, d))
    return x, np.sin(x).sum(axis=1)


@pytest.mark.parametrize("n", [500, 2000])
def test_fit_learns_a_sine_with_few_atoms(n):
    x, y = data(n)
    f = SparseExpansion(0.3, dim=1, step_size=0.5, eps=1e-4)
    f.fit(x, y)
    grid = np.linspace(-2.5, 2.5, 101)[:, None]
    err = np.abs(f.predict(grid) - np.sin(grid[:, 0])).max()
    assert err < 0.15, err
    assert 0 < f.model_order < n / 5
    assert f.atoms().shape == (f.model_order, 1) and f.weights().shape == (f.model_order, 1)


def test_one_sample_at_a_time_is_the_batch_fit():
    x, y = data(300, d=2)
    a = SparseExpansion([0.5, 0.7])
    b = SparseExpansion([0.5, 0.7])
    a.fit(x, y)
    for xi, yi in zip(x, y):
        b.partial_fit(xi, yi)
    np.testing.assert_array_equal(a.atoms(), b.atoms())
    np.testing.assert_array_equal(a.weights(), b.weights())


def test_several_outputs():
    x, y = data(400)
    f = SparseExpansion(0.4, dim=1, outputs=2)
    f.fit(x, np.stack([y, -y], axis=1))
    p = f.predict(x[:10])
    assert p.shape == (10, 2)
    np.testing.assert_allclose(p[:, 0], -p[:, 1], atol=1e-12)


def test_save_load_round_trip(tmp_path):
    x, y = data(300)
    f = SparseExpansion(0.3, dim=1)
    f.fit(x, y)
    path = tmp_path / "f.rkhs"
    f.save(path)
    g = SparseExpansion.load(path)
    np.testing.assert_array_equal(f.predict(x), g.predict(x))
    assert g.model_order == f.model_order and g.bandwidths == f.bandwidths
    # fitting goes on from the loaded model
    g.fit(x[:10], y[:10])


def test_bad_inputs_raise(tmp_path):
    with pytest.raises(ValueError, match="dim="):
        SparseExpansion(0.3)
    with pytest.raises(ValueError, match="bandwidth"):
        SparseExpansion([0.3, -1.0])
    with pytest.raises(ValueError, match="step_size"):
        SparseExpansion(0.3, dim=1, step_size=0.0)
    f = SparseExpansion(0.3, dim=2)
    with pytest.raises(ValueError, match="3 values, the kernel has dimension 2"):
        f.partial_fit(np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="not finite"):
        f.partial_fit(np.array([np.nan, 0.0]), 1.0)
    with pytest.raises(ValueError, match="1 columns, the kernel has dimension 2"):
        f.predict(np.zeros((4, 1)))
    with pytest.raises(ValueError, match="rows"):
        f.fit(np.zeros((4, 2)), np.zeros(3))
    with pytest.raises(FileNotFoundError):
        SparseExpansion.load(tmp_path / "missing.rkhs")
    junk = tmp_path / "junk.rkhs"
    junk.write_bytes(b"not an expansion file at all")
    with pytest.raises(ValueError, match="junk.rkhs"):
        SparseExpansion.load(junk)
