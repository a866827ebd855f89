"""The study's per-run metrics: an oracle model on an analytic plane, and a real fixed-range model."""

import pytest
import torch
from torch.utils.data import default_collate

from mvsblocks.apps.estimators import DepthEstimate, DepthEstimator
from mvsblocks.apps.study import EvalScene, StudyConfig, evaluate_model, study_scenes
from mvsblocks.geometry import depth_to_points
from mvsblocks.metrics import stage_range_stats
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.synthetic import Plane, SyntheticSample, horizontal_rig, render_depth, sample_to_casmvsnet

H = W = 32
DEPTH = 100.0


def _plane_scene(views=3) -> EvalScene:
    """A fronto-parallel plane at z = 100 seen by parallel cameras: every view's depth is 100 everywhere."""
    K, E = horizontal_rig(views, H, W, focal=30.0, baseline=4.0)
    depth, mask = render_depth([Plane((0, 0, DEPTH), (0, 0, -1.0))], K, E, H, W)
    assert torch.allclose(depth, torch.full_like(depth, DEPTH))
    points = depth_to_points(depth.float(), K.float(), E.float())[mask.bool()]
    depth_ms = {f"stage{k + 1}": depth[0, :: 4 // 2**k, :: 4 // 2**k].float() for k in range(3)}
    mask_ms = {key: torch.ones_like(value, dtype=torch.bool) for key, value in depth_ms.items()}
    images = torch.rand(views, 3, H, W, generator=torch.Generator().manual_seed(0))
    planes = torch.linspace(50.0, 150.0, 64)
    sample = SyntheticSample(images, K.float(), E.float(), depth_ms, mask_ms, planes, points.float(), None)
    return EvalScene(default_collate([sample_to_casmvsnet(sample)]), sample)


class _Oracle(DepthEstimator):
    """Returns the exact depth, full confidence and a range [99, 101] at every stage."""

    name, size_multiple, stage_scales, inverse_first_stage = "oracle", 4, (0.25, 0.5, 1.0), False

    def __call__(self, imgs, cameras, planes):
        out = self.forward(imgs, cameras, planes)
        return DepthEstimate(out["depth"], out["photometric_confidence"], out)

    def forward(self, imgs, cameras, planes):
        out = {}
        for k, size in enumerate((H // 4, H // 2, H)):
            hyp = torch.linspace(DEPTH - 1, DEPTH + 1, 8).view(1, 8, 1, 1).expand(1, 8, size, size)
            out[f"stage{k + 1}"] = {"hypotheses": hyp}
        out["depth"] = torch.full((1, H, W), DEPTH)
        out["photometric_confidence"] = torch.ones(1, H, W)
        return out


def test_exact_depth_scores_perfectly():
    scene = _plane_scene()
    record = evaluate_model(_Oracle(), [scene], torch.device("cpu"), max_distance=10.0)
    assert record["mae"] == pytest.approx(0.0, abs=1e-6) and record["within_tau"] == 1.0
    delta0 = 100.0 / 64
    for stage in ("stage2", "stage3"):
        assert record[f"{stage}_coverage"] == 1.0
        assert record[f"{stage}_length"] == pytest.approx(2.0)
        assert record[f"{stage}_length_d0"] == pytest.approx(2.0 / delta0)
    # every pixel that both other views see is consistent; a border a few pixels wide is seen by one only
    assert 0.8 * 3 * H * W <= record["fused_points"] < 3 * H * W
    assert record["accuracy"] == pytest.approx(0.0, abs=1e-3)  # fused points are back-projected GT pixels
    footprint = DEPTH / 30.0  # one pixel at z = 100 with f = 30
    assert 0.0 <= record["completeness"] < 0.5 * footprint  # only the border's GT points lack a fused twin


def test_a_wrong_depth_is_scored_by_its_error():
    class Off(_Oracle):
        def forward(self, imgs, cameras, planes):
            out = super().forward(imgs, cameras, planes)
            out["depth"] = out["depth"] + 50.0
            return out

    record = evaluate_model(Off(), [_plane_scene()], torch.device("cpu"), max_distance=100.0)
    assert record["mae"] == pytest.approx(50.0) and record["relative_mae"] == pytest.approx(0.5)
    tau = DEPTH**2 / (30.0 * 8.0)  # one pixel of disparity in the widest pair: z² / (f b), b = 2 × 4
    assert tau < 50.0 and record["within_tau"] == 0.0
    # every view agrees on the plane z = 150, 50 behind the truth; its points lie 50 .. √(50² + 27²) from the
    # GT points (the fused plane is wider: x spans ±16 · 150/30 against ±16 · 100/30)
    assert 50.0 <= record["accuracy"] <= 57.0


def test_no_confident_pixel_gives_no_accuracy():
    class Unsure(_Oracle):
        def forward(self, imgs, cameras, planes):
            out = super().forward(imgs, cameras, planes)
            out["photometric_confidence"] = torch.zeros(1, H, W)
            return out

    record = evaluate_model(Unsure(), [_plane_scene()], torch.device("cpu"), max_distance=10.0)
    assert record["fused_points"] == 0 and record["accuracy"] is None and record["completeness"] is None


def test_fixed_range_lengths_and_coverage_of_a_real_model():
    """CasMVSNet's unclamped fixed range is (D_k/2)·r_k·Δ0 either side: 64 Δ0 at stage 2, 8 Δ0 at stage 3."""
    config = StudyConfig(out="unused", eval_scenes=1, eval_height=64, eval_width=64, num_depth=64)
    (scene,) = study_scenes(config)
    torch.manual_seed(0)
    model = DDRNet(DDRNetConfig(sampler="fixed", clamp="never", refined_loss_weights=())).eval()
    record = evaluate_model(model, [scene], torch.device("cpu"), max_distance=50.0)
    assert record["stage2_length_d0"] == pytest.approx(64.0, rel=1e-4)
    assert record["stage3_length_d0"] == pytest.approx(8.0, rel=1e-4)
    batch = scene.batch
    with torch.inference_mode():
        outputs = model(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
    stats = stage_range_stats(outputs, batch["depth"], batch["mask"])  # the library's own range metric
    for stage in ("stage2", "stage3"):
        assert record[f"{stage}_coverage"] == pytest.approx(stats[stage].coverage, abs=1e-6)
        assert record[f"{stage}_length"] == pytest.approx(stats[stage].mean_length, rel=1e-5)
    gt, mask = batch["depth"]["stage3"][0], batch["mask"]["stage3"][0].bool()
    mae = (outputs["depth"][0] - gt).abs()[mask & (gt > 0)].mean()
    assert record["mae"] == pytest.approx(float(mae), rel=1e-5)
    assert record["fused_points"] >= 0 and 0.0 <= record["within_tau"] <= 1.0
