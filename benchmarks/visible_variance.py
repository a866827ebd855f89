"""Time and peak memory of the visible-view variance in inference against a naive reference and the plain variance.

The naive reference materialises every view's warped volume and its in-view mask, then takes the
variance over the views that see each sample (the plain variance where none does). The library's
``CostVolume("visible_variance")`` streams the views and builds the volume in depth chunks;
``CostVolume("variance")`` (the plain variance, in place) is the cost the shipped weights had before phase 7
(since phase 8 they use the view-weighted variance: ``benchmarks/view_weighted_variance.py``).

    python benchmarks/visible_variance.py            # the shipped model's stage sizes at 192x256, V = 3 and 5
    python benchmarks/visible_variance.py --small    # a quick smoke run
    python benchmarks/visible_variance.py --model    # the shipped DDRNet with each aggregation, same weights
"""

from __future__ import annotations

import argparse
import dataclasses

import torch
from _common import configure_malloc, dtu_like_projections, median_time, mib, peak_memory

from mvsblocks import Cameras, CostVolume, DDRNet
from mvsblocks.geometry import homography_warp_with_mask
from mvsblocks.synthetic import make_realistic_sample


def naive_visible_variance(features: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor) -> torch.Tensor:
    """Every warped volume and mask held at once; the masked variance, the plain one where no source sees."""
    V = features.shape[1]
    D = hypotheses.shape[1]
    ref = features[:, 0].unsqueeze(2).expand(-1, -1, D, -1, -1)
    warped, masks = [ref], [torch.ones_like(ref[:, :1])]
    for v in range(1, V):
        volume, mask = homography_warp_with_mask(features[:, v], proj[:, v], proj[:, 0], hypotheses)
        warped.append(volume)
        masks.append(mask.unsqueeze(1).to(volume.dtype))
    stack, weight = torch.stack(warped), torch.stack(masks)
    count = weight.sum(0)
    mean = (stack * weight).sum(0) / count
    visible = ((stack - mean).square() * weight).sum(0) / count
    plain = stack.var(0, unbiased=False)
    return torch.where(count > 1.5, visible, plain)


def make_case(C, D, H, W, V):
    torch.manual_seed(0)
    features = torch.rand(1, V, C, H, W)
    proj = dtu_like_projections(V, H, W, focal=1.45 * W)
    ramp = torch.linspace(-20.0, 20.0, W).view(1, 1, 1, W)
    hypotheses = (torch.linspace(450.0, 850.0, D).view(1, D, 1, 1) + ramp).expand(1, D, H, W).contiguous()
    return features, proj, hypotheses


def volume_calls(case, naive, library: tuple[str, str], other: tuple[str, str]):
    """``{"naive": ..., label: ...}``: the naive reference, then the library's and another aggregation's
    ``CostVolume`` on ``case``, each given as ``(label, aggregation)``."""
    features, proj, hypotheses = case
    calls = {"naive": lambda: naive(features, proj, hypotheses)}
    for label, aggregation in (library, other):
        module = CostVolume(aggregation)
        calls[label] = lambda module=module: module(features, proj, hypotheses)
    return calls


def _calls(case):
    """The three ways to build the volume of ``case``: naive, visible-view variance, plain variance."""
    return volume_calls(case, naive_visible_variance, ("visible", "visible_variance"), ("plain", "variance"))


def run_case(calls, repeats):
    """Median times of ``calls`` (naive first, the library's second) and the library's max relative error."""
    naive, library = list(calls.values())[:2]
    with torch.inference_mode():
        expected, out = naive(), library()
        rel = ((out - expected).abs().max() / expected.abs().max()).item()
        del expected, out
        times = {name: median_time(call, repeats, "cpu") for name, call in calls.items()}
    return times, rel


def memory_case(calls):
    peaks = {}
    with torch.inference_mode():
        for name, call in calls.items():
            peaks[name], out = peak_memory(call, "cpu")
            del out
    return peaks


def stage_cases(small: bool):
    """``(label, C, D, H, W, V)``: the shipped model's three stages at 192x256, and stage 2 with V = 5."""
    div = 4 if small else 1
    return [
        ("stage 1, V=3", 32, 48, 48 // div, 64 // div, 3),
        ("stage 2, V=3", 16, 32, 96 // div, 128 // div, 3),
        ("stage 3, V=3", 8, 8, 192 // div, 256 // div, 3),
        ("stage 2, V=5", 16, 32, 96 // div, 128 // div, 5),
    ]


def compare(calls_of, small: bool, repeats: int) -> None:
    """Time every stage case, then measure peaks; print ratios of the library (second call) to the others."""
    cases = stage_cases(small)
    timings = [run_case(calls_of(make_case(*case[1:])), repeats) for case in cases]
    configure_malloc()  # memory is measured after all timings, with freed memory returned to the OS
    memories = [memory_case(calls_of(make_case(*case[1:]))) for case in cases]
    naive, library, other = timings[0][0]
    print(
        f"\n{'case':14s} {naive + ' peak / time':>22s} {library + ' peak / time':>24s} {other + ' peak / time':>22s}"
        f"  {library[:3]}/{naive} peak, time  {library[:3]}/{other} time  max rel"
    )
    for (label, *_), (t, rel), m in zip(cases, timings, memories):
        print(
            f"{label:14s} {mib(m[naive])} {t[naive]:6.3f} s  {mib(m[library])} {t[library]:6.3f} s  "
            f"{mib(m[other])} {t[other]:6.3f} s  {m[library] / m[naive]:6.3f} {t[library] / t[naive]:6.3f}"
            f"  {t[library] / t[other]:10.3f}  {rel:.1e}"
        )


def model_cases(sizes, repeats, aggregations=("visible_variance", "variance")):
    """Median forward times of the shipped parameters with each aggregation; ratios of the first to the others."""
    shipped = DDRNet.pretrained("synthetic")
    nets = {name: DDRNet(dataclasses.replace(shipped.config, aggregation=name)).eval() for name in aggregations}
    for net in nets.values():
        net.load_state_dict(shipped.state_dict())
    for H, W in sizes:
        sample = make_realistic_sample(3, num_views=3, height=H, width=W, split="train")
        cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
        args = (sample.images[None], cameras, sample.depth_values[None])
        with torch.inference_mode():
            for net in nets.values():
                net(*args)  # warm-up
            times = {name: median_time(lambda net=net: net(*args), repeats, "cpu") for name, net in nets.items()}
        first, *others = aggregations
        spelled = ", ".join(f"{name} {t:.3f} s" for name, t in times.items())
        ratios = ", ".join(f"{first} / {name} {times[first] / times[name]:.3f}" for name in others)
        print(f"{H}x{W}, V=3: {spelled}; {ratios}")


def benchmark_args(description: str) -> argparse.Namespace:
    """The benchmarks' shared flags (``--small``, ``--repeats``, ``--threads``, ``--model``), threads applied."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--small", action="store_true", help="small sizes for a smoke run")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--model", action="store_true", help="time the whole shipped model instead")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU, B=1")
    return args


def main() -> None:
    args = benchmark_args(__doc__.splitlines()[0])
    if args.model:
        model_cases([(96, 128)] if args.small else [(192, 256), (512, 640)], args.repeats)
        return
    compare(_calls, args.small, args.repeats)


if __name__ == "__main__":
    main()
