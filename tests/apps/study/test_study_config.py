"""The study's options: validation, variants, the run's training config, the command line."""

import argparse
import re
from pathlib import Path

import pytest

from mvsblocks.apps.cli.options import add_arguments, options_from_args
from mvsblocks.apps.study import VARIANTS, StudyConfig, command_line, variant_config
from mvsblocks.apps.study.training import initial_state, train_config
from mvsblocks.apps.training.initial_weights import read_initial_weights
from mvsblocks.models import DDRNetConfig
from mvsblocks.settings import options_table


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"variants": ("cas",)}, "`variants` must be one of"),
        ({"variants": ()}, "at least one variant"),
        ({"variants": ("rem", "rem")}, "must not repeat"),
        ({"seeds": (-1,)}, "`seeds` must be"),
        ({"seeds": ()}, "`seeds` must be"),
        ({"steps": 0}, "`steps`"),
        ({"steps": 3, "epochs": 2}, "multiple of `epochs`"),
        ({"height": 100}, "`height` must be a multiple of 32"),
        ({"eval_width": 50}, "`eval_width` must be a multiple of 32"),
        ({"views": 1}, "`views`"),
        ({"lr": 0.0}, "`lr`"),
        ({"max_distance": float("nan")}, "`max_distance`"),
        ({"init": ""}, "`init` must be a non-empty string"),
        ({"scenes": "indoor"}, "`scenes` must be one of"),
    ],
)
def test_bad_options_are_refused_by_name(changes, message):
    with pytest.raises(ValueError, match=message):
        StudyConfig(**changes)


def test_variants_change_only_sampler_and_loss():
    base = DDRNetConfig()
    expected = {
        "fixed": ("fixed", (), None),
        "variance": ("variance", (), None),
        "rem": ("learned", (0.0, 0.0), None),
        "rem-clamp": ("learned", (3.0, 0.0), None),
        "rem-soft": ("learned", (3.0, 0.0), 1.0),
    }
    assert tuple(VARIANTS) == tuple(expected)
    for name, (sampler, beta, soft) in expected.items():
        config = variant_config(name, base)
        assert (config.sampler, config.refined_loss_weights, config.soft_temperature) == (sampler, beta, soft)
        changed = ("sampler", "refined_loss_weights", "soft_temperature")
        same = {k: v for k, v in vars(config).items() if k not in changed and not k.startswith("_")}  # public fields
        assert same == {k: v for k, v in vars(base).items() if k in same}


def test_train_config_is_the_equal_budget():
    config = StudyConfig(out="s", steps=40, epochs=2, batch_size=2)
    train = train_config(config, "variance", 7, out="s/runs/x")
    assert (train.seed, train.epochs, train.batch_size, train.train_size) == (7, 2, 2, 40)
    assert train.scenes == "realistic" and train.val_every == 0 and train.model.sampler == "variance"
    assert train.epochs * train.train_size // train.batch_size == config.steps


def test_initial_state_shares_the_backbone_and_draws_rem_from_the_seed():
    config = StudyConfig(out="s")
    source = read_initial_weights("synthetic-v1").state_dict
    a, b = initial_state(config, "rem", 0), initial_state(config, "rem", 1)
    fixed = initial_state(config, "fixed", 0)
    assert set(fixed) < set(a)
    for key in fixed:  # the backbone: the shipped weights, for every variant and seed
        assert a[key].equal(source[key]) and b[key].equal(source[key]) and fixed[key].equal(source[key])
    rem = [k for k in a if k not in fixed and k.endswith("conv.weight")]
    assert rem and not any(a[k].equal(source[k]) for k in rem)  # REM starts afresh ...
    assert not all(a[k].equal(b[k]) for k in rem)  # ... from the run's seed
    assert all(a[k].equal(initial_state(config, "rem", 0)[k]) for k in rem)
    scratch = initial_state(config.replace(init="none"), "fixed", 0)
    assert not all(scratch[k].equal(source[k]) for k in fixed if k.endswith("weight"))


def test_command_line_parses_back_to_the_config():
    config = StudyConfig(out="runs/study", seeds=(3, 4), variants=("rem", "fixed"), steps=60, lr=5e-4, force=True)
    parser = argparse.ArgumentParser()
    add_arguments(parser, StudyConfig)
    words = command_line(config).split()
    assert words[:2] == ["mvsblocks", "study"]
    assert options_from_args(StudyConfig, parser.parse_args(words[2:])) == config


def test_docs_options_table_is_the_generated_one():
    text = (Path(__file__).parents[3] / "docs" / "study.md").read_text(encoding="utf-8")
    match = re.search(r"<!-- options-table:start -->\n(.*?)<!-- options-table:end -->", text, re.S)
    assert match, "docs/study.md lacks the options-table markers"
    assert match.group(1).strip() == options_table(StudyConfig).strip(), (
        "run: python -c 'from mvsblocks.settings import options_table; from mvsblocks.apps.study import StudyConfig; "
        "print(options_table(StudyConfig))'"
    )
