"""The examples run at toy size."""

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
