"""overwrite=True writes the new output completely before replacing the old: a failure loses nothing."""

import os

import numpy as np
import pytest

import mvsblocks.io.atomic as atomic_module
import mvsblocks.io.colmap as colmap_module
import mvsblocks.io.layout as layout_module
from mvsblocks.io import (
    atomic_file,
    atomic_write_text,
    import_colmap,
    staged_dir,
    write_eval_layout,
    write_image,
    write_pfm,
)


def _snapshot(folder):
    """``{relative path: bytes}`` of every file under ``folder``."""
    return {
        os.path.relpath(os.path.join(base, name), folder): open(os.path.join(base, name), "rb").read()
        for base, _, names in os.walk(folder)
        for name in names
    }


def _scene(value, num_views=3):
    images = np.full((num_views, 32, 32, 3), value)
    K = np.stack([np.array([[30.0, 0, 15.5], [0, 30, 15.5], [0, 0, 1]])] * num_views)
    E = np.stack([np.eye(4)] * num_views)
    E[:, 0, 3] = -np.arange(num_views)
    depths = np.full((num_views, 32, 32), 5.0 + value, np.float32)
    return (images, K, E, 5.0, 0.1, 16), {"depths": depths, "masks": depths > 0}


def _fail_on_call(monkeypatch, module, name, call):
    original, calls = getattr(module, name), []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == call:
            raise OSError(28, "No space left on device (injected)")
        return original(*args, **kwargs)

    monkeypatch.setattr(module, name, failing)


