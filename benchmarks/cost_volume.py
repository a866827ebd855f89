"""Time and peak memory of ``CostVolume`` in inference mode against the official approach.

The naive reference below follows the official CasMVSNet/DDR-Net code: the reference feature repeated
D times, running sum and square-sum volumes, one warped source volume at a time, and the variance
computed in place at the end.

    python benchmarks/cost_volume.py            # the two DTU test sizes at V = 5
    python benchmarks/cost_volume.py --small    # a quick smoke run

Targets (issue): peak memory <= 0.5x and time <= 1.0x of the naive reference, outputs equal to a max
relative difference of 1e-5.
"""

from __future__ import annotations

import argparse

import torch
import torch.nn.functional as F
from _common import configure_malloc, dtu_like_projections, median_time, mib, peak_memory

from mvsblocks import CostVolume


def naive_homo_warping(src_fea, src_proj, ref_proj, depth_values):
    """The official homo_warping: grid built under no_grad at (B, 3, D, H*W)."""
    B, C, H, W = src_fea.shape
    D = depth_values.shape[1]
    with torch.no_grad():
        proj = torch.matmul(src_proj, torch.inverse(ref_proj))
        rot, trans = proj[:, :3, :3], proj[:, :3, 3:4]
        y, x = torch.meshgrid(
            torch.arange(H, dtype=torch.float32, device=src_fea.device),
            torch.arange(W, dtype=torch.float32, device=src_fea.device),
            indexing="ij",
        )
        xyz = torch.stack((x.reshape(-1), y.reshape(-1), torch.ones(H * W, device=src_fea.device)))
        xyz = xyz.unsqueeze(0).repeat(B, 1, 1)
        rot_xyz = torch.matmul(rot, xyz)
        rot_depth_xyz = rot_xyz.unsqueeze(2).repeat(1, 1, D, 1) * depth_values.view(B, 1, D, -1)
        proj_xyz = rot_depth_xyz + trans.view(B, 3, 1, 1)
        proj_xy = proj_xyz[:, :2] / proj_xyz[:, 2:3]
        grid = torch.stack((proj_xy[:, 0] / ((W - 1) / 2) - 1, proj_xy[:, 1] / ((H - 1) / 2) - 1), dim=3)
    warped = F.grid_sample(
        src_fea, grid.view(B, D * H, W, 2), mode="bilinear", padding_mode="zeros", align_corners=True
    )
    return warped.view(B, C, D, H, W)


def naive_cost_volume(features, proj, depth_values):
    """The official DepthNet cost volume: in place in eval mode, out of place (every warped volume kept
    for autograd) when autograd is on, as the official training branch does."""
    V, D = features.shape[1], depth_values.shape[1]
    ref = features[:, 0]
    ref_volume = ref.unsqueeze(2).repeat(1, 1, D, 1, 1)
    volume_sum = ref_volume
    volume_sq_sum = ref_volume**2
    del ref_volume
    training = torch.is_grad_enabled() and features.requires_grad
    for v in range(1, V):
        warped = naive_homo_warping(features[:, v], proj[:, v], proj[:, 0], depth_values)
        if training:
            volume_sum = volume_sum + warped
            volume_sq_sum = volume_sq_sum + warped**2
        else:
            volume_sum += warped
            volume_sq_sum += warped.pow_(2)
        del warped
    if training:
        return volume_sq_sum / V - (volume_sum / V) ** 2
    return volume_sq_sum.div_(V).sub_(volume_sum.div_(V).pow_(2))


def make_case(C, D, H, W, V, device):
    torch.manual_seed(0)
    features = torch.rand(1, V, C, H, W, device=device)
    proj = dtu_like_projections(V, H, W, focal=1.45 * W, device=device)
    planes = torch.linspace(550.0, 750.0, D, device=device)
    # per-pixel hypotheses (a slanted band around the target), as every stage after the first sees
    ramp = torch.linspace(-20.0, 20.0, W, device=device).view(1, 1, 1, W)
    hypotheses = (planes.view(1, D, 1, 1) + ramp).expand(1, D, H, W).contiguous()
    return features, proj, hypotheses


def time_case(case, device, repeats):
    """Median times and the max relative difference (default allocator settings)."""
    features, proj, hypotheses = case
    module = CostVolume()
    with torch.inference_mode():
        out = module(features, proj, hypotheses)
        expected = naive_cost_volume(features, proj, hypotheses)
        rel = ((out - expected).abs().max() / expected.abs().max()).item()
        del out, expected
        naive_time = median_time(lambda: naive_cost_volume(features, proj, hypotheses), repeats, device)
        lean_time = median_time(lambda: module(features, proj, hypotheses), repeats, device)
    return naive_time, lean_time, rel


def memory_case(case, device):
    features, proj, hypotheses = case
    module = CostVolume()
    with torch.inference_mode():
        naive_peak, out = peak_memory(lambda: naive_cost_volume(features, proj, hypotheses), device)
        del out
        lean_peak, out = peak_memory(lambda: module(features, proj, hypotheses), device)
        del out
    return naive_peak, lean_peak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", action="store_true", help="small sizes for a smoke run")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    div = 8 if args.small else 1
    cases = [
        ("DTU test stage 1", 32, 48, 296 // div, 400 // div),
        ("DTU test stage 3", 8, 8, 1184 // div, 1600 // div),
    ]
    device = args.device
    name = f" ({torch.cuda.get_device_name()})" if device.startswith("cuda") else ""
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, device {device}{name}, V=5, B=1")
    timings = [time_case(make_case(C, D, H, W, 5, device), device, args.repeats) for _, C, D, H, W in cases]
    configure_malloc()  # memory is measured after all timings, with freed memory returned to the OS
    memories = [memory_case(make_case(C, D, H, W, 5, device), device) for _, C, D, H, W in cases]
    print(
        "\ncase                 C   D   HxW         naive peak / time      lean peak / time      "
        "peak x  time x  max rel"
    )
    for (label, C, D, H, W), (nt, lt, rel), (npk, lpk) in zip(cases, timings, memories):
        ok = lpk / npk <= 0.5 and lt / nt <= 1.0 and rel <= 1e-5
        print(
            f"{label:18s} {C:3d} {D:3d} {H:4d}x{W:<5d} {mib(npk)} {nt:6.3f} s   {mib(lpk)} {lt:6.3f} s  "
            f"{lpk / npk:6.3f} {lt / nt:7.3f}  {rel:.1e} {'OK' if ok else 'MISSED'}"
        )
    print("targets: peak <= 0.5x, time <= 1.0x, max relative difference <= 1e-5")


if __name__ == "__main__":
    main()
