"""The data side of a training step: the wait it measures, the item cache and the workers that render ahead."""

from __future__ import annotations

import json
import logging
import pickle
import time
from collections import Counter
from pathlib import Path

import pytest
import torch
from torch.utils.data import DataLoader, Dataset

import mvsblocks.apps.training.state as state_module
from mvsblocks.apps.training import train
from mvsblocks.apps.training.data import StepClock
from mvsblocks.data.cache import CachedDataset, ItemCache, item_nbytes
from mvsblocks.synthetic import SyntheticMVSDataset
from tests._train_toy import TOY_CONFIG

TOY = TOY_CONFIG  # 2 epochs of 2 steps of 2 items, 2 validation items
SLEEP_S = 0.05
TIMINGS = ("step_time_s", "data_wait_s", "data_wait_share")

pytestmark = pytest.mark.usefixtures("one_thread")


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _flat(item, prefix: str = "") -> dict:
    out = {}
    for key, value in item.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def _equal(a, b) -> bool:
    a, b = _flat(a), _flat(b)
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


class _Slow(Dataset):
    """``dataset`` whose every read sleeps ``SLEEP_S`` first: the oracle of the data wait."""

    def __init__(self, dataset: Dataset) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int):
        time.sleep(SLEEP_S)
        return self.dataset[index]


def _count_renders(monkeypatch) -> Counter:
    """Count the items ``SyntheticMVSDataset`` renders in this process, by ``(seed, index)``."""
    renders: Counter = Counter()
    original = SyntheticMVSDataset.__getitem__

    def counting(self, index):
        renders[(self.seed, index)] += 1
        return original(self, index)

    monkeypatch.setattr(SyntheticMVSDataset, "__getitem__", counting)
    return renders


# ----------------------------------------------------------------------------------------- the measure


def test_every_epoch_record_has_its_timings_and_a_line_in_the_metrics(tmp_path, caplog):
    run = tmp_path / "run"
    with caplog.at_level(logging.INFO, logger="mvsblocks.train"):
        result = train(TOY.replace(out=str(run), val_every=2))
    records = result.epoch_records
    assert [r["epoch"] for r in records] == [0, 1]
    for record in records:
        assert record["step_time_s"] > 0
        assert 0 <= record["data_wait_s"] <= record["time_s"]
        assert 0 <= record["data_wait_share"] <= 1
        # the epoch's steps (2 of them) are at most the epoch, so the median one is at most half of it
        assert record["step_time_s"] <= record["time_s"] / 2 + 1e-3
    # epoch 0 is not validated, yet it has a line; the validated epoch 1 keeps every validation field
    lines = _lines(run / "metrics.jsonl")
    assert lines == [json.loads(json.dumps(r)) for r in records]
    assert "mae" not in lines[0] and set(TIMINGS) <= lines[0].keys()
    assert lines[1]["mae"] >= 0 and set(TIMINGS) <= lines[1].keys()
    assert [r["epoch"] for r in result.metrics] == [1]  # the validated records, as before
    logged = [m for m in caplog.messages if m.startswith("epoch ")]
    assert len(logged) == 2 and all("s/step, data wait" in m and m.endswith("%") for m in logged)


def test_without_validation_every_epoch_still_writes_its_line(tmp_path):
    run = tmp_path / "run"
    result = train(TOY.replace(out=str(run), val_every=0, max_steps=3))
    resumed = train(TOY.replace(out=str(run), val_every=0, resume=str(run)))
    assert result.metrics == () and resumed.metrics == ()
    lines = _lines(run / "metrics.jsonl")
    assert [(r["epoch"], r["step"], r["epoch_complete"]) for r in lines] == [(0, 2, True), (1, 3, False), (1, 4, True)]
    assert all(0 <= r["data_wait_share"] <= 1 for r in lines)


def test_a_slow_dataset_is_waited_for_at_least_its_sleep(tmp_path, monkeypatch):
    original = state_module.build_datasets
    monkeypatch.setattr(state_module, "build_datasets", lambda config: tuple(_Slow(d) for d in original(config)))
    config = TOY.replace(out=str(tmp_path / "run"), cache_mib=0, num_workers=0, val_every=0)  # no cache, no prefetch
    result = train(config)
    oracle = TOY.batch_size * SLEEP_S  # every step reads batch_size items in the main process
    for record in result.epoch_records:
        steps = 2
        assert record["data_wait_s"] >= steps * oracle
        assert record["step_time_s"] >= oracle  # a step includes its wait
        assert record["data_wait_s"] <= record["time_s"]
        assert 0 < record["data_wait_share"] <= 1


