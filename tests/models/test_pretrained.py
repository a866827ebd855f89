"""The weights shipped in the package load in one line and beat the untrained net and a plane sweep.

``synthetic-v1`` is checked on the classic scenes it was trained for; ``synthetic`` (the alias of the newest
version, ``synthetic-v2``) on held-out realistic scenes, against ``synthetic-v1`` and the no-learning plane sweep.
"""

import hashlib
import re
from pathlib import Path

import pytest
import torch

import mvsblocks
from mvsblocks.apps.panel import PanelConfig, run_panel
from mvsblocks.baselines import plane_sweep
from mvsblocks.geometry import casmvsnet_projection_matrices
from mvsblocks.metrics import depth_errors
from mvsblocks.models import DDRNet, DDRNetConfig, shipped_weights
from mvsblocks.models.ddrnet import resolve_weights
from mvsblocks.synthetic import SyntheticMVSDataset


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


WEIGHTS = Path(mvsblocks.__file__).parent / "weights"


def _versioned_files() -> dict[str, int]:
    """``{file stem: version}`` of the shipped files, read from the folder (the oracle for the names)."""
    found = {p.stem: re.fullmatch(r"synthetic-v(\d+)", p.stem) for p in WEIGHTS.glob("*.pt")}
    assert all(found.values()), f"every shipped file has a versioned name: {sorted(found)}"
    return {stem: int(match[1]) for stem, match in found.items()}


def test_every_file_is_versioned_and_every_versioned_name_loads():
    versions = _versioned_files()
    assert {"synthetic-v1", "synthetic-v2"} <= set(versions)
    assert set(shipped_weights()) == {*versions, "synthetic"}  # the alias is listed too
    digests = set()
    for name in versions:
        assert resolve_weights(name) == name
        model = DDRNet.pretrained(name)
        assert isinstance(model.config, DDRNetConfig) and not model.training
        assert all(bool(torch.isfinite(t).all()) for t in model.state_dict().values() if t.is_floating_point())
        digests.add(hashlib.sha256((WEIGHTS / f"{name}.pt").read_bytes()).hexdigest())
    assert len(digests) == len(versions), "two shipped files hold the same bytes"


def test_the_alias_loads_the_same_tensors_as_the_newest_version():
    versions = _versioned_files()
    newest = max(versions, key=versions.get)
    assert resolve_weights("synthetic") == newest
    alias, pinned = DDRNet.pretrained("synthetic"), DDRNet.pretrained(newest)
    assert alias.config == pinned.config
    a, b = alias.state_dict(), pinned.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    older = DDRNet.pretrained(min(versions, key=versions.get)).state_dict()
    assert not all(torch.equal(a[k], older[k]) for k in a)  # so the comparison above can fail


def test_unknown_weights_name_lists_the_available_ones():
    with pytest.raises(ValueError, match=r"'imagenet'; available: \['synthetic', 'synthetic-v1', 'synthetic-v2'\]"):
        DDRNet.pretrained("imagenet")
    with pytest.raises(ValueError, match=r"available: .*'synthetic-v2'"):
        resolve_weights("synthetic.pt")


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
