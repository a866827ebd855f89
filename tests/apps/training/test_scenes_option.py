"""``scenes`` and ``mixed_shapes``: which synthetic generator a run trains on, checked where the options are made."""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import pytest
import torch
from torch.utils.data import default_collate

import mvsblocks.synthetic as synthetic
from mvsblocks.apps.cli import main
from mvsblocks.apps.training import TrainConfig, train
from mvsblocks.apps.training.data import build_datasets
from mvsblocks.apps.training.distributed import setup, teardown
from mvsblocks.apps.training.validation import validate
from mvsblocks.data.cache import CachedDataset
from tests._train_toy import TOY_CONFIG

pytestmark = pytest.mark.usefixtures("one_thread")

REALISTIC = {"scenes": "realistic", "mixed_shapes": True, "batch_size": 1}


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (
            {"mixed_shapes": True, "batch_size": 1},
            r"`mixed_shapes` needs `scenes` one of \('realistic', 'realistic-wide', 'realistic-full', "
            r"'realistic-broad', 'realistic-hard', 'realistic-hard-wide'\), got `scenes` classic",
        ),
        ({"scenes": "realistic", "mixed_shapes": True}, r"`mixed_shapes` needs `batch_size` 1 .*got 2"),
        ({"scenes": "realistic", "data": "some/folder"}, r"`scenes` realistic .* needs `data` synthetic"),
        (
            {"scenes": "photos"},
            r"`scenes` must be one of \('classic', 'realistic', 'realistic-wide', 'realistic-full', "
            r"'realistic-broad', 'realistic-hard', 'realistic-hard-wide'\)",
        ),
    ],
)
def test_inconsistent_scene_options_are_refused(options, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**options)