def _no_litter(root):
    return [p.name for p in root.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize(("writer", "call"), [("write_pfm", 2), ("write_mask", 2), ("write_image", 1)])
def test_failure_mid_write_keeps_the_old_scene(tmp_path, monkeypatch, writer, call):
    args, gt = _scene(0.25)
    write_eval_layout(tmp_path, "scan1", *args, **gt)
    (tmp_path / "scan1" / "notes.txt").write_text("mine")
    before = _snapshot(tmp_path / "scan1")
    _fail_on_call(monkeypatch, layout_module, writer, call)
    new_args, new_gt = _scene(0.75, num_views=2)
    with pytest.raises(OSError, match="injected"):
        write_eval_layout(tmp_path, "scan1", *new_args, **new_gt, overwrite=True)
    assert _snapshot(tmp_path / "scan1") == before
    assert _no_litter(tmp_path) == []
    monkeypatch.undo()
    write_eval_layout(tmp_path, "scan1", *new_args, **new_gt, overwrite=True)
    after = _snapshot(tmp_path / "scan1")
    assert sorted(k for k in after if k.startswith("cams")) == ["cams/00000000_cam.txt", "cams/00000001_cam.txt"]
    assert after["notes.txt"] == b"mine"  # entries the writer does not own are kept
    assert _no_litter(tmp_path) == []


@pytest.mark.parametrize("call", [1, 3, 6, 8])
def test_failure_during_the_swap_restores_the_old_scene(tmp_path, monkeypatch, call):
    args, gt = _scene(0.25)
    write_eval_layout(tmp_path, "scan1", *args, **gt)
    before = _snapshot(tmp_path / "scan1")
    _fail_on_call(monkeypatch, atomic_module.os, "rename", call)
    with pytest.raises(OSError, match="injected"):
        write_eval_layout(tmp_path, "scan1", *_scene(0.75)[0], overwrite=True)
    monkeypatch.undo()
    assert _snapshot(tmp_path / "scan1") == before
    assert _no_litter(tmp_path) == []


def test_failure_writing_a_new_scene_leaves_nothing(tmp_path, monkeypatch):
    _fail_on_call(monkeypatch, layout_module, "write_cam", 2)
    args, _ = _scene(0.5)
    with pytest.raises(OSError, match="injected"):
        write_eval_layout(tmp_path, "scan1", *args)
    assert list(tmp_path.iterdir()) == []


def test_atomic_file_keeps_the_old_file_on_failure(tmp_path):
    write_pfm(tmp_path / "d.pfm", np.ones((2, 2)))
    before = (tmp_path / "d.pfm").read_bytes()
    with pytest.raises(RuntimeError, match="mid-write"), atomic_file(tmp_path / "d.pfm", overwrite=True) as tmp:
        tmp.write_bytes(b"Pf\n2 2\n-1\n\0\0")
        raise RuntimeError("mid-write")
    assert (tmp_path / "d.pfm").read_bytes() == before and os.listdir(tmp_path) == ["d.pfm"]


def test_image_writer_failure_keeps_the_old_image(tmp_path, monkeypatch):
    write_image(tmp_path / "a.png", np.zeros((4, 4, 3)))
    before = (tmp_path / "a.png").read_bytes()
    pil = pytest.importorskip("PIL.Image")

    def failing_save(self, fp, *args, **kwargs):
        with open(fp, "wb") as handle:
            handle.write(b"\x89PNG half")
        raise OSError(28, "No space left on device (injected)")

    monkeypatch.setattr(pil.Image, "save", failing_save)
    with pytest.raises(OSError, match="injected"):
        write_image(tmp_path / "a.png", np.ones((4, 4, 3)), overwrite=True)
    assert (tmp_path / "a.png").read_bytes() == before and os.listdir(tmp_path) == ["a.png"]


def test_staged_dir_refuses_existing_entries_before_writing(tmp_path):
    (tmp_path / "scene").mkdir()
    (tmp_path / "scene" / "pair.txt").write_text("old")
    with pytest.raises(FileExistsError, match="overwrite=True"), staged_dir(tmp_path / "scene", ["pair.txt"], False):
        pytest.fail("the block must not run")
    assert _no_litter(tmp_path) == []


def test_import_colmap_failure_keeps_the_old_scene(tmp_path, monkeypatch):
    sparse, images = tmp_path / "sparse", tmp_path / "images"
    sparse.mkdir()
    (sparse / "cameras.txt").write_text("1 PINHOLE 32 32 30 30 16 16\n")
    (sparse / "images.txt").write_text("1 1 0 0 0 0 0 0 1 a.png\n16 16 1\n2 1 0 0 0 -1 0 0 1 b.png\n16 16 1\n")
    (sparse / "points3D.txt").write_text("1 0 0 5 1 2 3 0.5 1 0 2 0\n")
    for name in ("a.png", "b.png"):
        write_image(images / name, np.zeros((32, 32, 3)))
    out = tmp_path / "out"
    import_colmap(sparse, images, out)
    before = _snapshot(out / "scan1")
    _fail_on_call(monkeypatch, colmap_module, "_copy_image", 2)
    with pytest.raises(OSError, match="injected"):
        import_colmap(sparse, images, out, num_depth=32, overwrite=True)
    assert _snapshot(out / "scan1") == before and _no_litter(out) == []


def _special_files(tmp_path):
    """A FIFO, a character device (a copy of /dev/null's node, root only) and a socket."""
    import socket
    import stat

    made = {"fifo": tmp_path / "fifo"}
    os.mkfifo(made["fifo"])
    try:
        os.mknod(tmp_path / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))
        made["device"] = tmp_path / "null"
    except PermissionError:  # not root: no device node
        pass
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(tmp_path / "sock"))
    server.close()
    made["socket"] = tmp_path / "sock"
    return made


def test_atomic_file_never_replaces_a_special_file(tmp_path):
    for kind, path in _special_files(tmp_path).items():
        mode = os.lstat(path).st_mode
        for overwrite in (True, False):
            refused = pytest.raises(OSError, match=rf"{path.name} exists and is not a regular file")
            with refused, atomic_file(path, overwrite=overwrite) as tmp:
                tmp.write_text("data")
            assert os.lstat(path).st_mode == mode, kind  # still the special file
        with pytest.raises(ValueError, match="not a regular file"):  # also a ValueError
            write_pfm(path, np.ones((2, 2)), overwrite=True)
        link = tmp_path / f"link-to-{kind}.png"
        link.symlink_to(path)
        with pytest.raises(OSError, match="through the symbolic link"):
            write_image(link, np.zeros((4, 4, 3)), overwrite=True)
        assert link.is_symlink() and os.lstat(path).st_mode == mode
    assert _no_litter(tmp_path) == []


