"""Build and load the library's C++ kernels at first use: one shared object per source, cached on disk.

A kernel source shipped in the package is compiled once per machine with the system's C++ compiler
(``$CXX``, else ``c++``, ``g++`` or ``clang++``) into ``$MVSBLOCKS_KERNEL_CACHE`` (default
``$XDG_CACHE_HOME/mvsblocks/kernels``, else ``~/.cache/mvsblocks/kernels``), under a name derived from
the source, the compiler, the flags and the CPU, and loaded with :mod:`ctypes`. Nothing is installed
beyond the package. Where no compiler works the loader returns ``None`` and says why once in the log;
the callers then run their PyTorch path (the reference the kernels are tested against).

The flags keep IEEE arithmetic: ``-O3 -march=native`` with ``-ffp-contract=off`` (no fused multiply-adds
the reference does not make) and OpenMP's ``simd`` pragmas only (no OpenMP runtime: the callers split
the work over threads themselves, see :func:`run_split`).
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable, Optional

import torch

__all__ = ["FLAGS", "cache_dir", "find_compiler", "load_kernel_library", "run_split"]

#: the compiler flags every kernel is built with
FLAGS = (
    "-O3",
    "-march=native",
    "-ffp-contract=off",
    "-fno-math-errno",
    "-fopenmp-simd",
    "-std=c++17",
    "-fPIC",
    "-shared",
)

_LOG = logging.getLogger(__name__)
_LOCK = threading.Lock()
_LOADED: dict[str, Optional[ctypes.CDLL]] = {}
_POOL: Optional[ThreadPoolExecutor] = None
_POOL_SIZE = 0


def _forget_pool() -> None:
    """In a forked child the parent's worker threads do not exist: start a new pool there."""
    global _POOL, _POOL_SIZE, _LOCK
    _POOL, _POOL_SIZE, _LOCK = None, 0, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def cache_dir() -> Path:
    """Where built kernels are kept: ``$MVSBLOCKS_KERNEL_CACHE``, else the user's cache folder."""
    if os.environ.get("MVSBLOCKS_KERNEL_CACHE"):
        return Path(os.environ["MVSBLOCKS_KERNEL_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mvsblocks" / "kernels"


def find_compiler() -> Optional[str]:
    """The C++ compiler to build with: ``$CXX`` if set, else the first of ``c++``, ``g++``, ``clang++`` found."""
    if os.environ.get("CXX"):
        return shutil.which(os.environ["CXX"]) or os.environ["CXX"]
    for name in ("c++", "g++", "clang++"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _cpu_fingerprint() -> str:
    """The CPU's instruction-set flags (``-march=native`` builds for them), or the machine name."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                return line
    except OSError:
        pass
    return platform.machine() + platform.processor()


def _build(source: Path, compiler: str) -> Path:
    """Compile ``source`` (unless a build for this source, compiler, flags and CPU is cached); its path."""
    version = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=60).stdout
    key = hashlib.sha256(
        "\0".join([source.read_text(), compiler, version, *FLAGS, _cpu_fingerprint()]).encode()
    ).hexdigest()[:16]
    target = cache_dir() / f"{source.stem}-{key}.so"
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(dir=target.parent, prefix=f".{source.stem}-", suffix=".so")
    os.close(fd)
    try:
        done = subprocess.run(
            [compiler, *FLAGS, str(source), "-o", partial], capture_output=True, text=True, timeout=300
        )
        if done.returncode != 0:
            raise RuntimeError(f"{compiler} failed on {source.name}: {done.stderr.strip()[-800:]}")
        os.replace(partial, target)  # whole or absent, also with builds racing in other processes
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    return target


def load_kernel_library(source: Path) -> Optional[ctypes.CDLL]:
    """The loaded shared object of the C++ ``source``, built on first use; ``None`` (logged once) if it can't be.

    Example:
        >>> from mvsblocks.cost.native.warp_variance import SOURCE
        >>> library = load_kernel_library(SOURCE)
        >>> library is None or hasattr(library, "mvs_warp_variance_rows")
        True
    """
    with _LOCK:
        if str(source) in _LOADED:
            return _LOADED[str(source)]
        library = None
        compiler = find_compiler()
        try:
            if compiler is None:
                raise RuntimeError("no C++ compiler found (set $CXX)")
            library = ctypes.CDLL(str(_build(source, compiler)))
        except (OSError, RuntimeError, subprocess.SubprocessError) as error:
            _LOG.warning("the native kernel %s is unavailable, using the PyTorch path: %s", source.name, error)
        _LOADED[str(source)] = library
        return library


def run_split(task: Callable[[int, int], None], count: int, min_per_thread: int = 1) -> None:
    """Run ``task(begin, end)`` over ``0 .. count`` split into contiguous parts, one per PyTorch thread.

    The kernels release the GIL (``ctypes`` calls do), so the parts run in parallel; parts smaller than
    ``min_per_thread`` items are merged (few items run on the calling thread alone).
    """
    global _POOL, _POOL_SIZE
    threads = max(1, min(torch.get_num_threads(), count // max(1, min_per_thread)))
    if threads == 1:
        task(0, count)
        return
    with _LOCK:
        if _POOL is None or threads > _POOL_SIZE:  # grown when PyTorch's thread count grows
            _POOL, _POOL_SIZE = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="mvsblocks-kernel"), threads
        pool = _POOL
    bounds = [count * i // threads for i in range(threads + 1)]
    futures = [pool.submit(task, bounds[i], bounds[i + 1]) for i in range(1, threads)]
    task(bounds[0], bounds[1])
    for future in futures:
        future.result()
