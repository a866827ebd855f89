"""The one options builder: every command's settings dataclass to flags and back, and who is blamed for what."""

from __future__ import annotations

import argparse
import dataclasses
import json
from dataclasses import dataclass
from typing import Any

import pytest

from mvsblocks.apps.cli.main import _build_parser
from mvsblocks.apps.cli.options import (
    GenerateOptions,
    OptionError,
    ProcessOptions,
    add_arguments,
    flags,
    options_from_args,
)
from mvsblocks.apps.evaluation import EvaluateConfig
from mvsblocks.apps.panel import PanelConfig
from mvsblocks.apps.reconstruct import ReconstructConfig
from mvsblocks.apps.report import DemoConfig
from mvsblocks.apps.study import StudyConfig
from mvsblocks.apps.training import AverageConfig, TrainConfig
from mvsblocks.fusion import FusionConfig
from mvsblocks.models import DDRNetConfig
from mvsblocks.settings import check_plain, field_flag, from_plain, setting, to_plain

COMMANDS = {
    "demo": DemoConfig,
    "generate": GenerateOptions,
    "reconstruct": ReconstructConfig,
    "evaluate": EvaluateConfig,
    "panel": PanelConfig,
    "study": StudyConfig,
    "average": AverageConfig,
    "train": TrainConfig,
}


def _parser(cls: type) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    add_arguments(parser, cls)
    return parser


def _argv(config: Any, default: Any) -> list[str]:
    """A naive reference: the flags of every non-default leaf, written out by hand from the field types."""
    words: list[str] = []
    for field in dataclasses.fields(config):
        value, base = getattr(config, field.name), getattr(default, field.name)
        if dataclasses.is_dataclass(value):
            words += _argv(value, base)
        elif value != base:
            flag = field_flag(field)
            if isinstance(value, bool):
                words.append(flag if value else "--no-" + flag[2:])
            elif isinstance(value, tuple):
                words += [flag, *map(str, value)]
            else:
                words += [flag, str(value)]
    return words


