"""Time and peak memory of ``nearest_distances``: scipy's KD-tree against chunked torch brute force.

Both backends run in the same process on the same points (uniform in a 100 mm cube, or a noisy sphere
surface of radius 50 mm with ``--cloud surface``); the brute force is the reference of the ratios. The
brute force at 1e6 x 1e6 takes about half an hour on 2 cores, so by default it is measured at 1e5 query
points against the 1e6 reference and extrapolated linearly in the number of queries (its cost is exactly
proportional to it); ``--full`` measures it.

    python benchmarks/nearest_neighbours.py            # 1e5 x 1e5 and 1e6 x 1e6
    python benchmarks/nearest_neighbours.py --small    # a quick smoke run (1e4 x 1e4, 1e5 x 1e5)
"""

from __future__ import annotations

import argparse
import time

import torch
from _common import configure_malloc, median_time, mib, peak_memory

from mvsblocks.metrics.nearest import nearest_distances


def make_cloud(n: int, kind: str, seed: int) -> torch.Tensor:
    """``(n, 3)`` float64 points: uniform in a 100 mm cube, or a sphere of radius 50 mm with 0.5 mm noise."""
    generator = torch.Generator().manual_seed(seed)
    if kind == "cube":
        return torch.rand(n, 3, generator=generator, dtype=torch.float64) * 100.0
    directions = torch.randn(n, 3, generator=generator, dtype=torch.float64)
    directions /= directions.norm(dim=1, keepdim=True)
    return directions * (50.0 + 0.5 * torch.randn(n, 1, generator=generator, dtype=torch.float64))


def timed(fn, repeats: int):
    """(median seconds over ``repeats`` calls, the first call's result); the first call is timed too."""
    begin = time.perf_counter()
    result = fn()
    first = time.perf_counter() - begin
    return (median_time(fn, repeats - 1) if repeats > 1 else first), result


def run_case(n_query: int, n_ref: int, args) -> tuple:
    """Times, the agreement of the two backends and the peaks of one size."""
    query, reference = make_cloud(n_query, args.cloud, 1), make_cloud(n_ref, args.cloud, 2)
    nearest_distances(query[:1000], reference[:1000], "kdtree")  # warm-up (imports, thread pools)
    tree_s, tree_d = timed(lambda: nearest_distances(query, reference, "kdtree"), args.repeats)
    brute_query, scale = query, 1.0
    if not args.full and n_query * n_ref > args.max_brute_pairs:
        brute_query = query[: max(1, args.max_brute_pairs // n_ref)]
        scale = n_query / brute_query.shape[0]
    repeats = 1 if n_query * n_ref > 10**10 else args.repeats
    brute_s, brute_d = timed(lambda: nearest_distances(brute_query, reference, "torch"), repeats)
    diff = (brute_d - tree_d[: brute_d.shape[0]]).abs().max().item()
    note = f" (torch timed at {brute_query.shape[0]:.0e} queries, x{scale:g})" if scale > 1 else ""
    timing = f"kdtree {tree_s:.3f} s, torch {brute_s * scale:.1f} s{note}"
    print(f"  timed {n_query:.0e} x {n_ref:.0e}: {timing}", flush=True)
    return query, reference, brute_query, tree_s, brute_s * scale, scale, diff


def peaks(query, reference, brute_query) -> tuple:
    """Peak bytes of one call per backend (the brute force's peak does not grow with the query count)."""
    tree_peak, _ = peak_memory(lambda: nearest_distances(query, reference, "kdtree"))
    brute_peak, _ = peak_memory(lambda: nearest_distances(brute_query[: 10**4], reference, "torch"))
    return tree_peak, brute_peak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", action="store_true", help="small sizes for a smoke run")
    parser.add_argument("--full", action="store_true", help="run the brute force at every size (slow)")
    parser.add_argument("--cloud", choices=("cube", "surface"), default="cube")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--max-brute-pairs", type=int, default=10**11, help="larger brute-force runs extrapolate")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    sizes = [(10**4, 10**4), (10**5, 10**5)] if args.small else [(10**5, 10**5), (10**6, 10**6)]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, cloud {args.cloud}, float64 distances")
    cases = [run_case(n_query, n_ref, args) for n_query, n_ref in sizes]
    configure_malloc()  # memory is measured after all timings, with freed memory returned to the OS
    print("\nquery x ref    kdtree time / peak          torch time / peak            torch/kdtree  max |diff|")
    for (n_query, n_ref), (query, reference, brute_query, tree_s, brute_s, scale, diff) in zip(sizes, cases):
        tree_peak, brute_peak = peaks(query, reference, brute_query)
        note = f"  (torch timed at {brute_query.shape[0]:.0e} queries, x{scale:g})" if scale > 1 else ""
        print(
            f"{n_query:.0e} x {n_ref:.0e}  {tree_s:8.3f} s {mib(tree_peak)}   {brute_s:9.1f} s {mib(brute_peak)}"
            f"   {brute_s / tree_s:9.1f}x   {diff:.1e}{note}"
        )
    print("peak: resident-set growth during one call (torch at 1e4 queries: its chunks bound it)")


if __name__ == "__main__":
    main()
