import pytest
import torch
from torch import nn

from mvsblocks.geometry import Cameras, cameras_to_casmvsnet
from mvsblocks.losses import refined_depths
from mvsblocks.models import DDRNet, DDRNetConfig, DDRNetOutput, StageOutput, load_official_checkpoint
from tests.models._toy import toy_inputs


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return DDRNet().eval()


@pytest.mark.parametrize("V", [2, 3, 5])
def test_shapes_for_view_counts(model, V):
    imgs, cams, dv = toy_inputs(V=V)
    with torch.no_grad():
        out = model(imgs, cams, dv)
    assert isinstance(out, DDRNetOutput) and len(out.stages) == 3
    for k, (D, s) in enumerate(zip((48, 32, 8), (16, 32, 64))):
        stage = out[f"stage{k + 1}"]
        assert isinstance(stage, StageOutput)
        assert stage.depth.shape == stage.photometric_confidence.shape == (1, s, s)
        assert stage.probability.shape == stage.hypotheses.shape == (1, D, s, s)
        assert torch.allclose(stage.probability.sum(1), torch.ones(1, s, s), atol=1e-5)
    assert out["stage1"]["uncertainty"].shape == (1, 16, 16) and out["stage3"].uncertainty is None
    # each stage carries the range it sampled, at the previous stage's resolution
    assert out["stage1"].range_lo is None and out["stage2"]["range_lo"].shape == (1, 16, 16)
    assert out["stage3"]["range_hi"].shape == (1, 32, 32)
    assert [None if r is None else tuple(r.shape) for r in refined_depths(out)] == [(1, 16, 16), (1, 32, 32), None]
    assert out["depth"].shape == (1, 64, 64)


def test_batch_items_with_different_ranges_equal_single_runs(model):
    imgs, cams, dv = toy_inputs(B=2, depth_offsets=[0.0, 150.0])
    with torch.no_grad():
        both = model(imgs, cams, dv)
        for b in range(2):
            single = model(
                imgs[b : b + 1], Cameras(cams.intrinsics[b : b + 1], cams.extrinsics[b : b + 1]), dv[b : b + 1]
            )
            for k in range(3):
                assert torch.allclose(both.stages[k].depth[b], single.stages[k].depth[0], atol=1e-3)
                assert torch.allclose(both.stages[k].hypotheses[b], single.stages[k].hypotheses[0], atol=1e-3)
    # clamp="always": every stage's hypotheses stay inside the item's own scene range
    for k in range(3):
        hyp = both.stages[k].hypotheses
        for b in range(2):
            assert hyp[b].min() >= dv[b, 0] - 1e-3 and hyp[b].max() <= dv[b, -1] + 1e-3


def test_casmvsnet_call_form_equals_cameras(model):
    imgs, cams, dv = toy_inputs()
    with torch.no_grad():
        a = model(imgs, cams, dv)
        b = model(imgs, cameras_to_casmvsnet(cams), dv)
    assert torch.allclose(a.depth, b.depth)


def test_state_dict_round_trip(model):
    clone = DDRNet()
    clone.load_state_dict(model.state_dict())
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), clone.state_dict().values()))
    # the official names load too, directly or through load_official_checkpoint
    official = model.official_state_dict()
    assert any(k.startswith("REM.0.") for k in official) and any(
        k.startswith("cost_regularization.2.") for k in official
    )
    other = DDRNet()
    other.load_state_dict(official)
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), other.state_dict().values()))


def test_checkpoint_file_round_trip(model, tmp_path):
    path = tmp_path / "model_000015.ckpt"
    torch.save({"epoch": 15, "model": model.official_state_dict(), "optimizer": {}}, path)
    loaded = load_official_checkpoint(path)
    imgs, cams, dv = toy_inputs()
    with torch.no_grad():
        ref_cfg = DDRNet(DDRNetConfig.official_ddrnet()).eval()
        ref_cfg.load_state_dict(model.state_dict())
        assert torch.allclose(loaded(imgs, cams, dv).depth, ref_cfg(imgs, cams, dv).depth)


def test_checkpoint_errors(model, tmp_path):
    from mvsblocks.models import CheckpointError

    with pytest.raises(FileNotFoundError, match="nothing.ckpt"):
        load_official_checkpoint(tmp_path / "nothing.ckpt")
    (tmp_path / "junk.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a loadable torch checkpoint"):
        load_official_checkpoint(tmp_path / "junk.ckpt")
    sd = model.official_state_dict()
    sd.pop("feature.out1.weight")
    sd["feature.extra.weight"] = torch.zeros(1)
    with pytest.raises(
        CheckpointError, match=r"missing keys .*feature\.out1\.weight.*unexpected keys .*feature\.extra"
    ):
        load_official_checkpoint(sd)
    sd = model.official_state_dict()
    sd["REM.0.conv1.conv.weight"] = torch.zeros(32, 16, 5, 5)
    with pytest.raises(CheckpointError, match=r"shape mismatches .*stages\.0\.rem\.conv1\.conv\.weight"):
        load_official_checkpoint(sd)
    with pytest.raises(CheckpointError, match="not a DDR-Net/CasMVSNet model"):
        load_official_checkpoint({"linear.weight": torch.zeros(2, 2)})


