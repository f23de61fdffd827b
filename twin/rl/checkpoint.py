"""Checkpoints and shipped policies: written atomically, loaded without unpickling code.

Both are ``torch.save`` dicts of tensors, numbers, strings and lists, read back
with ``torch.load(..., weights_only=True)``, which refuses arbitrary objects.
A corrupt, truncated or mismatched file is a one-line :class:`TwinError`.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from twin.errors import TwinError

__all__ = ["save_atomic", "load_checked", "POLICY_FILE", "CHECKPOINT_FILE", "POLICY_KIND"]

POLICY_FILE = "policy.pt"
CHECKPOINT_FILE = "checkpoint.pt"
POLICY_KIND = "twin-dqn-policy/1"
CHECKPOINT_KIND = "twin-dqn-checkpoint/1"


def save_atomic(obj: dict, path: Path) -> None:
    """``torch.save`` to a temporary name beside ``path``, then rename over it."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_checked(path: Path, kind: str, what: str) -> dict:
    """Load a file written by :func:`save_atomic` and check that it is a ``kind``."""
    if not path.is_file():
        raise TwinError(f"{what} {path} not found")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for damaged files
        if "Unsupported global" in str(exc):
            raise TwinError(f"{what} {path} holds objects other than tensors and numbers; refusing to "
                            "unpickle it (only files written by `twin train` load)") from None
        detail = " ".join(str(exc).split())[:160]
        raise TwinError(f"{what} {path} is corrupt or truncated ({detail}); retrain it or restore the file") from None
    if not isinstance(obj, dict) or obj.get("kind") != kind:
        raise TwinError(f"{what} {path} is not a {kind} file; point to a file written by `twin train`")
    return obj
