"""A reconstruction sharded over ranks writes exactly the files of one process (the oracle), byte for byte.

The ranks are real processes joined through the torchrun environment variables (gloo on the CPU): spawned
here, or launched by ``torchrun`` itself (slow set). Each rank runs one thread, as does the one-process run.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp

from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct
from mvsblocks.apps.reconstruct.fused_cloud import fuse_share, join_parts
from mvsblocks.apps.reconstruct.sharding import balanced_shares, open_ranks
from mvsblocks.fusion import FusionConfig, FusionView, fuse_and_count
from mvsblocks.io import write_ply
from mvsblocks.synthetic import Plane, horizontal_rig, render_depth, write_synthetic_scenes

TIMEOUT_S = 120
NUM_VIEWS = 6
CONFIG = ReconstructConfig(num_views=3, device="cpu", max_size=96)
#: what a run's manifest reports that depends on the time it took
TIMINGS = ("depth_seconds_per_view",)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    root = tmp_path_factory.mktemp("scenes")
    return write_synthetic_scenes(root, 1, num_views=NUM_VIEWS, height=64, width=96, num_depth=32)[0]


@pytest.fixture(scope="module")
def oracle(scan, tmp_path_factory):
    """The one-process run (one thread): ``{relative path: bytes}`` of its output folder."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out = tmp_path_factory.mktemp("oracle") / "out"
        reconstruct(scan, out, CONFIG)
    finally:
        torch.set_num_threads(threads)
    return _files(out)


