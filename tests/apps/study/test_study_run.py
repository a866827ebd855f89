"""``mvsblocks study`` end to end at toy size: the folder, the report, resuming, refusals."""

import json
import statistics

import pytest

from mvsblocks.apps.cli import main
from mvsblocks.apps.study import StudyConfig, run_study

TOY = ["--steps", "2", "--epochs", "1", "--seeds", "0", "1", "--variants", "fixed", "rem", "--eval-scenes", "1"]
TOY += ["--height", "64", "--width", "64", "--eval-height", "64", "--eval-width", "64", "--num-depth", "64"]
TOY += ["--timing-repeats", "1"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study") / "toy"
    assert main(["study", "--out", str(root), *TOY]) == 0
    return root


def _report(root):
    return json.loads((root / "study.json").read_text())


def test_folder_holds_runs_results_report_and_figures(study):
    for name in ("fixed-seed0", "fixed-seed1", "rem-seed0", "rem-seed1"):
        assert (study / "runs" / name / "config.json").is_file()
        assert (study / "results" / f"{name}.json").is_file()
    assert (study / "figures" / "range_histograms.png").stat().st_size > 1000
    assert (study / "figures" / "coverage_curves.png").stat().st_size > 1000
    tables = (study / "tables.md").read_text()
    assert "CasMVSNet fixed" in tables and "REM, β=(0,0)" in tables and "± " in tables


def test_report_aggregates_the_runs(study):
    report = _report(study)
    assert report["command"].startswith(f"mvsblocks study --out {study}")
    assert set(report["variants"]) == {"fixed", "rem"} and set(report["timing"]) == {"fixed", "rem"}
    for variant in report["variants"].values():
        runs, summary = variant["runs"], variant["summary"]
        assert [r["seed"] for r in runs] == [0, 1] and all(r["steps"] == 2 for r in runs)
        for metric in ("mae", "stage3_coverage", "stage2_length_d0", "within_tau"):
            values = [r["metrics"][metric] for r in runs]
            assert summary[metric]["mean"] == pytest.approx(statistics.fmean(values))
            assert summary[metric]["std"] == pytest.approx(statistics.stdev(values))
        assert runs[0]["metrics"]["mae"] != runs[1]["metrics"]["mae"]  # the seed matters
    assert report["timing"]["fixed"]["time_s"] > 0 and report["timing"]["rem"]["peak_mib"] >= 0


def test_existing_report_needs_force_and_other_options_are_refused(study, capsys):
    assert main(["study", "--out", str(study), *TOY]) == 2
    assert "study.json exists" in capsys.readouterr().err
    changed = [*TOY]
    changed[1] = "4"  # --steps
    assert main(["study", "--out", str(study), "--force", *changed]) == 2
    err = capsys.readouterr().err  # a typed error about `out`, reported after its flag
    assert "--out: " in err and "`steps`: folder 2 vs now 4" in err


def test_rerun_reuses_runs_and_resumes_a_lost_result(study):
    before = _report(study)
    checkpoints = {p: p.stat().st_mtime_ns for p in (study / "runs").rglob("*.ckpt")}
    (study / "results" / "rem-seed1.json").unlink()  # as if the study had stopped after training it
    config = StudyConfig(out=str(study), force=True, steps=2, epochs=1, seeds=(0, 1), variants=("fixed", "rem"))
    config = config.replace(eval_scenes=1, height=64, width=64, eval_height=64, eval_width=64, num_depth=64)
    after = run_study(config.replace(timing_repeats=1))
    assert {p: p.stat().st_mtime_ns for p in (study / "runs").rglob("*.ckpt")} == checkpoints  # nothing retrained
    for name in ("fixed", "rem"):
        assert after["variants"][name]["runs"][1]["metrics"] == before["variants"][name]["runs"][1]["metrics"]
    subset = run_study(config.replace(variants=("rem",), seeds=(1,)))  # run-local options may change
    assert list(subset["variants"]) == ["rem"] and len(subset["variants"]["rem"]["runs"]) == 1


def test_a_foreign_folder_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="without a study's config.json"):
        run_study(StudyConfig(out=str(tmp_path)))
    with pytest.raises(ValueError, match="`out` must name the study folder"):
        run_study(StudyConfig())
