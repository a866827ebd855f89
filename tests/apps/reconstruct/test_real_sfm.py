"""The whole user path on real SfM: JPEG photos of a held-out scene -> pycolmap -> default ``reconstruct``.

The photos carry only what a camera writes (pixels and the EXIF 35 mm focal length); pycolmap finds the
cameras and the sparse points, ``reconstruct PHOTOS --out DIR`` runs with its defaults, and the cloud is
scored against the exact geometry after the similarity fitted to the camera centres and axes.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mvsblocks.apps.panel.sfm_check import make_photo_scene, score_reconstruction, write_photos, write_true_scan
from mvsblocks.apps.reconstruct import reconstruct
from mvsblocks.apps.reconstruct.alignment import align_extrinsics, camera_centres, fit_camera_similarity


def test_alignment_recovers_a_similarity_of_a_straight_rig():
    E = np.repeat(np.eye(4)[None], 4, axis=0)
    E[:, 0, 3] = -np.arange(4.0)  # collinear centres: the centres alone leave a roll free
    angle = math.radians(30)
    R = np.array([[1, 0, 0], [0, math.cos(angle), -math.sin(angle)], [0, math.sin(angle), math.cos(angle)]])
    from mvsblocks.apps.reconstruct.alignment import Similarity

    truth = align_extrinsics(E, Similarity(2.5, R, np.array([1.0, -2.0, 3.0]), 0.0))
    fit = fit_camera_similarity(E, truth)
    assert fit.scale == pytest.approx(2.5) and np.allclose(fit.rotation, R) and fit.rms < 1e-9
    np.testing.assert_allclose(camera_centres(align_extrinsics(E, fit)), camera_centres(truth), atol=1e-9)


def test_two_views_give_a_cloud_with_the_defaults(tmp_path):
    sample = make_photo_scene(1, 2, 288, 384)  # two photos with their true cameras (SfM: see the next test)
    result = reconstruct(write_true_scan(sample, tmp_path / "scan"), tmp_path / "out")
    assert len(result.depth_paths) == 2 and result.num_points > 1000
    report = json.loads((tmp_path / "out" / "reconstruct.json").read_text())["report"]
    assert report["fusion"]["required_views"] == [1]
    assert score_reconstruction(tmp_path / "out", sample)["accuracy"] < 20.0  # mm


@pytest.mark.slow  # about a minute and a half on 2 cores; CI runs the slow set (python -m pytest -q -m slow)
def test_photos_to_cloud_with_defaults(tmp_path):
    views = 8
    sample = make_photo_scene(1, views, 288, 384)
    photos = write_photos(sample, tmp_path / "photos")
    result = reconstruct(photos, tmp_path / "out")
    manifest = json.loads((tmp_path / "out" / "reconstruct.json").read_text())
    assert (tmp_path / "out" / "sfm" / "sparse" / "0" / "images.bin").is_file()  # the model, for a rerun
    assert len(result.depth_paths) == views and result.num_points > 0
    assert manifest["report"]["fusion"]["required_views"] == [min(3, views - 1)]
    score = score_reconstruction(tmp_path / "out", sample)
    distance = float(sample.depth_ms["stage3"][sample.mask_ms["stage3"]].median())
    assert score["points"] == result.num_points and score["views"] == views
    assert score["centre_rms"] < 0.05 * distance  # SfM found the rig (aligned on centres and axes)
    assert np.isfinite(score["accuracy"]) and score["accuracy"] < 0.05 * distance  # fused points on the surface
    again = reconstruct(photos, tmp_path / "out")  # resumes: SfM and depth maps reused
    assert again.skipped_views == views and again.num_points == result.num_points
