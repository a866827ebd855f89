"""``--resume`` with changed options: what the run learns from is refused, how long it runs is applied and recorded.

Also the files ``--resume`` and ``average`` read: a legacy (non-zip) torch file and a ``model`` entry that is
no state dict are named in the message.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from mvsblocks.apps.cli import main
from mvsblocks.apps.training import train
from mvsblocks.models import DDRNet
from mvsblocks.settings import to_plain
from tests._train_toy import TOY_CONFIG

TOY = TOY_CONFIG.replace(val_every=0)
ARGS = [
    "--device", "cpu", "--num-hypotheses", "16", "8", "8", "--height", "32", "--width", "64", "--views", "2",
    "--num-depth", "32", "--train-size", "4", "--val-size", "2", "--batch-size", "2", "--epochs", "2",
    "--val-every", "0",
]  # fmt: skip

pytestmark = pytest.mark.usefixtures("one_thread")


def _payload(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


@pytest.fixture(scope="module")
def first_epoch(tmp_path_factory):
    """A run folder stopped after its first epoch (2 steps), written by the command."""
    run = tmp_path_factory.mktemp("resume") / "run"
    assert main(["train", "--out", str(run), *ARGS, "--max-steps", "2"]) == 0
    return run


def _copy(run: Path, target: Path) -> Path:
    target.mkdir()
    for path in run.iterdir():
        (target / path.name).write_bytes(path.read_bytes())
    return target


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (["--lr", "0.0001"], ["`lr` is 0.001", "you passed 0.0001"]),
        (["--height", "64"], ["`height` is 32", "you passed 64"]),
        (["--lr", "0.002", "--batch-size", "1"], ["`lr` is 0.001", "`batch_size` is 2", "you passed 1"]),
    ],
)
def test_resume_refuses_options_that_change_what_the_run_learns(first_epoch, tmp_path, capsys, flags, named):
    run = _copy(first_epoch, tmp_path / "run")
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    assert main(["train", "--resume", str(run), *flags]) == 2
    err = capsys.readouterr().err
    # the error is about --resume, named by its flag; the options in it by their fields
    assert f"error: --resume: `resume` continues the run in {run}" in err and "start a new run" in err, err
    for text in named:
        assert text in err, err
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before  # nothing written


def test_the_library_refuses_them_too(first_epoch, tmp_path):
    run = _copy(first_epoch, tmp_path / "run")
    with pytest.raises(ValueError, match=r"`resume` continues the run in .*whose `lr` is 0\.001; you passed 0\.0001"):
        train(TOY.replace(out=str(run), resume=str(run), lr=1e-4))
    with pytest.raises(ValueError, match=r"whose `data_seed` is 0; you passed 3"):
        train(TOY.replace(resume=str(run), data_seed=3))


def test_run_local_changes_are_applied_and_recorded_alike_in_config_json_and_the_checkpoint(first_epoch, tmp_path):
    run = _copy(first_epoch, tmp_path / "run")
    assert main(["train", "--resume", str(run), "--epochs", "3", "--skip-nonfinite"]) == 0
    last = _payload(run / "model_000002.ckpt")
    assert last["step"] == 6  # the new epoch count was applied
    stored = json.loads((run / "config.json").read_text())
    assert stored == last["train_config"]  # config.json and the checkpoint agree
    assert (stored["epochs"], stored["skip_nonfinite"], stored["lr"], stored["height"]) == (3, True, 0.001, 32)
    assert stored["resume"] is None and stored["force"] is False and stored["out"] == str(run)
    # the learning rate the optimiser ran with is the recorded one (the milestones of the first run are kept)
    assert last["optimizer"]["param_groups"][0]["initial_lr"] == stored["lr"]
    # config.json still starts the same run afresh
    again = tmp_path / "again"
    stored["out"] = str(again)
    (tmp_path / "again.json").write_text(json.dumps(stored))
    assert main(["train", "--config", str(tmp_path / "again.json"), "--max-steps", "1"]) == 0
    assert (again / "model_000000_step00000001.ckpt").is_file()


def test_a_legacy_non_zip_file_on_resume_is_read_or_named(first_epoch, tmp_path, capsys):
    run = _copy(first_epoch, tmp_path / "run")
    legacy = run / "model_000000.ckpt"
    torch.save(_payload(legacy), legacy, _use_new_zipfile_serialization=False)
    assert main(["train", "--resume", str(legacy), "--max-steps", "3"]) == 0  # read whole, not memory-mapped
    assert _payload(run / "model_000001_step00000003.ckpt")["step"] == 3
    official = tmp_path / "official.ckpt"
    torch.save({"epoch": 3, "model": DDRNet().state_dict()}, official, _use_new_zipfile_serialization=False)
    assert main(["train", "--resume", str(official)]) == 2
    err = capsys.readouterr().err
    assert str(official) in err and "cannot be resumed" in err and "mmap" not in err, err


@pytest.mark.parametrize("model", [[1.0, 2.0], torch.zeros(3), "weights", None])
def test_average_names_the_file_whose_model_is_not_a_state_dict(tmp_path, capsys, model):
    bad = tmp_path / "bad.pt"
    torch.save({"config": to_plain(DDRNet().config), "model": model}, bad)
    assert main(["average", str(bad), "synthetic", "--out", str(tmp_path / "soup.pt")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: its `model` entry is" in err, err
    assert "not a state dict" in err and not (tmp_path / "soup.pt").exists()
