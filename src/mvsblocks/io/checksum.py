"""SHA-256 checksums of checkpoint payloads: stored inside the payload, verified when it is read back.

``torch.load`` does not check the CRCs of its zip records, so a flipped byte inside a tensor loads
silently. The trainer therefore stores ``payload["sha256"]``, the digest of the payload's content: every
key and value in a canonical order, each tensor by dtype, shape and raw bytes. The file stays a plain
``{'epoch', 'model', 'optimizer', ...}`` dict that ``torch.load(weights_only=True)`` reads; a reader
that knows nothing of the checksum ignores one more key.

Example:
    >>> payload = with_checksum({"step": 3, "model": {"w": torch.ones(2)}})
    >>> verify_checksum(payload, "model_000000.ckpt")
    True
    >>> payload["model"]["w"][0] = 2.0  # one changed value
    >>> verify_checksum(payload, "model_000000.ckpt")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: model_000000.ckpt is corrupted: the SHA-256 of its content ...
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Mapping
from typing import Any

import torch

__all__ = ["CHECKSUM_KEY", "payload_digest", "verify_checksum", "with_checksum"]

#: the payload entry that holds the hex digest
CHECKSUM_KEY = "sha256"


def _update(digest: Any, value: Any) -> None:
    if isinstance(value, torch.Tensor):
        tensor = value.detach().cpu().contiguous()
        digest.update(f"T{tensor.dtype}{tuple(tensor.shape)};".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().data)
    elif isinstance(value, Mapping):
        digest.update(f"M{len(value)};".encode())
        for key in sorted(value, key=repr):
            _update(digest, key)
            _update(digest, value[key])
    elif isinstance(value, (list, tuple)):  # a tuple may come back as a list: the same content
        digest.update(f"L{len(value)};".encode())
        for item in value:
            _update(digest, item)
    else:
        digest.update(f"{type(value).__name__}:{value!r};".encode())


def payload_digest(payload: Mapping[str, Any]) -> str:
    """The hex SHA-256 of ``payload``'s content, its ``sha256`` entry left out."""
    digest = hashlib.sha256()
    _update(digest, {k: v for k, v in payload.items() if k != CHECKSUM_KEY})
    return digest.hexdigest()


def with_checksum(payload: Mapping[str, Any]) -> dict[str, Any]:
    """``payload`` with its ``sha256`` entry (:func:`payload_digest`) added."""
    return {**payload, CHECKSUM_KEY: payload_digest(payload)}


def verify_checksum(payload: Mapping[str, Any], source: str) -> bool:
    """Check the ``sha256`` entry of a payload read from ``source`` (named in the message).

    Returns:
        True when verified; False (with a ``UserWarning``) for a payload without a checksum (written by an
        older version), which cannot be verified.

    Raises:
        ValueError: the content does not match the stored digest.
    """
    stored = payload.get(CHECKSUM_KEY)
    if stored is None:
        warnings.warn(f"{source} carries no checksum (an older checkpoint); it cannot be verified", stacklevel=3)
        return False
    actual = payload_digest(payload)
    if actual != stored:
        raise ValueError(
            f"{source} is corrupted: the SHA-256 of its content ({actual[:16]}...) differs from the one stored "
            f"when it was written ({str(stored)[:16]}...); resume from another checkpoint"
        )
    return True