def _files(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones included); the manifest without its timings."""
    files = {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
    manifest = json.loads(files.pop("reconstruct.json"))
    for key in TIMINGS:
        manifest["report"].pop(key)
    files["reconstruct.json"] = json.dumps(manifest, sort_keys=True).encode()
    return files


def _rank(rank: int, world_size: int, port: int, scan: str, out: str, die_at: int, force: bool, fail: bool) -> None:
    """One rank, joined as torchrun would; ``die_at``: on the last rank, exit hard at that view of its share
    (``fail``: raise an error there instead)."""
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), LOCAL_RANK=str(rank),
                      WORLD_SIZE=str(world_size))  # fmt: skip
    torch.set_num_threads(1)
    from mvsblocks.apps.reconstruct import depth_stage, fused_cloud, range_pass
    from mvsblocks.io import write_image

    written, fused, probed = [], [], []  # what this rank did: its depth maps, fusion references, range probes
    write_view, fuse_views, probe = depth_stage._write_view, fused_cloud.fuse_views, range_pass._probe

    def counted_probe(views, estimator, pair, evidence, num_views):
        probed.append(pair.ref_view)
        return probe(views, estimator, pair, evidence, num_views)

    def counted_write(paths, batch, depth, confidence):
        if die_at >= 0 and rank == world_size - 1 and len(written) == die_at:  # killed while it writes a view
            write_image(paths.image, batch.reference.image.permute(1, 2, 0), overwrite=True)
            if fail:
                raise OSError(28, "No space left on device (simulated)")
            os._exit(3)
        written.append(int(paths.depth.stem))
        write_view(paths, batch, depth, confidence)

    def counted_fusion(views, pairs, config, indices, progress=None):
        fused.extend(views.view_ids[i] for i in indices)
        return fuse_views(views, pairs, config, indices, progress)

    depth_stage._write_view, fused_cloud.fuse_views, range_pass._probe = counted_write, counted_fusion, counted_probe
    try:
        result = reconstruct(scan, out, dataclasses.replace(CONFIG, force=force))
    except Exception as error:
        Path(out, f"../rank{rank}.json").write_text(json.dumps({"error": type(error).__name__, "message": str(error)}))
        deadline = time.monotonic() + 30  # the spawner kills the others once one fails: let them finish first
        while rank and not Path(out, "../rank0.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        raise
    report = {"skipped": result.skipped_views, "points": result.num_points, "written": written, "fused": fused,
              "probed": probed}  # fmt: skip
    Path(out, f"../rank{rank}.json").write_text(json.dumps(report))


def _spawn(world_size: int, scan: Path, out: Path, die_at: int = -1, force: bool = False, fail: bool = False) -> bool:
    """Run ``world_size`` ranks; whether they all succeeded (a rank that exits makes the others stop)."""
    context = mp.start_processes(_rank, args=(world_size, _free_port(), str(scan), str(out), die_at, force, fail),
                                 nprocs=world_size, join=False, start_method="spawn")  # fmt: skip
    deadline = time.monotonic() + TIMEOUT_S
    try:
        while not context.join(timeout=1):
            if time.monotonic() > deadline:
                pytest.fail(f"the sharded reconstruction did not finish in {TIMEOUT_S} s")
    except (mp.ProcessExitedException, mp.ProcessRaisedException):
        return False
    finally:
        for process in context.processes:
            if process.is_alive():
                process.kill()
    return True


def test_two_ranks_write_the_one_process_files(scan, oracle, tmp_path):
    assert _spawn(2, scan, tmp_path / "out")
    assert _files(tmp_path / "out") == oracle
    reports = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]
    assert [(r["skipped"], r["points"]) for r in reports] == [(0, reports[0]["points"])] * 2  # one result
    # each view's depth map was made once, and each view fused once, the work split in two halves
    for key in ("written", "fused"):
        assert sorted(reports[0][key] + reports[1][key]) == list(range(NUM_VIEWS))
        assert [len(r[key]) for r in reports] == [NUM_VIEWS // 2] * 2


@pytest.mark.slow
def test_a_killed_rank_is_redone_on_resume_with_other_world_sizes(scan, oracle, tmp_path):
    out = tmp_path / "out"
    assert not _spawn(2, scan, out, die_at=1)  # rank 1 dies writing its second view
    assert not (out / "fused.ply").exists()
    assert _spawn(3, scan, out)  # the stale lock is broken, the leftovers removed, the missing views redone
    skipped = json.loads((tmp_path / "rank0.json").read_text())["skipped"]
    assert 1 <= skipped < NUM_VIEWS  # rank 1's first view survived, its second did not
    assert _files(out) == {**oracle, "reconstruct.json": _with_skipped(oracle["reconstruct.json"], skipped)}
    resumed = reconstruct(scan, out, CONFIG)  # and one process resumes it: nothing to redo
    assert resumed.skipped_views == NUM_VIEWS


@pytest.mark.slow
def test_two_ranks_force_over_another_run(scan, oracle, tmp_path):
    out = tmp_path / "out"
    reconstruct(scan, out, dataclasses.replace(CONFIG, max_size=64))  # another run's outputs
    assert _spawn(2, scan, out, force=True)  # staged by rank 0, written by both, swapped in at the end
    assert _files(out) == oracle


@pytest.mark.slow
def test_an_error_on_one_rank_stops_every_rank_and_leaves_the_folder_resumable(scan, oracle, tmp_path):
    out = tmp_path / "out"
    assert not _spawn(2, scan, out, die_at=1, fail=True)
    reports = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]
    assert reports[1]["error"] == "OSError"  # the rank that failed raises its own error ...
    assert reports[0]["error"] == "RankFailedError" and "rank 1" in reports[0]["message"]  # ... the other names it
    assert "No space left" in reports[0]["message"]
    assert not (out / ".mvsblocks.lock").exists()  # rank 0 released the lock
    assert not (out / "fused.ply").exists()
    assert reconstruct(scan, out, CONFIG).skipped_views >= 1  # one process resumes
    assert _files(out) == {**oracle, "reconstruct.json": _files(out)["reconstruct.json"]}


def _with_skipped(manifest: bytes, skipped: int) -> bytes:
    data = json.loads(manifest)
    data["report"]["skipped"] = skipped
    return json.dumps(data, sort_keys=True).encode()


@pytest.mark.slow
def test_two_ranks_on_a_colmap_model(tmp_path):
    """Each rank converts the model itself; rank 0's ranges (sparse points, probes) reach every rank."""
    from tests.apps.reconstruct.scene_helpers import make_scene, write_colmap

    scene = make_scene(0)
    near = scene.xyz[:, 2] < np.quantile(scene.xyz[:, 2], 0.5)  # no sparse point far away: views are probed
    workspace = write_colmap(scene._replace(visibility=scene.visibility & near), tmp_path / "ws", binary=False)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        reconstruct(workspace, tmp_path / "one", CONFIG)
    finally:
        torch.set_num_threads(threads)
    ranges = json.loads((tmp_path / "one" / "ranges.json").read_text())
    probed = sorted(int(view) for view, entry in ranges.items() if entry["how"] == "sparse+probe")
    assert len(probed) >= 2
    assert _spawn(2, workspace, tmp_path / "two")
    assert _files(tmp_path / "two") == _files(tmp_path / "one")
    reports = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]
    done = reports[0]["probed"] + reports[1]["probed"]
    assert len(set(done)) == len(done) and set(probed) <= set(done)  # each open view probed once ...
    assert all(r["probed"] for r in reports)  # ... the probes shared by the ranks


