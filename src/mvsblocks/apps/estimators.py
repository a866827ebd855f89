"""The one depth-estimator interface of the applications: the network, or a classical plane sweep.

Every application that turns views into depth maps asks a :class:`DepthEstimator`: ``reconstruct``
(``--method``), the panel (its networks and baselines), the demo (the sweep beside DDRNet) and the study.
An estimator maps ``(images, cameras, depth_values)`` to a :class:`DepthEstimate`.

- :class:`NetworkEstimator`: a :class:`~mvsblocks.models.DDRNet` in inference mode; its confidence is the
  last stage's photometric confidence, range-aware (:func:`~mvsblocks.apps.range_confidence.range_aware_confidence`),
  and its :attr:`DepthEstimate.outputs` are the network's stage outputs.
- :class:`SweepEstimator`: :func:`mvsblocks.baselines.classical_plane_sweep` (no weights), with the
  range-aware confidence ``1 - c_best / c_mean``.
- :class:`ReferenceSweepEstimator`: :func:`mvsblocks.baselines.plane_sweep` (variance, 5×5 box, winner
  take all), the reference baseline; it gives no confidence.

:func:`sweep_estimator` builds the named sweeps (:data:`SWEEPS`) and :func:`network_estimator` a network
from a shipped name or a checkpoint file.

Convention:
    ``images (B, V, 3, H, W)`` float in ``[0, 1]``, view 0 the reference; ``cameras`` a
    :class:`~mvsblocks.geometry.Cameras` at the images' resolution or a CasMVSNet ``proj_matrices``
    layout (``{"stage1": (B, V, 2, 4, 4), ...}``, the last stage at the images' resolution);
    ``depth_values (B, D)`` increasing. The estimate's maps are ``(B, H, W)`` float32 on the CPU.

Example:
    >>> from mvsblocks.geometry import Cameras
    >>> K = torch.tensor([[40.0, 0, 31.5], [0, 40, 31.5], [0, 0, 1]]).expand(1, 2, 3, 3)
    >>> E = torch.eye(4).repeat(1, 2, 1, 1); E[0, 1, 0, 3] = -1.0
    >>> images, planes = torch.rand(1, 2, 3, 64, 64), torch.linspace(10, 20, 32)[None]
    >>> out = sweep_estimator("census-guided")(images, Cameras(K, E), planes)
    >>> out.depth.shape, out.confidence.shape, out.outputs
    (torch.Size([1, 64, 64]), torch.Size([1, 64, 64]), None)
"""

from __future__ import annotations

import abc
import inspect
from collections.abc import Mapping
from typing import Any, Callable, NamedTuple, Optional, Union

import torch

from mvsblocks.apps.range_confidence import range_aware_confidence
from mvsblocks.apps.weights import load_network
from mvsblocks.baselines import classical_plane_sweep, plane_sweep, validate_sweep_options
from mvsblocks.geometry import Cameras, stage_cameras_from_casmvsnet
from mvsblocks.models import DDRNet, DDRNetConfig, DDRNetOutput

__all__ = [
    "SWEEPS",
    "DepthEstimate",
    "DepthEstimator",
    "NetworkEstimator",
    "ReferenceSweepEstimator",
    "SweepEstimator",
    "network_estimator",
    "sweep_estimator",
]

CameraInput = Union[Cameras, Mapping[str, torch.Tensor]]


class DepthEstimate(NamedTuple):
    """What an estimator gives for a batch.

    Attributes:
        depth: ``(B, H, W)`` float32 on the CPU.
        confidence: ``(B, H, W)`` in ``[0, 1]`` (float32, CPU), 0 at the ends of the sweep; ``None`` for an
            estimator without one (:class:`ReferenceSweepEstimator`).
        outputs: the network's :class:`~mvsblocks.models.DDRNetOutput` (on its device), ``None`` for a sweep.
    """

    depth: torch.Tensor
    confidence: Optional[torch.Tensor]
    outputs: Optional[DDRNetOutput] = None


