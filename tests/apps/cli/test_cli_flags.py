"""The command line speaks in flags: help, one flag per setting, ``--version``, every bad size at once."""

from __future__ import annotations

import argparse
import importlib.metadata
import re
import subprocess
import sys

import pytest

from mvsblocks.apps.cli.main import _build_parser, main


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {"mvsblocks": parser, **action.choices}


def _options(parser: argparse.ArgumentParser):
    for name, command in _commands(parser).items():
        for action in command._actions:
            if action.option_strings and not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                yield name, action


def test_no_help_text_states_its_default_twice():
    for name, action in _options(_build_parser()):
        expected = 0 if action.required else 1  # a required option has no default to state
        assert action.help.count("(default") == expected, (name, action.option_strings, action.help)


def test_a_help_text_that_states_its_default_keeps_its_own_words():
    commands = _commands(_build_parser())
    (checkpoint,) = [a for a in commands["reconstruct"]._actions if "--checkpoint" in a.option_strings]
    assert checkpoint.help.endswith("(default: the shipped `synthetic` weights).")
    assert "None" not in checkpoint.help


def test_every_setting_has_one_flag_or_one_flag_pair():
    for name, action in _options(_build_parser()):
        if isinstance(action, argparse.BooleanOptionalAction):
            (flag,) = [f for f in action.option_strings if not f.startswith("--no-")]
            assert action.option_strings == [flag, "--no-" + flag[2:]], (name, action.option_strings)
        else:
            assert len([f for f in action.option_strings if f.startswith("--")]) == 1, (name, action.option_strings)


def test_generate_offers_force_and_no_force_only(tmp_path, capsys):
    text = subprocess.run(
        [sys.executable, "-m", "mvsblocks", "generate", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "--force, --no-force" in text and "--overwrite" not in text
    with pytest.raises(SystemExit) as info:
        main(["generate", str(tmp_path / "scenes"), "--overwrite"])
    assert info.value.code == 2 and "--overwrite" in capsys.readouterr().err  # argparse: unrecognized


def test_version_prints_the_installed_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"mvsblocks {importlib.metadata.version('mvsblocks')}"


def test_python_dash_m_version():
    done = subprocess.run([sys.executable, "-m", "mvsblocks", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and re.fullmatch(r"mvsblocks \d+\.\d+\.\d+\S*\n", done.stdout), done


@pytest.mark.parametrize("command", ["generate", "demo"])
def test_a_size_check_reports_every_bad_side_at_once(tmp_path, capsys, command):
    out = tmp_path / "out"
    argv = ["generate", str(out)] if command == "generate" else ["demo", "--out", str(out)]
    assert main([*argv, "--height", "100", "--width", "20"]) == 2
    err = capsys.readouterr().err
    assert "--height, --width: `height` must be a multiple of 32, e.g. 96 or 128; got 100" in err
    assert "`width` must be a multiple of 32, e.g. 32; got 20" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_one_bad_side_is_reported_alone(tmp_path, capsys):
    assert main(["generate", str(tmp_path / "out"), "--height", "64", "--width", "20"]) == 2
    err = capsys.readouterr().err
    assert "--width: `width` must be a multiple of 32" in err and "height" not in err


def _cloud(path):
    import torch

    from mvsblocks.io import PointCloud
    from mvsblocks.io.ply import write_ply

    points = torch.rand(50, 3, generator=torch.Generator().manual_seed(0))
    return write_ply(path, PointCloud(points, torch.full((50, 3), 128, dtype=torch.uint8), None))


def test_an_existing_output_is_reported_as_about_force(tmp_path, capsys):
    cloud, metrics = _cloud(tmp_path / "cloud.ply"), tmp_path / "metrics.json"
    metrics.write_text("{}\n")
    assert main(["evaluate", str(cloud), "--gt-cloud", str(cloud), "--output", str(metrics)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mvsblocks evaluate: error: --force: {metrics} already exists"), err
    assert metrics.read_text() == "{}\n"
    assert main(["evaluate", str(tmp_path / "missing"), "--gt-depths", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "pred_dir" not in err and "missing" in err, err


def test_evaluate_prints_the_evaluation_summary(tmp_path, capsys):
    import json

    from mvsblocks.apps.evaluation import evaluation_summary

    cloud, metrics = _cloud(tmp_path / "cloud.ply"), tmp_path / "metrics.json"
    assert main(["evaluate", str(cloud), "--gt-cloud", str(cloud), "--output", str(metrics)]) == 0
    written = {**json.loads(metrics.read_text()), "output": str(metrics)}
    assert capsys.readouterr().out.strip() == evaluation_summary(written).strip()


def test_a_typed_error_at_run_time_is_reported_after_the_flag_of_its_argument(tmp_path, capsys, monkeypatch):
    import mvsblocks.synthetic as synthetic
    from mvsblocks.validation import RangeError

    def refuse(argument):
        def write(root, **kwargs):
            raise RangeError(f"`{argument}` is refused here", argument=argument)

        return write

    monkeypatch.setattr(synthetic, "write_synthetic_scenes", refuse("num_views"))
    assert main(["generate", str(tmp_path / "out"), "--views", "9"]) == 2
    # GenerateOptions.num_views is the flag --views; the positional root is OUT
    assert capsys.readouterr().err == "mvsblocks generate: error: --views: `num_views` is refused here\n"
    monkeypatch.setattr(synthetic, "write_synthetic_scenes", refuse("root"))
    assert main(["generate", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == "mvsblocks generate: error: OUT: `root` is refused here\n"
    monkeypatch.setattr(synthetic, "write_synthetic_scenes", refuse("depth"))  # no setting of the command
    assert main(["generate", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == "mvsblocks generate: error: `depth` is refused here\n"
