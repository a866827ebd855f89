"""How many CPU threads torch uses: the cores this process may run on, unless the user said otherwise.

Torch sizes its intra-op thread pool once, when it is imported. A process whose CPU set is narrowed later
(``taskset -p``, a job scheduler, a container's cpuset) keeps too many threads, and every thread beyond the
cores it may use only waits for the others. :func:`configure_threads` sets the pool from, in order:

1. an explicit count (``mvsblocks --threads N``);
2. nothing, when ``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` is set: the user's choice, which torch read;
3. at most the available cores, the CPUs of ``os.sched_getaffinity`` (``os.cpu_count`` where that is
   missing); a smaller count the program already chose (``torch.set_num_threads``) is kept.

Example:
    >>> import torch
    >>> before = torch.get_num_threads()
    >>> configure_threads(1), torch.get_num_threads()
    (1, 1)
    >>> _ = configure_threads(before)
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from typing import Optional

__all__ = ["THREAD_VARIABLES", "configure_threads"]

logger = logging.getLogger(__name__)

#: Environment variables that set the thread count of torch's CPU kernels (read when torch is imported).
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _available_cores() -> int:
    """The number of CPUs this process may run on (its affinity mask), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # e.g. macOS and Windows have no affinity call
        return max(1, os.cpu_count() or 1)


def _user_thread_variables(environ: Optional[Mapping[str, str]] = None) -> dict[str, str]:
    """The thread-count variables of :data:`THREAD_VARIABLES` that are set (non-empty) in ``environ``."""
    environ = os.environ if environ is None else environ
    return {name: environ[name] for name in THREAD_VARIABLES if environ.get(name, "").strip()}


def configure_threads(threads: Optional[int] = None, environ: Optional[Mapping[str, str]] = None) -> int:
    """Set torch's intra-op thread count (see the module docstring for the order); return the count in use.

    Args:
        threads: an explicit count (>= 1), or ``None`` for the environment's or the available cores'.
        environ: the environment to read (default ``os.environ``).
    """
    import torch

    if threads is not None:
        source = "--threads"
    else:
        given = _user_thread_variables(environ)
        if given:
            logger.info("torch uses %d CPU thread(s), as %s asks", torch.get_num_threads(), _listed(given))
            return torch.get_num_threads()
        threads, source = min(torch.get_num_threads(), _available_cores()), "at most the cores this process may use"
    if threads != torch.get_num_threads():
        torch.set_num_threads(threads)
    logger.info("torch uses %d CPU thread(s) (%s)", threads, source)
    return threads


def _listed(variables: Mapping[str, str]) -> str:
    return ", ".join(f"{name}={value}" for name, value in variables.items())
