"""Uniform parameter averages of checkpoints (a "model soup"): :func:`average_weights`, ``mvsblocks average``.

Checkpoints fine-tuned from the same weights often sit in one basin of the loss, where the mean of their
parameters is as good as each of them or better (Wortsman et al., *Model soups*, ICML 2022). The shipped
``synthetic`` weights are such a mean (see ``docs/training-history.md``).

The sources are what ``--init-weights`` takes: shipped names, ``mvsblocks train`` checkpoints (a run folder
means its latest one) or ``{"config", "model"}`` files. They must store the same model configuration and the
same keys, shapes and dtypes. Every floating tensor is averaged in float64 and cast back; the other tensors
(BatchNorm's ``num_batches_tracked``) are taken from the first source. The result is a ``{"config", "model"}``
file that ``DDRNet``'s loaders, ``mvsblocks reconstruct --checkpoint`` and ``--init-weights`` read.

Example:
    >>> from mvsblocks.models import DDRNet
    >>> config, state = average_weights(["synthetic", "synthetic"])
    >>> reference = DDRNet.pretrained("synthetic").state_dict()
    >>> all(torch.equal(state[k], v) for k, v in reference.items())
    True
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import torch

from mvsblocks.apps.training.checkpoint import atomic_save
from mvsblocks.apps.training.guard import nonfinite_names
from mvsblocks.apps.training.initial_weights import InitialWeights, config_differences, read_initial_weights
from mvsblocks.io.checksum import with_checksum
from mvsblocks.models import DDRNetConfig
from mvsblocks.settings import documented, setting, to_plain
from mvsblocks.validation import RangeError

__all__ = ["AVERAGE_FORMAT", "AverageConfig", "average_weights", "write_average"]

logger = logging.getLogger(__name__)

#: The ``format`` entry of the files :func:`write_average` writes.
AVERAGE_FORMAT = "mvsblocks.average/1"


@documented
@dataclass(frozen=True)
class AverageConfig:
    """Where ``mvsblocks average CHECKPOINT...`` writes the mean of the checkpoints' parameters.

    Example:
        >>> AverageConfig(out="soup.pt").force
        False
    """

    out: Optional[str] = setting(None, "The file to write (required; refused if it exists, unless --force).")
    force: bool = setting(False, "Replace an existing --out file.")

    def __post_init__(self) -> None:
        if not (isinstance(self.out, str) and self.out):
            raise RangeError(f"`out` must name the file to write, got {self.out!r}", argument="out", got=self.out)


def _read(source: str) -> InitialWeights:
    try:
        weights = read_initial_weights(source)
    except FileNotFoundError:
        raise FileNotFoundError(f"`checkpoints`: {source!r} is neither shipped weights nor a checkpoint") from None
    if weights.config is None:
        raise ValueError(
            f"`checkpoints`: {weights.description} stores no model config (an official checkpoint or a bare state "
            "dict?); only mvsblocks checkpoints and weights files can be averaged"
        )
    return weights


def _check_alike(first: InitialWeights, other: InitialWeights) -> None:
    differences = config_differences(other.config, first.config, labels=("this", "the first"))
    if differences:
        raise ValueError(
            f"`checkpoints`: {other.description} has another model config than {first.description}: "
            + "; ".join(differences)
        )
    a, b = first.state_dict, other.state_dict
    only = sorted(set(a) ^ set(b))
    if only:
        raise ValueError(f"`checkpoints`: {only[0]!r} is in only one of {first.description} and {other.description}")
    for key, tensor in a.items():
        if (tensor.shape, tensor.dtype) != (b[key].shape, b[key].dtype):
            raise ValueError(
                f"`checkpoints`: {key!r} is {tuple(b[key].shape)} {b[key].dtype} in {other.description} but "
                f"{tuple(tensor.shape)} {tensor.dtype} in {first.description}"
            )


def average_weights(sources: Sequence[str]) -> tuple[DDRNetConfig, dict[str, torch.Tensor]]:
    """``(config, state dict)``: the uniform mean of the parameters of the checkpoints ``sources`` names.

    Args:
        sources: at least two shipped names, checkpoint files or run folders (what ``--init-weights`` takes).

    Returns:
        Their common :class:`~mvsblocks.models.DDRNetConfig` and a state dict in DDRNet's key names: floating
        tensors are the mean (computed in float64, in the sources' dtype), the others the first source's.

    Raises:
        FileNotFoundError: a source is neither shipped weights nor a file.
        ValueError: fewer than two sources, a source without a stored config, sources whose configs, keys,
            shapes or dtypes differ, or non-finite weights; the message names the sources.
    """
    sources = [str(source) for source in sources]
    if len(sources) < 2:
        raise RangeError(
            f"`checkpoints` must name at least two checkpoints to average, got {len(sources)}",
            argument="checkpoints",
            expected="at least 2",
            got=len(sources),
        )
    first = _read(sources[0])
    total = {key: t.double() if t.is_floating_point() else t.clone() for key, t in first.state_dict.items()}
    for source in sources[1:]:
        other = _read(source)
        _check_alike(first, other)
        for key, tensor in other.state_dict.items():
            if tensor.is_floating_point():
                total[key] += tensor.double()
    state = {
        key: (t / len(sources)).to(first.state_dict[key].dtype) if t.is_floating_point() else t
        for key, t in total.items()
    }
    bad = nonfinite_names(state.items())
    if bad:
        raise RangeError(f"`checkpoints`: the average has non-finite weights in {bad[:3]}", argument="checkpoints")
    return first.config, state


def write_average(sources: Sequence[str], config: AverageConfig) -> Path:
    """Write :func:`average_weights` of ``sources`` to ``config.out`` (atomically) and return its path.

    The file holds ``{"format", "config", "model", "sources", "sha256"}``, ``sources`` being what was read.

    Raises:
        FileExistsError: ``config.out`` exists and ``config.force`` is not set (checked before reading).
        FileNotFoundError, ValueError: see :func:`average_weights`.
    """
    out = Path(str(config.out))
    if out.exists() and not config.force:
        raise FileExistsError(f"{out} already exists; pass --force (force=True) to replace it")
    model_config, state = average_weights(sources)
    payload = {"format": AVERAGE_FORMAT, "config": to_plain(model_config), "model": state, "sources": list(sources)}
    logger.info("averaged %d checkpoints into %s", len(sources), out)
    return atomic_save(with_checksum(payload), out, force=config.force)