@pytest.mark.parametrize(
    "config",
    [
        DemoConfig(out="r", views=3, force=True),
        GenerateOptions(num_scenes=2, num_depth=64, image_format="jpg", overwrite=True),
        ReconstructConfig(max_size=320, depth_range=(1.0, 9.0), fusion=FusionConfig(min_views=1, normals=True)),
        PanelConfig(weights=("synthetic",), baselines=(), scenes=2, out="p.json"),
        StudyConfig(out="s", seeds=(3, 4), variants=("fixed",), steps=40, lr=5e-4),
        TrainConfig(model=DDRNetConfig(num_hypotheses=(16, 8, 8), rem_plain_last=True), resize=(64, 96), epochs=3),
        TrainConfig(model=DDRNetConfig(refined_loss_weights=()), scans=("a", "b"), num_workers=2),
        ProcessOptions(threads=2),
    ],
    ids=lambda config: type(config).__name__,
)
def test_flags_parse_back_to_the_settings_they_were_written_from(config):
    cls = type(config)
    words = _argv(config, cls())
    assert words  # every case sets something
    assert options_from_args(cls, _parser(cls).parse_args(words)) == config
    assert options_from_args(cls, _parser(cls).parse_args([])) == cls()  # nothing given: the defaults


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_setting_of_every_command_is_one_flag_of_that_command(name):
    cls = COMMANDS[name]
    (sub,) = [a for a in _build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    command = sub.choices[name]
    dests = {a.dest: a for a in command._actions if a.option_strings}
    for path, flag in flags(cls).items():
        assert path in dests and flag in dests[path].option_strings, (name, path, flag)
    assert len(set(flags(cls).values())) == len(flags(cls))  # no flag serves two fields


def test_nested_fields_are_flags_of_their_own_group_with_the_field_path_as_destination():
    parser = _parser(ReconstructConfig)
    (group,) = [g for g in parser._action_groups if g.title == "fusion"]
    assert {a.dest for a in group._group_actions} == {f"fusion.{f.name}" for f in dataclasses.fields(FusionConfig)}
    args = parser.parse_args(["--min-views", "2", "--max-size", "96"])
    assert vars(args) == {"fusion.min_views": 2, "max_size": 96}  # only what was given
    config = options_from_args(ReconstructConfig, args)
    assert config.fusion == FusionConfig(min_views=2) and config.max_size == 96


def test_a_refused_value_names_its_flag_and_keeps_the_dataclass_message():
    with pytest.raises(ValueError) as expected:
        FusionConfig(pixel_threshold=0.0)
    with pytest.raises(OptionError) as error:
        options_from_args(ReconstructConfig, _parser(ReconstructConfig).parse_args(["--pixel-threshold", "0"]))
    assert error.value.flags == ("--pixel-threshold",)
    assert str(error.value) == f"--pixel-threshold: {expected.value}"  # the message, unchanged, after the flag
    assert isinstance(error.value, ValueError) and error.value.error.args == expected.value.args


def test_values_refused_only_together_are_blamed_on_each_flag_without_which_the_rest_passes():
    parser = _parser(TrainConfig)
    for words in (["--scenes", "realistic"], ["--data", "folder"]):
        options_from_args(TrainConfig, parser.parse_args(words))  # each is accepted alone
    with pytest.raises(OptionError) as error:
        options_from_args(TrainConfig, parser.parse_args(["--scenes", "realistic", "--data", "folder"]))
    assert error.value.flags == ("--data", "--scenes")
    assert str(error.value).startswith("--data, --scenes: `scenes` realistic generates synthetic data")


def test_a_value_refused_alone_is_blamed_alone():
    parser = _parser(StudyConfig)
    with pytest.raises(OptionError) as error:
        options_from_args(StudyConfig, parser.parse_args(["--steps", "5", "--lr", "0.01"]))
    assert error.value.flags == ("--steps",)  # 5 steps over the default 2 epochs; --lr is fine


def test_other_sources_lie_under_the_flags_in_order_and_their_errors_name_them():
    parser = _parser(TrainConfig)
    stored = {"epochs": 3, "lr": 0.5, "model": {"num_hypotheses": [16, 8, 8], "clamp": "never"}}
    from_file = {"lr": 0.25, "model": {"clamp": "official"}}
    args = parser.parse_args(["--lr", "0.125", "--rem-plain-last"])
    config = options_from_args(TrainConfig, args, base=[("checkpoint", stored), ("file", from_file)])
    assert (config.epochs, config.lr) == (3, 0.125)
    assert config.model == DDRNetConfig(num_hypotheses=(16, 8, 8), clamp="official", rem_plain_last=True)
    with pytest.raises(ValueError, match=r"^file: `epochs` must be an integer, got 'three'$"):
        options_from_args(TrainConfig, parser.parse_args([]), base=[("file", {"epochs": "three"})])


def test_the_nested_form_only_a_flat_key_names_the_form_to_write():
    with pytest.raises(ValueError) as error:
        from_plain(ReconstructConfig, {"max_size": 320, "min_views": 1}, "reconstruct.json")
    message = str(error.value)
    assert message.startswith("reconstruct.json: `min_views` is a field of `fusion` (FusionConfig)")
    assert '{"fusion": {"min_views": ...}}' in message
    # the nested form reads back what to_plain wrote
    config = ReconstructConfig(fusion=FusionConfig(min_views=1))
    assert from_plain(ReconstructConfig, json.loads(json.dumps(to_plain(config)))) == config
    assert check_plain(ReconstructConfig, {"fusion": {"min-views": 1}}) == {"fusion": {"min_views": 1}}


@dataclass(frozen=True)
class _Sampler:
    name: str = setting("learned", "Sampler.", choices=("learned", "fixed"))
    options: dict = setting({}, "The sampler's own options (a JSON object).")  # noqa: RUF009
    planes: tuple[int, ...] = setting((), "Planes per stage (none: the sampler's).")

    def __post_init__(self):
        unknown = set(self.options) - {"scale"}
        if unknown:
            raise ValueError(f"`options` has unknown option(s) {sorted(unknown)}")


def test_a_mapping_setting_takes_a_json_object_and_a_tuple_may_be_emptied():
    parser = _parser(_Sampler)
    config = options_from_args(_Sampler, parser.parse_args(["--options", '{"scale": 2}', "--planes"]))
    assert config == _Sampler(options={"scale": 2}, planes=())
    assert to_plain(config) == {"name": "learned", "options": {"scale": 2}, "planes": []}
    with pytest.raises(OptionError, match=r"^--options: `options` has unknown option\(s\) \['size'\]$"):
        options_from_args(_Sampler, parser.parse_args(["--options", '{"size": 2}']))
    with pytest.raises(SystemExit):
        parser.parse_args(["--options", "[1, 2]"])  # not an object: argparse's usage error
