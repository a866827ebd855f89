"""DDRNet inference at the DTU test size: the library's lean path against the official approach.

The naive path below mirrors the official DDR-Net / CasMVSNet code with the same weights: per-stage
hypotheses built at full image resolution and trilinearly resized, full cost volumes with a D-times
repeated reference and sum / square-sum volumes, and a plain 3D U-Net forward (PyTorch's default
convolution backends, BatchNorm as a separate pass). The lean path is ``model(...)`` under
``torch.inference_mode()``: depth-chunked cost volumes streamed through the first 3D block, oneDNN
convolutions in ``channels_last_3d`` with folded BatchNorm, in-place skips.

    python benchmarks/ddrnet_inference.py                   # 1184x1600, 5 views (the paper's DTU test)
    python benchmarks/ddrnet_inference.py --height 256 --width 320 --no-compile   # a quick run

Targets (issue): peak <= 0.5x and time <= 0.8x of the naive path, the same depth maps.
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F
from _common import configure_malloc, median_time, mib, peak_memory
from cost_volume import naive_cost_volume

from mvsblocks.data.synthetic import make_sample
from mvsblocks.geometry import Cameras, cameras_to_casmvsnet, casmvsnet_projection_matrices
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.regression import photometric_confidence


def _plain_block(block, x):
    return block.act(block.bn(block.conv(x)))


def naive_regularizer(reg, x):
    """The official CostRegNet forward."""
    conv0 = _plain_block(reg.conv0, x)
    conv2 = _plain_block(reg.conv2, _plain_block(reg.conv1, conv0))
    conv4 = _plain_block(reg.conv4, _plain_block(reg.conv3, conv2))
    y = _plain_block(reg.conv6, _plain_block(reg.conv5, conv4))
    y = conv4 + _plain_block(reg.conv7, y)
    y = conv2 + _plain_block(reg.conv9, y)
    y = conv0 + _plain_block(reg.conv11, y)
    return reg.prob(y)


def naive_rem(rem, prob):
    x = prob
    for i in range(5):
        x = _plain_block(getattr(rem, f"conv{i}"), x)
    return torch.sigmoid(x).squeeze(1)


def naive_hypotheses(cur_depth, uncertainty, D, interval, size, stage_size, bounds):
    """Official get_depth_range_samples at full image resolution, then trilinear to the stage."""
    cur = F.interpolate(cur_depth[:, None], size, mode="bilinear", align_corners=False)[:, 0]
    half = D / 2 * interval
    if uncertainty is not None:
        c = F.interpolate(uncertainty[:, None], size, mode="bilinear", align_corners=False)[:, 0]
        lo, hi = cur - half * c * 1.5, cur + half * c * 1.5
        if bounds is not None:
            lo, hi = lo.clamp(min=bounds[0]), hi.clamp(max=bounds[1])
    else:
        lo, hi = cur - half, cur + half
    steps = torch.arange(D, dtype=lo.dtype, device=lo.device).view(1, -1, 1, 1)
    samples = lo[:, None] + steps * ((hi - lo) / (D - 1))[:, None]
    return F.interpolate(samples[:, None], [D, *stage_size], mode="trilinear", align_corners=False)[:, 0]


def naive_forward(model, imgs, proj_matrices, depth_values):
    cfg = model.config
    dmin, dmax = float(depth_values[0, 0]), float(depth_values[0, -1])
    interval = (dmax - dmin) / depth_values.shape[1]
    feats = [model.feature(imgs[:, v]) for v in range(imgs.shape[1])]
    size = imgs.shape[-2:]
    depth = uncertainty = None
    outputs = []
    for k, stage in enumerate(model.stages):
        features = torch.stack([f[k] for f in feats], dim=1)
        proj = casmvsnet_projection_matrices(proj_matrices[f"stage{k + 1}"])
        D, stage_size = cfg.num_hypotheses[k], features.shape[-2:]
        if depth is None:
            planes = torch.linspace(0, 1, D, device=imgs.device).view(1, D, 1, 1) * (dmax - dmin) + dmin
            hyp = planes.expand(1, D, *stage_size).contiguous()
        else:
            bounds = (dmin, dmax) if cfg.clamp_stage(k) else None
            hyp = naive_hypotheses(depth, uncertainty, D, cfg.interval_ratios[k] * interval, size, stage_size, bounds)
        volume = naive_cost_volume(features, proj, hyp)
        del features
        prob = F.softmax(naive_regularizer(stage.regularizer, volume).squeeze(1), dim=1)
        del volume
        depth = torch.sum(prob * hyp, 1)
        uncertainty = naive_rem(stage.rem, prob) if stage.rem is not None else None
        outputs.append((depth, photometric_confidence(prob)))
    return outputs


def _inputs(args, device):
    sample = make_sample(args.seed, num_views=args.views, height=args.height, width=args.width, with_points=False)
    imgs = sample.images[None].float().to(device)
    cams = Cameras(sample.intrinsics[None].float(), sample.extrinsics[None].float()).to(device)
    return imgs, cams, cameras_to_casmvsnet(cams), sample.depth_values[None].float().to(device), sample


def _rel(a, b):
    return float((a - b).abs().max() / b.abs().max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=int, default=1184)
    parser.add_argument("--width", type=int, default=1600)
    parser.add_argument("--views", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile measurement")
    parser.add_argument("--no-bf16", action="store_true", help="skip the bf16 autocast measurement")
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    device = "cpu"
    model = DDRNet(DDRNetConfig.official_ddrnet()).eval()
    imgs, cams, layout, depth_values, sample = _inputs(args)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, {device}; DDRNet (official config, "
        f"seeded random weights), B=1 V={args.views} {args.height}x{args.width}, D=(48, 32, 8)"
    )

    def lean():
        return model(imgs, cams, depth_values)

    def naive():
        return naive_forward(model, imgs, layout, depth_values)

    rows = {}
    with torch.inference_mode():
        reference = naive()  # warm-up and the depth maps to compare against
        out = lean()
        diffs = [_rel(out.stages[k].depth, reference[k][0]) for k in range(3)]
        rows["naive (official approach)"] = [median_time(naive, args.repeats, device)]
        rows["lean (default)"] = [median_time(lean, args.repeats, device)]
        autocast_device = "cuda" if device.startswith("cuda") else "cpu"
        if not args.no_bf16:
            with torch.autocast(autocast_device, dtype=torch.bfloat16):
                bf16 = lean()
                rows["lean + bf16 autocast"] = [median_time(lean, args.repeats, device)]
            bf16_diff = _rel(bf16.depth, reference[2][0])
        if not args.no_compile:
            compiled = torch.compile(model, dynamic=False)
            start = time.perf_counter()
            compiled(imgs, cams, depth_values)
            compile_time = time.perf_counter() - start
            rows["lean + torch.compile"] = [
                median_time(lambda: compiled(imgs, cams, depth_values), args.repeats, device)
            ]
            compiled_diff = _rel(compiled(imgs, cams, depth_values).depth, reference[2][0])

        configure_malloc()  # peak memory after the timings, with freed memory returned to the OS
        rows["naive (official approach)"].append(peak_memory(naive, device)[0])
        rows["lean (default)"].append(peak_memory(lean, device)[0])
        if not args.no_bf16:
            with torch.autocast(autocast_device, dtype=torch.bfloat16):
                rows["lean + bf16 autocast"].append(peak_memory(lean, device)[0])
        if not args.no_compile:
            rows["lean + torch.compile"].append(peak_memory(lambda: compiled(imgs, cams, depth_values), device)[0])

    naive_time, naive_peak = rows["naive (official approach)"]
    print(f"\n{'path':28s} {'median time':>12s} {'peak memory':>13s} {'time x':>7s} {'peak x':>7s}")
    for name, (t, peak) in rows.items():
        print(f"{name:28s} {t:10.2f} s {mib(peak)} {t / naive_time:7.3f} {peak / naive_peak:7.3f}")
    print("\nlean vs naive depth, max relative difference per stage: " + ", ".join(f"{d:.1e}" for d in diffs))
    gt, mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
    print(
        f"(the random-weight network's final depth is {float((out.depth[0] - gt)[mask].abs().mean()):.1f} mm "
        "from the scene; the comparison is lean against naive, not against ground truth)"
    )
    if not args.no_bf16:
        print(f"bf16 autocast final depth vs naive fp32: max relative difference {bf16_diff:.1e}")
    if not args.no_compile:
        print(f"torch.compile: first call (compilation) {compile_time:.1f} s; final depth vs naive {compiled_diff:.1e}")
    t_ratio = rows["lean (default)"][0] / naive_time
    p_ratio = rows["lean (default)"][1] / naive_peak
    ok = t_ratio <= 0.8 and p_ratio <= 0.5 and max(diffs) <= 1e-4
    print(
        f"targets: time <= 0.8x ({t_ratio:.3f}), peak <= 0.5x ({p_ratio:.3f}), same depth maps "
        f"(max rel diff <= 1e-4: {max(diffs):.1e}) -> {'OK' if ok else 'MISSED'}"
    )


if __name__ == "__main__":
    main()
