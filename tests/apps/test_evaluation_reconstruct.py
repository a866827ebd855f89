"""evaluate what reconstruct writes: downscaled depth maps against full-size GT, GT clouds from GT depths,
the console summary and messages that name the CLI's flags.

Oracles: the data pipeline's own fit (``plan_image_fit`` / ``fit_map``: what a network fed at
``--max-size`` sees as GT), exact integer labels, a plane shifted by a known distance.
"""

import json

import numpy as np
import pytest
import torch

from mvsblocks import settings
from mvsblocks.apps import evaluation
from mvsblocks.apps.evaluation import EvaluateConfig, evaluate_depth_maps, run_evaluation
from mvsblocks.data.image_fit import fit_image, fit_map, plan_image_fit
from mvsblocks.geometry import depth_to_points
from mvsblocks.io import CamFile, PointCloud, read_cam, read_pfm, write_cam, write_mask, write_pfm, write_ply

H, W = 96, 128
K_GT = np.array([[100.0, 0, 63.5], [0, 100.0, 47.5], [0, 0, 1]])


def _extrinsic(x=0.0):
    E = np.eye(4)
    E[:3, 3] = [x, 0.0, 0.0]
    return E


def _labels():
    """GT depth that names its pixel: 1000 + row * W + column."""
    return 1000.0 + np.arange(H * W, dtype=np.float64).reshape(H, W)


def _gt_scene(root, depth, mask=None, views=("00000000",)):
    for view in views:
        write_pfm(root / "depths" / f"{view}.pfm", depth)
        write_cam(root / "cams" / f"{view}_cam.txt", CamFile(_extrinsic(), K_GT, 500.0, 5.0, 192))
        if mask is not None:
            write_mask(root / "masks" / f"{view}.png", mask)
    return root


def _max_size_fit(max_size=64):
    """The fit ``reconstruct --max-size`` plans (downscale, then centre-crop to multiples of 32)."""
    return plan_image_fit(
        (H, W),
        "view",
        stage_scales=(0.25, 0.5, 1.0),
        size_multiple=32,
        max_hw=(max_size, max_size),
        crop_to_multiple=True,
    )


def _prediction(root, depth, K, view="00000000", extrinsic=None):
    write_pfm(root / "depths" / f"{view}.pfm", depth)
    E = _extrinsic() if extrinsic is None else extrinsic
    write_cam(root / "cams" / f"{view}_cam.txt", CamFile(E, np.asarray(K, dtype=np.float64), 500.0, 5.0, 192))
    return root


def test_a_downscaled_cropped_reconstruction_is_scored_on_the_fitted_gt(tmp_path):
    mask = np.ones((H, W), bool)
    mask[:, :40] = False
    gt = _gt_scene(tmp_path / "scan", _labels(), mask)
    fit = _max_size_fit()
    assert fit.out_hw == (32, 64) and fit.top == 8  # 96 x 128 -> 48 x 64 -> cropped to 32 x 64
    _, K = fit_image(torch.zeros(1, H, W), torch.from_numpy(K_GT), fit)
    pred = _prediction(tmp_path / "recon", fit_map(_labels(), fit, "gt"), K.double().numpy())
    result = evaluate_depth_maps(pred, gt, thresholds=(0.5,))
    view = result["views"]["00000000"]
    assert view["mae"] == 0.0 and view["count"] == int(fit_map(mask, fit, "mask").sum())
    assert result["resampled"] == ["00000000"]
    write_pfm(pred / "depths" / "00000000.pfm", fit_map(_labels(), fit, "gt") + 1.5, overwrite=True)
    assert evaluate_depth_maps(pred, gt)["views"]["00000000"]["mae"] == pytest.approx(1.5)


def test_prediction_pixels_outside_the_gt_image_are_invalid(tmp_path):
    gt = _gt_scene(tmp_path / "scan", _labels())
    K = K_GT.copy()
    K[0, 2] += 10  # the prediction's column u sees GT column u - 10: columns 0..9 see nothing
    shifted = np.concatenate([np.zeros((H, 10)), _labels()[:, :-10]], axis=1)
    pred = _prediction(tmp_path / "recon", shifted, K)
    view = evaluate_depth_maps(pred, gt)["views"]["00000000"]
    assert view["mae"] == 0.0 and view["count"] == H * (W - 10)


def test_a_different_pose_is_refused_with_the_view_named(tmp_path):
    gt = _gt_scene(tmp_path / "scan", _labels())
    K = K_GT.copy()
    K[:2] /= 2
    pred = _prediction(tmp_path / "recon", np.ones((48, 64)), K, extrinsic=_extrinsic(5.0))
    with pytest.raises(ValueError, match="00000000: .*extrinsic"):
        evaluate_depth_maps(pred, gt)


def test_a_generated_scene_at_max_size_64(tmp_path):
    """`mvsblocks generate`'s scene, depth maps as reconstruct writes them at --max-size 64 (depths/, cams/)."""
    from mvsblocks.synthetic import write_synthetic_scenes

    (scan,) = write_synthetic_scenes(tmp_path / "gen", num_scenes=1, num_views=2, height=H, width=W, num_depth=32)
    fit = _max_size_fit()
    recon = tmp_path / "recon"
    for view in ("00000000", "00000001"):
        cam = read_cam(scan / "cams" / f"{view}_cam.txt")
        _, K = fit_image(torch.zeros(1, H, W), torch.from_numpy(cam.intrinsic), fit)
        _prediction(
            recon,
            fit_map(read_pfm(scan / "depths" / f"{view}.pfm"), fit, "gt"),
            K.double().numpy(),
            view,
            cam.extrinsic,
        )
    result = evaluate_depth_maps(recon, scan)
    assert result["pooled"]["mae"] == 0.0 and result["pooled"]["count"] > 0


