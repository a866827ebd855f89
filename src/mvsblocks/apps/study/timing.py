"""Inference time and peak memory of every variant, in one fresh process, on the same input.

:func:`measure_study` runs ``python -m mvsblocks.apps.study.timing <study folder>`` in a new process, so that
the measurement sees neither the training's heap nor its threads; that process calls
:func:`measure_variants` and prints the JSON result.

Each variant's model (its first seed's trained weights) runs the first evaluation scene in inference
mode. After one warm-up pass per model, the timed passes go round-robin over the variants (so drifts of
a noisy machine hit all of them alike), and each variant's time is the median of its passes. Peak memory
is one more pass per variant under :func:`mvsblocks.profiling.peak_memory` (the resident set above the
level before the pass on the CPU, with :func:`~mvsblocks.profiling.configure_malloc` applied; the
allocator's peak on CUDA).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Optional

import torch

from mvsblocks.apps.study.scenes import EvalScene, scene_inputs
from mvsblocks.models import DDRNet
from mvsblocks.profiling import configure_malloc, peak_memory
from mvsblocks.settings import from_plain, to_plain

__all__ = ["measure_study", "measure_variants"]


def _runner(model: DDRNet, scene: EvalScene, device: torch.device):
    images, cameras, planes = scene_inputs(scene.batch, device)

    def run() -> None:
        with torch.inference_mode():
            model(images, cameras, planes)
        if device.type == "cuda":
            torch.cuda.synchronize()

    return run


def measure_variants(
    models: Mapping[str, DDRNet], scene: EvalScene, device: torch.device, repeats: int
) -> dict[str, dict[str, Any]]:
    """``{variant: {"time_s": median, "times_s": [...], "peak_mib": ...}}`` (see the module)."""
    if device.type == "cpu":
        configure_malloc()
    runs = {name: _runner(model, scene, device) for name, model in models.items()}
    for run in runs.values():
        run()  # warm-up
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            start = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - start)
    out = {}
    for name, run in runs.items():
        peak, _ = peak_memory(run, str(device))
        out[name] = {
            "time_s": round(statistics.median(times[name]), 4),
            "times_s": [round(t, 4) for t in times[name]],
            "peak_mib": round(peak / 2**20, 1),
        }
    return out


def _models(root: Path, config: Any, device: torch.device) -> dict[str, DDRNet]:
    from mvsblocks.apps.study.training import run_name
    from mvsblocks.apps.training.checkpoint import latest_checkpoint
    from mvsblocks.apps.weights import load_network

    folders = {v: root / "runs" / run_name(v, config.seeds[0]) for v in config.variants}
    return {v: load_network(str(latest_checkpoint(folder)), device) for v, folder in folders.items()}


def measure_study(root: Path, config: Any, threads: Optional[int] = None) -> dict[str, dict[str, Any]]:
    """:func:`measure_variants` of a study folder's trained runs (``config``'s variants, first seed), in a
    fresh process with ``threads`` threads (``None``: the environment's).

    Raises:
        RuntimeError: the measuring process failed (its error output is quoted).
    """
    env = dict(os.environ)
    if threads is not None:
        env["OMP_NUM_THREADS"] = str(threads)
    command = [sys.executable, "-m", "mvsblocks.apps.study.timing", str(root), json.dumps(to_plain(config))]
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"measuring the variants of {root} failed:\n{done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m mvsblocks.apps.study.timing FOLDER CONFIG_JSON``: print the timing JSON of a study folder."""
    from mvsblocks.apps.study.config import StudyConfig
    from mvsblocks.apps.study.scenes import study_scenes
    from mvsblocks.apps.weights import resolve_device

    folder, text = sys.argv[1:] if argv is None else argv
    root = Path(folder)
    config = from_plain(StudyConfig, json.loads(text), "the study options")
    device = resolve_device(config.device)
    scene = study_scenes(config.replace(eval_scenes=1))[0]
    result = measure_variants(_models(root, config, device), scene, device, config.timing_repeats)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
