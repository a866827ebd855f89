"""The examples run at toy size."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_casmvsnet_loss_dropin_example_runs():
    script = ROOT / "examples" / "casmvsnet_loss_dropin.py"
    result = subprocess.run(
        [sys.executable, str(script), "--steps", "3", "--height", "32", "--width", "64"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stdout.splitlines() if line.startswith("step")]
    assert len(lines) == 3
    assert all("nan" not in line for line in lines)


def test_realistic_figures_at_toy_size(tmp_path):
    metrics = tmp_path / "metrics.jsonl"
    record = {"epoch": 0, "train_loss": 2.0, "val_loss": 3.0, "within_1": 0.5, "within_4": 0.8, "stage2_coverage": 0.9}
    metrics.write_text(json.dumps(record) + "\n" + json.dumps({**record, "epoch": 1, "val_loss": 2.5}) + "\n")
    script = ROOT / "examples" / "realistic_figures.py"
    args = ["--out", str(tmp_path), "--metrics", str(metrics), "--height", "64", "--width", "96"]
    subprocess.run([sys.executable, str(script), *args], check=True, capture_output=True, timeout=300)
    assert (tmp_path / "realistic_scenes.jpg").stat().st_size > 0
    assert (tmp_path / "realistic_training.png").stat().st_size > 0
