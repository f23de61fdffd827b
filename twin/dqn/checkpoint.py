"""Checkpoints and shipped policies: sealed with a checksum, written atomically,
loaded without unpickling code.

Both are ``torch.save`` dicts of tensors, numbers, strings and lists, read back
with ``torch.load(..., weights_only=True)``, which refuses arbitrary objects.
Every file carries ``sha256``, the SHA-256 of its other fields in a canonical
serialisation (:func:`payload_digest`), and loading recomputes it: a flipped
bit in a weight, a bound or the speed step is refused instead of silently
running another policy. A corrupt, truncated, foreign, unsealed or mismatched
file is a one-line :class:`TwinError`.

``python -m twin.dqn.checkpoint FILE...`` seals files written by an older twin
(no checksum) in place, without changing their contents.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np
import torch

from twin.errors import TwinError
from twin.io import write_bytes_atomic

__all__ = ["save_atomic", "load_checked", "payload_digest", "seal_file", "POLICY_FILE", "CHECKPOINT_FILE",
           "POLICY_KIND", "CHECKPOINT_KIND", "CHECKSUM_KEY"]

POLICY_FILE = "policy.pt"
CHECKPOINT_FILE = "checkpoint.pt"
POLICY_KIND = "twin-dqn-policy/1"
CHECKPOINT_KIND = "twin-dqn-checkpoint/1"
CHECKSUM_KEY = "sha256"


def _feed(h: "hashlib._Hash", value: object) -> None:
    """Hash ``value`` canonically: type tags, sorted dict keys, raw tensor bytes."""
    if isinstance(value, torch.Tensor):
        t = value.detach().cpu().contiguous()
        h.update(f"T{t.dtype}{tuple(t.shape)}:".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    elif isinstance(value, dict):
        h.update(f"D{len(value)}:".encode())
        for key in sorted(value, key=repr):
            h.update(f"K{key!r}:".encode())
            _feed(h, value[key])
    elif isinstance(value, (list, tuple)):  # a tuple may come back as a list; both hash alike
        h.update(f"L{len(value)}:".encode())
        for item in value:
            _feed(h, item)
    elif isinstance(value, np.generic):  # a numpy scalar may come back as a Python number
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
        raise TypeError(f"cannot checksum a {type(value).__name__}")  # a bug in the writer, not the user's


def payload_digest(obj: dict) -> str:
    """SHA-256 (hex) of every field of ``obj`` but :data:`CHECKSUM_KEY`, canonically serialised:
    for each key in sorted order its name, then for a tensor its dtype, shape and raw
    bytes (contiguous, CPU), for a number or string its type and ``repr``, recursively
    for dicts and lists."""
    h = hashlib.sha256()
    _feed(h, {k: v for k, v in obj.items() if k != CHECKSUM_KEY})
    return h.hexdigest()


def save_atomic(obj: dict, path: Path) -> None:
    """``torch.save`` ``obj`` sealed with its checksum, atomically (:mod:`twin.io`)."""
    sealed = {**{k: v for k, v in obj.items() if k != CHECKSUM_KEY}, CHECKSUM_KEY: payload_digest(obj)}
    write_bytes_atomic(Path(path), lambda f: torch.save(sealed, f))


def _load_raw(path: Path, what: str) -> object:
    if not path.is_file():
        raise TwinError(f"{what} {path} not found")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for damaged files
        if "Unsupported global" in str(exc):
            raise TwinError(f"{what} {path} holds objects other than tensors and numbers; refusing to "
                            "unpickle it (only files written by `twin train` load)") from None
        detail = " ".join(str(exc).split())[:160]
        raise TwinError(f"{what} {path} is corrupt or truncated ({detail}); retrain it or restore the file") from None


def load_checked(path: Path, kind: str, what: str) -> dict:
    """Load a file written by :func:`save_atomic`; check that it is a ``kind`` and that
    its checksum matches its contents."""
    path = Path(path)
    obj = _load_raw(path, what)
    if not isinstance(obj, dict) or obj.get("kind") != kind:
        raise TwinError(f"{what} {path} is not a {kind} file; point to a file written by `twin train`")
    stored = obj.get(CHECKSUM_KEY)
    if stored is None:
        raise TwinError(f"{what} {path} has no checksum: it was written by an older twin; retrain it, or if you "
                        f"trust the file seal it with `python -m twin.dqn.checkpoint {path}`")
    try:
        actual = payload_digest(obj)
    except TypeError:
        actual = None
    if stored != actual:
        raise TwinError(f"{what} {path} checksum does not match its contents: the file is damaged; "
                        "retrain or restore it")
    return obj


def seal_file(path: Path) -> bool:
    """Add the checksum to a twin policy or checkpoint written without one, in place;
    the other fields are saved unchanged. Returns False if it already had a valid one."""
    path = Path(path)
    obj = _load_raw(path, "file")
    if not isinstance(obj, dict) or obj.get("kind") not in (POLICY_KIND, CHECKPOINT_KIND):
        raise TwinError(f"{path} is neither a {POLICY_KIND} nor a {CHECKPOINT_KIND} file")
    if CHECKSUM_KEY in obj:
        load_checked(path, obj["kind"], "file")  # refuses a damaged one
        return False
    save_atomic(obj, path)
    return True


def _main(argv: list[str]) -> int:
    if not argv:
        print("usage: python -m twin.dqn.checkpoint FILE...  (seal policy.pt / checkpoint.pt files with a checksum)",
              file=sys.stderr)
        return 2
    try:
        for name in argv:
            print(f"{name}: {'sealed' if seal_file(Path(name)) else 'already sealed'}")
    except TwinError as exc:
        print(f"twin: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
