"""``mvsblocks reconstruct --method plane-sweep``: depth maps and a fused cloud with no learned weights."""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest
from tests.apps.reconstruct.scene_helpers import NUM_VIEWS, make_scene, write_eval_scan

import mvsblocks.apps.reconstruct.estimators as estimators
from mvsblocks.apps.cli import main
from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct
from mvsblocks.baselines import classical_plane_sweep
from mvsblocks.fusion import FusionConfig
from mvsblocks.io import read_pfm, read_ply
from mvsblocks.metrics import nearest_distances

SWEEP = ReconstructConfig(method="plane-sweep", num_views=3, max_size=96, device="cpu")


@pytest.fixture(scope="module")
def scene():
    return make_scene(0)


@pytest.fixture(scope="module")
def scan(scene, tmp_path_factory):
    return write_eval_scan(scene, tmp_path_factory.mktemp("scan"))


@pytest.fixture(scope="module")
def sweep_run(scan, tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:  # the plane sweep loads no network
        patch.setattr(estimators, "load_network", lambda *args: pytest.fail("the plane sweep loaded a network"))
        return reconstruct(scan, tmp_path_factory.mktemp("rec") / "out", SWEEP)


def _surface_points(scene) -> np.ndarray:
    """The exact surface seen by every view: each pixel back-projected at its exact depth."""
    points = []
    for K, E, depth in zip(scene.K, scene.E, scene.depth):
        vs, us = np.nonzero(depth > 0)
        z = depth[vs, us]
        camera = np.linalg.inv(K) @ np.stack([us * z, vs * z, z])
        world = np.linalg.inv(E) @ np.vstack([camera, np.ones(len(z))])
        points.append(world[:3].T)
    return np.concatenate(points)


def test_plane_sweep_writes_accurate_depth_maps_and_a_fused_cloud(scene, sweep_run):
    assert len(sweep_run.depth_paths) == NUM_VIEWS and sweep_run.ply.is_file()
    depth = np.stack([read_pfm(p) for p in sweep_run.depth_paths])
    assert depth.shape == scene.depth.shape
    valid = scene.depth > 0
    relative = np.abs(depth - scene.depth)[valid] / scene.depth[valid]
    assert np.median(relative) < 0.005 and (relative < 0.01).mean() > 0.7
    confidence = np.stack([read_pfm(sweep_run.out_dir / "confidence" / p.name) for p in sweep_run.depth_paths])
    assert confidence.min() >= 0.0 and confidence.max() <= 1.0
    confident = valid & (confidence > 0.8)  # the default --conf-threshold keeps the better pixels
    assert confident.mean() > 0.3
    assert np.median(np.abs(depth - scene.depth)[confident] / scene.depth[confident]) < np.median(relative)
    cloud = read_ply(sweep_run.ply)
    assert sweep_run.num_points == len(cloud.points) > 5000  # default fusion: confidence > 0.8, 3 views agree
    distances = nearest_distances(cloud.points.double(), _surface_points(scene)).numpy()
    assert np.median(distances) < 0.001 * np.median(scene.depth[valid])


def test_the_sweep_sees_the_views_and_planes_the_network_sees(scan, sweep_run, tmp_path):
    network = reconstruct(scan, tmp_path / "net", ReconstructConfig(num_views=3, max_size=96, device="cpu"))
    for name in ("cams", "images"):
        for path in sorted((network.out_dir / name).iterdir()):
            assert (sweep_run.out_dir / name / path.name).read_bytes() == path.read_bytes(), path.name
    assert (sweep_run.out_dir / "pair.txt").read_text() == (network.out_dir / "pair.txt").read_text()
    # a network run's manifest stays as it was before the plane sweep existed (earlier runs resume)
    options = json.loads((network.out_dir / "reconstruct.json").read_text())["options"]
    assert "method" not in options and not [k for k in options if k.startswith("sweep_")]
    options = json.loads((sweep_run.out_dir / "reconstruct.json").read_text())["options"]
    assert options["method"] == "plane-sweep" and options["sweep_cost"] == "census" and "checkpoint" not in options


def test_a_rerun_resumes_and_other_sweep_options_are_another_run(scan, sweep_run):
    again = reconstruct(scan, sweep_run.out_dir, SWEEP)
    assert again.skipped_views == NUM_VIEWS and again.num_points == sweep_run.num_points
    other = ReconstructConfig(**{**SWEEP.__dict__, "sweep_radius": 2})
    with pytest.raises(FileExistsError, match="--force"):
        reconstruct(scan, sweep_run.out_dir, other)


def test_cli_plane_sweep_with_zncc_and_the_checkpoint_conflict(scan, tmp_path, capsys):
    out = tmp_path / "rec"
    args = ["reconstruct", str(scan), "--out", str(out), "--max-size", "64", "--num-views", "3"]
    args += ["--method", "plane-sweep"]
    assert main([*args, "--sweep-cost", "zncc", "--sweep-aggregation", "box", "--sweep-radius", "2"]) == 0
    assert "fused points" in capsys.readouterr().out
    assert len(list((out / "depths").glob("*.pfm"))) == NUM_VIEWS and (out / "fused.ply").is_file()
    assert main([*args, "--checkpoint", "model.ckpt"]) == 2
    err = capsys.readouterr().err
    assert "--checkpoint" in err and "--method" in err
    assert main([*args, "--sweep-window", "4"]) == 2
    assert "--sweep-window: `sweep_window` must be odd" in capsys.readouterr().err


def test_config_checks_and_defaults():
    with pytest.raises(ValueError, match="`checkpoint` gives network weights, which `method` plane-sweep"):
        ReconstructConfig(method="plane-sweep", checkpoint="model.ckpt")
    with pytest.raises(ValueError, match="`method` must be one of"):
        ReconstructConfig(method="sgm")
    with pytest.raises(ValueError, match="`sweep_eps` must be a finite number > 0"):
        ReconstructConfig(sweep_eps=-1.0)
    with pytest.raises(ValueError, match="`sweep_cost` must be one of"):
        ReconstructConfig(sweep_cost="sad")
    with pytest.raises(ValueError, match="`sweep_subpixel` must be a bool"):
        ReconstructConfig(sweep_subpixel=1)
    defaults = inspect.signature(classical_plane_sweep).parameters
    for name in ("cost", "window", "aggregation", "radius", "eps", "subpixel"):
        assert getattr(ReconstructConfig(), f"sweep_{name}") == defaults[name].default, name
    assert isinstance(SWEEP.fusion, FusionConfig)
