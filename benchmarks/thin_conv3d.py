"""The thin 3D convolutions of the last stage: layouts and precisions measured against the fp32 oneDNN call.

    python benchmarks/thin_conv3d.py                 # 8 -> 8 channels, 3x3x3, at D=8 and two plane sizes

Candidates for one ``Conv3d(8, 8, 3, padding=1)`` on ``(1, 8, D, H, W)`` (the stage-3 U-Net's full-resolution
level), each timed round-robin in this process (median of ``--repeats``):

- ``oneDNN fp32 (default)``: the fast kernels' call, ``channels_last_3d``;
- ``PyTorch default``: ``F.conv3d`` on a contiguous input (what the plain kernels run);
- ``depth folded into channels``: exact for a stride-1 3x3x3 kernel with depth padding 1: the planes
  ``d - 1, d, d + 1`` are stacked as ``3 C`` channels and the depth planes become the batch of one
  ``conv2d`` with the weight reshaped to ``(C_out, 3 C, 3, 3)`` (oneDNN's 2D kernels, wider input);
- ``oneDNN bf16``: the same call in bfloat16 (input and weight rounded), with its error against fp32.

Prints GFLOP/s (2 x multiply-adds), the ratio to the default and the max relative error.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import torch.nn.functional as F

from mvsblocks.nn import set_kernels


def folded_conv3d(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """A stride-1, padding-1 3x3x3 convolution of ``x (1, C, D, H, W)`` as one 2D convolution over depth planes."""
    C, D = x.shape[1], x.shape[2]
    padded = F.pad(x, (0, 0, 0, 0, 1, 1))  # zero planes before and after
    stacked = torch.cat([padded[:, :, k : k + D] for k in range(3)], dim=1)  # (1, 3C, D, H, W): planes d-1, d, d+1
    planes = stacked[0].permute(1, 0, 2, 3).contiguous(memory_format=torch.channels_last)  # (D, 3C, H, W)
    w2d = weight.permute(0, 2, 1, 3, 4).reshape(weight.shape[0], 3 * C, 3, 3)  # (C_out, k_d * C, 3, 3)
    y = F.conv2d(planes, w2d, bias, padding=1)  # (D, C_out, H, W)
    return y.permute(1, 0, 2, 3)[None]


def _median(fn, repeats):
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def run(D, H, W, C, repeats):
    torch.manual_seed(0)
    conv = torch.nn.Conv3d(C, C, 3, padding=1)
    fast = set_kernels(torch.nn.Sequential(torch.nn.Conv3d(C, C, 3, padding=1)), "fast")[0]
    fast.load_state_dict(conv.state_dict())
    x = torch.rand(1, C, D, H, W)
    x_cl = x.contiguous(memory_format=torch.channels_last_3d)
    fast16 = torch.nn.Conv3d(C, C, 3, padding=1).bfloat16()
    fast16.load_state_dict({k: v.bfloat16() for k, v in conv.state_dict().items()})
    x16 = x_cl.bfloat16()
    paths = {
        "oneDNN fp32 (default)": lambda: fast(x_cl),
        "PyTorch default": lambda: F.conv3d(x, conv.weight, conv.bias, padding=1),
        "depth folded into channels": lambda: folded_conv3d(x, conv.weight, conv.bias),
        "oneDNN bf16": lambda: fast16(x16),
    }
    flops = 2.0 * C * C * 27 * D * H * W
    with torch.inference_mode():
        reference = fast(x_cl)
        samples = {label: [] for label in paths}
        for _ in range(repeats):
            for label, fn in paths.items():
                samples[label] += _median(fn, 1)
        print(f"\n## Conv3d({C}, {C}, 3, padding=1) on (1, {C}, {D}, {H}, {W}): {flops / 1e9:.2f} GFLOP")
        print(f"{'path':30s} {'median':>9s} {'GFLOP/s':>8s} {'vs default':>10s} {'max rel err':>11s}")
        base = statistics.median(samples["oneDNN fp32 (default)"])
        for label, fn in paths.items():
            t = statistics.median(samples[label])
            err = float((fn().float() - reference).abs().max() / reference.abs().max())
            print(f"{label:30s} {t * 1e3:7.1f} ms {flops / t / 1e9:8.1f} {t / base:10.2f} {err:11.1e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    for D, H, W in ((8, 296, 400), (8, 1184, 1600)):
        run(D, H, W, 8, args.repeats)


if __name__ == "__main__":
    main()
