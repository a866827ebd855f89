"""stage_range_stats: every stage's searched range [min_D, max_D] against the GT, via range_stats."""

import pytest
import torch

from mvsblocks.metrics import RangeStats, range_stats, stage_range_stats
from mvsblocks.models.outputs import DDRNetOutput, StageOutput


def _stage(hypotheses):
    B, _, H, W = hypotheses.shape
    t = torch.zeros(B, H, W)
    return StageOutput(t, t, torch.softmax(hypotheses, dim=1), hypotheses)


def test_per_stage_coverage_and_length_by_hand():
    # stage 1: planes 10..20 everywhere (1 x 2); stage 2 (2 x 2): per-pixel ranges of length 2 around 12, 15, 30, 31
    stage1 = torch.linspace(10, 20, 4).view(1, 4, 1, 1).expand(1, 4, 1, 2)
    centres = torch.tensor([[12.0, 15.0], [30.0, 31.0]]).view(1, 1, 2, 2)
    stage2 = centres + torch.tensor([1.0, -1.0, 0.0]).view(1, 3, 1, 1)  # unsorted on purpose
    out = DDRNetOutput((_stage(stage1), _stage(stage2)))
    gt = {"stage1": torch.tensor([[[15.0, 25.0]]]), "stage2": torch.tensor([[[12.5, 17.0], [30.0, 0.0]]])}
    mask = {"stage1": torch.ones(1, 1, 2), "stage2": torch.ones(1, 2, 2)}
    stats = stage_range_stats(out, gt, mask)
    assert list(stats) == ["stage1", "stage2"]
    assert stats["stage1"] == RangeStats(0.5, 10.0, 2, 0, 10.0)
    assert stats["stage2"].coverage == pytest.approx(2 / 3)  # 12.5 and 30 covered, 17 not; GT 0 is invalid
    assert stats["stage2"].mean_length == pytest.approx(2.0) and stats["stage2"].count == 3


def test_it_reuses_range_stats_and_accepts_the_official_dicts():
    hyp = torch.rand(2, 5, 3, 4) * 10
    gt, mask = torch.rand(2, 3, 4) * 10, torch.rand(2, 3, 4) > 0.3
    official = {"stage1": {"depth_values": hyp, "depth": gt}}
    expected = range_stats(hyp.amin(1), hyp.amax(1), gt, mask)
    assert stage_range_stats(official, {"stage1": gt}, {"stage1": mask})["stage1"] == expected
    shared = {"stage1": {"depth_values": torch.tensor([[4.0, 6.0]]).expand(2, 2)}}
    assert stage_range_stats(shared, {"stage1": gt}, {"stage1": mask})["stage1"].mean_length == 2.0


def test_errors_name_what_is_wrong():
    out = DDRNetOutput((_stage(torch.rand(1, 3, 2, 2)),))
    with pytest.raises(KeyError, match="need an entry 'stage1'"):
        stage_range_stats(out, {}, {})
    with pytest.raises(ValueError, match="do not match the ground truth"):
        stage_range_stats(out, {"stage1": torch.ones(1, 4, 4)}, {"stage1": torch.ones(1, 4, 4)})
    with pytest.raises(ValueError, match="no 'stage1'"):
        stage_range_stats({"depth": torch.ones(1)}, {}, {})
