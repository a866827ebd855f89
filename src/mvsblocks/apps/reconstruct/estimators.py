"""The estimator of a reconstruction (``method``), on the applications' one interface.

:func:`depth_estimator` turns :attr:`ReconstructConfig.method <mvsblocks.apps.reconstruct.ReconstructConfig>`
into a :class:`~mvsblocks.apps.estimators.DepthEstimator`, and :func:`estimate_view` runs it on one
:class:`~mvsblocks.apps.reconstruct.views.ViewBatch`.

- ``"network"``: a :class:`~mvsblocks.apps.estimators.NetworkEstimator` of
  :func:`~mvsblocks.apps.weights.load_network` (``checkpoint``); the confidence is the last stage's
  photometric confidence, range-aware.
- ``"plane-sweep"``: a :class:`~mvsblocks.apps.estimators.SweepEstimator` with the ``sweep_*`` options, on
  exactly the batches the network would get (views fitted for the default network, sides multiples of
  32; the same source views and the same depth planes); no weights are loaded. Its confidence is
  ``1 - c_best / c_mean`` in ``[0, 1]`` (:mod:`mvsblocks.baselines.classical`), so fusion's
  ``conf_threshold`` (0.8 by default) keeps the pixels whose best aggregated cost is below a fifth of
  their mean cost over the sweep.
"""

from __future__ import annotations

import torch

from mvsblocks.apps.estimators import DepthEstimator, NetworkEstimator, SweepEstimator
from mvsblocks.apps.reconstruct.config import NETWORK, ReconstructConfig
from mvsblocks.apps.reconstruct.views import ViewBatch
from mvsblocks.apps.weights import load_network

__all__ = ["depth_estimator", "estimate_view"]


def depth_estimator(config: ReconstructConfig, device: torch.device) -> DepthEstimator:
    """The estimator of ``config.method`` on ``device`` (the network is loaded here, the sweep needs nothing).

    Raises:
        FileNotFoundError, CheckpointError: from :func:`~mvsblocks.apps.weights.load_network`.
    """
    if config.method == NETWORK:
        return NetworkEstimator(load_network(config.checkpoint, device), "DDRNet")
    options = {"cost": config.sweep_cost, "window": config.sweep_window, "aggregation": config.sweep_aggregation,
               "radius": config.sweep_radius, "eps": config.sweep_eps, "subpixel": config.sweep_subpixel}  # fmt: skip
    return SweepEstimator("plane-sweep", device, **options)


def estimate_view(estimator: DepthEstimator, batch: ViewBatch) -> tuple[torch.Tensor, torch.Tensor]:
    """The reference view's depth and range-aware confidence ``(H, W)`` (float32, CPU) of one batch.

    Example:
        >>> from mvsblocks.geometry import Cameras
        >>> K = torch.tensor([[40.0, 0, 31.5], [0, 40, 31.5], [0, 0, 1]]).expand(1, 2, 3, 3)
        >>> E = torch.eye(4).repeat(1, 2, 1, 1); E[0, 1, 0, 3] = -1.0
        >>> batch = ViewBatch(torch.rand(1, 2, 3, 64, 64), Cameras(K, E), torch.linspace(10, 20, 32)[None], None, None)
        >>> estimator = depth_estimator(ReconstructConfig(method="plane-sweep"), torch.device("cpu"))
        >>> depth, confidence = estimate_view(estimator, batch)
        >>> depth.shape, bool((confidence >= 0).all() and (confidence <= 1).all())
        (torch.Size([64, 64]), True)
    """
    out = estimator(batch.imgs, batch.cameras, batch.depth_values)
    if out.confidence is None:
        raise ValueError(f"{estimator!r} gives no confidence, which fusion needs")
    return out.depth[0], out.confidence[0]
