"""The evaluation panel: configuration, per-scene metrics against hand-computed values, tables, JSON, CLI."""

import json

import pytest
import torch

from mvsblocks.apps.cli import main
from mvsblocks.apps.panel import PanelConfig, merge_reports, panel_datasets, panel_table, run_panel, scene_metrics
from mvsblocks.metrics import reprojection_tolerance
from mvsblocks.synthetic import CONDITIONS, horizontal_rig


def _batch(gt):
    return {"depth": {"stage3": gt[None]}, "mask": {"stage3": torch.ones_like(gt, dtype=torch.bool)[None]}}


def test_config_refuses_bad_values():
    with pytest.raises(ValueError, match="`conditions` must be one of"):
        PanelConfig(conditions=("sunny",))
    with pytest.raises(ValueError, match="`baselines` must be one of"):
        PanelConfig(baselines=("sgm",))
    with pytest.raises(ValueError, match="nothing to evaluate"):
        PanelConfig(weights=(), baselines=())
    with pytest.raises(ValueError, match="`height` must be a multiple of 32"):
        PanelConfig(height=100)
    with pytest.raises(ValueError, match="`scenes`"):
        PanelConfig(scenes=0)
    assert PanelConfig().conditions == tuple(CONDITIONS)


def test_datasets_are_held_out_and_stereo_has_two_views():
    data = panel_datasets(PanelConfig(scenes=2, height=64, width=96))
    assert set(data) == set(CONDITIONS)
    assert all(d.split == "heldout" for d in data.values())
    assert data["stereo"].num_views == 2 and data["mixed"].num_views == 3
    seeds = {d.seed for d in data.values()}
    assert len(seeds) == len(data) and not seeds & {0, 1}  # one seed per condition, not training's


def test_scene_metrics_on_hand_made_depths():
    K, E = horizontal_rig(2, 4, 6, focal=100.0, baseline=10.0)
    gt = torch.full((4, 6), 500.0)  # tolerance z^2 / (f b) = 250 mm per pixel of disparity
    tolerance = reprojection_tolerance(gt, K, E)
    assert torch.allclose(tolerance, torch.full_like(tolerance, 250.0))
    perfect = scene_metrics(gt[None], _batch(gt), tolerance)
    assert perfect == {"relative_mae": 0.0, "mae": 0.0, "bad_1": 0.0, "bad_2": 0.0}
    off = gt.clone()
    off[0, :3] += 300.0  # 3 pixels beyond 1 px, within 2 px
    off[1, 0] += 600.0  # beyond 2 px
    off[2, 0] = float("nan")  # a non-finite prediction is bad at every threshold
    record = scene_metrics(off[None], _batch(gt), tolerance)
    assert record["bad_1"] == pytest.approx(5 / 24) and record["bad_2"] == pytest.approx(2 / 24)
    assert record["relative_mae"] == float("inf")


def test_table_marks_the_best_and_skips_methods_without_the_metric():
    report = {
        "methods": ["net", "sweep"],
        "conditions": {
            "stereo": {"net": {"bad_1": 0.2, "stage1_coverage": 0.9}, "sweep": {"bad_1": 0.4}},
            "noise": {"net": {"bad_1": 0.5, "stage1_coverage": 0.7}, "sweep": {"bad_1": 0.3}},
        },
    }
    table = panel_table(report, "bad_1").splitlines()
    assert table[2] == "| stereo | **20.0** | 40.0 |" and table[3] == "| noise | 50.0 | **30.0** |"
    coverage = panel_table(report, "stage1_coverage")
    assert "sweep" not in coverage and "90.0" in coverage
    with pytest.raises(ValueError, match="`metric` must be one of"):
        panel_table(report, "speed")
    baselines_only = {
        "methods": ["sweep"],
        "conditions": {c: {"sweep": r["sweep"]} for c, r in report["conditions"].items()},
    }
    assert panel_table(baselines_only, "stage1_coverage") == ""


def test_run_writes_json_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "panel.json"
    config = PanelConfig(
        weights=("synthetic-v1",),
        baselines=("plane-sweep",),
        conditions=("stereo",),
        scenes=1,
        height=64,
        width=96,
        num_depth=32,
        out=str(out),
    )
    report = run_panel(config)
    stored = json.loads(out.read_text())
    assert stored["methods"] == ["DDRNet synthetic-v1", "plane-sweep"] == report["methods"]
    row = stored["conditions"]["stereo"]
    assert 0.0 <= row["plane-sweep"]["bad_2"] <= row["plane-sweep"]["bad_1"] <= 1.0
    assert 0.0 <= row["DDRNet synthetic-v1"]["stage2_coverage"] <= 1.0
    with pytest.raises(FileExistsError, match="--force|force"):
        run_panel(config)
    before = out.read_text()
    assert json.loads(before)["conditions"] == stored["conditions"]  # untouched by the refused run


def test_cli_names_the_flag(capsys):
    assert main(["panel", "--conditions", "stereo", "--scenes", "0"]) == 2
    assert "--scenes" in capsys.readouterr().err


def test_merge_needs_the_same_scenes_and_distinct_methods():
    def report(seed, method, value):
        config = {"seed": seed, "scenes": 2, "weights": [], "baselines": [method]}
        return {"config": config, "methods": [method], "conditions": {"stereo": {method: {"bad_1": value}}}}

    merged = merge_reports(report(1, "a", 0.5), report(1, "b", 0.25))
    assert merged["conditions"] == {"stereo": {"a": {"bad_1": 0.5}, "b": {"bad_1": 0.25}}}
    assert merged["config"]["baselines"] == ["a", "b"]
    with pytest.raises(ValueError, match="differ in `seed`"):
        merge_reports(report(1, "a", 0.5), report(2, "b", 0.25))
    with pytest.raises(ValueError, match="more than one"):
        merge_reports(report(1, "a", 0.5), report(1, "a", 0.25))
