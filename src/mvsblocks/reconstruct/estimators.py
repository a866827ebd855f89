"""The depth estimators of a reconstruction: the network, or the classical plane sweep (``method``).

:func:`depth_estimator` turns :attr:`ReconstructConfig.method <mvsblocks.reconstruct.ReconstructConfig>`
into a :class:`DepthEstimator`: the function from a :class:`~mvsblocks.reconstruct.views.ViewBatch` to
its depth and confidence ``(H, W)``, and the size rules the views are fitted with.

- ``"network"``: DDRNet (:func:`~mvsblocks.reconstruct.weights.load_network`); the confidence is the
  last stage's photometric confidence.
- ``"plane-sweep"``: :func:`mvsblocks.baselines.classical_plane_sweep` with the ``sweep_*`` options, on
  exactly the batches the network would get (views fitted for the default network, sides multiples of
  32; the same source views and the same depth planes); no weights are loaded. Its confidence is
  ``1 - c_best / c_mean`` in ``[0, 1]`` (:mod:`mvsblocks.baselines.classical`), so fusion's
  ``conf_threshold`` (0.8 by default) keeps the pixels whose best aggregated cost is below a fifth of
  their mean cost over the sweep.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import torch

from mvsblocks.baselines import classical_plane_sweep
from mvsblocks.models import DDRNetConfig
from mvsblocks.reconstruct.config import NETWORK, ReconstructConfig
from mvsblocks.reconstruct.depth_stage import estimate_depth
from mvsblocks.reconstruct.range_confidence import range_aware_confidence
from mvsblocks.reconstruct.views import ViewBatch
from mvsblocks.reconstruct.weights import load_network

__all__ = ["DepthEstimator", "depth_estimator", "estimate_sweep_depth"]


class DepthEstimator(NamedTuple):
    """How a reconstruction computes depth maps.

    Attributes:
        estimate: ``estimate(batch) -> (depth, confidence)``, both ``(H, W)`` float32 on the CPU.
        size_multiple: the fitted views' sides are multiples of this.
        stage_scales: every scale must map the fitted size to whole pixels.
        inverse_first_stage: the first sweep is uniform in inverse depth (the plane sweep takes the planes as
            given, so a caller that passes inverse-spaced planes gets that too), which makes a far bound near
            infinity cheap.
    """

    estimate: Callable[[ViewBatch], tuple[torch.Tensor, torch.Tensor]]
    size_multiple: int
    stage_scales: tuple[float, ...]
    inverse_first_stage: bool = True


def estimate_sweep_depth(
    batch: ViewBatch, config: ReconstructConfig, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    """The plane sweep's depth and range-aware confidence ``(H, W)`` (float32, CPU) of one batch.

    The confidence is 0 where the depth lies within one plane of either end of the sweep
    (:func:`~mvsblocks.reconstruct.range_confidence.range_aware_confidence`).

    Example:
        >>> from mvsblocks.geometry import Cameras
        >>> K = torch.tensor([[40.0, 0, 31.5], [0, 40, 31.5], [0, 0, 1]]).expand(1, 2, 3, 3)
        >>> E = torch.eye(4).repeat(1, 2, 1, 1); E[0, 1, 0, 3] = -1.0
        >>> batch = ViewBatch(torch.rand(1, 2, 3, 64, 64), Cameras(K, E), torch.linspace(10, 20, 32)[None], None, None)
        >>> config = ReconstructConfig(method="plane-sweep")
        >>> depth, confidence = estimate_sweep_depth(batch, config, torch.device("cpu"))
        >>> depth.shape, bool((confidence >= 0).all() and (confidence <= 1).all())
        (torch.Size([64, 64]), True)
    """
    cameras = batch.cameras.to(device)
    out = classical_plane_sweep(
        batch.imgs.to(device=device, dtype=torch.float32),
        cameras.projection_matrices().float(),
        batch.depth_values.to(device=device, dtype=torch.float32),
        cost=config.sweep_cost,
        window=config.sweep_window,
        aggregation=config.sweep_aggregation,
        radius=config.sweep_radius,
        eps=config.sweep_eps,
        subpixel=config.sweep_subpixel,
    )
    depth = out.depth[0].float().cpu()
    planes = batch.depth_values[0].float().cpu()
    return depth, range_aware_confidence(out.confidence[0].float().cpu(), depth, planes)


def depth_estimator(config: ReconstructConfig, device: torch.device) -> DepthEstimator:
    """The estimator of ``config.method`` on ``device`` (the network is loaded here, the sweep needs nothing).

    Raises:
        FileNotFoundError, CheckpointError: from :func:`~mvsblocks.reconstruct.weights.load_network`.
    """
    if config.method == NETWORK:
        model = load_network(config.checkpoint, device)
        estimate = functools.partial(estimate_depth, model, device=device)
        scales = tuple(model.config.stage_scales)
        return DepthEstimator(estimate, model.config.size_multiple, scales, bool(model.config.inverse_depth))
    network = DDRNetConfig()  # the views the default network would get
    estimate = functools.partial(estimate_sweep_depth, config=config, device=device)
    return DepthEstimator(estimate, network.size_multiple, tuple(network.stage_scales))
