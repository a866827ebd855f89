"""examples/primer_figures.py runs at toy size and writes every figure docs/primer.md shows."""

import re
import subprocess
import sys
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
SIZES = {"plane_sweep": (1200, 240), "cost_slices": (768, 400), "coarse_to_fine": (1040, 264), "pipeline": (960, 288)}


def test_the_primer_figures_at_toy_size(tmp_path):
    script = ROOT / "examples" / "primer_figures.py"
    args = ["--out", str(tmp_path), "--height", "64", "--width", "96"]
    result = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    written = {Path(line).stem for line in result.stdout.splitlines() if line.endswith(".png")}
    assert written == set(SIZES)
    for name, size in SIZES.items():
        with Image.open(tmp_path / f"{name}.png") as image:
            assert image.size == size, name  # figsize × 80 dpi
            assert len(image.getcolors(256) or []) > 8, name  # drawn, not blank


def test_the_primer_shows_the_figures_the_script_writes():
    page = (ROOT / "docs" / "primer.md").read_text(encoding="utf-8")
    shown = set(re.findall(r"\]\(figures/primer/(\w+)\.png\)", page))
    assert shown == set(SIZES)
    assert all((ROOT / "docs" / "figures" / "primer" / f"{name}.png").is_file() for name in SIZES)
