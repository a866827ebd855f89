"""Training that goes wrong: non-finite steps stop (or are skipped), nothing non-finite is saved or logged."""

from __future__ import annotations

import json
import random
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import mvsblocks.apps.training.loop as loop
import mvsblocks.apps.training.validation as validation
from mvsblocks.apps.cli import main
from mvsblocks.apps.training import NonFiniteError, train
from mvsblocks.apps.training.checkpoint import checkpoint_payload
from mvsblocks.models import DDRNet
from tests._train_toy import TOY_CONFIG

# 2 steps per epoch of 2 items at 32x64 (about 0.2 s per step on one thread)
TOY = TOY_CONFIG
TOY_ARGS = ["--device", "cpu", "--num-hypotheses", "16", "8", "8", "--height", "32", "--width", "64"]
TOY_ARGS += ["--views", "2", "--num-depth", "32", "--train-size", "4", "--val-size", "2", "--batch-size", "2"]

pytestmark = pytest.mark.usefixtures("one_thread")


def _strict_lines(path: Path) -> list[dict]:
    """The JSON lines of ``path``, refusing NaN/Infinity (not JSON)."""

    def refuse(constant: str):
        raise AssertionError(f"{path} holds {constant}, which is not JSON")

    return [json.loads(line, parse_constant=refuse) for line in path.read_text().splitlines()]


def _poison(monkeypatch, module, calls: set[int], key: str = "imgs") -> list[int]:
    """Make the ``calls``-th (1-based) batches moved by ``module.move_batch`` carry NaN in ``key``."""
    original, seen = module.move_batch, [0]

    def poisoned(batch, device):
        out = original(batch, device)
        seen[0] += 1
        if seen[0] in calls:
            out[key] = torch.full_like(out[key], float("nan"))
        return out

    monkeypatch.setattr(module, "move_batch", poisoned)
    return seen


