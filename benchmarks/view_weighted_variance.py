"""Time and peak memory of the view-weighted variance in inference against a naive reference and the visible one.

The naive reference stacks every view's warped volume and in-view mask, weighs the seeing sources on the
stack and takes the two-pass weighted variance (the plain variance where no source sees a sample). The
library's ``CostVolume("view_weighted_variance")`` builds the volume in depth chunks;
``CostVolume("visible_variance")`` is the cost the shipped weights had before.

    python benchmarks/view_weighted_variance.py            # the shipped model's stage sizes at 192x256, V = 3, 5
    python benchmarks/view_weighted_variance.py --small    # a quick smoke run
    python benchmarks/view_weighted_variance.py --model    # the shipped DDRNet with each aggregation, same weights
"""

from __future__ import annotations

import torch
from visible_variance import benchmark_args, compare, model_cases, volume_calls

from mvsblocks.cost import VIEW_TEMPERATURE
from mvsblocks.geometry import homography_warp_with_mask


def naive_view_weighted(features: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor) -> torch.Tensor:
    """Every warped volume and mask held at once; weights and a two-pass weighted variance on the stack."""
    V, D = features.shape[1], hypotheses.shape[1]
    ref = features[:, 0].unsqueeze(2).expand(-1, -1, D, -1, -1)
    pairs = [homography_warp_with_mask(features[:, v], proj[:, v], proj[:, 0], hypotheses) for v in range(1, V)]
    sources = torch.stack([volume for volume, _ in pairs])  # (V-1, B, C, D, H, W)
    seen = torch.stack([mask.unsqueeze(1).to(sources.dtype) for _, mask in pairs])  # (V-1, B, 1, D, H, W)
    errors = (sources - ref).square().mean(2, keepdim=True)
    count = seen.sum(0)
    mean_error = (errors * seen).sum(0) / count.clamp_min(1.0)
    raw = seen * torch.exp(-errors / (VIEW_TEMPERATURE * mean_error).clamp_min(1e-30))
    weights = torch.cat([torch.ones_like(count)[None], count * raw / raw.sum(0).clamp_min(1e-30)])
    stack = torch.cat([ref[None], sources])
    mean = (weights * stack).sum(0) / weights.sum(0)
    weighted = (weights * (stack - mean).square()).sum(0) / weights.sum(0)
    return torch.where(count > 0.5, weighted, stack.var(0, unbiased=False))


def _calls(case):
    """The three ways to build the volume of ``case``: naive, view-weighted (the library), visible-view variance."""
    library, other = ("weighted", "view_weighted_variance"), ("visible", "visible_variance")
    return volume_calls(case, naive_view_weighted, library, other)


def main() -> None:
    args = benchmark_args(__doc__.splitlines()[0])
    if args.model:
        sizes = [(96, 128)] if args.small else [(192, 256), (512, 640)]
        model_cases(sizes, args.repeats, ("view_weighted_variance", "visible_variance", "variance"))
        return
    compare(_calls, args.small, args.repeats)


if __name__ == "__main__":
    main()
