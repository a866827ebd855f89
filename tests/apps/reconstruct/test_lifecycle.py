"""The life of a reconstruction's output folder: --force loses nothing, one run at a time, resume knows its inputs."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys

import pytest
import torch
from tests.apps.reconstruct.scene_helpers import NUM_VIEWS, make_scene, write_colmap, write_eval_scan

from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct
from mvsblocks.io import read_image, read_pair, write_image, write_pair
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.settings import to_plain

#: a fast plane sweep (64-pixel views, 3x3 census, box aggregation)
FAST = ReconstructConfig(
    method="plane-sweep",
    num_views=2,
    max_size=64,
    device="cpu",
    sweep_window=3,
    sweep_aggregation="box",
    sweep_radius=1,
)
FORCE = dataclasses.replace(FAST, force=True)
#: the lock file inside the output folder
LOCK_NAME = ".mvsblocks.lock"
SRC = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))), "src")


@pytest.fixture(scope="module")
def scene():
    return make_scene(0)


@pytest.fixture(scope="module")
def master_scan(scene, tmp_path_factory):
    scan = write_eval_scan(scene, tmp_path_factory.mktemp("master"))
    for cam in (scan / "cams").iterdir():  # 16 planes instead of 192: these tests check files, not depth
        lines = cam.read_text().splitlines()
        d_min, interval, num, d_max = lines[-1].split()
        lines[-1] = f"{d_min} {float(interval) * (int(num) - 1) / 15!r} 16 {d_max}"
        cam.write_text("\n".join(lines) + "\n")
    return scan


@pytest.fixture
def scan(master_scan, tmp_path):
    return shutil.copytree(master_scan, tmp_path / "scan")


def _snapshot(folder):
    """``{relative path: bytes}`` of every file under ``folder`` (hidden ones included; others by kind)."""
    snapshot = {}
    for base, _, names in os.walk(folder):
        for name in names:
            path = os.path.join(base, name)
            regular = os.path.isfile(path) and not os.path.islink(path)
            with open(path, "rb") if regular else contextlib.nullcontext() as handle:
                snapshot[os.path.relpath(path, folder)] = handle.read() if regular else os.lstat(path).st_mode
    return snapshot


def _interrupt_at(index):
    def progress(iterable, **kwargs):
        for position, item in enumerate(iterable):
            if position == index:
                raise KeyboardInterrupt
            yield item

    return progress


# 1. --force never destroys before it succeeds


def test_force_with_a_broken_image_keeps_the_previous_outputs(scan, tmp_path):
    out = tmp_path / "out"
    reconstruct(scan, out, FAST)
    before = _snapshot(out)
    assert "fused.ply" in before and "depths/00000003.pfm" in before
    (scan / "images" / "00000002.png").write_bytes(b"not a png at all")
    with pytest.raises(Exception, match="00000002"):
        reconstruct(scan, out, FORCE)
    assert _snapshot(out) == before  # byte-identical, and no temporary litter


def test_force_interrupted_keeps_the_previous_outputs_and_success_replaces_them(scan, tmp_path):
    out = tmp_path / "out"
    reconstruct(scan, out, FAST)
    before = _snapshot(out)
    (out / "notes.txt").write_text("mine")
    (out / "depths" / "stale.pfm").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        reconstruct(scan, out, FORCE, progress=_interrupt_at(2))
    assert _snapshot(out) == {**before, "notes.txt": b"mine", "depths/stale.pfm": b"old"}
    result = reconstruct(scan, out, FORCE)
    assert result.skipped_views == 0 and len(result.depth_paths) == NUM_VIEWS
    assert (out / "notes.txt").read_text() == "mine" and not (out / "depths" / "stale.pfm").exists()
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []


# 2. one run per output folder


def test_the_lock_is_held_during_the_run_and_a_second_run_is_refused(scan, tmp_path):
    out = tmp_path / "out"
    seen = []

    def nested(iterable, **kwargs):
        for position, item in enumerate(iterable):
            if position == 1 and kwargs.get("desc") == "depth maps":
                seen.append(json.loads((out / LOCK_NAME).read_text()))
                with pytest.raises(FileExistsError, match=rf"pid {os.getpid()}.*{LOCK_NAME}") as refused:
                    reconstruct(scan, out, FAST)
                seen.append(str(refused.value))
            yield item

    result = reconstruct(scan, out, FAST, progress=nested)
    assert len(result.depth_paths) == NUM_VIEWS and seen
    assert seen[0]["pid"] == os.getpid() and seen[0]["host"] == socket.gethostname()
    assert str(out / LOCK_NAME) in seen[1] and socket.gethostname() in seen[1]
    assert not (out / LOCK_NAME).exists()  # released
    assert reconstruct(scan, out, FAST).skipped_views == NUM_VIEWS


def _write_lock(out, pid, host=None):
    out.mkdir(parents=True, exist_ok=True)
    record = {"pid": pid, "host": host or socket.gethostname(), "token": "x" * 32}
    (out / LOCK_NAME).write_text(json.dumps(record))


def test_a_lock_of_a_live_process_refuses_even_a_resume(scan, tmp_path):
    out = tmp_path / "out"
    reconstruct(scan, out, FAST)
    before = _snapshot(out)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _write_lock(out, sleeper.pid)
        for config in (FAST, FORCE):
            with pytest.raises(FileExistsError, match=rf"pid {sleeper.pid}"):
                reconstruct(scan, out, config)
        _write_lock(out, 1, host="another-machine.example")
        with pytest.raises(FileExistsError, match="another-machine.example"):
            reconstruct(scan, out, FAST)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert {k: v for k, v in _snapshot(out).items() if k != LOCK_NAME} == before


def test_a_stale_lock_is_recovered_with_a_warning(scan, tmp_path, caplog):
    out = tmp_path / "out"
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    _write_lock(out, gone.pid)
    with caplog.at_level(logging.WARNING, logger="mvsblocks"):
        result = reconstruct(scan, out, FAST)
    assert len(result.depth_paths) == NUM_VIEWS and not (out / LOCK_NAME).exists()
    assert any("stale" in r.getMessage() and str(gone.pid) in r.getMessage() for r in caplog.records)


def test_a_holder_killed_with_sigkill_leaves_a_lock_the_next_run_recovers(scan, tmp_path):
    from mvsblocks.apps.reconstruct.lock import lock_folder

    out = tmp_path / "out"
    code = (
        "import sys, time\nfrom mvsblocks.apps.reconstruct.lock import lock_folder\n"
        "with lock_folder(sys.argv[1]):\n    print('locked', flush=True)\n    time.sleep(60)\n"
    )
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(FileExistsError, match=rf"pid {holder.pid}"):
            reconstruct(scan, out, FAST)
        with pytest.raises(FileExistsError), lock_folder(out):
            pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (out / LOCK_NAME).exists()  # killed: nothing released it
    assert len(reconstruct(scan, out, FAST).depth_paths) == NUM_VIEWS


def test_the_writers_own_temporary_files_are_not_other_files(scan, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / ".pair.txt.0123456789ab.partial").write_text("left by a killed run")
    (out / ".fused.ply.ba9876543210.partial").write_text("left by a killed run")
    (out / f".out.{'c' * 12}.partial").mkdir()
    result = reconstruct(scan, out, FAST)
    assert len(result.depth_paths) == NUM_VIEWS
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []  # a dead run's litter is gone
    (out / "notes.txt").write_text("a user's file")  # a user's file still counts
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("a user's file")
    (other / ".notes.txt.swp").write_text("")
    with pytest.raises(FileExistsError, match=r"other files \(\.notes\.txt\.swp, notes\.txt\)"):
        reconstruct(scan, other, FAST)


# 3. resume knows its inputs


def _sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_manifest_records_a_fingerprint_of_every_input(scan, tmp_path):
    out = tmp_path / "out"
    reconstruct(scan, out, FAST)
    inputs = json.loads((out / "reconstruct.json").read_text())["inputs"]
    expected = {scan / "pair.txt"} | {scan / d / f for d in ("images", "cams") for f in os.listdir(scan / d)}
    assert set(inputs) == {str(p.resolve()) for p in expected}
    image = scan / "images" / "00000001.png"
    stat = image.stat()
    assert inputs[str(image.resolve())] == {
        "size": stat.st_size,
        "mtime_ns": stat.st_mtime_ns,
        "sha256": _sha256(image),
    }


@pytest.mark.parametrize("edit", ["image", "cam", "pair"])
def test_a_changed_input_refuses_the_resume(scan, tmp_path, edit):
    out = tmp_path / "out"
    reconstruct(scan, out, FAST)
    before = _snapshot(out)
    if edit == "image":
        path = scan / "images" / "00000001.png"
        mtime = path.stat().st_mtime_ns
        write_image(path, read_image(path)[::-1].copy(), overwrite=True)  # upside down
        os.utime(path, ns=(mtime, mtime))  # even with the old time stamp
    elif edit == "cam":
        path = scan / "cams" / "00000002_cam.txt"
        lines = path.read_text().splitlines()
        d_min, interval, _, d_max = lines[-1].split()  # half the planes
        path.write_text("\n".join([*lines[:-1], f"{d_min} {float(interval) * 2!r} 8 {d_max}"]) + "\n")
    else:
        path = scan / "pair.txt"
        pairs = read_pair(path)
        pairs[0] = pairs[0]._replace(sources=list(reversed(pairs[0].sources)))
        write_pair(path, pairs, overwrite=True)
    with pytest.raises(FileExistsError, match=rf"input changed since the outputs in {out}.*{path.name}.*--force"):
        reconstruct(scan, out, FAST)
    assert _snapshot(out) == before
    result = reconstruct(scan, out, FORCE)
    assert result.skipped_views == 0
    assert reconstruct(scan, out, FAST).skipped_views == NUM_VIEWS  # the new fingerprint resumes


def test_an_unchanged_input_resumes_after_a_touch(scan, tmp_path):
    out = tmp_path / "out"
    reconstruct(scan, out, FAST)
    path = scan / "images" / "00000001.png"
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))
    assert reconstruct(scan, out, FAST).skipped_views == NUM_VIEWS  # same content: resumed


def test_a_colmap_model_without_a_view_or_with_a_changed_photo_refuses_the_resume(scene, tmp_path):
    workspace = write_colmap(scene, tmp_path / "ws", binary=False)
    out = tmp_path / "out"
    reconstruct(workspace, out, FAST)
    inputs = json.loads((out / "reconstruct.json").read_text())["inputs"]
    names = {os.path.relpath(p, workspace) for p in inputs}
    assert names == {"sparse/cameras.txt", "sparse/images.txt", "sparse/points3D.txt"} | {
        f"images/view{v}.png" for v in range(NUM_VIEWS)
    }
    photo = workspace / "images" / "view3.png"
    original = photo.read_bytes()
    photo.write_bytes(original[:-1] + bytes([original[-1] ^ 1]))
    with pytest.raises(FileExistsError, match="view3.png"):
        reconstruct(workspace, out, FAST)
    photo.write_bytes(original)
    assert reconstruct(workspace, out, FAST).skipped_views == NUM_VIEWS
    images, points = workspace / "sparse" / "images.txt", workspace / "sparse" / "points3D.txt"
    images.write_text("".join(images.read_text().splitlines(keepends=True)[:-2]))  # drop the last view (id 4)
    rows = [line.split() for line in points.read_text().splitlines()]
    rows = [row[:8] + [x for i, j in zip(row[8::2], row[9::2]) if i != "4" for x in (i, j)] for row in rows]
    points.write_text("".join(" ".join(row) + "\n" for row in rows if len(row) > 8))  # and its observations
    with pytest.raises(FileExistsError, match=r"images\.txt.*--force"):
        reconstruct(workspace, out, FAST)


def test_a_retrained_checkpoint_refuses_the_resume(scan, tmp_path):
    config = DDRNetConfig(num_hypotheses=(16, 8, 8))
    checkpoint = tmp_path / "tiny.pt"
    torch.manual_seed(0)
    torch.save({"config": to_plain(config), "model": DDRNet(config).state_dict()}, checkpoint)
    run = ReconstructConfig(checkpoint=str(checkpoint), num_views=2, max_size=64, device="cpu")
    reconstruct(scan, tmp_path / "out", run)
    torch.save({"config": to_plain(config), "model": DDRNet(config).state_dict()}, checkpoint)  # other weights
    with pytest.raises(FileExistsError, match=r"tiny\.pt changed\); pass --force"):
        reconstruct(scan, tmp_path / "out", run)


# 4. special files are never replaced


def test_force_never_replaces_a_special_file_in_the_output(scan, tmp_path):
    out = tmp_path / "out"
    reconstruct(scan, out, FAST)
    (out / "fused.ply").unlink()
    os.mkfifo(out / "fused.ply")
    before = _snapshot(out)
    for config in (FORCE, FAST):  # a resume would write the cloud anew: refused too
        with pytest.raises(OSError, match=r"fused\.ply.*not a regular file"):
            reconstruct(scan, out, config)
    assert (out / "fused.ply").is_fifo() and _snapshot(out) == before


def test_force_never_replaces_a_folder_where_a_file_goes(scan, tmp_path):
    out = tmp_path / "out"
    reconstruct(scan, out, FAST)
    (out / "fused.ply").unlink()
    (out / "fused.ply").mkdir()
    (out / "fused.ply" / "a user's file.txt").write_text("mine")
    before = _snapshot(out)
    with pytest.raises(IsADirectoryError, match=r"fused\.ply is a directory"):
        reconstruct(scan, out, FORCE)
    with pytest.raises(IsADirectoryError, match=r"fused\.ply is a directory"):
        reconstruct(scan, out, FAST)  # the resume writes the cloud anew: refused too
    assert _snapshot(out) == before


# 5. undefined is not perfect: no view to reconstruct is an error


def test_no_view_with_a_source_is_an_error(scan, tmp_path):
    pairs = [pair._replace(sources=[]) for pair in read_pair(scan / "pair.txt")]
    write_pair(scan / "pair.txt", pairs, overwrite=True)
    with pytest.raises(ValueError, match=r"pair\.txt: no view has a source view"):
        reconstruct(scan, tmp_path / "out", FAST)
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_views_without_sources_are_skipped_with_a_warning(scan, tmp_path, caplog):
    pairs = read_pair(scan / "pair.txt")
    pairs[1] = pairs[1]._replace(sources=[])
    write_pair(scan / "pair.txt", pairs, overwrite=True)
    with caplog.at_level(logging.WARNING, logger="mvsblocks"):
        result = reconstruct(scan, tmp_path / "out", FAST)
    assert [p.name for p in result.depth_paths] == ["00000000.pfm", "00000002.pfm", "00000003.pfm"]
    assert any("view 1 has no source view" in r.getMessage() for r in caplog.records)