def test_the_step_clock_counts_the_wait_inside_the_step():
    def slow(n):
        for i in range(n):
            time.sleep(SLEEP_S)
            yield i

    clock = StepClock()
    for _ in clock.batches(slow(3), prepare=lambda b: b):
        time.sleep(SLEEP_S / 2)
        clock.step_done()
    assert len(clock.steps) == len(clock.waits) == 3
    assert clock.wait_s >= 3 * SLEEP_S
    assert all(step >= wait + SLEEP_S / 2 for step, wait in zip(clock.steps, clock.waits))
    fields = StepClock.fields(clock.sums())
    assert fields["data_wait_share"] == pytest.approx(clock.wait_s / sum(clock.steps), abs=1e-4)
    assert StepClock.fields(StepClock().sums()) == {"step_time_s": None, "data_wait_s": 0.0, "data_wait_share": None}
    # two ranks: the means over them
    assert StepClock.fields([1.0, 2.0, 0.4, 4.0], world_size=2) == {
        "step_time_s": 0.5,
        "data_wait_s": 0.2,
        "data_wait_share": 0.1,
    }


# ----------------------------------------------------------------------------------------- the cache


def _toy_set(length: int = 5, seed: int = 3) -> SyntheticMVSDataset:
    return SyntheticMVSDataset(length, seed=seed, num_views=2, height=32, width=64, num_depth=8)


def test_the_cache_returns_fresh_renders_and_renders_each_index_once(monkeypatch):
    renders = _count_renders(monkeypatch)
    data = _toy_set()
    cached = CachedDataset(data, ItemCache(2**30))
    for _ in range(3):  # three epochs
        for index in range(len(data)):
            assert _equal(cached[index], data[index])  # the reference is a fresh render
    assert renders == Counter({(3, i): 1 + 3 for i in range(5)})  # once by the cache, three times as references
    assert cached.holds(range(5)) and cached[-1] is not None and len(cached.cache) == 5
    # a copy: changing a returned item leaves the cache as it was
    cached[0]["imgs"].fill_(7.0)
    assert _equal(cached[0], data[0])


def test_the_cache_never_grows_past_its_budget(monkeypatch):
    renders = _count_renders(monkeypatch)
    data = _toy_set()
    size = item_nbytes(data[0])
    renders.clear()
    cache = ItemCache(budget_bytes=2 * size + size // 2)  # room for two items
    cached = CachedDataset(data, cache)
    for _ in range(2):
        for index in range(len(data)):
            assert _equal(cached[index], _toy_set()[index])
            assert cache.nbytes <= cache.budget_bytes
    assert len(cache) == 2 and cache.nbytes == 2 * size
    # the two cached items rendered once, the three others every time they were read (2 epochs)
    own = Counter({key: n - 2 for key, n in renders.items()})  # minus the two reference renders
    assert sorted(own.values()) == [1, 1, 2, 2, 2]
    with pytest.raises(ValueError, match="budget_bytes"):
        ItemCache(-1)


def test_workers_fill_the_cache_of_the_main_process_with_equal_items():
    data = _toy_set(4)
    cached = CachedDataset(data, ItemCache(2**30), "train")
    loader = DataLoader(cached, batch_size=2, num_workers=1)
    batches = list(cached.filling(loader, loader.batch_sampler))
    assert len(batches) == 2 and cached.holds(range(4))
    for index in range(4):
        assert _equal(cached.cache.get(("train", index)), data[index])
    # and a batch of cached items is the batch the worker collated
    again = list(DataLoader(cached, batch_size=2, num_workers=0))
    assert all(_equal(a, b) for a, b in zip(again, batches))
    # a pickled cache (spawned workers) travels empty
    travelled = pickle.loads(pickle.dumps(cached))
    assert len(travelled.cache) == 0 and travelled.cache.budget_bytes == 2**30
    assert _equal(travelled[1], data[1])


def test_training_renders_each_item_once_and_the_cache_changes_nothing(tmp_path, monkeypatch):
    renders = _count_renders(monkeypatch)
    config = TOY.replace(epochs=3, val_every=1)
    inline = train(config.replace(out=str(tmp_path / "inline"), num_workers=0))  # cached, no workers
    train_seed, val_seed = config.data_seed, config.data_seed + 1
    expected = {(train_seed, i): 1 for i in range(config.train_size)}
    expected |= {(val_seed, i): 1 for i in range(config.val_size)}
    assert renders == Counter(expected)  # 3 epochs and 3 validations, yet each item once
    renders.clear()
    ahead = train(config.replace(out=str(tmp_path / "ahead")))  # the default: a worker renders epoch 1
    assert all(seed == val_seed for seed, _ in renders)  # the training items were rendered in the worker
    renders.clear()
    plain = train(config.replace(out=str(tmp_path / "plain"), num_workers=0, cache_mib=0))
    assert renders[(train_seed, 0)] == 3 and renders[(val_seed, 0)] == 3  # no cache: every epoch renders
    # the same batches in every case: bitwise the same run (losses, weights and validation)
    assert inline.losses == ahead.losses == plain.losses
    for other in (ahead, plain):
        state, reference = other.model.state_dict(), inline.model.state_dict()
        assert all(torch.equal(state[k], reference[k]) for k in reference)
    drop = set(TIMINGS) | {"time_s"}
    assert [{k: v for k, v in r.items() if k not in drop} for r in inline.metrics] == [
        {k: v for k, v in r.items() if k not in drop} for r in plain.metrics
    ]
