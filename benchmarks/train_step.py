"""One DDRNet training step on the fast kernel policy against the plain one (PyTorch's default kernels).

A step is forward, the DDR loss (``model.loss()``), backward and an Adam step, on a batch of analytic
synthetic scenes (``SyntheticMVSDataset``, 192 initial planes, the default DDRNet configuration in train
mode). Both paths start from the same weights and optimiser state (deep copies) and run in the same
process, timed round-robin; the plain path is the same model with ``set_kernels("plain")``, which is what the official
code runs. Timings come first (median of ``--repeats`` steps after one warm-up step), then the peak
memory of one more step of each path.

    python benchmarks/train_step.py                       # the three sizes of issue 9
    python benchmarks/train_step.py --cases 128x160 --repeats 9

Targets (issue 9): step time <= 0.3x the plain path at 128x160 and 256x320 (V=3, B=2), <= 0.5x at
512x640 (V=3, B=1); peak memory no worse (<= 1.0x). On CUDA (``--device cuda``) the policy leaves
cuDNN's choices alone, so both paths should take the same time there.
"""

from __future__ import annotations

import argparse
import copy
import statistics

import torch
from _common import configure_malloc, median_time, mib, peak_memory
from torch.utils.data import default_collate

from mvsblocks.models import DDRNet
from mvsblocks.synthetic import SyntheticMVSDataset

CASES = {"128x160": (128, 160, 3, 2, 0.3), "256x320": (256, 320, 3, 2, 0.3), "512x640": (512, 640, 3, 1, 0.5)}


def _batch(height, width, views, batch_size, device):
    dataset = SyntheticMVSDataset(batch_size, seed=0, num_views=views, height=height, width=width, num_depth=192)
    batch = default_collate([dataset[i] for i in range(batch_size)])
    move = lambda v: v.to(device) if torch.is_tensor(v) else {k: x.to(device) for k, x in v.items()}  # noqa: E731
    return {key: move(batch[key]) for key in ("imgs", "proj_matrices", "depth_values", "depth", "mask")}


def _trainer(model, mode, batch):
    model = copy.deepcopy(model).set_kernels(mode)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    loss_fn = model.loss()

    def step():
        out = model(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
        loss, _ = loss_fn(out, batch["depth"], batch["mask"])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        return float(loss.detach())

    return step


def run_case(name, args, device):
    height, width, views, batch_size, target = CASES[name]
    torch.manual_seed(args.seed)
    model = DDRNet().train().to(device)
    batch = _batch(height, width, views, batch_size, device)
    steps = {mode: _trainer(model, mode, batch) for mode in ("plain", "fast")}
    losses = {mode: step() for mode, step in steps.items()}  # warm-up: the first step of both paths
    samples: dict[str, list[float]] = {mode: [] for mode in steps}
    for _ in range(args.repeats):  # round-robin, so that both paths see the same machine state
        for mode, step in steps.items():
            samples[mode].append(median_time(step, 1, device))
    times = {mode: statistics.median(values) for mode, values in samples.items()}
    configure_malloc()
    peaks = {mode: peak_memory(step, device)[0] for mode, step in steps.items()}
    t_ratio, p_ratio = times["fast"] / times["plain"], peaks["fast"] / peaks["plain"]
    first = f"first-step loss plain {losses['plain']:.4f}, fast {losses['fast']:.4f}"
    print(f"\n## {name}, V={views}, B={batch_size} ({first})")
    for mode in ("plain", "fast"):
        print(f"{mode:6s} median step {times[mode]:8.3f} s ({1 / times[mode]:6.2f} steps/s)  peak {mib(peaks[mode])}")
    ok = t_ratio <= target and p_ratio <= 1.0
    print(f"fast / plain: time {t_ratio:.3f}x (target <= {target}), peak {p_ratio:.3f}x (target <= 1.0) "
          f"-> {'OK' if ok else 'MISSED'}")  # fmt: skip
    return ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = parser.parse_args()
    name = torch.cuda.get_device_name() if args.device.startswith("cuda") else "cpu"
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {args.device} ({name})")
    results = [run_case(case, args, args.device) for case in args.cases]
    print("\nall targets met" if all(results) else "\nsome targets missed")


if __name__ == "__main__":
    main()
