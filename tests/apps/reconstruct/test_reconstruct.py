"""mvsblocks.apps.reconstruct: COLMAP (text, binary, distorted) and eval-layout inputs give the same cloud."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest
import torch
from tests.apps.reconstruct.scene_helpers import NUM_VIEWS, make_scene, write_colmap, write_eval_scan

from mvsblocks.apps.reconstruct import ReconstructConfig, detect_input, reconstruct
from mvsblocks.fusion import FusionConfig
from mvsblocks.io import read_cam, read_pfm, read_ply
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.settings import to_plain

FUSION = FusionConfig(conf_threshold=0.3, min_views=1)
#: the accuracy bounds below are those of one version of the shipped weights (`synthetic` may be replaced)
WEIGHTS = str(resources.files("mvsblocks") / "weights" / "synthetic-v1.pt")
CONFIG = ReconstructConfig(checkpoint=WEIGHTS, num_views=3, max_size=96, fusion=FUSION, device="cpu")


@pytest.fixture(scope="module")
def scene():
    return make_scene(0)


@pytest.fixture(scope="module")
def eval_run(scene, tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    scan = write_eval_scan(scene, root)
    return reconstruct(scan, root / "out", CONFIG)


def _depths(result):
    return np.stack([read_pfm(p) for p in result.depth_paths])


def test_eval_layout_depth_is_accurate(scene, eval_run):
    depth = _depths(eval_run)
    assert depth.shape == (NUM_VIEWS, 64, 96)
    valid = scene.depth > 0
    relative = np.abs(depth - scene.depth)[valid] / scene.depth[valid]
    assert np.median(relative) < 0.01  # the shipped synthetic-v1 weights on the analytic scene
    assert eval_run.num_points > 1000 and eval_run.num_points == len(read_ply(eval_run.ply).points)
    cam = read_cam(eval_run.out_dir / "cams" / "00000000_cam.txt")
    np.testing.assert_allclose(cam.intrinsic, scene.K[0], rtol=1e-6)
    assert (eval_run.out_dir / "previews" / "00000000_depth.png").is_file()


@pytest.mark.parametrize("binary", [False, True])
def test_colmap_model_matches_eval_layout(scene, eval_run, tmp_path, binary):
    workspace = write_colmap(scene, tmp_path / "ws", binary=binary)
    assert detect_input(workspace).kind == "colmap"
    result = reconstruct(workspace, tmp_path / "out", CONFIG)
    np.testing.assert_allclose(_depths(result), _depths(eval_run), rtol=1e-4, atol=1e-3)
    assert result.num_points == eval_run.num_points
    names = (result.out_dir / "image_names.txt").read_text().split()
    assert names == ["00000000", "view0.png", "00000001", "view1.png", "00000002", "view2.png", "00000003", "view3.png"]


def test_distorted_colmap_model_is_undistorted(scene, eval_run, tmp_path):
    dist = np.array([0.05, -0.02, 0.001, -0.001])
    workspace = write_colmap(scene, tmp_path / "ws", binary=True, model="OPENCV", dist=dist)
    result = reconstruct(workspace, tmp_path / "out", CONFIG)
    depth = _depths(result)
    # the undistorted images are cropped to their valid pixels (same focal length): slice the truth alike
    cam = read_cam(result.out_dir / "cams" / "00000000_cam.txt")
    dx, dy = (round(scene.K[0][i, 2] - cam.intrinsic[i, 2]) for i in (0, 1))
    truth = scene.depth[:, dy : dy + depth.shape[1], dx : dx + depth.shape[2]]
    valid = truth > 0
    relative = np.abs(depth - truth)[valid] / truth[valid]
    assert np.median(relative) < 0.015  # an un-undistorted image would be off by pixels at the borders
    assert result.num_points / depth.size > 0.8 * eval_run.num_points / _depths(eval_run).size  # share kept


def test_bare_sparse_model_needs_images(scene, tmp_path):
    workspace = write_colmap(scene, tmp_path / "ws", binary=True)
    with pytest.raises(ValueError, match="--images"):
        reconstruct(workspace / "sparse", tmp_path / "out", CONFIG)
    result = reconstruct(workspace / "sparse", tmp_path / "out", CONFIG.__class__(**{**CONFIG.__dict__,
                         "images": str(workspace / "images")}))  # fmt: skip
    assert len(result.depth_paths) == NUM_VIEWS


def test_rerun_skips_and_refuses_other_runs(scene, eval_run, tmp_path):
    scan = eval_run.out_dir.parent / "scan"
    again = reconstruct(scan, eval_run.out_dir, CONFIG)
    assert again.skipped_views == NUM_VIEWS and again.num_points == eval_run.num_points
    other = ReconstructConfig(num_views=2, max_size=96, fusion=FUSION, device="cpu")
    with pytest.raises(FileExistsError, match="--force"):
        reconstruct(scan, eval_run.out_dir, other)
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="--force"):
        reconstruct(scan, tmp_path, CONFIG)
    with pytest.raises(ValueError, match="holds the input"):
        reconstruct(scan, scan, CONFIG.__class__(**{**CONFIG.__dict__, "force": True}))


def test_force_replaces_only_owned_outputs(scene, tmp_path):
    scan = write_eval_scan(scene, tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "depths").mkdir()
    (out / "depths" / "stale.pfm").write_text("old")
    result = reconstruct(scan, out, CONFIG.__class__(**{**CONFIG.__dict__, "force": True}))
    assert (out / "notes.txt").read_text() == "mine" and not (out / "depths" / "stale.pfm").exists()
    assert result.skipped_views == 0


def test_interrupt_leaves_only_complete_files_and_resumes(scene, tmp_path):
    scan = write_eval_scan(scene, tmp_path)
    out = tmp_path / "out"

    def interrupting(iterable, **kwargs):
        for index, item in enumerate(iterable):
            if index == 2:
                raise KeyboardInterrupt
            yield item

    with pytest.raises(KeyboardInterrupt):
        reconstruct(scan, out, CONFIG, progress=interrupting)
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]  # no temporary files left
    assert sorted(p.name for p in (out / "depths").iterdir()) == ["00000000.pfm", "00000001.pfm"]
    seen = []
    result = reconstruct(scan, out, CONFIG, progress=lambda it, **kw: seen.append(kw) or it)
    assert result.skipped_views == 2 and len(result.depth_paths) == NUM_VIEWS
    assert seen[0]["desc"] == "depth maps"


def test_trained_checkpoint(scene, tmp_path):
    scan = write_eval_scan(scene, tmp_path)
    config = DDRNetConfig(num_hypotheses=(16, 8, 8))
    torch.save({"config": to_plain(config), "model": DDRNet(config).state_dict()}, tmp_path / "tiny.pt")
    run = ReconstructConfig(checkpoint=str(tmp_path / "tiny.pt"), num_views=3, max_size=64, device="cpu")
    result = reconstruct(scan, tmp_path / "out", run)
    assert read_pfm(result.depth_paths[0]).shape == (32, 64)  # 64x96 fitted to 43x64, cropped to 32x64
    official = DDRNet(DDRNetConfig.official_casmvsnet()).official_state_dict()
    torch.save({"epoch": 0, "model": official}, tmp_path / "official.ckpt")
    run = ReconstructConfig(checkpoint=str(tmp_path / "official.ckpt"), num_views=2, max_size=64, device="cpu")
    assert len(reconstruct(scan, tmp_path / "out2", run).depth_paths) == NUM_VIEWS
