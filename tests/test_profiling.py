"""``mvsblocks.profiling``: the peak of a call is seen even when earlier work left freed memory resident.

Oracle: the size of the tensor the call allocates. Each check runs in a fresh interpreter, so the
allocator's state is the one the script sets up, not the test session's.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

SCRIPT = """
import torch
from mvsblocks.profiling import peak_memory
torch.set_num_threads(1)
n = 2 * 1024 * 1024  # 8 MiB of float32
for _ in range(5):  # freed 8 MiB blocks raise glibc's mmap threshold, so later ones come from its heap
    x = torch.ones(n)
    x.add_(1)
    del x
print(*[peak_memory(lambda: torch.ones(n).add_(1).sum())[0] for _ in range(3)])
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="resident set size from /proc")
def test_a_call_after_freed_allocations_still_shows_its_tensor():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=120)
    peaks = [int(word) for word in out.stdout.split()]
    assert len(peaks) == 3
    assert all(peak >= 7.5 * 2**20 for peak in peaks), peaks  # 8 MiB each, not the leftovers' 0
