"""Every config with an image size names every bad side at once (height and width, and the study's eval sizes)."""

from __future__ import annotations

import pytest

from mvsblocks.apps.panel import PanelConfig
from mvsblocks.apps.study import StudyConfig
from mvsblocks.apps.training import TrainConfig


@pytest.mark.parametrize("make", [
    lambda: TrainConfig(height=100, width=100),
    lambda: PanelConfig(height=100, width=100),
    lambda: StudyConfig(height=100, width=100),
])  # fmt: skip
def test_both_bad_sides_are_named(make):
    with pytest.raises(ValueError) as error:
        make()
    assert "`height`" in str(error.value) and "`width`" in str(error.value)
