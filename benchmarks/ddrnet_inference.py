"""DDRNet inference at the DTU sizes: the library's fast kernel policy against the official approach.

The naive path below mirrors the official DDR-Net / CasMVSNet code with the same weights: per-stage
hypotheses built at full image resolution and trilinearly resized, full cost volumes with a D-times
repeated reference and sum / square-sum volumes, and a plain 3D U-Net forward (PyTorch's default
convolution backends, BatchNorm as a separate pass). The fast path is ``model(...)`` under
``torch.inference_mode()`` with the default kernel policy: cost volumes streamed through the first 3D
block, oneDNN convolutions in ``channels_last_3d`` with folded BatchNorm, the last decoder block in row
bands, in-place skips.
A copy of the model converted with ``set_kernels(copy, "plain")`` (PyTorch's default kernels, whole volumes)
is timed too, and the naive path runs on it.

    python benchmarks/ddrnet_inference.py                         # 512x640 V=3 and 1184x1600 V=5
    python benchmarks/ddrnet_inference.py --cases dtu_train       # only the DTU training size

Targets (issue 30): time <= 0.4x of the naive path at both sizes, peak <= 0.4x at 1184x1600 V=5.
On CUDA (``--device cuda``, the default when one is present) the allocator's peaks are reported.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time

import torch
import torch.nn.functional as F
from _common import configure_malloc, median_time, mib, peak_memory
from cost_volume import naive_cost_volume

from mvsblocks.geometry import Cameras, cameras_to_casmvsnet, casmvsnet_projection_matrices
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.nn import set_kernels
from mvsblocks.regression import photometric_confidence
from mvsblocks.synthetic import make_sample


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
    """The official approach on ``model``'s weights; ``model`` is a plain copy (``set_kernels(copy, "plain")``),
    so the FPN, called as a module, runs PyTorch's default kernels."""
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
        if depth is None:  # each batch item's own range
            low, high = depth_values[:, :1, None, None], depth_values[:, -1:, None, None]
            planes = torch.linspace(0, 1, D, device=imgs.device).view(1, D, 1, 1) * (high - low) + low
            hyp = planes.expand(imgs.shape[0], D, *stage_size).contiguous()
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


CASES = {"dtu_train": (512, 640, 3), "dtu_test": (1184, 1600, 5)}  # (H, W, V)
TARGETS = {"dtu_train": (0.4, None), "dtu_test": (0.4, 0.4)}  # (time x, peak x) against the naive path


def _inputs(height, width, views, seed, device):
    sample = make_sample(seed, num_views=views, height=height, width=width, with_points=False)
    imgs = sample.images[None].float().to(device)
    cams = Cameras(sample.intrinsics[None].float(), sample.extrinsics[None].float()).to(device)
    return imgs, cams, cameras_to_casmvsnet(cams), sample.depth_values[None].float().to(device), sample


def _rel(a, b):
    return float((a - b).abs().max() / b.abs().max())


def run_case(name, args, device):
    """Time and peak of the naive, plain-kernel and fast paths on one case; returns whether targets hold."""
    height, width, views = CASES[name]
    torch.manual_seed(args.seed)
    model = DDRNet(DDRNetConfig.official_ddrnet()).eval().to(device)  # fast from construction
    plain = set_kernels(copy.deepcopy(model), "plain")  # the same weights on PyTorch's default kernels
    imgs, cams, layout, depth_values, sample = _inputs(height, width, views, args.seed, device)
    print(f"\n## {name}: B=1 V={views} {height}x{width}, D=(48, 32, 8)")
    paths = {
        "naive (official approach)": lambda: naive_forward(plain, imgs, layout, depth_values),
        "plain kernels (set_kernels('plain'))": lambda: plain(imgs, cams, depth_values),
        "fast (default)": lambda: model(imgs, cams, depth_values),
    }
    rows, outputs = {}, {}
    with torch.inference_mode():
        for label, fn in paths.items():
            outputs[label] = fn()  # warm-up, and the depth maps to compare
        times: dict[str, list[float]] = {label: [] for label in paths}
        for _ in range(args.repeats):  # round-robin, so that every path sees the same machine state
            for label, fn in paths.items():
                times[label].append(median_time(fn, 1, device))
        rows = {label: [statistics.median(values)] for label, values in times.items()}
        if args.bf16:
            with torch.autocast(device, dtype=torch.bfloat16):
                fn = paths["fast (default)"]
                outputs["fast + bf16 autocast"] = fn()
                rows["fast + bf16 autocast"] = [median_time(fn, args.repeats, device)]
        if args.compile:
            compiled = torch.compile(model, dynamic=False)
            start = time.perf_counter()
            outputs["torch.compile"] = compiled(imgs, cams, depth_values)
            print(f"torch.compile: first call (compilation) {time.perf_counter() - start:.1f} s")
            rows["torch.compile"] = [median_time(lambda: compiled(imgs, cams, depth_values), args.repeats, device)]
        configure_malloc()  # peak memory after the timings, with freed memory returned to the OS
        for label, fn in paths.items():
            rows[label].append(peak_memory(fn, device)[0])
        if args.bf16:
            with torch.autocast(device, dtype=torch.bfloat16):
                rows["fast + bf16 autocast"].append(peak_memory(paths["fast (default)"], device)[0])
        if args.compile:
            rows["torch.compile"].append(peak_memory(lambda: compiled(imgs, cams, depth_values), device)[0])
    reference = outputs.pop("naive (official approach)")
    naive_time, naive_peak = rows["naive (official approach)"]
    print(f"{'path':38s} {'median time':>12s} {'peak memory':>13s} {'time x':>7s} {'peak x':>7s} {'depth diff':>10s}")
    for label, (t, peak) in rows.items():
        out = outputs.get(label)
        diff = max(_rel(out.stages[k].depth, reference[k][0]) for k in range(3)) if out is not None else 0.0
        print(f"{label:38s} {t:10.3f} s {mib(peak)} {t / naive_time:7.3f} {peak / naive_peak:7.3f} {diff:10.1e}")
    fast = outputs["fast (default)"]
    gt, mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"].to(device)
    print(
        f"(the random-weight network's final depth is {float((fast.depth[0] - gt.to(device))[mask].abs().mean()):.1f}"
        " mm from the scene; the comparison is between paths, not against ground truth)"
    )
    t_ratio, p_ratio = (value / base for value, base in zip(rows["fast (default)"], (naive_time, naive_peak)))
    time_target, peak_target = TARGETS[name]
    ok = t_ratio <= time_target and (peak_target is None or p_ratio <= peak_target)
    peak_text = f", peak <= {peak_target}x ({p_ratio:.3f})" if peak_target is not None else f" (peak {p_ratio:.3f}x)"
    print(f"targets: time <= {time_target}x ({t_ratio:.3f}){peak_text} -> {'OK' if ok else 'MISSED'}")
    return ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=sorted(CASES), default=["dtu_train", "dtu_test"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--compile", action="store_true", help="also measure torch.compile")
    parser.add_argument("--bf16", action="store_true", help="also measure bf16 autocast")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = parser.parse_args()
    name = torch.cuda.get_device_name() if args.device.startswith("cuda") else "cpu"
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {args.device} ({name}); DDRNet (official "
          "config, seeded random weights)")  # fmt: skip
    results = [run_case(case, args, args.device) for case in args.cases]
    print("\nall targets met" if all(results) else "\nsome targets missed")


if __name__ == "__main__":
    main()
