"""The weights shipped in the package load in one line and beat the untrained net and a plane sweep.

``synthetic-v1`` is checked on the classic scenes it was trained for; ``synthetic`` (the current weights) on
held-out realistic scenes, against ``synthetic-v1`` and the no-learning plane sweep.
"""

import pytest
import torch

from mvsblocks.baselines import plane_sweep
from mvsblocks.data.synthetic import SyntheticMVSDataset
from mvsblocks.geometry import casmvsnet_projection_matrices
from mvsblocks.metrics import depth_errors
from mvsblocks.models import DDRNet, DDRNetConfig, shipped_weights
from mvsblocks.panel import PanelConfig, run_panel


def test_shipped_weights_load_and_beat_the_baselines():
    model = DDRNet.pretrained("synthetic-v1")
    assert not model.training
    torch.manual_seed(0)
    untrained = DDRNet(model.config).eval()
    # held-out scenes: training used data seeds 0 (train) and 1 (validation)
    data = SyntheticMVSDataset(2, seed=11, num_views=3, height=128, width=160)
    totals = {"trained": 0.0, "untrained": 0.0, "sweep": 0.0}
    with torch.inference_mode():
        for i in range(len(data)):
            item = data[i]
            layout = {k: v[None] for k, v in item["proj_matrices"].items()}
            imgs, dv = item["imgs"][None], item["depth_values"][None]
            gt, mask = item["depth"]["stage3"][None], item["mask"]["stage3"][None]
            estimates = {
                "trained": model(imgs, layout, dv).depth,
                "untrained": untrained(imgs, layout, dv).depth,
                "sweep": plane_sweep(imgs, casmvsnet_projection_matrices(layout["stage3"]), dv, window=5),
            }
            for name, depth in estimates.items():
                totals[name] += depth_errors(depth, gt, mask).mae
    assert totals["trained"] < 0.5 * totals["untrained"]
    assert totals["trained"] < totals["sweep"]


def test_the_current_and_the_versioned_weights_are_both_shipped():
    assert {"synthetic", "synthetic-v1"} <= set(shipped_weights())
    for name in ("synthetic", "synthetic-v1"):
        model = DDRNet.pretrained(name)
        assert isinstance(model.config, DDRNetConfig) and not model.training
        assert all(bool(torch.isfinite(t).all()) for t in model.state_dict().values() if t.is_floating_point())


def test_unknown_weights_name_lists_the_available_ones():
    with pytest.raises(ValueError, match=r"available: .*'synthetic'.*'synthetic-v1'"):
        DDRNet.pretrained("imagenet")


def test_current_weights_beat_v1_and_the_plane_sweep_on_held_out_realistic_scenes():
    # two held-out scenes (seeds, textures) of two panel conditions, smaller than the panel's
    config = PanelConfig(
        weights=("synthetic", "synthetic-v1"),
        baselines=("plane-sweep",),
        conditions=("mixed", "stereo"),
        scenes=2,
        height=128,
        width=160,
    )
    report = run_panel(config)
    for metric in ("bad_1", "bad_2", "relative_mae"):
        mean = {m: sum(r[m][metric] for r in report["conditions"].values()) / 2 for m in report["methods"]}
        assert mean["DDRNet synthetic"] < min(mean["DDRNet synthetic-v1"], mean["plane-sweep"]), (metric, mean)
