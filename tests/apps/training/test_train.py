"""``mvsblocks train`` end to end at toy size: files, refusals, resume, config files, the LR schedule."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import re
import warnings
from pathlib import Path

import pytest
import torch

from mvsblocks.apps.cli import main
from mvsblocks.apps.training import TrainConfig, add_train_arguments, lr_milestones, options_table, train
from mvsblocks.apps.training.checkpoint import atomic_save, model_config_from_dict
from mvsblocks.apps.training.options import config_from_args, load_config_file
from mvsblocks.models import DDRNet, DDRNetConfig, load_checkpoint_file
from mvsblocks.settings import cli_fields, field_flag, from_plain
from tests._train_toy import TOY_CONFIG

# 32x64 images, 2 views, (16, 8, 8) hypotheses: about 0.2 s per step on one CPU thread
TOY = [
    "--device", "cpu", "--data", "synthetic", "--num-hypotheses", "16", "8", "8",
    "--height", "32", "--width", "64", "--views", "2", "--num-depth", "32",
    "--train-size", "4", "--val-size", "2", "--batch-size", "2", "--epochs", "2",
]  # fmt: skip


pytestmark = pytest.mark.usefixtures("one_thread")


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    return parser.parse_args(argv)


def _state(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


def _assert_same_tensors(a, b, where=""):
    if isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_same_tensors(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_tensors(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


def test_cli_writes_loadable_checkpoints_and_metrics(tmp_path):
    run = tmp_path / "run"
    assert main(["train", "--out", str(run), *TOY]) == 0
    assert sorted(p.name for p in run.iterdir()) == [
        "config.json",
        "metrics.jsonl",
        "model_000000.ckpt",
        "model_000001.ckpt",
    ]
    # the model state dict reads with the library's safe loader and loads strictly
    state_dict = load_checkpoint_file(run / "model_000001.ckpt")
    payload = _state(run / "model_000001.ckpt")
    assert {"epoch", "step", "model", "optimizer", "scheduler", "config", "train_config"} <= payload.keys()
    assert (payload["epoch"], payload["step"], payload["epoch_complete"]) == (1, 4, True)
    model = DDRNet(model_config_from_dict(payload["config"]))
    model.load_state_dict(state_dict, strict=True)
    assert model.config.num_hypotheses == (16, 8, 8)
    assert payload["config"] == payload["train_config"]["model"]  # settings.to_plain of model.config
    assert payload["train_config"]["model"]["num_hypotheses"] == [16, 8, 8]
    # config.json is the nested plain form, read back by settings.from_plain and by --config
    stored = json.loads((run / "config.json").read_text())
    assert from_plain(TrainConfig, stored) == TOY_CONFIG.replace(out=str(run))
    assert config_from_args(_parse(["--config", str(run / "config.json")])) == TOY_CONFIG.replace(out=str(run))

    lines = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [line["epoch"] for line in lines] == [0, 1]
    for line in lines:
        assert line["count"] > 0 and line["mae"] >= 0
        assert 0 <= line["within_1"] <= line["within_2"] <= line["within_4"] <= 1
        for stage in (1, 2):
            assert 0 <= line[f"stage{stage}_coverage"] <= 1
            assert line[f"stage{stage}_range_length"] > 0
        assert "stage3_coverage" not in line


def test_refuses_to_overwrite_without_force(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--out", str(run), *TOY, "--train-size", "2", "--epochs", "1", "--val-every", "0"]
    assert main(args) == 0
    before = (run / "model_000000.ckpt").stat().st_mtime_ns
    capsys.readouterr()
    assert main(args) == 2  # the CLI reports FileExistsError
    assert str(run) in capsys.readouterr().err
    with pytest.raises(FileExistsError, match="not empty"):
        train(TOY_CONFIG.replace(out=str(run), train_size=2, epochs=1, val_every=0))
    assert (run / "model_000000.ckpt").stat().st_mtime_ns == before
    with pytest.raises(FileExistsError, match="model_000000.ckpt"):
        atomic_save({"x": torch.zeros(1)}, run / "model_000000.ckpt")
    assert main([*args, "--force"]) == 0
    assert (run / "model_000000.ckpt").stat().st_mtime_ns != before
    assert not [p for p in run.iterdir() if p.name.endswith(".partial")]  # atomic_file's temporaries


def test_resume_reproduces_the_uninterrupted_run(tmp_path):
    full = train(TOY_CONFIG.replace(out=str(tmp_path / "full"), val_every=0))
    assert (full.epoch, full.step) == (1, 4)
    reference = _state(tmp_path / "full" / "model_000001.ckpt")

    # 1 + 1 epochs: stop at the end of epoch 0, resume from its checkpoint with the CLI (options inherited)
    first = tmp_path / "split"
    train(TOY_CONFIG.replace(out=str(first), val_every=0, max_steps=2))
    assert sorted(p.name for p in first.glob("*.ckpt")) == ["model_000000.ckpt"]
    assert main(["train", "--resume", str(first / "model_000000.ckpt")]) == 0
    resumed = _state(first / "model_000001.ckpt")
    for key in ("model", "optimizer", "scheduler", "step", "epoch"):
        _assert_same_tensors(resumed[key], reference[key], key)

    # stopped inside epoch 1 (step 3 of 4), resumed from the run folder
    middle = tmp_path / "middle"
    train(TOY_CONFIG.replace(out=str(middle), val_every=0, max_steps=3))
    assert (middle / "model_000001_step00000003.ckpt").is_file()
    result = train(TOY_CONFIG.replace(out=str(middle), val_every=0, resume=str(middle)))
    assert (result.epoch, result.step, len(result.losses)) == (1, 4, 1)
    _assert_same_tensors(_state(middle / "model_000001.ckpt")["model"], reference["model"], "model")

    # resuming an older checkpoint would overwrite a newer one
    with pytest.raises(FileExistsError, match="model_000001"):
        train(TOY_CONFIG.replace(out=str(middle), val_every=0, resume=str(middle / "model_000000.ckpt")))


def test_resume_rejects_another_model(tmp_path):
    run = tmp_path / "run"
    train(TOY_CONFIG.replace(out=str(run), train_size=2, epochs=2, max_steps=1, val_every=0))
    with pytest.raises(ValueError, match="num_hypotheses"):
        model = TOY_CONFIG.model.replace(num_hypotheses=(16, 16, 8))
        train(TOY_CONFIG.replace(out=str(run), train_size=2, model=model, resume=str(run)))


def test_config_file_and_flag_precedence(tmp_path):
    path = tmp_path / "options.json"
    path.write_text(json.dumps({"epochs": 5, "model": {"num-hypotheses": [16, 8, 8]}, "lr": 0.01, "scans": "list.txt"}))
    config = config_from_args(_parse(["--config", str(path), "--lr", "0.002", "--out", "x"]))
    assert (config.epochs, config.model.num_hypotheses, config.lr, config.scans, config.out) == (
        5,
        (16, 8, 8),
        0.002,
        ("list.txt",),
        "x",
    )
    assert config.height == TrainConfig().height  # untouched options keep their defaults
    assert load_config_file(path)["model"] == {"num_hypotheses": (16, 8, 8)}

    path.write_text(json.dumps({"epochs": 5, "learning_rate": 0.1}))
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['learning_rate'\]"):
        config_from_args(_parse(["--config", str(path)]))
    path.write_text(json.dumps({"epochs": "five"}))
    with pytest.raises(ValueError, match="`epochs` must be an integer"):
        load_config_file(path)
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match="one JSON object"):
        load_config_file(path)
    with pytest.raises(FileNotFoundError):
        load_config_file(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="sampler"):
        TrainConfig(model=DDRNetConfig(sampler="magic"))


def test_cli_reports_a_bad_config_file(tmp_path, capsys):
    path = tmp_path / "options.json"
    path.write_text(json.dumps({"epochz": 3}))
    assert main(["train", "--config", str(path), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "epochz" in err and str(path) in err
    assert not (tmp_path / "run").exists()


def test_lr_milestones_scale_the_paper_schedule(tmp_path):
    assert lr_milestones(16) == (10, 12, 14)  # the paper
    assert lr_milestones(8) == (5, 6, 7)
    assert lr_milestones(32) == (20, 24, 28)
    assert lr_milestones(4) == (3, 3, 4)  # half-up rounding; repeats halve twice
    assert TrainConfig(epochs=20).milestones == (13, 15, 18)
    with pytest.raises(ValueError):
        lr_milestones(0)
    # 4 epochs: the LR is 1e-3 for epochs 0-2 and 1e-3 / 4 for epoch 3
    result = train(TOY_CONFIG.replace(out=None, train_size=2, val_size=1, epochs=4, lr=1e-3))
    assert [round(r["lr"], 12) for r in result.metrics] == [1e-3, 1e-3, 1e-3, 2.5e-4]
    assert result.run_dir is None and result.checkpoint is None


def test_trains_from_an_eval_layout_folder(tmp_path):
    from mvsblocks.synthetic import write_synthetic_scenes

    data = tmp_path / "data"
    write_synthetic_scenes(data, 2, num_views=3, height=32, width=64, num_depth=32)
    run = tmp_path / "run"
    args = ["train", "--out", str(run), "--data", str(data), "--layout", "eval", "--device", "cpu"]
    args += ["--num-hypotheses", "16", "8", "8", "--views", "2", "--num-depth", "32", "--interval-scale", "1"]
    args += ["--epochs", "1", "--batch-size", "1", "--max-steps", "2"]
    assert main(args) == 0  # scan1 trains, scan2 (the last) is held out
    line = json.loads((run / "metrics.jsonl").read_text().splitlines()[-1])
    assert line["count"] > 0 and line["step"] == 2
    assert (run / "model_000000_step00000002.ckpt").is_file()


def test_nested_options_file_and_its_errors(tmp_path):
    path = tmp_path / "options.json"
    path.write_text(json.dumps({"model": {"num-hypotheses": [16, 8, 8], "sampler": "variance"}, "epochs": 3}))
    config = config_from_args(_parse(["--config", str(path), "--refined-loss-weights", "1", "0"]))
    assert (config.epochs, config.model.num_hypotheses, config.model.sampler) == (3, (16, 8, 8), "variance")
    assert config.model.refined_loss_weights == (1.0, 0.0)  # the flag wins over the file
    assert load_config_file(path) == {"epochs": 3, "model": {"num_hypotheses": (16, 8, 8), "sampler": "variance"}}
    path.write_text(json.dumps({"model": {"num_hypotheses": "16"}}))
    with pytest.raises(ValueError, match=r"options.json.*`num_hypotheses` must be a list"):
        load_config_file(path)
    path.write_text(json.dumps({"model": {"epochs": 3}}))
    with pytest.raises(ValueError, match=r"options.json.*unknown key\(s\) \['epochs'\]"):
        load_config_file(path)
    path.write_text(json.dumps({"model": {"sampler": "fixed"}, "sampler": "learned"}))
    with pytest.raises(ValueError, match=r"`sampler` is a field of `model` \(DDRNetConfig\)"):
        load_config_file(path)
    path.write_text(json.dumps({"model": [16, 8, 8]}))
    with pytest.raises(ValueError, match="`model` must be an object"):
        load_config_file(path)


def test_a_flat_options_file_is_refused_naming_the_key_and_the_nested_form(tmp_path, capsys):
    path = tmp_path / "options.json"
    path.write_text(json.dumps({"epochs": 3, "num-hypotheses": [16, 8, 8]}))
    with pytest.raises(ValueError) as error:
        load_config_file(path)
    expected = "`num-hypotheses` is a field of `model` (DDRNetConfig), not of TrainConfig; write it in the nested form"
    assert str(path) in str(error.value) and expected in str(error.value)
    assert '{"model": {"num-hypotheses": ...}}' in str(error.value)
    assert main(["train", "--config", str(path), "--out", str(tmp_path / "run")]) == 2
    assert expected in capsys.readouterr().err and not (tmp_path / "run").exists()


def test_a_checkpoint_with_flat_options_is_refused_naming_the_key(tmp_path):
    flat = {"out": "elsewhere", "sampler": "fixed", "num_hypotheses": [16, 8, 8], "epochs": 3, "lr": 0.01}
    payload = {"epoch": 0, "step": 2, "model": {}, "optimizer": {}, "scheduler": {}, "train_config": flat}
    atomic_save({**payload, "config": dataclasses.asdict(DDRNetConfig())}, tmp_path / "model_000000.ckpt")
    with pytest.raises(ValueError, match=r"model_000000\.ckpt.*is a field of `model` \(DDRNetConfig\)"):
        config_from_args(_parse(["--resume", str(tmp_path), "--epochs", "4"]))


def test_train_config_takes_the_model_in_its_model_field_only():
    nested = TrainConfig(model=DDRNetConfig(num_hypotheses=(16, 8, 8), clamp="never"), height=32)
    with pytest.raises(TypeError, match="num_hypotheses"):
        TrainConfig(num_hypotheses=(16, 8, 8), height=32)
    with pytest.raises(TypeError, match="num_hypotheses"):
        nested.replace(num_hypotheses=(16, 16, 8))
    with pytest.raises(AttributeError):
        nested.num_hypotheses
    assert not hasattr(nested, "model_config")
    changed = nested.replace(model=nested.model.replace(num_hypotheses=(16, 16, 8)), epochs=3)
    assert changed.model.num_hypotheses == (16, 16, 8) and changed.epochs == 3 and changed.height == 32
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the nested form warns about nothing
        assert TrainConfig(model=DDRNetConfig(sampler="fixed")).model.sampler == "fixed"
    with pytest.raises(TypeError, match="DDRNetConfig"):
        TrainConfig(model={"sampler": "fixed"})


def test_sampler_rule_from_flags():
    def model(*argv: str) -> DDRNetConfig:
        return config_from_args(_parse(list(argv))).model

    default = DDRNetConfig()
    assert model("--sampler", "fixed").refined_loss_weights == ()  # CasMVSNet's loss
    assert model("--sampler", "variance").refined_loss_weights == ()
    assert model("--sampler", "learned").refined_loss_weights == default.refined_loss_weights
    assert model().refined_loss_weights == default.refined_loss_weights
    assert model("--sampler", "fixed", "--refined-loss-weights", "2", "0").refined_loss_weights == (2.0, 0.0)
    assert model("--refined-loss-weights").refined_loss_weights == ()  # zero values: no refined term
    assert model("--sampler", "fixed").depth_loss_weights == default.depth_loss_weights
    assert model("--depth-loss-weights", "1", "1", "1").depth_loss_weights == (1.0, 1.0, 1.0)
    assert model("--no-align-corners", "--rem-plain-last").align_corners is False
    assert model("--rem-plain-last").rem_plain_last is True


def test_every_setting_has_a_flag():
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    text = parser.format_help()
    for cls in (TrainConfig, DDRNetConfig):
        for field in cli_fields(cls):  # the settings (DDRNetConfig.sampler_options is none)
            if field.name != "model":
                assert re.search(rf"{re.escape(field_flag(field))}\b", text), field.name
    # today's spellings keep working
    args = vars(_parse(["--workers", "2", "--resize", "64", "96", "--force", "--no-rem-plain-last", "--scans", "a"]))
    given = [args[name] for name in ("num_workers", "resize", "force", "model.rem_plain_last", "scans")]
    assert given == [2, [64, 96], True, False, ["a"]]
    assert not vars(_parse([]))  # nothing given: nothing in the namespace (file and checkpoint values show)


def test_docs_options_table_is_the_generated_one():
    text = (Path(__file__).parents[3] / "docs" / "training.md").read_text(encoding="utf-8")
    match = re.search(r"<!-- options-table:start -->\n(.*?)<!-- options-table:end -->", text, re.S)
    assert match, "docs/training.md lacks the options-table markers"
    assert match.group(1).strip() == options_table().strip(), (
        "run: python -c 'from mvsblocks.apps.training import options_table; print(options_table())'"
    )


def test_the_mvsblocks_train_module_is_gone():
    assert importlib.util.find_spec("mvsblocks.train") is None  # mvsblocks.apps.training holds the trainer
