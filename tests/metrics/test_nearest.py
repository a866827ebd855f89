"""nearest_distances: both backends against a naive O(NM) loop; non-finite and empty inputs; errors."""

import builtins
import math

import numpy as np
import pytest
import torch

from mvsblocks.metrics import nearest as nearest_module
from mvsblocks.metrics import nearest_distances

BACKENDS = ["kdtree", "torch"]


def _naive(query, reference):
    """For each query point, the smallest Euclidean distance over all reference points (float64 loop)."""
    q, r = np.asarray(query, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    out = []
    for point in q:
        best = math.inf
        for other in r:
            if np.isfinite(point).all() and np.isfinite(other).all():
                best = min(best, math.sqrt(sum((a - b) ** 2 for a, b in zip(point, other))))
        out.append(best)
    return np.array(out)


@pytest.mark.parametrize("backend", BACKENDS)
def test_matches_a_naive_loop(backend):
    generator = torch.Generator().manual_seed(0)
    query = torch.rand(60, 3, generator=generator, dtype=torch.float64) * 100
    reference = torch.rand(45, 3, generator=generator, dtype=torch.float64) * 100 + 500  # far from the origin
    got = nearest_distances(query, reference, backend)
    assert got.dtype == torch.float64 and got.shape == (60,)
    np.testing.assert_allclose(got.numpy(), _naive(query, reference), rtol=1e-13, atol=1e-12)


def test_torch_chunks_do_not_change_the_result():
    generator = torch.Generator().manual_seed(1)
    query, reference = torch.rand(37, 3, generator=generator), torch.rand(53, 3, generator=generator)
    whole = nearest_distances(query, reference, "torch", chunk_pairs=10**6)
    for chunk_pairs in (1, 7, 100):
        torch.testing.assert_close(nearest_distances(query, reference, "torch", chunk_pairs=chunk_pairs), whole)
    torch.testing.assert_close(nearest_distances(query, reference, "kdtree"), whole, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("backend", ["auto", *BACKENDS])
def test_known_offset_and_identity(backend):
    grid = torch.stack(torch.meshgrid(*[torch.arange(5.0)] * 3, indexing="ij"), dim=-1).reshape(-1, 3)
    assert nearest_distances(grid, grid, backend).abs().max().item() == 0.0
    shifted = grid + torch.tensor([0.0, 0.0, 0.25])
    torch.testing.assert_close(nearest_distances(shifted, grid, backend), torch.full((125,), 0.25, dtype=torch.float64))


@pytest.mark.parametrize("backend", BACKENDS)
def test_non_finite_and_empty(backend):
    inf, nan = math.inf, math.nan
    reference = torch.tensor([[0.0, 0, 0], [nan, 0, 0], [inf, 0, 0]])
    query = torch.tensor([[3.0, 4, 0], [nan, 0, 0], [0, -inf, 0]])
    assert nearest_distances(query, reference, backend).tolist() == [5.0, inf, inf]
    assert nearest_distances(query, torch.zeros(0, 3), backend).tolist() == [inf, inf, inf]
    assert nearest_distances(query, reference[1:], backend).tolist() == [inf, inf, inf]
    assert nearest_distances(torch.zeros(0, 3), reference, backend).shape == (0,)


def test_arrays_and_float32_in_float64_out():
    got = nearest_distances(np.array([[0.0, 0.0, 1.0]], dtype=np.float32), [[0, 0, 0]])
    assert isinstance(got, torch.Tensor) and got.dtype == torch.float64 and got.tolist() == [1.0]


@pytest.mark.parametrize(
    ("query", "reference", "backend", "error", "match"),
    [
        (torch.zeros(4, 2), torch.zeros(1, 3), "auto", ValueError, r"`query` must have shape \(N, 3\), got \(4, 2\)"),
        (torch.zeros(4, 3), torch.zeros(3), "auto", ValueError, r"`reference` must have shape \(N, 3\), got \(3,\)"),
        (torch.zeros(1, 3), torch.zeros(1, 3), "faiss", ValueError, r"`backend` must be one of"),
        ("abc", torch.zeros(1, 3), "auto", TypeError, r"`query` must be an \(N, 3\) array of numbers"),
    ],
)
def test_bad_inputs(query, reference, backend, error, match):
    with pytest.raises(error, match=match):
        nearest_distances(query, reference, backend)


def test_without_scipy_auto_falls_back_and_kdtree_says_how_to_install(monkeypatch):
    real_import = builtins.__import__

    def no_scipy(name, *args, **kwargs):
        if name == "scipy" or name.startswith("scipy."):
            raise ImportError("No module named 'scipy'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_scipy)
    monkeypatch.setattr(nearest_module.importlib, "import_module", lambda name: no_scipy(name))
    assert nearest_distances([[0.0, 0, 2]], [[0.0, 0, 0]], "auto").tolist() == [2.0]
    with pytest.raises(ImportError, match="pip install scipy"):
        nearest_distances([[0.0, 0, 2]], [[0.0, 0, 0]], "kdtree")
