"""run_demo end to end at toy size (the real scene, network, reconstruction, fusion and metrics)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch

from mvsblocks.apps.report import DemoConfig, run_demo
from tests.apps.report._folder import check_page, load_metrics

pytest.importorskip("matplotlib", reason="the report draws with matplotlib (the `cli` extra)")

_MISSING = [
    name for name in ("mvsblocks.apps.reconstruct", "mvsblocks.fusion") if importlib.util.find_spec(name) is None
]
_NEEDS = pytest.mark.skipif(bool(_MISSING), reason=f"not yet in the package: {_MISSING}")
TOY = {"views": 3, "height": 64, "width": 96, "planes": 24}


def test_refuses_a_non_empty_folder_before_writing(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="force=True"):
        run_demo(DemoConfig(out=str(tmp_path), **TOY))
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    (tmp_path / "file").write_text("")
    with pytest.raises(FileExistsError, match="not a folder"):
        run_demo(DemoConfig(out=str(tmp_path / "file"), **TOY))


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """One toy run, with force, into a folder that already holds a file of the user's."""
    folder = tmp_path_factory.mktemp("demo") / "report"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    seen = []

    def progress(iterable, **kwargs):
        seen.append(kwargs.get("desc"))
        return iterable

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out = run_demo(DemoConfig(out=str(folder), force=True, **TOY), progress=progress)
    finally:
        torch.set_num_threads(threads)
    return out, seen


@_NEEDS
def test_report_folder_is_complete(demo):
    folder, seen = demo
    assert (folder / "notes.txt").read_text() == "mine"  # force replaces only the demo's own files
    assert "demo" in seen
    parsed = check_page(folder)
    assert {
        "depth.png",
        "errors.png",
        "uncertainty.png",
        "range_length.png",
        "range_histogram.png",
        "cloud.png",
    } <= set(parsed.sources)
    assert "reconstruction/fused.ply" in parsed.links
    assert (folder / "metrics.md").read_text(encoding="utf-8").count("|") > 20


@_NEEDS
def test_metrics_are_finite_and_consistent(demo):
    from mvsblocks.io import read_ply

    folder, _ = demo
    metrics = load_metrics(folder)
    assert set(metrics) == {"run", "depth", "ranges", "cloud"}
    assert set(metrics["depth"]) == {"plane sweep (no learning)", "DDRNet (shipped weights)"}
    for row in metrics["depth"].values():
        assert row["count"] > 0 and row["mae"] is not None and row["mae"] >= 0
        assert all(0 <= w <= 1 for w in row["within"]) and row["within"] == sorted(row["within"])
    stages = metrics["ranges"]
    assert list(stages) == ["stage1", "stage2", "stage3"]
    assert stages["stage1"]["coverage"] > 0.99  # the initial sweep covers the scene's depth range
    assert stages["stage3"]["median_length"] < stages["stage1"]["median_length"]  # REM narrows the range
    cloud = metrics["cloud"]
    assert cloud["points"] == read_ply(folder / "reconstruction" / "fused.ply").points.shape[0] > 0
    assert 0 <= cloud["fscore"] <= 1 and cloud["accuracy"] >= 0 and cloud["completeness"] >= 0


@_NEEDS
def test_scene_on_disk_is_what_generate_writes(demo, tmp_path):
    """The demo's scene folder holds the same files as ``write_synthetic_scenes`` (``mvsblocks generate``)."""
    from mvsblocks.io import read_pfm
    from mvsblocks.synthetic import Difficulty, write_synthetic_scenes

    folder, _ = demo
    size = {"num_views": 3, "height": 64, "width": 96, "num_depth": 24}
    (expected,) = write_synthetic_scenes(tmp_path, 1, seed=0, difficulty=Difficulty(num_objects=4), **size)
    got = folder / "scene" / "scan1"
    names = sorted(str(p.relative_to(expected)) for p in expected.rglob("*") if p.is_file())
    assert names == sorted(str(p.relative_to(got)) for p in got.rglob("*") if p.is_file())
    for name in names:
        if name.endswith(".pfm"):
            np.testing.assert_array_equal(np.asarray(read_pfm(got / name)), np.asarray(read_pfm(expected / name)))
        elif name.endswith(".txt"):
            assert (got / name).read_text() == (expected / name).read_text(), name
        else:
            assert (got / name).read_bytes() == (expected / name).read_bytes(), name


@_NEEDS
def test_ground_truth_cloud_is_every_views_exact_depth(demo):
    """The cloud metrics' truth holds one point per valid pixel of every view's ground-truth mask."""
    import matplotlib.image

    folder, _ = demo
    masks = sorted((folder / "scene" / "scan1" / "masks").glob("*.png"))
    assert len(masks) == 3
    valid = sum(int((matplotlib.image.imread(path) > 0.5).sum()) for path in masks)
    assert load_metrics(folder)["cloud"]["truth_points"] == valid > 0
