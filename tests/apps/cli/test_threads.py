"""Torch's CPU threads: ``--threads``, the user's OMP/MKL variables, else the cores the process may run on."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

from mvsblocks.apps.cli import main

TOY_SCENE = ["--scenes", "1", "--views", "2", "--height", "32", "--width", "32", "--planes", "8"]


@pytest.fixture
def restore_threads():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize("where", ["before the command", "after the command"])
def test_threads_sets_torchs_thread_count(tmp_path, restore_threads, where):
    torch.set_num_threads(2)
    out = str(tmp_path / "scenes")
    argv = ["--threads", "1", "generate", out, *TOY_SCENE]
    if where == "after the command":
        argv = ["generate", out, *TOY_SCENE, "--threads", "1"]
    assert main(argv) == 0
    assert torch.get_num_threads() == 1


def test_a_bad_thread_count_is_refused_naming_the_flag(tmp_path, capsys, restore_threads):
    assert main(["--threads", "0", "generate", str(tmp_path / "scenes"), *TOY_SCENE]) == 2
    assert "mvsblocks generate: error: --threads: `threads` must be an integer >= 1, got 0" in capsys.readouterr().err
    assert not (tmp_path / "scenes").exists()


def test_the_help_documents_the_thread_knobs():
    text = subprocess.run(
        [sys.executable, "-m", "mvsblocks", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "--threads N" in text and "OMP_NUM_THREADS" in text and "MKL_NUM_THREADS" in text
    demo = subprocess.run(
        [sys.executable, "-m", "mvsblocks", "demo", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "--threads N" in demo and "OMP_NUM_THREADS" in demo


#: a child that narrows its CPU set after torch is imported (as ``taskset -p`` or a scheduler would), then runs
#: a command and prints torch's thread count
_CHILD = """
import os, sys, torch
from mvsblocks.apps.cli import main
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
assert main(["generate", sys.argv[1], "--views", "2", "--height", "32", "--width", "32", "--planes", "8"]) == 0
print(torch.get_num_threads(), len(os.sched_getaffinity(0)))
"""


def _child_threads(tmp_path, **variables: str) -> tuple[int, int]:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env.update(variables)
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(tmp_path / "scenes")], capture_output=True, text=True, env=env, check=True
    )
    threads, cores = map(int, done.stdout.splitlines()[-1].split())
    return threads, cores


needs_two_cores = pytest.mark.skipif(
    not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2, reason="needs an affinity of 2+ CPUs"
)


@needs_two_cores
def test_the_default_is_the_cores_the_process_may_run_on(tmp_path):
    assert _child_threads(tmp_path) == (1, 1)


@needs_two_cores
def test_the_users_omp_num_threads_wins(tmp_path):
    assert _child_threads(tmp_path, OMP_NUM_THREADS="2") == (2, 1)
