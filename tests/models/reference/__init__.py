"""The official reference data the parity tests read, vendored so that a plain clone runs them.

``golden()`` rebuilds ``golden_official.pt`` (made by the official DDR-Net and CasMVSNet code; see
``README.md`` here) from the shrunk copy ``golden_official.xz``: every tensor the tests compare is stored
as it was, and what is stored more compactly is rebuilt bit for bit and checked against the SHA-256 of
the original tensor. A missing or altered file is an error, never a skip.
"""

from __future__ import annotations

import hashlib
import io
import lzma
import math
import re
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

import torch

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden_official.xz"
KINDS = ("ddrnet", "casmvsnet")
_LINE = re.compile(r"(\S+) \(([\d, ]*)\) (\w+)$")


def state_dict_file(kind: str) -> Path:
    """``official_{kind}_state_dict.txt``: every key, shape and dtype of the official model, in order."""
    return _existing(HERE / f"official_{kind}_state_dict.txt")


def official_shapes(kind: str, prefix: str = "") -> dict[str, tuple[int, ...]]:
    """``{key without prefix: shape}`` for the official keys that start with ``prefix``."""
    out = {}
    for name, shape, _ in _entries(kind):
        if name.startswith(prefix):
            out[name[len(prefix) :]] = shape
    return out


def tensor_digest(t: torch.Tensor) -> str:
    """SHA-256 of a tensor's dtype, shape and bytes."""
    t = t.detach().contiguous().cpu()
    h = hashlib.sha256(f"{t.dtype}{tuple(t.shape)}".encode())
    h.update(t.view(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def seeded_state_dict(kind: str, seed: int) -> dict[str, torch.Tensor]:
    """The seeded random weights the golden vectors were made with, in the official key order.

    One ``torch.manual_seed(seed)``, then for each key in order: BatchNorm weight and ``running_var``
    ``U(0.5, 1.5)``, BatchNorm bias and ``running_mean`` ``0.1·N(0, 1)``, ``num_batches_tracked`` 0, and
    every other tensor (convolution weights and biases) ``N(0, 1)·sqrt(2 / numel(t[0]))``.
    """
    entries = _entries(kind)
    names = {name for name, _, _ in entries}
    out: dict[str, torch.Tensor] = {}
    torch.manual_seed(seed)
    for name, shape, dtype in entries:
        module, leaf = name.rsplit(".", 1)
        if leaf == "num_batches_tracked":
            out[name] = torch.zeros(shape, dtype=getattr(torch, dtype))
        elif f"{module}.running_mean" in names:
            if leaf in ("weight", "running_var"):
                out[name] = torch.empty(shape).uniform_(0.5, 1.5)
            else:
                out[name] = torch.randn(shape) * 0.1
        else:
            out[name] = torch.randn(shape) * math.sqrt(2 / math.prod(shape[1:]))
    return out


@lru_cache(maxsize=1)
def _golden() -> dict[str, Any]:
    packed = torch.load(io.BytesIO(lzma.decompress(_existing(GOLDEN).read_bytes())), weights_only=True)
    rebuilt: dict[str, dict[str, torch.Tensor]] = {}
    torch.manual_seed(packed["imgs_seed"])
    imgs = torch.rand(packed["imgs_shape"])
    rebuilt["inputs/imgs"] = {"": imgs}
    golden: dict[str, Any] = {
        "about": packed["about"],
        "inputs": {
            "imgs": imgs,
            "proj_matrices": packed["proj_matrices"],
            "depth_values": packed["depth_values"],
        },
    }
    for kind in KINDS:
        part = packed[kind]
        state_dict = seeded_state_dict(kind, part["seed"])
        rebuilt[f"{kind}/state_dict"] = state_dict
        stages = {}
        for stage, tensors in part["stages"].items():
            tensors = dict(tensors)
            planes = tensors.pop("depth_planes", None)
            if planes is not None:  # the same planes at every pixel
                tensors["depth_values"] = (
                    planes.view(*planes.shape, 1, 1).expand(*planes.shape, *tensors["depth"].shape[-2:]).contiguous()
                )
            first = tensors.pop("depth_first", None)
            if first is not None:  # per-pixel planes: first + index · spacing is the official tensor bit for bit
                step, count = tensors.pop("depth_step"), tensors.pop("depth_count")
                index = torch.arange(count, dtype=first.dtype).view(1, -1, 1, 1)
                tensors["depth_values"] = first.unsqueeze(1) + index * step.unsqueeze(1)
            if "depth_values" in tensors:
                rebuilt[f"{kind}/stages/{stage}/depth_values"] = {"": tensors["depth_values"]}
            stages[stage] = {key: tensors[key] for key in part["order"][stage]}
        golden[kind] = {"state_dict": state_dict, "stages": stages}
        if "refined_depth_stage1" in part:
            golden[kind]["refined_depth_stage1"] = part["refined_depth_stage1"]
        golden[kind]["loss"] = {**packed["loss_targets"], "total": part["total"], "last_stage": part["last_stage"]}
    for where, tensors in rebuilt.items():
        for key, tensor in tensors.items():
            name = f"{where}/{key}" if key else where
            if tensor_digest(tensor) != packed["digests"][name]:
                raise AssertionError(
                    f"{name} rebuilt from {GOLDEN.name} differs from the official golden file's tensor "
                    "(SHA-256 mismatch): has torch's CPU random generator changed?"
                )
    return golden


def golden() -> dict[str, Any]:
    """The official golden vectors, with the structure and values of ``golden_official.pt``.

    Keys: ``about``; ``inputs`` (``imgs``, ``proj_matrices``, ``depth_values``); per kind
    (``ddrnet``, ``casmvsnet``) ``state_dict``, ``stages`` (official output names per stage) and
    ``loss`` (``depth_gt_ms``, ``mask_ms``, ``total``, ``last_stage``); ``ddrnet`` also has
    ``refined_depth_stage1``. Each call returns fresh containers around shared, read-only-by-convention
    tensors.
    """
    g = _golden()
    out = dict(g)
    for kind in KINDS:
        out[kind] = {**g[kind], "stages": {s: dict(v) for s, v in g[kind]["stages"].items()}}
    return out


def _existing(path: Path) -> Path:
    if not path.is_file():
        raise FileNotFoundError(
            f"vendored reference data missing: {path} "
            "(it ships with the repository; see tests/models/reference/README.md)"
        )
    return path


@cache
def _entries(kind: str) -> tuple[tuple[str, tuple[int, ...], str], ...]:
    entries = []
    for line in state_dict_file(kind).read_text().splitlines():
        match = _LINE.match(line)
        if match:
            shape = tuple(int(s) for s in match.group(2).replace(" ", "").split(",") if s)
            entries.append((match.group(1), shape, match.group(3)))
    if not entries:
        raise ValueError(f"no `key (shape) dtype` lines in {state_dict_file(kind)}")
    return tuple(entries)
