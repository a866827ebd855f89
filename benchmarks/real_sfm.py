"""The user's path on photo-like scenes with exact geometry: photos -> pycolmap SfM -> default reconstruct.

For each seed, a held-out realistic synthetic scene (:mod:`mvsblocks.apps.panel.sfm_check`) is written as JPEG
photos (with the EXIF 35 mm focal length a camera writes) and reconstructed twice with the default
options: from the bare photo folder (SfM through pycolmap, ranges from the sparse points and the probe)
and from its true cameras and true depth range. Both are scored against the exact geometry after the
SfM model is aligned to the truth (similarity on the camera centres and axes). Results go to a JSON file,
one entry per scene, and a rerun skips the scenes already there.

    python benchmarks/real_sfm.py --out docs/sfm_check.json --seeds 0 1 2 3 --views 8
    python benchmarks/real_sfm.py --out docs/sfm_check.json --seeds 100 --views 2   # two-view scenes
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import tempfile
from pathlib import Path

from mvsblocks.apps.panel.sfm_check import run_check


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="JSON file of the results (extended in place)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--views", type=int, default=8)
    parser.add_argument("--height", type=int, default=288)
    parser.add_argument("--width", type=int, default=384)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    results = json.loads(args.out.read_text(encoding="utf-8")) if args.out.is_file() else {}
    for seed in args.seeds:
        key = f"seed{seed}-v{args.views}-{args.height}x{args.width}"
        if key in results:
            continue
        with tempfile.TemporaryDirectory() as root:
            try:
                results[key] = run_check(seed, Path(root), args.views, args.height, args.width)
            except ValueError as error:  # SfM found no model: recorded, not hidden
                results[key] = {"seed": seed, "views": args.views, "error": str(error)}
        args.out.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        row = results[key]
        if "error" in row:
            print(f"{key}: {row['error']}")
            continue
        print(f"{key}: bad@tau sfm {100 * row['sfm']['bad_1']:.1f} % vs true {100 * row['true']['bad_1']:.1f} %, "
              f"points {row['sfm']['points']} vs {row['true']['points']}, "
              f"{row['sfm_seconds']:.0f} s vs {row['true_seconds']:.0f} s")  # fmt: skip
    done = [r for k, r in results.items() if "error" not in r and f"-v{args.views}-" in k]
    if done:
        gap = statistics.median(100 * (r["sfm"]["bad_1"] - r["true"]["bad_1"]) for r in done)
        print(f"{len(done)} scenes: median bad@tau gap (sfm - true) {gap:.1f} points")


if __name__ == "__main__":
    main()