class DepthEstimator(abc.ABC):
    """A depth estimator: ``estimator(images, cameras, depth_values) -> DepthEstimate`` (see the module).

    Attributes:
        name: how reports name it (``"DDRNet synthetic"``, ``"census-guided"``).
        size_multiple: the views given to it must have sides that are multiples of this.
        stage_scales: every scale must map the views' size to whole pixels.
        inverse_first_stage: the first sweep is uniform in inverse depth, so a far bound near infinity is
            cheap (a sweep takes the planes as given, so a caller that passes inverse-spaced planes gets that).
    """

    name: str
    size_multiple: int
    stage_scales: tuple[float, ...]
    inverse_first_stage: bool

    @abc.abstractmethod
    def __call__(self, images: torch.Tensor, cameras: CameraInput, depth_values: torch.Tensor) -> DepthEstimate:
        """The depth of the reference view of every batch item (see the module's convention)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


def _per_item(confidence: torch.Tensor, depth: torch.Tensor, planes: torch.Tensor, probability=None):
    items = [
        range_aware_confidence(confidence[b], depth[b], planes[b], None if probability is None else probability[b])
        for b in range(depth.shape[0])
    ]
    return torch.stack(items)


class NetworkEstimator(DepthEstimator):
    """A DDRNet (put in eval mode) as an estimator; it runs on the device of its parameters.

    Args:
        model: the network.
        name: its name in reports (default ``"DDRNet"``).
    """

    def __init__(self, model: DDRNet, name: str = "DDRNet") -> None:
        if not isinstance(model, DDRNet):
            raise TypeError(f"`model` must be a DDRNet, got {type(model).__name__}")
        self.model, self.name = model.eval(), name
        self.size_multiple = int(model.config.size_multiple)
        self.stage_scales = tuple(float(s) for s in model.config.stage_scales)
        self.inverse_first_stage = bool(model.config.inverse_depth)

    def __call__(self, images: torch.Tensor, cameras: CameraInput, depth_values: torch.Tensor) -> DepthEstimate:
        parameter = next(self.model.parameters())
        device, dtype = parameter.device, parameter.dtype
        if isinstance(cameras, Cameras):
            cameras = cameras.to(device)
        else:
            cameras = {stage: proj.to(device) for stage, proj in cameras.items()}
        with torch.inference_mode():
            out = self.model(images.to(device=device, dtype=dtype), cameras, depth_values.to(device))
            depth, first = out.depth.float().cpu(), out.stages[0]
            planes, probability = first.hypotheses[:, :, 0, 0].float().cpu(), first.probability.float().cpu()
            confidence = _per_item(out.confidence.float().cpu(), depth, planes, probability)
        return DepthEstimate(depth, confidence, out)


def _projection(cameras: CameraInput) -> torch.Tensor:
    """``(B, V, 4, 4)`` projection matrices at the images' resolution (a layout's last stage)."""
    full = cameras if isinstance(cameras, Cameras) else stage_cameras_from_casmvsnet(cameras)[-1]
    return full.projection_matrices().float()


class _Sweep(DepthEstimator):
    """The size rules of the default network, so a sweep gets exactly the views the network would."""

    def __init__(self, name: str, device: Union[str, torch.device]) -> None:
        network = DDRNetConfig()
        self.name, self.device = name, torch.device(device)
        self.size_multiple, self.stage_scales = int(network.size_multiple), tuple(network.stage_scales)
        self.inverse_first_stage = True

    def _inputs(self, images, cameras, depth_values):
        images = images.to(device=self.device, dtype=torch.float32)
        return images, _projection(cameras).to(self.device), depth_values.to(device=self.device, dtype=torch.float32)


#: The keyword options of :func:`~mvsblocks.baselines.classical_plane_sweep` and their defaults.
_SWEEP_DEFAULTS = {
    name: parameter.default
    for name, parameter in inspect.signature(classical_plane_sweep).parameters.items()
    if parameter.kind is inspect.Parameter.KEYWORD_ONLY
}


class SweepEstimator(_Sweep):
    """:func:`~mvsblocks.baselines.classical_plane_sweep` with fixed options, as an estimator.

    Args:
        name: its name in reports.
        device: where it runs (default the CPU).
        **options: the sweep's keyword options (``cost``, ``window``, ``aggregation``, ``radius``, ``eps``,
            ``subpixel``, ``grey``, ``depth_chunk``), checked here.
    """

    def __init__(self, name: str = "plane-sweep", device: Union[str, torch.device] = "cpu", **options: Any) -> None:
        super().__init__(name, device)
        unknown = sorted(set(options) - set(_SWEEP_DEFAULTS))
        if unknown:
            raise TypeError(f"SweepEstimator: unknown option(s) {unknown}; valid options are {sorted(_SWEEP_DEFAULTS)}")
        checked = {**_SWEEP_DEFAULTS, **options}
        validate_sweep_options(checked["cost"], checked["window"], checked["aggregation"], checked["radius"],
                               checked["eps"], "")  # fmt: skip
        self.options = dict(options)

    def __call__(self, images: torch.Tensor, cameras: CameraInput, depth_values: torch.Tensor) -> DepthEstimate:
        images, proj, planes = self._inputs(images, cameras, depth_values)
        out = classical_plane_sweep(images, proj, planes, **self.options)
        depth, planes = out.depth.float().cpu(), planes.cpu()
        return DepthEstimate(depth, _per_item(out.confidence.float().cpu(), depth, planes))


class ReferenceSweepEstimator(_Sweep):
    """:func:`~mvsblocks.baselines.plane_sweep` (variance, ``window`` box, winner take all); no confidence."""

    def __init__(self, name: str = "plane-sweep", device: Union[str, torch.device] = "cpu", window: int = 5) -> None:
        super().__init__(name, device)
        self.window = window

    def __call__(self, images: torch.Tensor, cameras: CameraInput, depth_values: torch.Tensor) -> DepthEstimate:
        images, proj, planes = self._inputs(images, cameras, depth_values)
        return DepthEstimate(plane_sweep(images, proj, planes, window=self.window).float().cpu(), None)


#: The named sweeps of the panel and the demo: name → ``(device) -> DepthEstimator``.
SWEEPS: dict[str, Callable[[Union[str, torch.device]], DepthEstimator]] = {
    "plane-sweep": lambda device: ReferenceSweepEstimator("plane-sweep", device),
    "census-guided": lambda device: SweepEstimator("census-guided", device, cost="census", aggregation="guided"),
    "zncc-guided": lambda device: SweepEstimator("zncc-guided", device, cost="zncc", aggregation="guided"),
}


def sweep_estimator(name: str, device: Union[str, torch.device] = "cpu") -> DepthEstimator:
    """The named sweep of :data:`SWEEPS` on ``device``.

    Raises:
        ValueError: an unknown name (the valid names are listed).
    """
    if name not in SWEEPS:
        raise ValueError(f"unknown plane sweep {name!r}; valid sweeps are {sorted(SWEEPS)}")
    return SWEEPS[name](device)


def network_estimator(weights: Optional[str], device: torch.device) -> NetworkEstimator:
    """The network of a shipped name (:func:`~mvsblocks.models.shipped_weights`) or a checkpoint file.

    ``None`` is the shipped ``synthetic`` weights (:func:`~mvsblocks.apps.weights.load_network`). The
    estimator is named ``"DDRNet {weights}"``.

    Raises:
        FileNotFoundError, CheckpointError: from :func:`~mvsblocks.apps.weights.load_network`.
    """
    return NetworkEstimator(load_network(weights, device), f"DDRNet {weights or 'synthetic'}")
