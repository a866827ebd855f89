"""The model in the output form of the official DDR-Net code: ``outputs, refined_depth = model(...)``.

DDR-Net's official ``train.py`` unpacks its model's forward into a CasMVSNet output dict and the list of
clamp-refined depths, and gives both to its loss. :class:`OfficialForward` wraps a
:class:`mvsblocks.models.DDRNet` so that such a script runs unchanged; :func:`official_outputs` converts
one :class:`mvsblocks.models.DDRNetOutput`.

The dict holds plain dicts under the official key names (``"depth"``, ``"photometric_confidence"``,
``"prob_volume"``, ``"depth_values"``, ``"uncertaintyMap"`` where a REM follows) and the library's
``"range_lo"``/``"range_hi"`` where a stage carries them; the last stage's entries are also at the top
level (``outputs["depth"]``), as in the official code. The refined depths are those of
:func:`mvsblocks.losses.refined_depths`: one ``(B, H_k, W_k)`` per stage that passes a range on.
"""

from __future__ import annotations

from typing import Any, Optional

import torch
from torch import nn

from mvsblocks.losses.multistage import refined_depths
from mvsblocks.models.ddrnet import DDRNet, accept_official_keys
from mvsblocks.models.outputs import OFFICIAL_KEYS, DDRNetOutput, StageOutput

__all__ = ["OfficialForward", "official_outputs"]


def _stage_dict(stage: StageOutput) -> dict[str, torch.Tensor]:
    return {OFFICIAL_KEYS.get(name, name): value for name, value in stage.items() if value is not None}


def official_outputs(
    out: DDRNetOutput, eps: float = 1e-10, soft_temperature: Optional[float] = None
) -> tuple[dict[str, Any], list[torch.Tensor]]:
    """``(outputs, refined_depth)`` in the form of the official DDR-Net forward.

    Args:
        out: the model's :class:`DDRNetOutput`.
        eps, soft_temperature: of the clamp-refined depth (the model config's ``clamp_eps`` and
            ``soft_temperature``; see :func:`mvsblocks.losses.clamp_refined_depth`).

    Returns:
        ``outputs``: ``{"stage1": {...}, ..., **last stage}`` of plain dicts; ``refined_depth``: the list of
        the refined depths ``(B, H_k, W_k)`` of the stages that have one, coarse first.

    Example:
        >>> t = torch.zeros(1, 2, 2)
        >>> first = StageOutput(t, t, t[:, None], t[:, None] + 1.0)
        >>> out = DDRNetOutput((first, StageOutput(t, t, t[:, None], t[:, None], None, t, t + 2.0)))
        >>> outputs, refined = official_outputs(out)
        >>> sorted(outputs["stage1"]), len(refined), refined[0].shape
        (['depth', 'depth_values', 'photometric_confidence', 'prob_volume'], 1, torch.Size([1, 2, 2]))
    """
    if not isinstance(out, DDRNetOutput):
        raise TypeError(f"`out` must be a DDRNetOutput (the model's output), got {type(out).__name__}")
    outputs: dict[str, Any] = {f"stage{k + 1}": _stage_dict(stage) for k, stage in enumerate(out.stages)}
    outputs.update(_stage_dict(out.stages[-1]))
    refined = [r for r in refined_depths(out, eps, soft_temperature) if r is not None]
    return outputs, refined


class OfficialForward(nn.Module):
    """A :class:`mvsblocks.models.DDRNet` whose forward returns ``(outputs, refined_depth)`` (the official form).

    The adapter shares the model's blocks and their parameter names (``feature.*``, ``stages.k.*``), so
    ``adapter.state_dict()`` is the model's, and ``adapter.load_state_dict`` takes the library's and the
    official checkpoints' keys, as the official ``train.py`` loads them.

    Args:
        model: the wrapped :class:`mvsblocks.models.DDRNet`; the refined depths use its config's
            ``clamp_eps`` and ``soft_temperature``, and its kernel policy (:meth:`DDRNet.set_kernels`) holds.

    Shape:
        - input: ``imgs (B, V, 3, H, W)``, the CasMVSNet ``proj_matrices`` dict or :class:`Cameras`,
          ``depth_values (B, D0)``
        - output: see :func:`official_outputs`

    Example:
        >>> from mvsblocks.models import DDRNet, DDRNetConfig
        >>> from mvsblocks.geometry import Cameras
        >>> model = OfficialForward(DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8)))).eval()
        >>> K = torch.tensor([[40.0, 0, 16], [0, 40, 16], [0, 0, 1]]).expand(1, 2, 3, 3)
        >>> E = torch.eye(4).repeat(1, 2, 1, 1); E[0, 1, 0, 3] = -10.0
        >>> imgs, depth_values = torch.rand(1, 2, 3, 32, 32), torch.linspace(400, 900, 64)[None]
        >>> outputs, refined_depth = model(imgs, Cameras(K, E), depth_values)
        >>> outputs["depth"].shape, [tuple(r.shape) for r in refined_depth]
        (torch.Size([1, 32, 32]), [(1, 8, 8), (1, 16, 16)])
    """

    def __init__(self, model: DDRNet) -> None:
        super().__init__()
        if not isinstance(model, DDRNet):
            raise TypeError(f"`model` must be a DDRNet, got {type(model).__name__}")
        object.__setattr__(self, "_model", model)  # not a submodule: its blocks are adopted below
        for name, child in model.named_children():
            self.add_module(name, child)
        self._register_load_state_dict_pre_hook(accept_official_keys, with_module=True)

    @property
    def model(self) -> DDRNet:
        """The wrapped model (its blocks are this adapter's)."""
        return self._model

    def train(self, mode: bool = True) -> OfficialForward:
        self._model.train(mode)
        return super().train(mode)

    def forward(self, imgs: torch.Tensor, cameras: Any, depth_values: torch.Tensor):
        out = self._model(imgs, cameras, depth_values)
        config = self._model.config
        return official_outputs(out, config.clamp_eps, config.soft_temperature)