@pytest.mark.parametrize("sampler", ["fixed", "variance"])
def test_baseline_samplers_have_no_rem(sampler):
    net = DDRNet(DDRNetConfig(sampler=sampler)).eval()
    assert all(s.rem is None for s in net.stages)
    imgs, cams, dv = toy_inputs()
    with torch.no_grad():
        out = net(imgs, cams, dv)
    assert out.depth.shape == (1, 64, 64) and out["stage1"].uncertainty is None


def test_two_stage_config():
    config = DDRNetConfig(
        num_hypotheses=(32, 8),
        interval_ratios=(2.0, 1.0),
        regularizer_channels=(8, 8),
        depth_loss_weights=(1.0, 2.0),
        refined_loss_weights=(3.0,),
        groups=(8, 4),
    )
    net = DDRNet(config)
    imgs, cams, dv = toy_inputs(H=32, W=48)
    with torch.no_grad():
        out = net.eval()(imgs, cams, dv)
    assert out["stage1"].depth.shape == (1, 16, 24) and out.depth.shape == (1, 32, 48)


def test_bad_inputs(model):
    imgs, cams, dv = toy_inputs()
    with pytest.raises(ValueError, match=r"multiples of 32 .* got \(H, W\)=\(48, 64\)"):
        model(imgs[..., :48, :], cams, dv)
    with pytest.raises(ValueError, match=r"`cameras` has \(B, V\)=\(1, 2\) but `imgs` has \(B, V\)=\(1, 3\)"):
        model(imgs, cams.select_views([0, 1]), dv)
    with pytest.raises(ValueError, match="strictly increasing"):
        model(imgs, cams, dv.flip(-1))
    with pytest.raises(ValueError, match=r"`proj_matrices` lacks \['stage3'\]"):
        layout = cameras_to_casmvsnet(cams)
        layout.pop("stage3")
        model(imgs, layout, dv)
    with pytest.raises(ValueError, match="V >= 2"):
        model(imgs[:, :1], cams.select_views([0]), dv)


def test_config_validation():
    with pytest.raises(ValueError, match="`sampler` must be one of"):
        DDRNetConfig(sampler="magic")
    with pytest.raises(ValueError, match="`interval_ratios` must have one entry per stage"):
        DDRNetConfig(interval_ratios=(4.0, 2.0))
    with pytest.raises(ValueError, match="multiples of 8"):
        DDRNetConfig(num_hypotheses=(48, 30, 8))
    assert DDRNetConfig(num_hypotheses=[48, 32, 8]).num_hypotheses == (48, 32, 8)
    assert DDRNetConfig.official_ddrnet().clamp_stage(1) and not DDRNetConfig.official_ddrnet().clamp_stage(2)


def test_injectable_layers_reach_the_blocks():
    from mvsblocks.nn import FeaturePyramid

    fpn = FeaturePyramid(norm_layer=lambda c: nn.GroupNorm(2, c), act_layer=nn.SiLU)
    assert isinstance(fpn.conv0[0].bn, nn.GroupNorm) and isinstance(fpn.conv1[0].act, nn.SiLU)
    assert fpn.out_channels == [32, 16, 8] and fpn.strides == [4, 2, 1]


def test_blocks_are_injected_without_subclassing():
    from mvsblocks.nn import CostRegularizer3d, FeaturePyramid
    from mvsblocks.ranges import REM

    config = DDRNetConfig(num_hypotheses=(16, 8, 8))
    made = []

    def group_norm(channels):
        return nn.GroupNorm(2, channels)

    def regularizer(in_channels, stage):
        made.append(("regularizer", in_channels, stage))
        return CostRegularizer3d(in_channels, 8, norm_layer=group_norm, act_layer=nn.SiLU)

    def rem(num_hypotheses, stage):
        made.append(("rem", num_hypotheses, stage))
        return REM(num_hypotheses, plain_last=True)

    feature = FeaturePyramid(8, norm_layer=group_norm)
    model = DDRNet(config, feature_net=feature, regularizer_factory=regularizer, rem_factory=rem).eval()
    assert model.feature is feature
    # REM k is built before regulariser k (the order of the 0.1 model, so seeded initialisations are unchanged)
    assert made == [
        ("rem", 16, 0),
        ("regularizer", 32, 0),
        ("rem", 8, 1),
        ("regularizer", 16, 1),
        ("regularizer", 8, 2),
    ]
    assert isinstance(model.stages[0].regularizer.conv0.bn, nn.GroupNorm)
    assert model.stages[2].rem is None
    # the parameter names stay those of the default model, so checkpoints of the same architecture load
    assert {k.split(".")[0] for k in model.state_dict()} == {"feature", "stages"}
    imgs, cams, dv = toy_inputs(V=2, H=32, W=32)
    with torch.no_grad():
        out = model(imgs, cams, dv)
    assert torch.isfinite(out.depth).all()  # group norm is not depth-local: the plain path ran


def test_bad_feature_nets_are_refused_clearly():
    from mvsblocks.nn import FeaturePyramid

    with pytest.raises(TypeError, match="out_channels"):
        DDRNet(feature_net=nn.Conv2d(3, 8, 3))
    with pytest.raises(ValueError, match="2 levels .* 3 stages"):
        DDRNet(feature_net=FeaturePyramid(8, num_stages=2))