def test_the_command_names_the_flags(tmp_path, capsys):
    args = ["train", "--out", str(tmp_path / "run"), "--mixed-shapes"]
    assert main(args) == 2
    assert "--mixed-shapes: `mixed_shapes` needs `scenes` one of ('realistic'" in capsys.readouterr().err
    assert main([*args, "--scenes", "realistic"]) == 2
    assert "--mixed-shapes: `mixed_shapes` needs `batch_size` 1" in capsys.readouterr().err
    assert main(["train", "--out", str(tmp_path / "run"), "--scenes", "realistic", "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "`scenes` realistic generates synthetic data: it needs `data` synthetic" in err and "--scenes" in err
    assert not (tmp_path / "run").exists()


class _Recorder:
    """Stands in for RealisticMVSDataset and records how the trainer builds it."""

    calls: ClassVar[list] = []

    def __init__(self, length, seed=0, **options):
        self.calls.append({"length": length, "seed": seed, **options})
        self.length = length

    def __len__(self):
        return self.length


@pytest.mark.parametrize(
    "scenes",
    ["realistic", "realistic-wide", "realistic-full", "realistic-broad", "realistic-hard", "realistic-hard-wide"],
)
@pytest.mark.parametrize("mixed", [False, True])
def test_realistic_datasets_get_the_run_options(monkeypatch, mixed, scenes):
    monkeypatch.setattr(synthetic, "RealisticMVSDataset", _Recorder, raising=False)
    monkeypatch.setattr(_Recorder, "calls", [])
    config = TrainConfig(scenes=scenes, mixed_shapes=mixed, batch_size=1, train_size=5, val_size=3, data_seed=7)
    train_set, val_set = build_datasets(config)
    assert isinstance(train_set, CachedDataset) and isinstance(val_set, CachedDataset)  # the same cache as before
    realism = synthetic.SCENE_PRESETS[scenes]
    common = {"split": "train", "num_views": 3, "height": 128, "width": 160, "mixed_shapes": mixed, "realism": realism}
    common["num_depth"] = None if mixed else 192  # mixed shapes: each item draws its planes
    assert _Recorder.calls == [{"length": 5, "seed": 7, **common}, {"length": 3, "seed": 8, **common}]
    assert not isinstance(build_datasets(config.replace(cache_mib=0))[0], CachedDataset)


def test_classic_scenes_are_the_default_generator():
    train_set, _ = build_datasets(TOY_CONFIG.replace(cache_mib=0))
    assert type(train_set) is synthetic.SyntheticMVSDataset and TOY_CONFIG.scenes == "classic"


def test_a_tiny_realistic_run_of_mixed_shapes_trains_and_validates():
    config = TOY_CONFIG.replace(**REALISTIC, train_size=2, val_size=1, epochs=1, height=64, width=64, views=3)
    result = train(config)
    assert result.step == 2 and all(math.isfinite(loss) for loss in result.losses)
    (record,) = result.metrics
    assert math.isfinite(record["val_loss"]) and record["count"] > 0 and math.isfinite(record["mae"])
    assert all(torch.isfinite(t).all() for t in result.model.state_dict().values() if t.is_floating_point())


def test_validation_pools_items_of_different_shapes():
    """Validation over items of other view counts, widths and plane counts is the pool of per-item validations."""
    config = TOY_CONFIG.replace(**REALISTIC, train_size=2, val_size=3, epochs=1, height=64, width=128, views=3)
    config = config.replace(data_seed=1)  # validation seed 2: its items differ in V, W and D0
    _, val_set = build_datasets(config)
    items = [val_set[i] for i in range(3)]
    shapes = {(tuple(item["imgs"].shape), len(item["depth_values"])) for item in items}
    assert len(shapes) == 3 and all(v <= 3 and h == 64 and w <= 128 for (v, _, h, w), _ in shapes)
    result = train(config)
    (record,) = result.metrics
    ctx = setup("cpu")
    try:
        loss_fn = result.model.loss()
        alone = [validate(result.model, loss_fn, [default_collate([item])], ctx) for item in items]
    finally:
        teardown(ctx)
    count = sum(m["count"] for m in alone)
    assert record["count"] == count > 0
    assert record["mae"] == pytest.approx(sum(m["mae"] * m["count"] for m in alone) / count, rel=1e-6)
    assert record["val_loss"] == pytest.approx(sum(m["val_loss"] for m in alone) / 3, rel=1e-6)


@pytest.mark.parametrize("preset", ["realistic-wide", "realistic-full", "realistic-broad"])
def test_the_wide_presets_only_widen_the_default_distribution(preset):
    base, wide = synthetic.SCENE_PRESETS["realistic"], synthetic.SCENE_PRESETS[preset]
    assert base == synthetic.Realism() and "orbit" not in wide.rigs  # the panel's held-out rig
    assert wide.baseline[0] < base.baseline[0] and wide.baseline[1] >= base.baseline[1]
    assert wide.far_background[1] > base.far_background[1] and wide.far_background[0] == base.far_background[0]
    assert wide.angle[0] < base.angle[0] and wide.angle[1] >= base.angle[1]
    assert wide.specular >= base.specular
    assert (
        wide.specular_strength[0] == base.specular_strength[0]
        and wide.specular_strength[1] >= base.specular_strength[1]
    )
    widened = ("baseline", "angle", "far_background", "specular", "specular_strength")
    assert dataclasses.replace(wide, **{name: getattr(base, name) for name in widened}) == base


def test_the_broad_preset_reaches_the_panels_widest_rigs_and_strongest_highlights():
    broad = synthetic.SCENE_PRESETS["realistic-broad"]
    for name in ("wide_baseline", "far_range", "specular"):
        condition = synthetic.CONDITIONS[name]
        for span in ("baseline", "angle", "far_background", "specular_strength"):
            assert getattr(condition, span)[1] <= getattr(broad, span)[1], (name, span)
    assert broad.baseline[0] <= synthetic.CONDITIONS["far_range"].baseline[0]
    assert broad.specular > synthetic.SCENE_PRESETS["realistic-full"].specular
