"""Two CPU processes (gloo) train a toy DDRNet with DistributedDataParallel and stay in step."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from mvsblocks.apps.training import TrainConfig, train
from mvsblocks.models import DDRNetConfig

WORLD_SIZE = 2
TIMEOUT_S = 120


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _toy(out: Path, **changes) -> TrainConfig:
    config = TrainConfig(
        out=str(out),
        device="cpu",
        model=DDRNetConfig(num_hypotheses=(16, 8, 8)),
        height=32,
        width=64,
        views=2,
        num_depth=32,
        train_size=8,
        val_size=3,
        batch_size=1,
        epochs=1,
        max_steps=3,
    )
    return config.replace(**changes)


def _worker(rank: int, port: int, tmp: str) -> None:
    """One rank: join through the torchrun environment variables, train, dump what the test compares."""
    os.environ.update(
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
        RANK=str(rank),
        LOCAL_RANK=str(rank),
        WORLD_SIZE=str(WORLD_SIZE),
    )
    torch.set_num_threads(1)
    result = train(_toy(Path(tmp) / "run"))
    assert not dist.is_initialized()  # train() created the group, so it destroyed it
    torch.save(
        {
            "params": {name: p.detach().clone() for name, p in result.model.named_parameters()},
            "grads_missing": [name for name, p in result.model.named_parameters() if p.grad is None],
            "steps": result.step,
            "losses": list(result.losses),
            "metrics": [{k: v for k, v in m.items() if k != "time_s"} for m in result.metrics],
            "checkpoint": str(result.checkpoint) if result.checkpoint else None,
        },
        Path(tmp) / f"rank{rank}.pt",
    )


def _spawn(tmp: Path) -> None:
    context = mp.start_processes(
        _worker, args=(_free_port(), str(tmp)), nprocs=WORLD_SIZE, join=False, start_method="spawn"
    )
    deadline = time.monotonic() + TIMEOUT_S
    while not context.join(timeout=1):
        if time.monotonic() > deadline:
            for process in context.processes:
                if process.is_alive():
                    process.kill()
            pytest.fail(f"distributed training did not finish in {TIMEOUT_S} s")


def test_ddp_ranks_stay_identical(tmp_path):
    _spawn(tmp_path)  # an unused parameter would make DDP raise at the second step, failing the spawn
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(WORLD_SIZE)]
    assert [r["steps"] for r in ranks] == [3, 3]
    assert all(not r["grads_missing"] for r in ranks)
    # each rank saw its own batches ...
    assert ranks[0]["losses"] != ranks[1]["losses"]
    # ... yet the gradients were averaged, so the parameters agree exactly
    params = [r["params"] for r in ranks]
    assert params[0].keys() == params[1].keys()
    different = [name for name in params[0] if not torch.equal(params[0][name], params[1][name])]
    assert not different
    # validation metrics are all-reduced: every rank reports the whole validation set
    assert ranks[0]["metrics"] == ranks[1]["metrics"]
    assert ranks[0]["metrics"][-1]["count"] == 3 * 32 * 64
    # only rank 0 writes: one checkpoint, one metrics file, and the checkpoint holds rank 0's parameters
    run = tmp_path / "run"
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "metrics.jsonl", "model_000000_step00000003.ckpt"]
    assert ranks[1]["checkpoint"] is None
    saved = torch.load(run / "model_000000_step00000003.ckpt", weights_only=True)["model"]
    assert all(torch.equal(saved[name], value) for name, value in params[0].items())


@pytest.mark.slow
def test_torchrun_cli(tmp_path):
    """The real launcher: ``python -m torch.distributed.run --nproc_per_node=2 -m mvsblocks train``."""
    run = tmp_path / "run"
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_addr=127.0.0.1"]
    command += [f"--master_port={_free_port()}", "-m", "mvsblocks", "train", "--out", str(run), "--device", "cpu"]
    command += ["--num-hypotheses", "16", "8", "8", "--height", "32", "--width", "64", "--views", "2"]
    command += ["--num-depth", "32", "--train-size", "4", "--val-size", "2", "--batch-size", "1", "--epochs", "1"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S, env=env)
    assert done.returncode == 0, done.stderr[-4000:]
    assert (run / "model_000000.ckpt").is_file()
    assert len((run / "metrics.jsonl").read_text().splitlines()) == 1
