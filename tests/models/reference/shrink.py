"""One-off tool: shrink the official ``golden_official.pt`` into ``golden_official.xz`` and verify it.

Usage (needs the original file, which is not in the repository)::

    python -m tests.models.reference.shrink /path/to/golden_official.pt

It writes ``golden_official.xz`` beside this file, then rebuilds the golden dict with
:func:`tests.models.reference.golden` and checks that every tensor and every other value equals the
original bit for bit. The vendored file is fixed: rerun this only to audit it.
"""

from __future__ import annotations

import io
import lzma
import sys
from pathlib import Path

import torch

from tests.models.reference import GOLDEN, KINDS, golden, seeded_state_dict, tensor_digest

SEEDS = {"ddrnet": 1, "casmvsnet": 2}  # found by matching the stored weights; checked below
IMGS_SEED = 0


def pack(original: dict) -> dict:
    inputs = original["inputs"]
    torch.manual_seed(IMGS_SEED)
    assert torch.equal(torch.rand(inputs["imgs"].shape), inputs["imgs"]), "imgs are not torch.rand under seed 0"
    digests = {"inputs/imgs": tensor_digest(inputs["imgs"])}
    losses = [original[kind]["loss"] for kind in KINDS]
    for key in ("depth_gt_ms", "mask_ms"):  # the same targets for both kinds: stored once
        for stage in losses[0][key]:
            assert torch.equal(losses[0][key][stage], losses[1][key][stage])
    packed = {
        "about": original["about"],
        "imgs_seed": IMGS_SEED,
        "imgs_shape": tuple(inputs["imgs"].shape),
        "proj_matrices": inputs["proj_matrices"],
        "depth_values": inputs["depth_values"],
        "loss_targets": {key: losses[0][key] for key in ("depth_gt_ms", "mask_ms")},
        "digests": digests,
    }
    for kind in KINDS:
        source = original[kind]
        state_dict = seeded_state_dict(kind, SEEDS[kind])
        assert list(state_dict) == list(source["state_dict"])
        for name, tensor in source["state_dict"].items():
            assert torch.equal(state_dict[name], tensor) and state_dict[name].dtype == tensor.dtype, name
        for name, tensor in source["state_dict"].items():
            digests[f"{kind}/state_dict/{name}"] = tensor_digest(tensor)
        stages, order = {}, {}
        for stage, tensors in source["stages"].items():
            order[stage] = list(tensors)
            kept = {k: v for k, v in tensors.items() if k != "depth_values"}
            if "depth_values" in tensors:
                dv = tensors["depth_values"]
                digests[f"{kind}/stages/{stage}/depth_values"] = tensor_digest(dv)
                if torch.equal(dv, dv[:, :, :1, :1].expand_as(dv)):
                    kept["depth_planes"] = dv[:, :, 0, 0].clone()
                else:
                    count = dv.shape[1]
                    kept["depth_first"] = dv[:, 0].clone()
                    kept["depth_step"] = ((dv[:, -1] - dv[:, 0]) / (count - 1)).clone()
                    kept["depth_count"] = count
            stages[stage] = kept
        part = {"seed": SEEDS[kind], "stages": stages, "order": order}
        part["total"], part["last_stage"] = source["loss"]["total"], source["loss"]["last_stage"]
        if "refined_depth_stage1" in source:
            part["refined_depth_stage1"] = source["refined_depth_stage1"]
        packed[kind] = part
    return packed


def _same(a, b, where="") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), (where, list(a), list(b))
        for key in a:
            _same(a[key], b[key], f"{where}/{key}")
    elif torch.is_tensor(a):
        assert torch.is_tensor(b) and a.dtype == b.dtype and a.shape == b.shape and torch.equal(a, b), where
    else:
        assert a == b, where


def main(path: str) -> None:
    original = torch.load(path, weights_only=False)
    buffer = io.BytesIO()
    torch.save(pack(original), buffer)
    GOLDEN.write_bytes(lzma.compress(buffer.getvalue(), preset=9 | lzma.PRESET_EXTREME))
    _same(original, golden())
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size / 2**20:.2f} MiB); rebuilt golden equals {Path(path).name}")


if __name__ == "__main__":
    main(sys.argv[1])
