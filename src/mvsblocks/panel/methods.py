"""The methods a panel compares: networks (shipped weights or checkpoints) and classical plane sweeps.

Every method maps one CasMVSNet batch (batch size 1) to a depth map ``(1, H, W)``; networks also return
their stage outputs, from which the panel reads the range coverage.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Optional

import torch

from mvsblocks.baselines import classical_plane_sweep, plane_sweep
from mvsblocks.geometry import casmvsnet_projection_matrices
from mvsblocks.models import DDRNet, shipped_weights
from mvsblocks.reconstruct import load_network

__all__ = ["PanelMethod", "estimate", "load_methods"]


class PanelMethod(NamedTuple):
    """One compared method: ``network`` is set for networks, ``baseline`` names a classical one."""

    name: str
    network: Optional[DDRNet] = None
    baseline: Optional[str] = None


def load_methods(weights: tuple[str, ...], baselines: tuple[str, ...], device: torch.device) -> list[PanelMethod]:
    """The networks (shipped names first, else checkpoint files) and baselines, in the given order."""
    methods = []
    for name in weights:
        shipped = name in shipped_weights()
        network = DDRNet.pretrained(name).to(device) if shipped else load_network(name, device)
        methods.append(PanelMethod(f"DDRNet {name}", network=network.eval()))
    return methods + [PanelMethod(name, baseline=name) for name in baselines]


def _baseline(name: str, images: torch.Tensor, proj: torch.Tensor, planes: torch.Tensor) -> torch.Tensor:
    if name == "plane-sweep":
        return plane_sweep(images, proj, planes, window=5)
    cost = {"census-guided": "census", "zncc-guided": "zncc"}[name]
    return classical_plane_sweep(images, proj, planes, cost=cost, aggregation="guided").depth


def estimate(method: PanelMethod, batch: dict[str, Any], device: torch.device) -> tuple[torch.Tensor, Any]:
    """``(depth (1, H, W) on the CPU, the network's outputs or None)`` of one batch of size 1."""
    images = batch["imgs"].to(device)
    layout = {stage: proj.to(device) for stage, proj in batch["proj_matrices"].items()}
    planes = batch["depth_values"].to(device)
    with torch.inference_mode():
        if method.network is not None:
            outputs = method.network(images, layout, planes)
            return outputs["depth"].float().cpu(), outputs
        proj = casmvsnet_projection_matrices(layout["stage3"])
        return _baseline(str(method.baseline), images, proj, planes).float().cpu(), None