def _plane_points(depth_value=650.0, shift=0.0):
    depth = torch.full((1, H, W), depth_value, dtype=torch.float64)
    points = depth_to_points(depth, torch.from_numpy(K_GT)[None], torch.from_numpy(_extrinsic())[None])[0]
    return points.reshape(-1, 3) + torch.tensor([0.0, 0.0, shift], dtype=torch.float64)


def _ply(path, points):
    points = torch.as_tensor(points, dtype=torch.float32)
    write_ply(path, PointCloud(points, torch.zeros(len(points), 3, dtype=torch.uint8)))


def test_the_gt_cloud_is_built_from_the_gt_depths_when_none_is_given(tmp_path):
    gt = _gt_scene(tmp_path / "scan", np.full((H, W), 650.0), np.ones((H, W), bool), views=("00000000", "00000001"))
    recon = tmp_path / "recon"
    _prediction(recon, np.full((H, W), 650.0), K_GT)
    _ply(recon / "fused.ply", _plane_points(shift=0.5))  # 0.5 above the plane; the pixel spacing is 6.5
    result = run_evaluation(recon, EvaluateConfig(gt_depths=str(gt)))
    cloud = result["cloud"]
    assert cloud["gt"].startswith("the GT depth maps")
    assert cloud["dtu"]["accuracy"] == pytest.approx(0.5, abs=1e-3)
    assert cloud["dtu"]["completeness"] == pytest.approx(0.5, abs=1e-3)
    assert cloud["dtu"]["num_gt"] == H * W  # the second view's identical points are thinned away
    assert json.loads((recon / "metrics.json").read_text())["cloud"]["fscore"]["tau"] == 1.0
    off = run_evaluation(recon, EvaluateConfig(gt_depths=str(gt), gt_cloud_from_depths=False, force=True))
    assert "cloud" not in off


def test_the_summary_shows_units_thresholds_and_cloud_metrics(tmp_path):
    gt = _gt_scene(tmp_path / "scan", np.full((H, W), 650.0), np.ones((H, W), bool))
    recon = tmp_path / "recon"
    _prediction(recon, np.full((H, W), 651.0), K_GT)
    _ply(recon / "fused.ply", _plane_points(shift=0.5))
    text = evaluation.evaluation_summary(
        run_evaluation(recon, EvaluateConfig(gt_depths=str(gt), thresholds=(0.5, 2.0)))
    )
    assert "scene units" in text and "0.5" in text and "2" in text
    assert "accuracy" in text and "completeness" in text and "F-score" in text and "tau 1" in text
    assert "mae 1" in text
    for line in text.splitlines():
        assert line.strip() not in ("cloud:", "depth:")


def test_the_summary_of_an_empty_cloud_says_so():
    result = {
        "reconstruction": "r",
        "output": "r/metrics.json",
        "cloud": {
            "dtu": {
                "accuracy": None,
                "completeness": None,
                "overall": None,
                "num_pred": 0,
                "num_gt": 3,
                "pred_inliers": 0,
                "gt_inliers": 0,
                "nonfinite_count": 0,
                "undefined": ["accuracy", "overall"],
            },
            "fscore": {"precision": None, "recall": 0.0, "fscore": 0.0, "tau": 1.0, "num_pred": 0, "num_gt": 3},
            "pred": "r/fused.ply",
            "gt": "g.ply",
            "settings": {"tau": 1.0, "density": 0.2, "max_distance": 20.0},
        },
    }
    text = evaluation.evaluation_summary(result)
    assert "undefined" in text and "0 points" in text


def test_messages_name_the_flags_and_the_path_typed(tmp_path, capsys):
    from mvsblocks.apps.cli import main

    gt = _gt_scene(tmp_path / "scan", np.full((H, W), 650.0))
    recon = _prediction(tmp_path / "recon", np.full((H, W), 650.0), K_GT)
    assert main(["evaluate", str(recon), "--gt-depths", str(gt)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(recon), "--gt-depths", str(gt)]) == 2
    assert "error: --force: " in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path / "nowhere"), "--gt-depths", str(gt)]) == 2
    err = capsys.readouterr().err
    assert "error: RECONSTRUCTION: " in err and str(tmp_path / "nowhere") in err
    assert main(["evaluate", str(recon), "--gt-depths", str(tmp_path / "no_gt")]) == 2
    assert "error: --gt-depths: " in capsys.readouterr().err
    with pytest.raises(FileNotFoundError):  # still a FileNotFoundError for library callers
        run_evaluation(recon, EvaluateConfig(gt_depths=str(tmp_path / "no_gt")))


def test_the_help_says_the_units():
    import dataclasses

    helps = {field.name: settings.field_help(field) for field in dataclasses.fields(EvaluateConfig)}
    for name in ("density", "tau", "max_distance", "thresholds"):
        assert "scene units" in helps[name], name
    assert "metres" in helps["density"] and "mm" in helps["density"]
