"""Writers outside ``atomic_file`` refuse special files too: checkpoints, PLY clouds (a FIFO as the target)."""

from __future__ import annotations

import os
import stat

import pytest

from mvsblocks.apps.training.checkpoint import atomic_save, atomic_write_text
from mvsblocks.io import empty_cloud, write_ply
from mvsblocks.io.atomic import NotARegularFileError


@pytest.mark.parametrize("write", [
    lambda path: atomic_save({"a": 1}, path, force=True),
    lambda path: atomic_write_text("x", path),
    lambda path: write_ply(path, empty_cloud(), overwrite=True),
])  # fmt: skip
def test_a_fifo_target_is_refused_and_kept(tmp_path, write):
    fifo = tmp_path / "target"
    os.mkfifo(fifo)
    with pytest.raises(NotARegularFileError, match="not a regular file"):
        write(fifo)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    with pytest.raises(IsADirectoryError):
        write(tmp_path)
