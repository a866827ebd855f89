"""The ``mvsblocks`` command at toy sizes."""

import argparse
import subprocess
import sys

import pytest
import torch

from mvsblocks.apps.cli.main import _build_parser, main
from mvsblocks.data import MVSDataset


def test_demo_writes_its_report_and_prints_the_metrics(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # with no --out, the report goes under the current folder
    assert main(["demo", "--height", "64", "--width", "96", "--views", "3", "--planes", "24"]) == 0
    out = capsys.readouterr().out
    report = tmp_path / "mvsblocks_demo" / "report.html"
    assert report.is_file() and str(report) in out
    assert "plane sweep" in out and "DDRNet" in out  # the metrics table
    assert main(["demo", "--height", "64", "--width", "96", "--views", "3", "--planes", "24"]) == 2
    assert "--force" in capsys.readouterr().err  # never overwritten without asking


def test_reconstruct_runs_on_a_generated_scan_and_refuses_to_overwrite(tmp_path, capsys):
    scenes, out = tmp_path / "scenes", tmp_path / "rec"
    assert main(["generate", str(scenes), "--views", "4", "--height", "64", "--width", "96", "--planes", "32"]) == 0
    args = ["reconstruct", str(scenes / "scan1"), "--out", str(out), "--max-size", "64", "--min-views", "1"]
    assert main(args) == 0
    assert "fused points" in capsys.readouterr().out
    assert (out / "fused.ply").is_file() and len(list((out / "depths").glob("*.pfm"))) == 4
    assert main([*args, "--max-size", "96"]) == 2  # another run's outputs
    assert "--force" in capsys.readouterr().err
    assert main(["reconstruct", str(tmp_path / "missing"), "--out", str(out)]) == 2
    assert "missing" in capsys.readouterr().err


def test_generate_writes_an_evaluation_folder_that_loads(tmp_path, capsys):
    out = tmp_path / "scenes"
    args = ["generate", str(out), "--scenes", "1", "--views", "3", "--height", "64", "--width", "96", "--planes", "64"]
    assert main(args) == 0
    dataset = MVSDataset(out, layout="eval", num_views=3, num_depth=64)
    item = dataset[0]
    assert item["imgs"].shape == (3, 3, 64, 96)
    assert item["depth"]["stage3"].shape == (64, 96) and item["mask"]["stage3"].sum() > 0
    # the written GT depth lies inside the written sweep
    depth, mask = item["depth"]["stage3"], item["mask"]["stage3"] > 0
    assert depth[mask].min() >= item["depth_values"][0] - 1e-3
    assert depth[mask].max() <= item["depth_values"][-1] + 1e-3
    # nothing is overwritten without --force
    capsys.readouterr()
    assert main(args) == 2
    assert "exist" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0


def test_python_dash_m_help():
    result = subprocess.run([sys.executable, "-m", "mvsblocks", "--help"], capture_output=True, text=True, check=False)
    assert result.returncode == 0 and "demo" in result.stdout and "train" in result.stdout


def test_bad_arguments_exit_with_usage():
    with pytest.raises(SystemExit):
        main(["demo", "--views", "many"])
    assert torch.is_grad_enabled()


def test_train_help_and_a_missing_run_folder(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for group in ("run:", "data:", "optimisation:", "model:"):
        assert group in text
    assert "--workers" in text and "--refined-loss-weights [R ...]" in text and "--no-rem-plain-last" in text
    assert main(["train", "--device", "cpu"]) == 2  # neither --out nor --resume
    assert "pass --out DIR" in capsys.readouterr().err


def _subparsers(parser: argparse.ArgumentParser) -> dict:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices


def test_every_flag_of_every_subcommand_has_help_and_shows_its_default():
    parser = _build_parser()
    commands = _subparsers(parser)
    assert set(commands) == {"demo", "generate", "reconstruct", "evaluate", "panel", "study", "average", "train"}
    for name, sub in [("mvsblocks", parser), *commands.items()]:
        for action in sub._actions:
            if isinstance(action, (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction)):
                continue
            assert action.help and action.help.strip(), (name, action.option_strings or action.dest)
            if action.option_strings and not action.required:  # required ones have no default to show
                assert "(default: " in action.help, (name, action.option_strings)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["train", "--max-steps", "0"], "--max-steps: `max_steps` must be an integer >= 1, got 0"),
        (["train", "--height", "100"], "--height: `height` must be a multiple of 32, e.g. 96 or 128; got 100"),
        (["train", "--resize", "64", "0"], "--resize: `resize` W must be a multiple of 32"),
        (["train", "--lr", "nan"], "--lr: `lr` must be a finite number > 0, got nan"),
        (["train", "--val-fraction", "0"], "--val-fraction: `val_fraction` must be a finite number in (0, 1)"),
        (["train", "--interval-scale", "-1"], "--interval-scale: `interval_scale`"),
        (["train", "--workers", "-1"], "--workers: `num_workers` must be an integer >= 0"),
        (["train", "--num-depth", "1"], "--num-depth: `num_depth` must be an integer >= 2"),
        (["train", "--num-hypotheses", "12", "8", "8"], "--num-hypotheses: "),  # a nested (model) field
        (["generate", "OUT", "--scenes", "0"], "--scenes: `num_scenes` must be an integer >= 1, got 0"),
        (["study", "--out", "x", "--steps", "3", "--epochs", "2"], "--steps: `steps` (3) must be a multiple of"),
        (["study", "--out", "x", "--eval-height", "50"], "--eval-height: `eval_height` must be a multiple of 32"),
        (["generate", "OUT", "--height", "100"], "--height: `height` must be a multiple of 32, e.g. 96 or 128"),
        (["generate", "OUT", "--width", "20"], "--width: `width` must be a multiple of 32, e.g. 32; got 20"),
        (["generate", "OUT", "--planes", "1"], "--planes: `num_depth` must be an integer >= 2"),
        (["demo", "--views", "1"], "--views: `views` must be an integer >= 3, got 1"),
        (["demo", "--height", "0"], "--height: `height` must be a multiple of 32"),
        (["reconstruct", "OUT", "--out", "OUT", "--min-views", "-1"], "--min-views: `min_views` must be"),
        (["demo", "--threads", "0"], "--threads: `threads` must be an integer >= 1, got 0"),
    ],
)
def test_bad_options_are_refused_naming_the_flag_before_anything_is_written(tmp_path, capsys, argv, expected):
    out = tmp_path / "out"
    argv = [str(out) if a == "OUT" else a for a in argv]
    if argv[0] == "train":
        argv += ["--out", str(out), "--device", "cpu"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mvsblocks {argv[0]}: error: {expected}"), err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_values_valid_only_together_are_blamed_on_the_flags_without_which_the_rest_passes(tmp_path, capsys):
    # --mixed-shapes alone is refused (it needs realistic scenes and batch size 1): it is the flag to blame
    argv = ["train", "--out", str(tmp_path / "run"), "--device", "cpu", "--scenes", "realistic", "--mixed-shapes"]
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith("mvsblocks train: error: --mixed-shapes: `mixed_shapes` needs")


def test_generate_names_force_when_scenes_exist(tmp_path, capsys):
    args = ["generate", str(tmp_path / "scenes"), "--views", "2", "--height", "32", "--width", "32", "--planes", "8"]
    assert main(args) == 0
    capsys.readouterr()
    assert main(args) == 2
    assert capsys.readouterr().err.startswith("mvsblocks generate: error: --force: ")


@pytest.mark.parametrize("image_format", ["jpg", "png"])
def test_generate_writes_the_image_format_asked_for(tmp_path, image_format):
    out = tmp_path / "scenes"
    args = ["generate", str(out), "--views", "2", "--height", "32", "--width", "64", "--planes", "16"]
    assert main([*args, "--image-format", image_format]) == 0
    images = sorted(p.suffix for p in (out / "scan1" / "images").iterdir())
    assert images == [f".{image_format}"] * 2
    item = MVSDataset(out, layout="eval", num_views=2, num_depth=16)[0]
    assert item["imgs"].shape == (2, 3, 32, 64) and torch.isfinite(item["imgs"]).all()
