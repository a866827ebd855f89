"""Two CPU ranks (gloo): a non-finite step on one rank is skipped, or stops the run, on both."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

WORLD_SIZE = 2
TIMEOUT_S = 120


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _worker(rank: int, ports: list[int], tmp: str) -> None:
    """One rank: rank 1 alone gets a NaN image at its 2nd batch; train with skip, then without."""
    import mvsblocks.apps.training.loop as loop
    from mvsblocks.apps.training import NonFiniteError, TrainConfig, train
    from mvsblocks.models import DDRNetConfig

    torch.set_num_threads(1)
    original, seen = loop.move_batch, [0]

    def poisoned(batch, device):
        out = original(batch, device)
        seen[0] += 1
        if rank == 1 and seen[0] == 2:
            out["imgs"] = torch.full_like(out["imgs"], float("nan"))
        return out

    loop.move_batch = poisoned
    config = TrainConfig(
        device="cpu", model=DDRNetConfig(num_hypotheses=(16, 8, 8)), height=32, width=64, views=2, num_depth=32,
        train_size=6, val_size=0, batch_size=1, epochs=1,
    )  # fmt: skip
    report: dict = {}
    for port, skip in zip(ports, (True, False)):
        os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank))
        os.environ.update(LOCAL_RANK=str(rank), WORLD_SIZE=str(WORLD_SIZE))
        seen[0] = 0
        run = Path(tmp) / f"run_{skip}"
        try:
            result = train(config.replace(out=str(run), skip_nonfinite=skip))
            params = {n: p.detach().clone() for n, p in result.model.named_parameters()}
            report[skip] = {"step": result.step, "skipped": result.skipped_steps, "params": params}
        except NonFiniteError as error:
            report[skip] = {"error": str(error)}
    torch.save(report, Path(tmp) / f"rank{rank}.pt")


def test_ranks_agree_to_skip_or_stop(tmp_path):
    context = mp.start_processes(
        _worker, args=([_free_port(), _free_port()], str(tmp_path)), nprocs=WORLD_SIZE, join=False,
        start_method="spawn",
    )  # fmt: skip
    deadline = time.monotonic() + TIMEOUT_S
    while not context.join(timeout=1):
        if time.monotonic() > deadline:
            for process in context.processes:
                if process.is_alive():
                    process.kill()
            pytest.fail(f"the ranks did not finish in {TIMEOUT_S} s (one waiting for the other?)")
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(WORLD_SIZE)]
    # skipping: both ranks skip step 2 and stay identical
    skipped = [r[True] for r in ranks]
    assert [(r["step"], r["skipped"]) for r in skipped] == [(2, 1), (2, 1)]
    assert all(torch.equal(skipped[0]["params"][n], skipped[1]["params"][n]) for n in skipped[0]["params"])
    # stopping: both ranks raise, naming the step (rank 0 sees the averaged gradients, rank 1 its own loss)
    stopped = [r[False] for r in ranks]
    assert all("at step 2 (epoch 1/1, batch 2 of 3)" in r["error"] for r in stopped)
    assert "non-finite gradients" in stopped[0]["error"] and "loss (nan)" in stopped[1]["error"]
    assert (tmp_path / "run_False" / "model_000000_step00000001.ckpt").is_file()  # the last good state
