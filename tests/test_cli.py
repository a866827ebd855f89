"""The ``mvsblocks`` command at toy sizes."""

import re
import subprocess
import sys

import pytest
import torch

from mvsblocks.cli import main
from mvsblocks.data import MVSDataset


def test_demo_prints_depth_errors(capsys):
    assert main(["demo", "--height", "64", "--width", "96", "--views", "3", "--planes", "48"]) == 0
    out = capsys.readouterr().out
    match = re.search(r"plane sweep \(no learning\)\s+MAE\s+([\d.]+) mm", out)
    assert match, out
    # an analytic scene swept with 48 planes: most pixels lock on; the MAE is a few intervals at most
    interval = float(re.search(r"interval ([\d.]+) mm", out).group(1))
    assert float(match.group(1)) < 10 * interval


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