@pytest.mark.slow
def test_torchrun_cli(scan, oracle, tmp_path):
    """The real launcher: ``python -m torch.distributed.run --nproc_per_node=2 -m mvsblocks reconstruct``."""
    out = tmp_path / "out"
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_addr=127.0.0.1"]
    command += [f"--master_port={_free_port()}", "-m", "mvsblocks", "reconstruct", str(scan), "--out", str(out)]
    command += ["--num-views", "3", "--device", "cpu", "--max-size", "96", "--threads", "1"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S, env=os.environ.copy())
    assert done.returncode == 0, done.stderr[-4000:]
    assert _files(out) == oracle
    assert done.stdout.count("fused points in") == 1, done.stdout  # rank 0 alone reports the result


def test_one_process_ranks():
    with open_ranks(None) as ranks:
        assert (ranks.rank, ranks.world_size, ranks.is_main) == (0, 1, True)
        assert ranks.main_only(lambda: 7) == 7 and ranks.each(lambda: 8) == [8]


def test_a_sharded_run_refuses_an_indexed_device(monkeypatch):
    monkeypatch.setenv("WORLD_SIZE", "2")
    with pytest.raises(ValueError, match="--device cuda"), open_ranks("cuda:1"):
        pass


def _optimum(costs: list[float], parts: int) -> float:
    """The smallest largest share over every contiguous split (brute force)."""
    n, best = len(costs), float("inf")
    for cuts in itertools.combinations_with_replacement(range(n + 1), parts - 1):
        bounds = [0, *cuts, n]
        best = min(best, max(sum(costs[a:b]) for a, b in zip(bounds, bounds[1:])))
    return best


@pytest.mark.parametrize("parts", [1, 2, 3, 5])
def test_balanced_shares_are_contiguous_and_near_the_best_split(parts):
    generator = torch.Generator().manual_seed(parts)
    for _ in range(20):
        n = int(torch.randint(0, 9, (1,), generator=generator))
        costs = (torch.rand(n, generator=generator) * 100 + 1).tolist()
        shares = balanced_shares(costs, parts)
        assert len(shares) == parts and [i for share in shares for i in share] == list(range(n))
        largest = max((sum(costs[i] for i in share) for share in shares), default=0.0)
        assert largest <= _optimum(costs, parts) + max(costs, default=0.0) + 1e-9


def test_balanced_shares_refuse_bad_input():
    with pytest.raises(ValueError, match="`parts`"):
        balanced_shares([1.0], 0)
    with pytest.raises(ValueError, match="`costs`"):
        balanced_shares([1.0, float("nan")], 2)


@pytest.mark.parametrize("normals", [False, True])
def test_joined_parts_are_the_one_process_ply(tmp_path, normals):
    K, E = horizontal_rig(5, 12, 16, focal=30.0, baseline=1.0)
    depth, _ = render_depth([Plane((0, 0, 50.0), (0.1, 0, -1.0))], K, E, 12, 16)
    views = [
        FusionView(d, torch.rand(12, 16), torch.rand(3, 12, 16), k.float(), e.float()) for d, k, e in zip(depth, K, E)
    ]
    pairs = [[j for j in range(5) if j != i] for i in range(5)]
    config = FusionConfig(normals=normals, conf_threshold=0.2)
    whole = fuse_and_count(views, pairs, config)
    expected = write_ply(tmp_path / "one.ply", whole.cloud).read_bytes()
    shares = balanced_shares([1.0] * 5, 3)
    parts = [fuse_share(views, pairs, config, share, tmp_path, rank) for rank, share in enumerate(shares)]
    assert join_parts(parts, tmp_path / "joined.ply", normals) == whole.cloud.points.shape[0] > 0
    assert (tmp_path / "joined.ply").read_bytes() == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["joined.ply", "one.ply"]  # the parts are gone
    counts = [sum(column) for column in zip(*(part.counts for part in parts))]
    assert counts == list(whole.counts)


def test_fusing_views_refuses_indices_out_of_range(tmp_path):
    K, E = horizontal_rig(2, 8, 8, focal=20.0, baseline=1.0)
    views = [
        FusionView(torch.ones(8, 8), torch.ones(8, 8), torch.rand(3, 8, 8), k.float(), e.float()) for k, e in zip(K, E)
    ]
    with pytest.raises(ValueError, match="`indices`"):
        fuse_share(views, [[1], [0]], FusionConfig(), [0, 2], tmp_path)
    assert not list(tmp_path.iterdir())  # no part file left
