"""DemoConfig: checked values, and command-line flags derived from its settings."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from mvsblocks import settings
from mvsblocks.apps.cli import options as cli_options
from mvsblocks.apps.report import DemoConfig


def test_defaults_fit_the_agreed_interface():
    config = DemoConfig()
    assert (config.out, config.seed, config.views, config.height, config.width, config.planes, config.force) == (
        "mvsblocks_demo", 0, 5, 256, 320, 96, False,
    )  # fmt: skip
    assert config.resolved_max_size == 160
    assert DemoConfig(max_size=0).resolved_max_size == 320 and DemoConfig(max_size=640).resolved_max_size == 320


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"height": 100}, "`height` must be a multiple of 32"),
        ({"views": 2}, "`views` must be an integer >= 3"),
        ({"planes": 1}, "`planes` must be an integer >= 2"),
        ({"out": ""}, "`out` must name a folder"),
        ({"seed": 1.5}, "`seed` must be an integer"),
        ({"max_size": 100}, "`max_size` must be a multiple of 32"),
    ],
)
def test_bad_values_name_the_field(changes, message):
    with pytest.raises(ValueError, match=message):
        DemoConfig(**changes)


def test_every_field_is_a_flag_with_help():
    parser = argparse.ArgumentParser()
    cli_options.add_arguments(parser, DemoConfig)
    args = parser.parse_args(["--out", "r", "--views", "3", "--max-size", "96", "--force"])
    assert (args.out, args.views, args.max_size, args.force) == ("r", 3, 96, True)
    for field in dataclasses.fields(DemoConfig):
        assert settings.field_help(field), field.name
    assert "Attributes:" in DemoConfig.__doc__