def test_atomic_file_refuses_a_folder_and_replaces_a_link_not_its_target(tmp_path):
    (tmp_path / "folder").mkdir()
    with pytest.raises(IsADirectoryError, match="folder is a directory"):
        write_pfm(tmp_path / "folder", np.ones((2, 2)), overwrite=True)
    (tmp_path / "target.txt").write_text("kept")
    (tmp_path / "link.txt").symlink_to(tmp_path / "target.txt")
    with atomic_file(tmp_path / "link.txt", overwrite=True) as tmp:
        tmp.write_text("new")
    assert not (tmp_path / "link.txt").is_symlink() and (tmp_path / "link.txt").read_text() == "new"
    assert (tmp_path / "target.txt").read_text() == "kept"


def test_atomic_file_refuses_a_special_file_that_appears_while_writing(tmp_path):
    with pytest.raises(OSError, match="not a regular file"), atomic_file(tmp_path / "out.txt", True) as tmp:
        tmp.write_text("data")
        os.mkfifo(tmp_path / "out.txt")
    assert (tmp_path / "out.txt").is_fifo() and _no_litter(tmp_path) == []


def test_staged_dir_never_replaces_a_special_entry(tmp_path):
    scene = tmp_path / "scene"
    scene.mkdir()
    os.mkfifo(scene / "pair.txt")
    refused = pytest.raises(OSError, match=r"pair\.txt exists and is not a regular file \(a FIFO\)")
    with refused, staged_dir(scene, ["pair.txt", "cams"], overwrite=True) as stage:
        (stage / "pair.txt").write_text("0\n")
    assert (scene / "pair.txt").is_fifo() and _no_litter(tmp_path) == []


def test_staged_dir_inside_the_folder_keeps_its_temporaries_there(tmp_path):
    scene = tmp_path / "scene"
    write_eval_layout(tmp_path, "scene", *_scene(0.25)[0])
    before = _snapshot(scene)
    (scene / "notes.txt").write_text("mine")
    owned = ["pair.txt", "cams", "images"]
    with pytest.raises(RuntimeError, match="stop"), staged_dir(scene, owned, overwrite=True, inside=True) as stage:
        assert stage.parent == scene and stage.name.startswith(".scene.")
        (stage / "pair.txt").write_text("1\n0\n0\n")
        raise RuntimeError("stop")
    assert _snapshot(scene) == {**before, "notes.txt": b"mine"} and os.listdir(tmp_path) == ["scene"]
    with staged_dir(scene, ["pair.txt", "cams", "images"], overwrite=True, inside=True) as stage:
        (stage / "pair.txt").write_text("1\n0\n0\n")
    assert sorted(os.listdir(scene)) == ["notes.txt", "pair.txt"] and os.listdir(tmp_path) == ["scene"]


def test_atomic_file_without_overwrite_never_replaces_a_file_that_appeared_meanwhile(tmp_path):
    target = tmp_path / "cloud.ply"
    with pytest.raises(FileExistsError, match="overwrite=True"), atomic_file(target, overwrite=False) as tmp:
        tmp.write_text("ours")
        target.write_text("someone else's")  # created while ours is written
    assert target.read_text() == "someone else's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cloud.ply"]  # no temporary left


def test_atomic_file_fsyncs_the_file_and_on_request_the_folder(tmp_path, monkeypatch):
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(os.path.isdir(f"/proc/self/fd/{fd}")), real(fd)))
    with atomic_file(tmp_path / "a.txt", overwrite=False) as tmp:
        tmp.write_text("a")
    assert synced == [False]  # the file only
    synced.clear()
    with atomic_file(tmp_path / "b.ckpt", overwrite=False, sync_folder=True) as tmp:
        tmp.write_bytes(b"b")
    assert synced == [False, True]  # the file, then its folder


def test_atomic_write_text_writes_utf8_and_honours_overwrite(tmp_path):
    path = atomic_write_text('{"name": "é"}\n', tmp_path / "config.json")
    assert path.read_bytes() == '{"name": "é"}\n'.encode()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        atomic_write_text("{}", path, overwrite=False)
    assert atomic_write_text("{}", path).read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json"]
