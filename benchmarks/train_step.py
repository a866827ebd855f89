"""One DDRNet training step on the fast kernel policy against the plain one (PyTorch's default kernels).

A step is forward, the loss, backward and an Adam step, on a batch of analytic synthetic scenes
(``SyntheticMVSDataset``, 192 initial planes, the default DDRNet configuration in train mode). Three paths
start from the same weights and optimiser state (deep copies) and run in the same process, timed
round-robin:

- ``official``: the official approach, on PyTorch's default kernels: the forward of
  ``benchmarks/ddrnet_inference.py`` (full-resolution hypotheses resized trilinearly, whole cost volumes
  with every warped source and a D-times repeated reference kept for autograd, the plain 3D U-Net) and the
  smooth-L1 depth loss of every stage;
- ``plain``: the library's model with ``set_kernels("plain")`` and its DDR loss (``model.loss()``);
- ``fast``: the default kernels (oneDNN convolutions, the one-pass warp and its backward).

Timings come first (median of ``--repeats`` steps after one warm-up step), then the peak memory of one
more step of each path.

    python benchmarks/train_step.py                       # the three sizes of issue 9
    python benchmarks/train_step.py --cases 128x160 --repeats 9

Targets: step time <= 0.5x the official approach at 128x160 and 256x320 (V=3, B=2) (issue 30), and
<= 0.3x the plain path there, <= 0.5x at 512x640 (V=3, B=1) (issue 9); peak memory no worse than plain.
On CUDA (``--device cuda``) the policy leaves cuDNN's choices alone, so fast and plain should take the
same time there.
"""

from __future__ import annotations

import argparse
import copy
import statistics

import torch
import torch.nn.functional as F
from _common import configure_malloc, median_time, mib, peak_memory
from ddrnet_inference import naive_forward
from torch.utils.data import default_collate

from mvsblocks.models import DDRNet
from mvsblocks.synthetic import SyntheticMVSDataset

# (H, W, V, B, time target against plain, time target against the official approach)
CASES = {
    "128x160": (128, 160, 3, 2, 0.3, 0.5),
    "256x320": (256, 320, 3, 2, 0.3, 0.5),
    "512x640": (512, 640, 3, 1, 0.5, None),
}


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


def _official_trainer(model, batch):
    """The official approach's step on ``model``'s weights (PyTorch's default kernels, smooth-L1 per stage)."""
    model = copy.deepcopy(model).set_kernels("plain")
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)

    def step():
        outputs = naive_forward(model, batch["imgs"], batch["proj_matrices"], batch["depth_values"])
        loss = 0.0
        for k, (depth, _) in enumerate(outputs):
            gt, mask = batch["depth"][f"stage{k + 1}"], batch["mask"][f"stage{k + 1}"] > 0.5
            loss = loss + F.smooth_l1_loss(depth[mask], gt[mask], reduction="mean")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        return float(loss.detach())

    return step


def run_case(name, args, device):
    height, width, views, batch_size, target, official_target = CASES[name]
    torch.manual_seed(args.seed)
    model = DDRNet().train().to(device)
    batch = _batch(height, width, views, batch_size, device)
    steps = {"official": _official_trainer(model, batch)}
    steps.update({mode: _trainer(model, mode, batch) for mode in ("plain", "fast")})
    losses = {mode: step() for mode, step in steps.items()}  # warm-up: the first step of both paths
    samples: dict[str, list[float]] = {mode: [] for mode in steps}
    for _ in range(args.repeats):  # round-robin, so that both paths see the same machine state
        for mode, step in steps.items():
            samples[mode].append(median_time(step, 1, device))
    times = {mode: statistics.median(values) for mode, values in samples.items()}
    configure_malloc()
    peaks = {mode: peak_memory(step, device)[0] for mode, step in steps.items()}
    t_ratio, p_ratio = times["fast"] / times["plain"], peaks["fast"] / peaks["plain"]
    o_ratio, o_peak = times["fast"] / times["official"], peaks["fast"] / peaks["official"]
    first = f"first-step loss plain {losses['plain']:.4f}, fast {losses['fast']:.4f}"
    print(f"\n## {name}, V={views}, B={batch_size} ({first})")
    for mode in steps:
        print(f"{mode:8s} median step {times[mode]:8.3f} s ({1 / times[mode]:6.2f} steps/s)  peak {mib(peaks[mode])}")
    ok = t_ratio <= target and p_ratio <= 1.0 and (official_target is None or o_ratio <= official_target)
    print(f"fast / plain: time {t_ratio:.3f}x (target <= {target}), peak {p_ratio:.3f}x (target <= 1.0)")
    official = f" (target <= {official_target})" if official_target is not None else ""
    print(f"fast / official: time {o_ratio:.3f}x{official}, peak {o_peak:.3f}x -> {'OK' if ok else 'MISSED'}")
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
