"""write_report on a hand-made toy input: the page parses, its images exist and are PNGs, the JSON is strict."""

from __future__ import annotations

import time

import pytest
import torch

from mvsblocks.apps.report import REPORT_FILES, write_report
from tests.apps.report._folder import check_page, check_png, load_metrics
from tests.apps.report._toy import HEIGHT, WIDTH, toy_inputs

pytest.importorskip("matplotlib", reason="the report draws with matplotlib (the `cli` extra)")


def test_toy_report_is_complete_and_fast(tmp_path):
    folder = tmp_path / "r"
    folder.mkdir()
    (folder / "cloud.ply").write_bytes(b"ply")  # a file of the caller's, linked from the page
    start = time.perf_counter()
    page = write_report(folder, toy_inputs()._replace(files={"the cloud": "cloud.ply"}), title="toy")
    elapsed = time.perf_counter() - start
    assert elapsed < 30, f"a 32x48 report took {elapsed:.1f} s"
    assert page == folder / "report.html"
    assert sorted(p.name for p in folder.iterdir()) == sorted((*REPORT_FILES, "cloud.ply"))
    parsed = check_page(folder)
    assert sorted(parsed.sources) == sorted(n for n in REPORT_FILES if n.endswith(".png"))
    assert {"cloud.ply", "metrics.json", "metrics.md"} <= set(parsed.links)
    text = " ".join(parsed.text)
    for words in ("What was run", "Depth of the reference view", "Fused point cloud", "toy plane", "net <b>"):
        assert words in text
    assert check_png(folder / "cloud.png") == (4 * WIDTH + 12, 2 * HEIGHT)  # two views side by side, 2x


def test_metrics_json_is_strict_with_the_expected_keys(tmp_path):
    write_report(tmp_path, toy_inputs(with_nan=True))
    metrics = load_metrics(tmp_path)
    assert set(metrics) == {"run", "depth", "ranges", "cloud"}
    assert metrics["run"]["seed"] == 0
    sweep = metrics["depth"]["plane sweep"]
    assert sweep["mae"] is None and sweep["nonfinite"] == 1  # a NaN prediction: infinite MAE -> null
    assert set(sweep) >= {"mae", "rmse", "median", "within", "thresholds", "count"}
    assert metrics["depth"]["net <b>"]["mae"] == pytest.approx(0.1, abs=1e-4)
    assert metrics["depth"]["net <b>"]["within"] == [1.0, 1.0, 1.0]
    assert list(metrics["ranges"]) == ["stage1", "stage2", "stage3"]
    for row in metrics["ranges"].values():
        assert row["coverage"] == 1.0  # the toy ranges are centred on the truth
    assert metrics["cloud"]["fscore"] == 0.85


def test_markdown_holds_the_same_numbers(tmp_path):
    write_report(tmp_path, toy_inputs())
    text = (tmp_path / "metrics.md").read_text(encoding="utf-8")
    assert "| plane sweep | n/a |" in text  # the NaN prediction's MAE
    assert "| net <b> | 0.10 | 0.10 | 0.10 | 100.0% | 100.0% | 100.0% |" in text
    assert all(f"| stage{k} | " in text for k in (1, 2, 3)) and "85.0%" in text


def test_without_cloud_or_uncertainty(tmp_path):
    inputs = toy_inputs(with_cloud=False)
    inputs = inputs._replace(stages=[s._replace(uncertainty=None) for s in inputs.stages])
    write_report(tmp_path, inputs)
    parsed = check_page(tmp_path)
    assert "cloud.png" not in parsed.sources and "uncertainty.png" not in parsed.sources
    assert load_metrics(tmp_path)["cloud"] is None


def test_refuses_to_overwrite_and_keeps_other_files(tmp_path):
    write_report(tmp_path, toy_inputs())
    mine = tmp_path / "notes.txt"
    mine.write_text("mine")
    before = (tmp_path / "report.html").stat().st_mtime_ns
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_report(tmp_path, toy_inputs())
    assert (tmp_path / "report.html").stat().st_mtime_ns == before
    write_report(tmp_path, toy_inputs(), overwrite=True)
    assert mine.read_text() == "mine"


def test_bad_shapes_name_the_argument(tmp_path):
    inputs = toy_inputs()
    with pytest.raises(ValueError, match="`plane sweep` must have shape"):
        write_report(tmp_path, inputs._replace(depths={"plane sweep": torch.zeros(3, 3)}))
    with pytest.raises(ValueError, match="`image` must have shape"):
        write_report(tmp_path, inputs._replace(image=torch.zeros(HEIGHT, WIDTH)))
    assert not any(tmp_path.iterdir())
