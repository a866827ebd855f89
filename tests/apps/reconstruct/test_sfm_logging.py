"""COLMAP's own INFO log is quiet during SfM unless mvsblocks logs at DEBUG, and its level is restored."""

from __future__ import annotations

import logging
from types import SimpleNamespace

import pytest

from mvsblocks.apps.reconstruct import sfm


def _fake_pycolmap(level: int) -> SimpleNamespace:
    return SimpleNamespace(logging=SimpleNamespace(minloglevel=level))


@pytest.mark.parametrize(("debug", "inside"), [(False, 1), (True, 0)])
def test_colmap_logs_warnings_only_unless_debugging(debug, inside, caplog):
    fake = _fake_pycolmap(0)
    caplog.set_level(logging.DEBUG if debug else logging.INFO, logger=sfm.__name__)
    with sfm._colmap_log_level(fake):
        assert fake.logging.minloglevel == inside
    assert fake.logging.minloglevel == 0


def test_the_level_is_restored_when_sfm_fails():
    fake = _fake_pycolmap(2)
    with pytest.raises(RuntimeError), sfm._colmap_log_level(fake):
        raise RuntimeError("mapper failed")
    assert fake.logging.minloglevel == 2
