"""DDRNet training steps at toy size: the loss falls, every parameter gets a gradient, SyncBN converts."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm
from torch.utils.data import default_collate

from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.synthetic import SyntheticMVSDataset

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def batch():
    """One analytic scene (exact depth): 2 views of 32x64, a 32-plane sweep."""
    dataset = SyntheticMVSDataset(1, seed=0, num_views=2, height=32, width=64, num_depth=32)
    return default_collate([dataset[0]])


def _config(sampler: str = "learned") -> DDRNetConfig:
    refined = {} if sampler == "learned" else {"refined_loss_weights": ()}
    return DDRNetConfig(num_hypotheses=(16, 8, 8), sampler=sampler, **refined)


def _step(model, loss_fn, batch):
    out = model(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
    total, last = loss_fn(out, batch["depth"], batch["mask"])
    return total, last


def test_training_reduces_the_loss_on_an_analytic_scene(batch):
    torch.manual_seed(0)
    model = DDRNet(_config()).train()
    loss_fn = model.loss()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for _ in range(40):
        total, _ = _step(model, loss_fn, batch)
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        losses.append(float(total.detach()))
    assert all(torch.isfinite(torch.tensor(losses)))
    first, last = sum(losses[:5]) / 5, sum(losses[-5:]) / 5
    assert last < 0.5 * first, (first, last)


@pytest.mark.parametrize("sampler", ["learned", "fixed", "variance"])
def test_every_parameter_gets_a_gradient(batch, sampler):
    """DistributedDataParallel runs without find_unused_parameters: nothing may be left out of the loss."""
    model = DDRNet(_config(sampler)).train()
    total, last = _step(model, model.loss(), batch)
    assert torch.isfinite(total) and torch.isfinite(last)
    total.backward()
    missing = [name for name, p in model.named_parameters() if p.grad is None]
    assert not missing
    if sampler == "learned":
        assert any(".rem." in name for name, _ in model.named_parameters())


def test_sync_batchnorm_converts_every_batchnorm():
    model = DDRNet(_config())
    names = {name for name, m in model.named_modules() if isinstance(m, _BatchNorm)}
    assert names
    keys = set(model.state_dict())
    converted = nn.SyncBatchNorm.convert_sync_batchnorm(model)
    norms = {name: m for name, m in converted.named_modules() if isinstance(m, _BatchNorm)}
    assert set(norms) == names
    assert all(isinstance(m, nn.SyncBatchNorm) for m in norms.values())
    assert set(converted.state_dict()) == keys  # checkpoints stay loadable into a plain DDRNet
    DDRNet(_config()).load_state_dict(converted.state_dict(), strict=True)
