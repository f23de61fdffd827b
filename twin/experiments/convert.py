"""``twin convert``: policies and checkpoints of the earlier torch format to safetensors + JSON, once.

``twin convert FOLDER...`` turns each folder's ``policy.pt`` into
``model.safetensors`` + ``policy.json`` and its ``checkpoint.pt`` into
``checkpoint.safetensors`` (:mod:`twin.dqn.checkpoint`), with every tensor and field
unchanged, and removes the old files once the new ones load back equal.

This is the one place that still reads a torch file. It reads with
``torch.load(weights_only=True)``, which unpickles tensors, numbers, strings and
containers only, and it converts only a file whose own SHA-256 seal (written by the
twin that made it) matches its contents, so a tampered file is not carried over.
"""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import numpy as np
import torch

from twin.dqn.checkpoint import (CHECKPOINT_FILE, LEGACY_CHECKPOINT_FILE, LEGACY_POLICY_FILE, load_checkpoint,
                                 load_policy_files, save_checkpoint, save_policy)
from twin.errors import TwinError

__all__ = ["convert_folder", "legacy_digest"]

_LEGACY_POLICY_KIND = "twin-dqn-policy/1"
_LEGACY_CHECKPOINT_KIND = "twin-dqn-checkpoint/1"


def _feed(h: "hashlib._Hash", value: object) -> None:
    """The earlier format's canonical hash of ``value``: type tags, sorted dict keys, raw tensor bytes."""
    if isinstance(value, torch.Tensor):
        t = value.detach().cpu().contiguous()
        h.update(f"T{t.dtype}{tuple(t.shape)}:".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    elif isinstance(value, dict):
        h.update(f"D{len(value)}:".encode())
        for key in sorted(value, key=repr):
            h.update(f"K{key!r}:".encode())
            _feed(h, value[key])
    elif isinstance(value, (list, tuple)):
        h.update(f"L{len(value)}:".encode())
        for item in value:
            _feed(h, item)
    elif isinstance(value, np.generic):
        _feed(h, value.item())
    elif isinstance(value, bool) or value is None:
        h.update(f"B{value!r};".encode())
    elif isinstance(value, int):
        h.update(f"I{int(value)!r};".encode())
    elif isinstance(value, float):
        h.update(f"F{float(value)!r};".encode())
    elif isinstance(value, (str, bytes)):
        h.update(f"S{value!r};".encode())
    else:
        raise TypeError(f"cannot checksum a {type(value).__name__}")


def legacy_digest(obj: dict) -> str:
    """The SHA-256 seal of an earlier-format file's fields (all but ``sha256``)."""
    h = hashlib.sha256()
    _feed(h, {k: v for k, v in obj.items() if k != "sha256"})
    return h.hexdigest()


def _load_legacy(path: Path, kind: str) -> dict:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for damaged or foreign files
        raise TwinError(f"{path} is not a readable earlier-format twin file ({' '.join(str(exc).split())[:120]})"
                        ) from None
    if not isinstance(obj, dict) or obj.get("kind") != kind:
        raise TwinError(f"{path} is not a {kind} file")
    try:
        sealed = obj.get("sha256") == legacy_digest(obj)
    except TypeError:
        sealed = False
    if not sealed:
        raise TwinError(f"{path}: its SHA-256 seal is missing or does not match its contents; it is not converted")
    return obj


def _convert_policy(folder: Path) -> None:
    from twin.dqn.policy import ALGO

    old = _load_legacy(folder / LEGACY_POLICY_FILE, _LEGACY_POLICY_KIND)
    manifest = {k: v for k, v in old.items() if k not in ("kind", "sha256", "state_dict", "norm_low", "norm_high")}
    manifest.setdefault("action", "speed_step")  # files from before rl.action were speed_step ones
    manifest.update(algo=ALGO, normalization="minmax")
    tensors = {**old["state_dict"], "norm_low": old["norm_low"], "norm_high": old["norm_high"]}
    save_policy(folder, manifest, tensors)
    got, back, _ = load_policy_files(folder)
    if set(back) != set(tensors) or not all(torch.equal(back[k], tensors[k].cpu()) for k in tensors) or \
            any(got[k] != v for k, v in manifest.items() if not isinstance(v, tuple)):
        raise TwinError(f"{folder}: the converted policy does not read back equal; the old file is kept")
    (folder / LEGACY_POLICY_FILE).unlink()


def _convert_checkpoint(folder: Path) -> None:
    from twin.experiments.runs import checkpoint_files, checkpoint_state

    old = _load_legacy(folder / LEGACY_CHECKPOINT_FILE, _LEGACY_CHECKPOINT_KIND)
    state = {k: v for k, v in old.items() if k not in ("kind", "sha256")}
    state["replay"] = {k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in state["replay"].items()}
    save_checkpoint(folder / CHECKPOINT_FILE, *checkpoint_files(state))
    back = checkpoint_state(*load_checkpoint(folder / CHECKPOINT_FILE))
    if back["episode"] != state["episode"] or not torch.equal(back["torch_rng"], state["torch_rng"]):
        raise TwinError(f"{folder}: the converted checkpoint does not read back equal; the old file is kept")
    (folder / LEGACY_CHECKPOINT_FILE).unlink()


def convert_folder(folder: Path) -> list[str]:
    """Convert the earlier-format files in ``folder``; returns the names of the files converted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise TwinError(f"{folder} is not a folder; pass a policy or run folder holding {LEGACY_POLICY_FILE}")
    done = []
    if (folder / LEGACY_POLICY_FILE).is_file():
        _convert_policy(folder)
        done.append(LEGACY_POLICY_FILE)
    if (folder / LEGACY_CHECKPOINT_FILE).is_file():
        _convert_checkpoint(folder)
        done.append(LEGACY_CHECKPOINT_FILE)
    return done