def _state(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_a_nonfinite_loss_stops_naming_the_step_and_keeps_the_last_good_state(tmp_path, monkeypatch):
    run = tmp_path / "run"
    _poison(monkeypatch, loop, {3})  # the first batch of epoch 2, i.e. step 3
    with pytest.raises(NonFiniteError, match=r"loss \(nan\) at step 3 \(epoch 2/2, batch 1 of 2\)") as info:
        train(TOY.replace(out=str(run)))
    assert info.value.recoverable and "--skip-nonfinite" in str(info.value)
    # the last good state is saved at the position before the bad step: equal to the end of epoch 1
    saved = run / "model_000001_step00000002.ckpt"
    assert str(saved) in str(info.value)
    good, kept = _state(run / "model_000000.ckpt"), _state(saved)
    assert _same(good["model"], kept["model"])  # BatchNorm statistics of the bad forward undone
    assert (kept["epoch"], kept["epoch_complete"], kept["batch_in_epoch"], kept["step"]) == (1, False, 0, 2)
    assert all(torch.isfinite(t).all() for t in kept["model"].values() if t.is_floating_point())
    # resuming it with skip_nonfinite skips the bad batch and finishes the run
    monkeypatch.undo()
    _poison(monkeypatch, loop, {1})
    result = train(TOY.replace(out=str(run), resume=str(saved), skip_nonfinite=True))
    assert (result.step, result.skipped_steps, result.epoch_complete) == (3, 1, True)
    assert _state(run / "model_000001.ckpt")["skipped_steps"] == 1


def test_the_cli_reports_a_nonfinite_step_with_its_flags(tmp_path, monkeypatch, capsys):
    _poison(monkeypatch, loop, {2})
    assert main(["train", "--out", str(tmp_path / "run"), *TOY_ARGS, "--epochs", "1"]) == 2
    err = capsys.readouterr().err
    assert "step 2 (epoch 1/1, batch 2 of 2)" in err and "--skip-nonfinite" in err
    assert "skip_nonfinite=True" not in err


def test_skipping_every_step_leaves_the_model_as_it_was(tmp_path, monkeypatch):
    _poison(monkeypatch, loop, set(range(1, 100)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = train(TOY.replace(out=str(tmp_path / "run"), epochs=1, skip_nonfinite=True))
    assert not [w for w in caught if "lr_scheduler" in str(w.message)]  # the skips are deliberate: no torch warning
    assert (result.step, result.skipped_steps, result.losses) == (0, 2, ())
    random.seed(0), np.random.seed(0), torch.manual_seed(0)  # what the trainer does before building the model
    initial = DDRNet(TOY.model).state_dict()
    assert _same(result.model.state_dict(), initial)  # weights, BatchNorm statistics and their counters
    (line,) = _strict_lines(tmp_path / "run" / "metrics.jsonl")
    assert line["skipped_steps"] == 2 and line["train_loss"] is None and line["step"] == 0


def test_one_skipped_step_is_counted_and_training_goes_on(tmp_path, monkeypatch):
    _poison(monkeypatch, loop, {2})
    result = train(TOY.replace(out=str(tmp_path / "run"), skip_nonfinite=True, val_every=0))
    assert (result.step, result.skipped_steps, len(result.losses)) == (3, 1, 3)
    assert all(np.isfinite(result.losses))
    assert _state(tmp_path / "run" / "model_000001.ckpt")["skipped_steps"] == 1


def test_nonfinite_weights_stop_the_run_and_are_never_saved(tmp_path, monkeypatch):
    step, calls = torch.optim.Adam.step, [0]

    def corrupting(self, *args, **kwargs):
        out = step(self, *args, **kwargs)
        calls[0] += 1
        if calls[0] == 2:
            self.param_groups[0]["params"][0].data.fill_(float("inf"))
        return out

    monkeypatch.setattr(torch.optim.Adam, "step", corrupting)
    run = tmp_path / "run"
    with pytest.raises(NonFiniteError, match=r"weights \[.*\] after the optimiser step at step 2 \(epoch 1/2"):
        train(TOY.replace(out=str(run), skip_nonfinite=True))
    assert not list(run.glob("*.ckpt"))  # the bad state was never written
    model = DDRNet(TOY.model)
    with torch.no_grad():
        next(model.parameters()).fill_(float("nan"))
    optimizer = torch.optim.Adam(model.parameters())
    scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, [1])
    with pytest.raises(NonFiniteError, match="refusing to save"):
        checkpoint_payload(model, optimizer, scheduler, TOY, (0, True, 2, 2))


def test_metrics_stay_valid_json_when_validation_is_not_finite(tmp_path, monkeypatch):
    _poison(monkeypatch, validation, set(range(1, 100)))
    run = tmp_path / "run"
    train(TOY.replace(out=str(run), epochs=1))
    (line,) = _strict_lines(run / "metrics.jsonl")
    assert line["val_loss"] is None and "val_loss" in line["nonfinite"]
    assert line["train_loss"] is not None and np.isfinite(line["train_loss"])


def _poison_ground_truth(batch: dict) -> dict:
    """NaN, -1 and 0 ground truth in masked-out pixels and in a few pixels of the mask, at every stage."""
    depth = {k: v.clone() for k, v in batch["depth"].items()}
    mask = {k: v.clone() for k, v in batch["mask"].items()}
    for key in depth:
        d, m = depth[key], mask[key] > 0.5
        outside = (~m).nonzero()
        d[tuple(outside[: len(outside) // 2].T)] = float("nan")
        d[tuple(outside[len(outside) // 2 :].T)] = -1.0
        inside = m.nonzero()
        for i, value in enumerate((float("nan"), float("inf"), -5.0, 0.0)):
            d[tuple(inside[i])] = value
    return {**batch, "depth": depth, "mask": mask}


def test_invalid_ground_truth_values_train_with_a_finite_loss(tmp_path, monkeypatch):
    valid = []  # finite, positive GT inside the mask at the final stage of every validation item

    def validation_batch(batch, device, original=validation.move_batch):
        out = _poison_ground_truth(original(batch, device))
        depth, mask = out["depth"]["stage3"], out["mask"]["stage3"] > 0.5
        valid.append(int((mask & torch.isfinite(depth) & (depth > 0)).sum()))
        return out

    original = loop.move_batch
    monkeypatch.setattr(loop, "move_batch", lambda b, d: _poison_ground_truth(original(b, d)))
    monkeypatch.setattr(validation, "move_batch", validation_batch)
    result = train(TOY.replace(out=str(tmp_path / "run"), epochs=1))  # non-finite steps would raise
    assert result.step == 2 and all(np.isfinite(result.losses))
    (line,) = _strict_lines(tmp_path / "run" / "metrics.jsonl")
    assert np.isfinite(line["val_loss"]) and np.isfinite(line["mae"])
    assert line["count"] == sum(valid) > 0  # the poisoned pixels inside the mask are left out
