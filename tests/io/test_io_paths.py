"""Paths are confined to their root: scan names, COLMAP image names, list files, symlinks, and writers."""

import os

import numpy as np
import pytest

from mvsblocks.data import MVSDataset
from mvsblocks.io import (
    DataFormatError,
    check_name,
    confined_path,
    dtu_view_files,
    eval_pair_file,
    eval_view_files,
    import_colmap,
    write_eval_layout,
    write_image,
)
from mvsblocks.synthetic import write_synthetic_scenes

BAD_NAMES = ["", "..", ".", "../x", "a/b", "a\\b", "/abs", "C:\\x", "C:x", "\\\\server\\share", "nul\x00byte", ".hide"]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_bad_scan_names_are_refused_everywhere(tmp_path, name):
    with pytest.raises(ValueError):
        check_name(name)
    with pytest.raises(ValueError):
        eval_view_files(tmp_path, name, 0)
    with pytest.raises(ValueError):
        eval_pair_file(tmp_path, name)
    with pytest.raises(ValueError):
        dtu_view_files(tmp_path, name, 0, 3)
    with pytest.raises(ValueError):
        MVSDataset(tmp_path, "eval", [name])
    with pytest.raises(ValueError):
        write_eval_layout(tmp_path / "out", name, *_scene())
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.parametrize("relative", ["../x", "a/../../x", "a\\..\\..\\x", "/etc/passwd", "C:\\Windows", "a\x00b"])
def test_confined_path_refuses_climbing_out(tmp_path, relative):
    with pytest.raises(ValueError):
        confined_path(tmp_path, relative)
    with pytest.raises(DataFormatError, match=r"list\.txt: line 4: "):
        confined_path(tmp_path, relative, source=(tmp_path / "list.txt", 4))


def test_confined_path_allows_subfolders_and_links_that_stay_inside(tmp_path):
    (tmp_path / "real").mkdir()
    os.symlink(tmp_path / "real", tmp_path / "link")
    assert confined_path(tmp_path, "link", "a.jpg") == tmp_path / "link" / "a.jpg"
    assert confined_path(tmp_path, "cam0/a.jpg") == tmp_path / "cam0" / "a.jpg"


def _scene(num_views=3, height=32, width=32):
    images = np.full((num_views, height, width, 3), 0.5)
    K = np.stack([np.array([[30.0, 0, 15.5], [0, 30, 15.5], [0, 0, 1]])] * num_views)
    E = np.stack([np.eye(4)] * num_views)
    E[:, 0, 3] = -np.arange(num_views)
    return images, K, E, 5.0, 0.1, 16


def test_symlinked_scan_folder_escaping_the_root_is_refused_for_reading_and_writing(tmp_path):
    outside, root = tmp_path / "outside", tmp_path / "root"
    write_eval_layout(outside, "scan1", *_scene())
    root.mkdir()
    os.symlink(outside / "scan1", root / "scan1")
    with pytest.raises(ValueError, match="outside .*a symbolic link escapes the root"):
        MVSDataset(root, "eval", ["scan1"], num_views=2)
    with pytest.raises(ValueError, match="outside"):
        MVSDataset(root, "eval", None, num_views=2)
    before = sorted(p.name for p in (outside / "scan1" / "cams").iterdir())
    with pytest.raises(ValueError, match="outside"):
        write_eval_layout(root, "scan1", *_scene(2), overwrite=True)
    with pytest.raises(ValueError, match="outside"):
        write_synthetic_scenes(root, 1, num_views=2, height=32, width=32, num_depth=8, overwrite=True)
    assert sorted(p.name for p in (outside / "scan1" / "cams").iterdir()) == before  # untouched


def test_symlinked_file_escaping_the_root_is_refused(tmp_path):
    root = tmp_path / "root"
    write_eval_layout(root, "scan1", *_scene())
    secret = tmp_path / "secret.png"
    write_image(secret, np.zeros((32, 32, 3)))
    image = root / "scan1" / "images" / "00000001.png"
    image.unlink()
    os.symlink(secret, image)
    with pytest.raises(ValueError, match=r"00000001\.png resolves to .*secret\.png, outside"):
        MVSDataset(root, "eval", ["scan1"], num_views=2)


def test_scan_list_file_names_are_confined(tmp_path):
    write_eval_layout(tmp_path, "scan1", *_scene())
    (tmp_path / "list.txt").write_text("scan1\n../scan1\n")
    with pytest.raises(DataFormatError, match=r"list\.txt: line 2: scan name '\.\./scan1' must stay inside"):
        MVSDataset(tmp_path, "eval", tmp_path / "list.txt", num_views=2)


def test_hidden_folders_are_not_scans(tmp_path):
    write_eval_layout(tmp_path, "scan1", *_scene())
    (tmp_path / ".scan1.abc.partial").mkdir()
    (tmp_path / ".scan1.abc.partial" / "pair.txt").write_text("0\n")
    assert MVSDataset(tmp_path, "eval", None, num_views=2).scans == ["scan1"]


def _colmap(tmp_path, name):
    sparse, images = tmp_path / "sparse", tmp_path / "images"
    sparse.mkdir(exist_ok=True)
    images.mkdir(exist_ok=True)
    (sparse / "cameras.txt").write_text("1 PINHOLE 32 32 30 30 16 16\n")
    (sparse / "images.txt").write_text(f"1 1 0 0 0 0 0 0 1 ok.png\n16 16 1\n2 1 0 0 0 -1 0 0 1 {name}\n16 16 1\n")
    (sparse / "points3D.txt").write_text("1 0 0 5 1 2 3 0.5 1 0 2 0\n")
    write_image(images / "ok.png", np.zeros((32, 32, 3)))
    return sparse, images


@pytest.mark.parametrize("name", ["../secret.png", "/etc/secret.png", "sub/../../secret.png"])
def test_colmap_image_names_are_confined(tmp_path, name):
    write_image(tmp_path / "secret.png", np.zeros((32, 32, 3)))
    sparse, images = _colmap(tmp_path, name)
    with pytest.raises(DataFormatError, match=r"images\.txt: line 3: image NAME"):
        import_colmap(sparse, images, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_colmap_image_symlink_escape_is_refused(tmp_path):
    write_image(tmp_path / "secret.png", np.zeros((32, 32, 3)))
    sparse, images = _colmap(tmp_path, "b.png")
    os.symlink(tmp_path / "secret.png", images / "b.png")
    with pytest.raises(DataFormatError, match=r"images\.txt: image 'b\.png' .*outside"):
        import_colmap(sparse, images, tmp_path / "out")
    os.unlink(images / "b.png")
    write_image(images / "b.png", np.zeros((32, 32, 3)))
    scan = import_colmap(sparse, images, tmp_path / "out")  # the same model with a real file imports
    assert sorted(p.name for p in (scan / "images").iterdir()) == ["00000000.png", "00000001.png"]
    with pytest.raises(ValueError, match=r"scan name '\.\./x'"):
        import_colmap(sparse, images, tmp_path / "out", scan="../x")
