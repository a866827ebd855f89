"""The reference DDR-Net: FPN features, one :class:`DepthStage` per stage, REM-driven ranges.

Convention:
    ``imgs (B, V, 3, H, W)`` with view 0 the reference and ``H``, ``W`` multiples of 32 (three stages).
    Cameras come either as :class:`mvsblocks.geometry.Cameras` at the image resolution or as the
    CasMVSNet ``proj_matrices`` dict ``{"stage1": (B, V, 2, 4, 4), ...}``; ``depth_values (B, D0)``
    is the initial sweep (DTU: 192 planes from 425 mm).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from importlib import resources
from typing import Any, Optional, Union

import torch
from torch import nn

from mvsblocks.geometry.cameras import Cameras, check_casmvsnet_layout
from mvsblocks.geometry.homography_grid import sampling_dtype
from mvsblocks.interfaces import FeatureNet
from mvsblocks.losses.multistage import MultiStageDepthLoss
from mvsblocks.models.builders import (
    RegularizerFactory,
    RemFactory,
    build_stage,
    default_feature_net,
    default_regularizer_factory,
    default_rem_factory,
)
from mvsblocks.models.checkpoint import load_state_dict_strict
from mvsblocks.models.config import DDRNetConfig
from mvsblocks.models.official_keys import library_to_official_keys, official_to_library_keys
from mvsblocks.models.outputs import DDRNetOutput, StageOutput
from mvsblocks.nn.dtypes import parameter_dtype
from mvsblocks.nn.kernels import kernels_of, set_kernels
from mvsblocks.ranges.sampler_base import PreviousStage
from mvsblocks.ranges.scene import SceneRange
from mvsblocks.settings import from_plain
from mvsblocks.validation import (
    Rule,
    check_dim_size,
    check_floating,
    check_nonempty,
    check_rules,
    check_shape,
    checks,
    depth_values_rules,
    extrinsics_rules,
    intrinsics_rules,
)

__all__ = ["DDRNet", "resolve_weights", "shipped_weights"]

CameraInput = Union[Cameras, Mapping[str, torch.Tensor]]


def shipped_weights() -> list[str]:
    """The names :meth:`DDRNet.pretrained` accepts, sorted: every file ``mvsblocks/weights/{family}-v{N}.pt`` by
    its versioned name, which always holds the same numbers, and each family's alias (``synthetic``) for its
    highest ``N`` shipped, which moves when a newer version ships (:func:`resolve_weights` says which)."""
    return sorted(_shipped_names())


def resolve_weights(name: str) -> str:
    """The versioned name that ``name`` loads (itself, or an alias's newest version); else a ValueError."""
    names = _shipped_names()
    if name not in names:
        raise ValueError(f"no shipped weights named {name!r}; available: {sorted(names)}")
    return names[name]


def _shipped_names() -> dict[str, str]:
    folder = resources.files("mvsblocks").joinpath("weights")
    files = sorted(p.name[:-3] for p in folder.iterdir() if p.name.endswith(".pt")) if folder.is_dir() else []
    names = {name: name for name in files}
    for family, version in sorted((m[1], int(m[2])) for m in map(re.compile(r"(.+)-v(\d+)").fullmatch, files) if m):
        names[family] = f"{family}-v{version}"  # ascending, so the highest version is the last one written
    return names


def _check_feature_net(feature_net: nn.Module, num_stages: int) -> None:
    declared = isinstance(feature_net, nn.Module) and isinstance(feature_net, FeatureNet)
    if not declared or not isinstance(feature_net.out_channels, Sequence):
        raise TypeError(
            "`feature_net` must be an nn.Module with a sequence `out_channels` (channels per level, coarse first), "
            f"got {type(feature_net).__name__}"
        )
    if len(feature_net.out_channels) != num_stages:
        raise ValueError(
            f"`feature_net` gives {len(feature_net.out_channels)} levels ({list(feature_net.out_channels)}) "
            f"but the config has {num_stages} stages"
        )


def _stack_buffer(feat: torch.Tensor, views: int) -> torch.Tensor:
    """An empty ``(B, V, C, H, W)`` for ``V`` views like ``feat (B, C, H, W)``: per-view channels-last when ``feat``
    is (the fast kernels' features, which the one-pass warp then reads without a copy), else contiguous."""
    B, C, H, W = feat.shape
    if feat.is_contiguous(memory_format=torch.channels_last) and not feat.is_contiguous():
        return feat.new_empty(B, views, H, W, C).permute(0, 1, 4, 2, 3)
    return feat.new_empty(B, views, C, H, W)


class DDRNet(nn.Module):
    """DDR-Net (ICCV 2021), a coarse-to-fine MVS network with a learned dynamic depth range.

    Args:
        config: a :class:`DDRNetConfig` (default: the paper's settings with the library's fixes).
        feature_net: a :class:`mvsblocks.interfaces.FeatureNet` giving one feature map per stage, coarse
            first (default: the paper's FPN, :func:`mvsblocks.models.builders.default_feature_net`).
        regularizer_factory: ``(in_channels, stage) → nn.Module`` mapping a cost volume to logits
            (default: a 3D U-Net per stage).
        rem_factory: ``(num_hypotheses, stage) → nn.Module`` mapping a probability volume to the
            uncertainty ``C`` (default: the paper's REM); used when the sampler needs ``C``.

    Injected blocks keep the default parameter names (``feature.*``, ``stages.k.regularizer.*``,
    ``stages.k.rem.*``), so checkpoints of the same architecture load.

    Forward:
        ``model(imgs, cameras_or_proj_matrices, depth_values)`` →
        :class:`mvsblocks.models.DDRNetOutput`, which reads like CasMVSNet's output dict.

    Example:
        >>> model = DDRNet().eval()
        >>> imgs = torch.rand(1, 3, 3, 64, 64)
        >>> K = torch.tensor([[80.0, 0, 32], [0, 80, 32], [0, 0, 1]]).expand(1, 3, 3, 3)
        >>> E = torch.eye(4).repeat(1, 3, 1, 1); E[0, 1, 0, 3] = -20.0; E[0, 2, 0, 3] = 20.0
        >>> E[..., 2, 3] = 0.0
        >>> out = model(imgs, Cameras(K, E), torch.linspace(425.0, 935.0, 192)[None])
        >>> out["depth"].shape, out["stage1"]["depth"].shape
        (torch.Size([1, 64, 64]), torch.Size([1, 16, 16]))
    """

    def __init__(
        self,
        config: Optional[DDRNetConfig] = None,
        *,
        feature_net: Optional[nn.Module] = None,
        regularizer_factory: Optional[RegularizerFactory] = None,
        rem_factory: Optional[RemFactory] = None,
    ) -> None:
        super().__init__()
        config = config or DDRNetConfig()
        self.config = config
        self.feature = feature_net if feature_net is not None else default_feature_net(config)
        _check_feature_net(self.feature, config.num_stages)
        regularizers = regularizer_factory or default_regularizer_factory(config)
        rems = rem_factory or default_rem_factory(config)
        channels = self.feature.out_channels
        self.stages = nn.ModuleList(
            build_stage(config, k, channels[k], regularizers, rems) for k in range(config.num_stages)
        )
        self.set_kernels("fast")
        self._register_load_state_dict_pre_hook(accept_official_keys, with_module=True)

    # ------------------------------------------------------------------ inputs
    def _validate(self, imgs: torch.Tensor, depth_values: torch.Tensor) -> list[Rule]:
        check_shape(imgs, "imgs", ["B", "V", "3", "H", "W"])
        check_floating(imgs, "imgs")
        check_nonempty(imgs, "imgs", ["B", "V", "3", "H", "W"])
        if imgs.shape[1] < 2:
            raise ValueError(f"`imgs` must hold V >= 2 views, got V={imgs.shape[1]}")
        multiple = self.config.size_multiple
        H, W = imgs.shape[-2:]
        if H % multiple or W % multiple:
            raise ValueError(
                f"`imgs` height and width must be positive multiples of {multiple} for {self.config.num_stages} "
                f"stages, got (H, W)=({H}, {W}); crop or pad the images (and shift the intrinsics) first"
            )
        dtype = parameter_dtype(self)
        if dtype is not None and imgs.dtype != dtype:
            raise TypeError(
                f"`imgs` is {imgs.dtype} but the model's parameters are {dtype}: cast one to the other "
                f"(`model.to({imgs.dtype})` or `imgs.to({dtype})`), or keep float32 and use torch.autocast"
            )
        check_shape(depth_values, "depth_values", ["B", "D"])
        check_floating(depth_values, "depth_values")
        check_dim_size(depth_values, "depth_values", 0, imgs.shape[0], "B", "imgs")
        if depth_values.shape[1] < 2:
            raise ValueError(f"`depth_values` must hold D0 >= 2 planes, got shape {tuple(depth_values.shape)}")
        return depth_values_rules(depth_values)

    def _stage_projections(self, cameras: CameraInput, imgs: torch.Tensor) -> tuple[list[torch.Tensor], list[Rule]]:
        """Per-stage ``(B, V, 4, 4)`` projections (unchecked) and the value rules of the cameras."""
        if isinstance(cameras, Cameras):
            stage_cams = [cameras.scaled(s) for s in self.config.stage_scales]
            rules = intrinsics_rules(cameras.intrinsics, "cameras.intrinsics")
            rules += extrinsics_rules(cameras.extrinsics, "cameras.extrinsics")
            source = "cameras"
        elif isinstance(cameras, Mapping):
            keys = [f"stage{k + 1}" for k in range(self.config.num_stages)]
            missing = [key for key in keys if key not in cameras]
            if missing:
                raise ValueError(f"`proj_matrices` lacks {missing}; expected keys {keys} of (B, V, 2, 4, 4)")
            for key in keys:
                check_casmvsnet_layout(cameras[key], f"proj_matrices['{key}']", check_values=False)
            stage_cams = [Cameras.unchecked(cameras[key][:, :, 1, :3, :3], cameras[key][:, :, 0]) for key in keys]
            rules = []
            for key, cams in zip(keys, stage_cams):
                rules += intrinsics_rules(cams.intrinsics, f"proj_matrices['{key}'][..., 1, :3, :3] (intrinsics)")
                rules += extrinsics_rules(cams.extrinsics, f"proj_matrices['{key}'][..., 0, :, :] (extrinsics)")
            source = "proj_matrices"
        else:
            raise TypeError(
                "`cameras` must be Cameras or a CasMVSNet proj_matrices dict {'stage1': (B, V, 2, 4, 4), ...}, "
                f"got {type(cameras).__name__}"
            )
        for cams in stage_cams:
            if (cams.batch_size, cams.num_views) != tuple(imgs.shape[:2]):
                raise ValueError(
                    f"`{source}` has (B, V)={(cams.batch_size, cams.num_views)} but `imgs` has "
                    f"(B, V)={tuple(imgs.shape[:2])}; every image needs one camera"
                )
        return [c.projection_matrices() for c in stage_cams], rules

    def _features(self, imgs: torch.Tensor) -> list[torch.Tensor]:
        """Per-stage features ``(B, V, C_k, H_k, W_k)``, one FPN pass per view (BN statistics per view)."""
        stacked: list[Optional[torch.Tensor]] = [None] * self.config.num_stages
        for view in range(imgs.shape[1]):
            for k, feat in enumerate(self.feature(imgs[:, view])):
                if stacked[k] is None:
                    stacked[k] = _stack_buffer(feat, imgs.shape[1])
                stacked[k][:, view] = feat
        return stacked  # type: ignore[return-value]

    # ------------------------------------------------------------------ forward
    def forward(self, imgs: torch.Tensor, cameras: CameraInput, depth_values: torch.Tensor) -> DDRNetOutput:
        """Estimate the reference view's depth.

        Args:
            imgs: ``(B, V, 3, H, W)``, view 0 the reference.
            cameras: :class:`Cameras` at the image resolution, or the CasMVSNet ``proj_matrices`` dict.
            depth_values: ``(B, D0)`` increasing depths of the initial sweep (only the first and last
                entries and ``D0`` are used).

        Returns:
            :class:`DDRNetOutput` with one :class:`StageOutput` per stage.
        """
        rules = self._validate(imgs, depth_values)
        stage_proj, camera_rules = self._stage_projections(cameras, imgs)
        check_rules(camera_rules + rules)  # every value check of the call, one device sync
        if torch.compiler.is_compiling():  # a trace runs no value check (mvsblocks.validation)
            return self._run_stages(imgs, stage_proj, depth_values)
        with checks(False):  # checked once above: the blocks' own value checks would sync again
            return self._run_stages(imgs, stage_proj, depth_values)

    def _run_stages(self, imgs: torch.Tensor, stage_proj: list[torch.Tensor], depth_values: torch.Tensor):
        geometry = sampling_dtype(imgs.dtype)  # float64 for float64 models, else float32
        stage_proj = [p.to(geometry) for p in stage_proj]
        dv = depth_values.to(geometry)
        scene = SceneRange.from_checked(dv, self.config.first_item_only)  # its values are checked above
        features = self._features(imgs)
        outputs: list[StageOutput] = []
        prev: Optional[PreviousStage] = None
        for k, stage in enumerate(self.stages):
            out = stage(features[k], stage_proj[k], scene, prev)
            features[k] = None  # type: ignore[call-overload]  # free this level as soon as it is used
            outputs.append(out)
            prev = PreviousStage(out.depth.detach(), out.probability.detach(), out.hypotheses, out.uncertainty)
        return DDRNetOutput(tuple(outputs))

    # ------------------------------------------------------------------ helpers
    def set_kernels(self, mode: str = "fast") -> DDRNet:
        """Convert this model's blocks to the ``mode`` kernels, once; returns ``self``.

        See :func:`mvsblocks.nn.set_kernels`.

        A new model is ``"fast"``. Parameters, buffers and the state dict are unchanged by a conversion.

        Args:
            mode: ``"fast"``: on the CPU, float32 convolutions run on oneDNN in channels-last, in training
                and in inference (folded BatchNorm, cost volumes streamed through the first
                3D block without autograd). ``"plain"``: PyTorch's own modules and whole cost volumes,
                what the official code runs.

        Raises:
            ValueError: an unknown mode.
        """
        set_kernels(self, mode)
        return self

    @property
    def kernels(self) -> str:
        """``"fast"`` while a convolution runs on oneDNN, else ``"plain"`` (see :func:`~mvsblocks.nn.set_kernels`)."""
        return kernels_of(self)

    def loss(self) -> MultiStageDepthLoss:
        """The paper's loss (Eq. 8) with this config's weights: ``loss(out, depth_gt_ms, mask_ms)``."""
        return MultiStageDepthLoss(
            self.config.depth_loss_weights,
            self.config.refined_loss_weights,
            eps=self.config.clamp_eps,
            soft_temperature=self.config.soft_temperature,
        )

    def official_state_dict(self) -> dict[str, torch.Tensor]:
        """The state dict under the official key names (``cost_regularization.k.*``, ``REM.k.*``)."""
        return library_to_official_keys(self.state_dict())

    @classmethod
    def pretrained(cls, name: str = "synthetic", map_location: Any = "cpu") -> DDRNet:
        """Load weights shipped with the package (see ``docs/weights.md``), in eval mode.

        ``name`` is one of :func:`shipped_weights`: a versioned name such as ``"synthetic-v2"`` (always the same
        numbers; pin one for reproducible results) or the alias ``"synthetic"`` (the newest version).

        Raises:
            ValueError: no shipped weights of that name (the available ones are listed).
        """
        version = resolve_weights(name)
        folder = resources.files("mvsblocks").joinpath("weights")
        with resources.as_file(folder.joinpath(f"{version}.pt")) as path:
            payload = torch.load(path, map_location=map_location, weights_only=True)
        model = cls(from_plain(DDRNetConfig, payload["config"], f"shipped weights {name!r}"))
        load_state_dict_strict(model, payload["model"], f"shipped weights {name!r}")
        return model.eval()


def accept_official_keys(module, state_dict, prefix, local_metadata, strict, missing, unexpected, errors):
    """A ``load_state_dict`` pre-hook: rename official checkpoint keys in place (``load_state_dict(official)``)."""
    own = [k for k in state_dict if k.startswith(prefix)]
    renamed = official_to_library_keys({k[len(prefix) :]: state_dict[k] for k in own})
    if set(renamed) != {k[len(prefix) :] for k in own}:
        for k in own:
            del state_dict[k]
        state_dict.update({prefix + k: v for k, v in renamed.items()})
