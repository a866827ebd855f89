"""Disk errors at the command line: one line naming the path, exit status 2, no traceback."""

from __future__ import annotations

import errno
import os
import pathlib
import shutil
import subprocess

import pytest
import torch

from mvsblocks.apps.cli import main

TOY_SCENE = ["--views", "2", "--height", "32", "--width", "32", "--planes", "8"]


def _one_error_line(capsys, command: str) -> str:
    """The single line on stderr: ``mvsblocks COMMAND: error: ...`` (no traceback, no other line)."""
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"mvsblocks {command}: error: "), err
    return lines[0]


def test_an_output_folder_under_a_regular_file_is_one_line_naming_the_path(tmp_path, capsys):
    blocker = tmp_path / "notes.txt"
    blocker.write_text("a file, not a folder\n")
    target = blocker / "scenes"
    assert main(["generate", str(target), *TOY_SCENE]) == 2
    line = _one_error_line(capsys, "generate")
    assert os.strerror(errno.ENOTDIR) in line and str(blocker) in line
    assert blocker.read_text() == "a file, not a folder\n"


def test_an_existing_folder_as_the_output_file_is_one_line_naming_the_path(tmp_path, capsys):
    folder = tmp_path / "soup.pt"
    (folder / "kept").mkdir(parents=True)
    assert main(["average", "synthetic", "synthetic", "--out", str(folder), "--force"]) == 2
    line = _one_error_line(capsys, "average")
    assert str(folder) in line and "directory" in line.lower()
    assert ".partial" not in line  # the temporary beside the output is no name the user knows
    assert sorted(p.name for p in folder.iterdir()) == ["kept"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["soup.pt"]  # no temporary file left beside it


@pytest.mark.parametrize(
    ("error_class", "code"),
    [(OSError, errno.EROFS), (PermissionError, errno.EACCES)],
    ids=["read-only file system", "permission denied"],
)
def test_a_refused_folder_is_one_line_naming_the_path(tmp_path, capsys, monkeypatch, error_class, code):
    """What mkdir raises on a read-only mount or without permission (root ignores chmod, so it is injected)."""
    target = tmp_path / "scenes"
    real_mkdir = pathlib.Path.mkdir

    def refused(self, *args, **kwargs):
        if str(self).startswith(str(target)):
            raise error_class(code, os.strerror(code), str(self))
        return real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "mkdir", refused)
    assert main(["generate", str(target), *TOY_SCENE]) == 2
    line = _one_error_line(capsys, "generate")
    assert os.strerror(code) in line and str(target) in line


def test_torch_saves_write_failure_is_recognised_as_one():
    """The error torch.save raises on a full device (its writer checks the position, not the OSError)."""
    from mvsblocks.apps.cli.errors import is_write_failure as _write_failure

    with pytest.raises(RuntimeError) as info:
        torch.save({"weights": torch.zeros(100_000)}, "/dev/full")  # writing /dev/full always fails: ENOSPC
    assert _write_failure(info.value)
    assert not _write_failure(RuntimeError("mat1 and mat2 shapes cannot be multiplied"))


@pytest.fixture
def full_disk(tmp_path):
    """A 64 KiB tmpfs: a real "no space left on device" (needs root and mount rights; skipped otherwise)."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("needs root and mount(8)")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode(errors='replace').strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=False)


def test_average_on_a_full_disk_is_one_line_naming_the_file(full_disk, capsys):
    out = full_disk / "soup.pt"
    assert main(["average", "synthetic", "synthetic", "--out", str(out)]) == 2
    line = _one_error_line(capsys, "average")
    assert "inline_container" not in line and "unexpected pos" not in line
    assert os.strerror(errno.ENOSPC).lower() in line.lower() and str(out) in line
    assert list(full_disk.iterdir()) == []  # nothing half-written is left


def test_generate_on_a_full_disk_is_one_line_naming_the_path(full_disk, capsys):
    out = full_disk / "scenes"
    assert main(["generate", str(out), "--views", "3", "--height", "256", "--width", "320", "--planes", "8"]) == 2
    line = _one_error_line(capsys, "generate")
    assert os.strerror(errno.ENOSPC) in line and str(out) in line
