"""Tables, claims, figures and the generated doc section of a hand-made study report."""

import statistics

import pytest

from mvsblocks.apps.study import aggregate_runs
from mvsblocks.apps.study.aggregate import CURVE_FACTORS, LENGTH_BINS, coverage_at_length
from mvsblocks.apps.study.report import (
    PAPER,
    claim_rows,
    equal_length_rows,
    format_stat,
    study_tables,
    update_doc,
    write_figures,
)


def _metrics(length3, coverage3, mae):
    bins = len(LENGTH_BINS) - 1
    curve = {"factor": list(CURVE_FACTORS), "length": [f * length3 for f in CURVE_FACTORS]}
    curve["coverage"] = [min(1.0, coverage3 * f) for f in CURVE_FACTORS]
    record = {"mae": mae, "relative_mae": mae / 1000, "within_tau": 0.5, "accuracy": 3.0, "completeness": None}
    record["fused_points"] = 100
    for stage, length, coverage in (("stage2", 8 * length3, 0.9), ("stage3", length3, coverage3)):
        record |= {f"{stage}_length": 2.65 * length, f"{stage}_length_d0": length, f"{stage}_coverage": coverage}
        record |= {f"{stage}_histogram": [1.0 / bins] * bins, f"{stage}_curve": curve}
    return record


def _report():
    runs = {"fixed": [(8.0, 0.84, 10.0), (8.0, 0.86, 12.0)], "rem-clamp": [(6.0, 0.80, 9.0), (6.2, 0.81, 9.5)]}
    variants = {}
    for name, values in runs.items():
        records = [{"metrics": _metrics(*v), "train_s": 60.0} for v in values]
        summary = aggregate_runs([r["metrics"] for r in records]) | {"train_s": {"mean": 60.0, "std": 0.0, "n": 2}}
        variants[name] = {"label": name.upper(), "runs": records, "summary": summary}
    config = {"seeds": [0, 1], "steps": 10, "batch_size": 2, "height": 64, "width": 64, "views": 3}
    config |= {"eval_height": 64, "eval_width": 96}
    return {
        "command": "mvsblocks study --out s",
        "config": config,
        "scenes": 2,
        "device": "cpu",
        "variants": variants,
        "timing": {"fixed": {"time_s": 0.5, "peak_mib": 120.0}, "rem-clamp": {"time_s": 0.45, "peak_mib": 110.0}},
        "duration_s": {"train": 240.0, "eval": 30.0},
    }


def test_format_stat():
    assert format_stat({"mean": 0.5, "std": 0.25, "n": 2}, 100, 1) == "50.0 ± 25.0"
    assert format_stat({"mean": None, "std": None, "n": 0}) == "n/a"


def test_tables_show_means_spreads_and_the_paper():
    text = study_tables(_report())
    assert "| FIXED | 64.0 ± 0.0 | 90.0 ± 0.0 | 8.00 ± 0.00 | 85.0 ± 1.4 |" in text
    paper = PAPER["fixed"]
    assert f"{paper['stage3_length'] / 2.65:.1f}, {paper['stage3_coverage'] * 100:.1f}" in text  # 8.0, 84.4
    assert "| REM-CLAMP | 9.2 ± 0.4 |" in text  # MAE
    assert "n/a" in text  # completeness had no value
    assert "2 seeds × 10 steps" in text and "training 4.0 min" in text


def test_claims_compare_means_against_their_standard_error():
    rows = {(r["claim"], r["metric"]): r for r in claim_rows(_report())}
    shorter = rows[("REM + clamp's stage-3 range is shorter than the fixed one", "stage3_length_d0")]
    assert shorter["delta"] == pytest.approx(6.1 - 8.0) and shorter["exceeds"]
    coverage = rows[("... at about the same stage-3 coverage", "stage3_coverage")]
    assert coverage["delta"] == pytest.approx(0.805 - 0.85)
    assert not any(r["a"] == "rem" for r in rows.values())  # variants that were not run are left out


def test_figures_and_doc_section(tmp_path):
    paths = write_figures(_report(), tmp_path / "figures")
    assert [p.name for p in paths] == ["range_histograms.png", "coverage_curves.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    doc = tmp_path / "study.md"
    doc.write_text("# Study\n\nintro\n\n<!-- study:begin -->\nold\n<!-- study:end -->\n\nafter\n")
    update_doc(_report(), doc)
    text = doc.read_text()
    assert "old" not in text and text.startswith("# Study\n\nintro") and text.endswith("after\n")
    assert "| FIXED |" in text
    update_doc(_report(), doc)
    assert doc.read_text() == text  # idempotent
    (tmp_path / "plain.md").write_text("no markers")
    with pytest.raises(ValueError, match="no <!-- study:begin -->"):
        update_doc(_report(), tmp_path / "plain.md")


def test_equal_length_rows_read_the_reference_curves_at_the_variants_length():
    report = _report()
    rows = {r["metric"]: r for r in equal_length_rows(report)}
    # the fixed runs' curves cover min(1, c · f) at length 8 f; rem-clamp's mean stage-3 length is 6.1
    factor = 6.1 / 8.0
    expected = statistics.fmean(
        coverage_at_length(run["metrics"]["stage3_curve"], 6.1) for run in report["variants"]["fixed"]["runs"]
    )
    assert expected == pytest.approx(statistics.fmean([0.84 * factor, 0.86 * factor]), rel=0.05)
    assert rows["stage3_coverage"]["delta"] == pytest.approx(0.805 - expected)
    assert equal_length_rows({"variants": {"rem": report["variants"]["rem-clamp"]}}) == []
