"""This machine's ceilings: single-precision and bf16 GEMM rates and the large-copy bandwidth.

    python benchmarks/machine_rates.py            # prints the rates (medians of --repeats runs)

The roofline (``benchmarks/roofline.py``) sets each phase of DDRNet inference against these: GEMM is
what a convolution can reach at best, a large copy what a memory-bound pass can. Copy bandwidth counts the
bytes read plus the bytes written.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

__all__ = ["machine_rates"]


def _median_seconds(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def machine_rates(repeats: int = 5, n: int = 2048, copy_mib: int = 512) -> dict[str, float]:
    """``{"sgemm_gflops", "bf16_gemm_gflops", "copy_gbs"}`` measured now (GFLOP/s, GB/s read + write)."""
    a, b = torch.rand(n, n), torch.rand(n, n)
    out = torch.empty(n, n)
    sgemm = 2 * n**3 / _median_seconds(lambda: torch.mm(a, b, out=out), repeats) / 1e9
    a16, b16 = a.bfloat16(), b.bfloat16()
    bf16 = 2 * n**3 / _median_seconds(lambda: torch.mm(a16, b16), repeats) / 1e9
    src = torch.rand(copy_mib * 2**20 // 4)
    dst = torch.empty_like(src)
    copy = 2 * src.numel() * 4 / _median_seconds(lambda: dst.copy_(src), repeats) / 1e9
    return {"sgemm_gflops": sgemm, "bf16_gemm_gflops": bf16, "copy_gbs": copy}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rates = machine_rates(args.repeats)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU capability "
          f"{torch.backends.cpu.get_cpu_capability()}")  # fmt: skip
    print(f"single-precision GEMM (2048^3): {rates['sgemm_gflops']:7.1f} GFLOP/s")
    print(f"bf16 GEMM (2048^3):             {rates['bf16_gemm_gflops']:7.1f} GFLOP/s")
    print(f"large copy (512 MiB):           {rates['copy_gbs']:7.1f} GB/s (read + write)")


if __name__ == "__main__":
    main()
