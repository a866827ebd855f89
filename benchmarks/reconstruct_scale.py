"""Reconstruction at scale: time per view and peak memory per rank for 1 process and for 2 torchrun ranks,
and the peak memory of one process as the number of views grows.

The scene is a synthetic evaluation-layout scan (:func:`mvsblocks.synthetic.write_synthetic_scenes`) of
``--views`` small views, each with its 10 nearest source views in ``pair.txt`` (as a converted COLMAP model
has). Every run is a fresh process (``reconstruct`` into a new folder) that reports its own wall time, CPU
time and peak resident memory (``getrusage``); a sharded run is launched with ``python -m
torch.distributed.run --nproc_per_node 2`` and its CPU time is the sum over the ranks. It prints medians of
``--repeats`` runs and the ratios against the one-process run of the same session:

- 1 process at ``--threads`` threads (default 2, the machine's cores), and at 1 thread;
- 2 ranks of 1 thread each: each rank reads all views' headers but computes only its share;
- peak memory of 1 process at 10, 40 and 160 views (``--memory-views``).

    python benchmarks/reconstruct_scale.py --views 240 --repeats 3

``--worker`` is the mode each measured process runs in (it writes its numbers to a JSON file).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SOURCES = 10
OPTIONS = ["--num-views", "3", "--device", "cpu"]


def write_scene(root: Path, views: int, height: int, width: int) -> Path:
    from mvsblocks.io import read_pair, write_pair
    from mvsblocks.synthetic import write_synthetic_scenes

    scan = write_synthetic_scenes(root, 1, num_views=views, height=height, width=width, num_depth=32)[0]
    pairs = read_pair(scan / "pair.txt")
    write_pair(scan / "pair.txt", [pair._replace(sources=pair.sources[:SOURCES]) for pair in pairs], overwrite=True)
    return scan


def _memory_mib() -> tuple[float, float]:
    """``(now, peak)`` resident memory of this process in MiB (``VmRSS``, ``VmHWM``: reset by exec, unlike
    ``ru_maxrss``, which a process started by ``fork`` + ``exec`` inherits from its parent)."""
    fields = dict(line.split(":", 1) for line in Path("/proc/self/status").read_text().splitlines() if ":" in line)
    return tuple(int(fields[name].split()[0]) / 1024 for name in ("VmRSS", "VmHWM"))


def worker(scan: str, out: str, report: str, threads: int) -> None:
    """One measured process (or one rank): reconstruct, then write wall and CPU time and peak memory."""
    import torch

    torch.set_num_threads(threads)
    from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct

    start_mib, _ = _memory_mib()
    before = resource.getrusage(resource.RUSAGE_SELF)
    start = time.perf_counter()
    result = reconstruct(scan, out, ReconstructConfig(num_views=3, device="cpu"))
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    rank = int(os.environ.get("RANK", "0"))
    numbers = {"wall": wall, "cpu": cpu, "peak_mib": _memory_mib()[1], "start_mib": start_mib,
               "views": len(result.depth_paths), "points": result.num_points}  # fmt: skip
    Path(f"{report}.rank{rank}.json").write_text(json.dumps(numbers))


def run(scan: Path, folder: Path, ranks: int, threads: int, side_by_side: int = 1) -> dict:
    """One fresh reconstruction in ``ranks`` processes of ``threads`` threads; the numbers of each rank.

    ``side_by_side`` > 1: that many independent one-process runs of the whole scene at the same time (the
    machine's own slow-down when its cores are all busy); each is reported as a rank.
    """
    out, report = folder / f"out{time.monotonic_ns()}", folder / f"report{time.monotonic_ns()}"
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    env.pop("RANK", None), env.pop("WORLD_SIZE", None)
    commands = []
    for k in range(side_by_side):
        me = [str(Path(__file__).resolve()), "--worker", str(scan), f"{out}{k}", f"{report}{k}", str(threads)]
        if ranks == 1:
            commands.append([sys.executable, *me])
        else:
            commands.append([sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={ranks}",
                             "--standalone", *me])  # fmt: skip
    start = time.perf_counter()
    processes = [subprocess.Popen(c, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for c in commands]
    for process in processes:
        _, stderr = process.communicate()
        if process.returncode:
            raise RuntimeError(f"{process.args} failed: {stderr.decode()[-2000:]}")
    wall = time.perf_counter() - start
    names = [f"{report}{k}.rank{r}.json" for k in range(side_by_side) for r in range(ranks)]
    per_rank = [json.loads(Path(name).read_text()) for name in names]
    files = {p.name: p.read_bytes() for p in sorted(Path(f"{out}0", "depths").iterdir())}
    files["fused.ply"] = Path(f"{out}0", "fused.ply").read_bytes()
    return {"wall": wall, "ranks": per_rank, "files": files}


def _median(runs: list[dict], key) -> float:
    return statistics.median(key(r) for r in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=240)
    parser.add_argument("--height", type=int, default=64)
    parser.add_argument("--width", type=int, default=96)
    parser.add_argument("--threads", type=int, default=2, help="threads of the one-process run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--memory-views", type=int, nargs="*", default=[10, 40, 160])
    parser.add_argument("--worker", nargs=4, metavar=("SCAN", "OUT", "REPORT", "THREADS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        scan, out, report, threads = args.worker
        worker(scan, out, report, int(threads))
        return
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        scan = write_scene(folder / "scene", args.views, args.height, args.width)
        setups = {f"1 process x {args.threads} threads": (1, args.threads, 1), "1 process x 1 thread": (1, 1, 1),
                  "2 ranks x 1 thread": (2, 1, 1), "2 side-by-side processes": (1, 1, 2)}  # fmt: skip
        results = {name: [run(scan, folder, *setup) for _ in range(args.repeats)] for name, setup in setups.items()}
        print(f"{args.views} views {args.height}x{args.width}, {SOURCES} sources each, median of {args.repeats} runs")
        base = results[f"1 process x {args.threads} threads"]
        base_wall, base_cpu = (
            _median(base, lambda r: r["ranks"][0]["wall"]),
            _median(base, lambda r: r["ranks"][0]["cpu"]),
        )
        one_cpu = _median(results["1 process x 1 thread"], lambda r: r["ranks"][0]["cpu"])
        for name, runs in results.items():
            wall = _median(runs, lambda r: max(rank["wall"] for rank in r["ranks"]))
            cpu = _median(runs, lambda r: sum(rank["cpu"] for rank in r["ranks"]))
            launch = _median(runs, lambda r: r["wall"])
            per_rank = [(_median(runs, lambda r, k=k: r["ranks"][k]["cpu"]),
                         _median(runs, lambda r, k=k: r["ranks"][k]["peak_mib"]))
                        for k in range(len(runs[0]["ranks"]))]  # fmt: skip
            ranks = ", ".join(f"{c:.1f} s {m:.0f} MiB" for c, m in per_rank)
            same = all(r["files"] == base[0]["files"] for r in runs)
            print(f"  {name:24s} wall {wall:6.1f} s ({wall / base_wall:4.2f}x; {1000 * wall / args.views:4.0f} ms per "
                  f"view; {launch:5.1f} s with the launch), CPU {cpu:6.1f} s ({cpu / base_cpu:4.2f}x the "
                  f"{args.threads}-thread process, {cpu / one_cpu:4.2f}x the 1-thread one); per rank CPU and peak: "
                  f"{ranks}; depth maps and fused.ply byte-identical to 1 process: {same}")  # fmt: skip
        side = _median(results["2 side-by-side processes"], lambda r: sum(rank["cpu"] for rank in r["ranks"]) / 2)
        sharded = _median(results["2 ranks x 1 thread"], lambda r: sum(rank["cpu"] for rank in r["ranks"]))
        print(f"  with both cores busy a 1-thread process takes {side / one_cpu:4.2f}x its CPU time alone; the 2 "
              f"ranks take {sharded / side:4.2f}x the CPU time of one such process")  # fmt: skip
        print("peak memory of one process (1 thread) by the number of views:")
        peaks = {}
        for views in args.memory_views:
            scene = write_scene(folder / f"scene{views}", views, args.height, args.width)
            runs = [run(scene, folder, 1, 1) for _ in range(args.repeats)]
            peaks[views] = _median(runs, lambda r: r["ranks"][0]["peak_mib"])
            above = _median(runs, lambda r: r["ranks"][0]["peak_mib"] - r["ranks"][0]["start_mib"])
            ratio = peaks[views] / peaks[args.memory_views[0]]
            print(f"  {views:5d} views: peak {peaks[views]:6.0f} MiB ({ratio:4.2f}x the {args.memory_views[0]}-view "
                  f"run; {above:5.0f} MiB above the process's size before reconstruct)")  # fmt: skip


if __name__ == "__main__":
    main()
