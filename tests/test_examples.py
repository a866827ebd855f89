"""The examples run at toy size."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run_example(name: str, *args: str) -> subprocess.CompletedProcess:
    """Run ``examples/<name>`` with ``args``; fail with its error output when it exits non-zero."""
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / name), *args], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    return result


def test_casmvsnet_loss_dropin_example_runs():
    result = _run_example("casmvsnet_loss_dropin.py", "--steps", "3", "--height", "32", "--width", "64")
    lines = [line for line in result.stdout.splitlines() if line.startswith("step")]
    assert len(lines) == 3
    assert all("nan" not in line for line in lines)


def test_realistic_figures_at_toy_size(tmp_path):
    metrics = tmp_path / "metrics.jsonl"
    record = {"epoch": 0, "train_loss": 2.0, "val_loss": 3.0, "mae": 4.0}
    record.update({"within_1": 0.5, "within_4": 0.8, "stage2_coverage": 0.9})
    metrics.write_text(json.dumps(record) + "\n" + json.dumps({**record, "epoch": 1, "val_loss": 2.5}) + "\n")
    other = tmp_path / "other.jsonl"  # a run whose last record has no validation (skipped in the curves)
    other.write_text(json.dumps({**record, "mae": 3.0}) + "\n" + json.dumps({"epoch": 1, "step": 3}) + "\n")
    script = ROOT / "examples" / "realistic_figures.py"
    args = ["--out", str(tmp_path), "--metrics", str(metrics), "--height", "64", "--width", "96"]
    args += ["--compare", str(metrics), str(other)]
    subprocess.run([sys.executable, str(script), *args], check=True, capture_output=True, timeout=300)
    assert (tmp_path / "realistic_scenes.jpg").stat().st_size > 0
    assert (tmp_path / "realistic_training.png").stat().st_size > 0
    assert (tmp_path / "realistic_compare.png").stat().st_size > 0


def test_rem_in_your_net_example_trains_and_reports_coverage():
    result = _run_example("rem_in_your_net.py", "--steps", "3", "--height", "32", "--width", "64")
    losses = [float(m.group(1)) for m in re.finditer(r"^step \d+: loss (\S+)", result.stdout, re.M)]
    assert len(losses) == 3, result.stdout
    assert all(math.isfinite(loss) and loss > 0 for loss in losses), losses
    found = re.search(r"stage-2 range coverage (\S+) \(mean length (\S+), (\d+) pixels\)", result.stdout)
    assert found is not None, result.stdout
    coverage, length, count = float(found.group(1)), float(found.group(2)), int(found.group(3))
    assert 0.0 <= coverage <= 1.0
    assert count > 0
    # λC with C in [0.5, 1) and the official λ is a finite, non-empty range (never the whole sweep here)
    assert 0.0 < length < math.inf


def test_plane_sweep_from_scratch_recovers_the_analytic_depth(tmp_path):
    figure = tmp_path / "sweep.png"
    args = ["--height", "64", "--width", "96", "--planes", "48", "--out", str(figure)]
    out = _run_example("plane_sweep_from_scratch.py", *args).stdout
    spacing = float(re.search(r"plane spacing (\S+);", out).group(1))
    # the hand-built variance of homography_warp equals the library's cost_volume
    assert float(re.search(r"max \|diff\| (\S+)", out).group(1)) < 1e-4
    in_frame = out[out.index("in frame:") :]
    row = r"(winner-take-all|soft-argmin)\s+MAE\s+\S+\s+median\s+(\S+)\s+(\S+)% within 1 plane\(s\),\s+(\S+)%"
    rows = {
        m.group(1): (float(m.group(2)), float(m.group(3)) / 100, float(m.group(4)) / 100)
        for m in re.finditer(row, in_frame)
    }
    assert set(rows) == {"winner-take-all", "soft-argmin"}, out
    # a correct warp puts the median pixel within a plane of the exact depth; a transposed rotation or
    # reversed views (measured: median > 12 spacings, < 15 % within 2 planes) are far from it
    for name, (median, within1, within2) in rows.items():
        assert median < spacing, (name, median, spacing)
        assert within2 > 0.6, (name, within2)
        assert within1 <= within2
    assert figure.stat().st_size > 0


def test_reconstruct_colmap_example_fuses_an_accurate_cloud(tmp_path):
    from mvsblocks.io import read_ply

    out_dir = tmp_path / "run"
    args = ["--out", str(out_dir), "--height", "96", "--width", "128", "--views", "5"]
    result = _run_example("reconstruct_colmap.py", *args)
    assert (out_dir / "colmap" / "sparse" / "points3D.txt").is_file()
    ply = out_dir / "reconstruction" / "fused.ply"
    num_points = int(re.search(r"(\d+) fused points", result.stdout).group(1))
    assert len(read_ply(ply).points) == num_points > 1000
    found = re.search(r"accuracy (\S+)\s+completeness (\S+).*?mm; (\d+)/(\d+) fused", result.stdout)
    accuracy, completeness = float(found.group(1)), float(found.group(2))
    inliers, evaluated = int(found.group(3)), int(found.group(4))
    # mm, with a pixel footprint of about 2.2 mm; a wrong pose convention gives ~11 mm and < 50 % inliers
    assert accuracy < 2.0 and completeness < 5.0, result.stdout
    assert inliers > 0.95 * evaluated
    assert (out_dir / "cloud_preview.png").read_bytes()[:4] == b"\x89PNG"
    script = str(ROOT / "examples" / "reconstruct_colmap.py")
    again = subprocess.run([sys.executable, script, *args], capture_output=True, text=True, timeout=300)
    assert again.returncode != 0 and "--force" in again.stderr


def test_block_figures_script_draws_every_figure(tmp_path):
    _run_example("block_figures.py", "--out", str(tmp_path))
    names = {"homography", "cost_volume", "soft_argmin", "rem", "ranges", "clamp_loss", "ddrnet"}
    assert {p.stem for p in tmp_path.glob("*.png")} == names
    for path in tmp_path.glob("*.png"):
        assert path.read_bytes()[:4] == b"\x89PNG" and (ROOT / "docs" / "figures" / "blocks" / path.name).is_file()
