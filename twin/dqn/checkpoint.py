"""Checkpoints and shipped policies: sealed with a checksum, written atomically,
loaded without unpickling code.

Both are ``torch.save`` dicts of tensors, numbers, strings and lists, read back
with ``torch.load(..., weights_only=True)``, which refuses arbitrary objects.
Every file carries ``sha256``, the SHA-256 of its other fields in a canonical
serialisation (:func:`payload_digest`), and loading recomputes it: a flipped
bit in a weight, a bound or the speed step is refused instead of silently
running another policy. Before unpickling, the raw zip archive is checked byte
for byte (:func:`_zip_problem`: CRC-32s, headers, padding, directory, end
records), so a flipped bit anywhere in the file is refused, even one that would
not change what loads. The loaded fields are then checked by the caller with
:class:`Fields` (type, dtype, shape, finiteness, range). A corrupt, truncated,
foreign, unsealed or mismatched file is a one-line :class:`TwinError`.

``python -m twin.dqn.checkpoint FILE...`` seals files written by an older twin
(no checksum) in place, without changing their contents.
"""

from __future__ import annotations

import hashlib
import math
import struct
import sys
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import NoReturn

import numpy as np
import torch

from twin.errors import TwinError
from twin.io import write_bytes_atomic

__all__ = ["save_atomic", "load_checked", "payload_digest", "seal_file", "Fields", "POLICY_FILE", "CHECKPOINT_FILE",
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


# -- the loaded fields: presence, type, dtype, shape, finiteness, range ----------------------------------
def _shown(value: object) -> str:
    """``value`` in a message: a tensor as its dtype and shape, anything else as a short repr."""
    if isinstance(value, torch.Tensor):
        return f"a {str(value.dtype).removeprefix('torch.')} tensor of shape {list(value.shape)}"
    text = repr(value)
    text = text if len(text) <= 60 else text[:57] + "..."
    return f"{text} (a {type(value).__name__})" if isinstance(value, (str, list, dict, tuple)) else text


class Fields:
    """The schema checks of a loaded policy or checkpoint.

    Every check returns the checked value or raises a one-line :class:`TwinError`
    naming the file and the field: ``policy X: field speed_step must be a finite
    number in (0, 2.5], got nan; retrain it``. ``name`` is the field's dotted path
    (``agent.online``, ``state_dict['net.0.weight']``)."""

    def __init__(self, what: str, path: Path, fix: str) -> None:
        self.what, self.path, self.fix = what, path, fix

    def fail(self, name: str, message: str) -> NoReturn:
        raise TwinError(f"{self.what} {self.path}: field {name} {message}; {self.fix}")

    def bad(self, name: str, expected: str, value: object) -> NoReturn:
        self.fail(name, f"must be {expected}, got {_shown(value)}")

    def get(self, obj: dict, key: str, name: str | None = None) -> object:
        if key not in obj:
            self.fail(name or key, "is missing")
        return obj[key]

    def dict(self, value: object, name: str, keys: Iterable[str] | None = None) -> dict:
        """A dict with string keys; with ``keys``, exactly those."""
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            self.bad(name, "a dict", value)
        if keys is not None:
            keys = list(keys)
            missing = [k for k in keys if k not in value]
            extra = [k for k in value if k not in keys]
            if missing or extra:
                self.fail(name, f"must hold exactly the keys {', '.join(keys)}"
                          + (f"; {', '.join(missing)} missing" if missing else "")
                          + (f"; {', '.join(extra)} unexpected" if extra else ""))
        return value

    def list(self, value: object, name: str, length: int | None = None) -> list:
        if not isinstance(value, (list, tuple)) or (length is not None and len(value) != length):
            self.bad(name, "a list" + (f" of {length} items" if length is not None else ""), value)
        return list(value)

    def string(self, value: object, name: str) -> str:
        if not isinstance(value, str):
            self.bad(name, "a string", value)
        return value

    def integer(self, value: object, name: str, lo: int, hi: int | None = None) -> int:
        ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
        if not ok or value < lo or (hi is not None and value > hi):
            self.bad(name, f"an integer in {lo} .. {hi}" if hi is not None else f"an integer of at least {lo}", value)
        return int(value)

    def number(self, value: object, name: str, lo: float = -math.inf, hi: float = math.inf,
               lo_open: bool = False) -> float:
        """A finite int or float in [lo, hi] (``(lo, hi]`` if ``lo_open``)."""
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
        x = float(value) if ok else math.nan
        if not (math.isfinite(x) and (x > lo if lo_open else x >= lo) and x <= hi):
            span = "" if (lo, hi) == (-math.inf, math.inf) else \
                f" in {'(' if lo_open else '['}{lo:g}, {hi:g}]" if hi < math.inf else \
                f" {'above' if lo_open else 'of at least'} {lo:g}"
            self.bad(name, f"a finite number{span}", value)
        return x

    def tensor(self, value: object, name: str, dtype: torch.dtype, shape: tuple[int | None, ...] | None = None,
               finite: bool = True) -> torch.Tensor:
        """A dense CPU tensor of ``dtype`` and ``shape`` (None: any size on that axis), every value finite."""
        want = f"a {str(dtype).removeprefix('torch.')} tensor" + (
            f" of shape [{', '.join('n' if d is None else str(d) for d in shape)}]" if shape is not None else "")
        if not isinstance(value, torch.Tensor) or value.layout != torch.strided or value.dtype != dtype or \
                value.is_quantized or (shape is not None and (value.dim() != len(shape) or any(
                    d is not None and d != n for d, n in zip(shape, value.shape)))):
            self.bad(name, want, value)
        if finite and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            self.fail(name, f"must be finite, but holds {int((~torch.isfinite(value)).sum())} NaN or infinite values")
        return value

    def check(self, ok: bool, name: str, message: str) -> None:
        if not ok:
            self.fail(name, message)

    def state_dict(self, value: object, name: str, shapes: dict[str, tuple[int, ...]]) -> dict:
        """The weights of a network: exactly the keys of ``shapes``, float64 tensors of those shapes, finite."""
        sd = self.dict(value, name, shapes)
        for key, shape in shapes.items():
            self.tensor(sd[key], f"{name}[{key!r}]", torch.float64, shape)
        return sd


# -- the raw file: every byte of torch's zip archive is accounted for -----------------------------
_LOCAL = struct.Struct("<4sHHHHHIIIHH")  # signature, version needed, flags, method, time, date, crc, sizes, name, extra
_CENTRAL = struct.Struct("<4sHHHHHHIIIHHHHHII")
_EOCD64 = struct.Struct("<4sQHHIIQQQQ")
_LOCATOR = struct.Struct("<4sIQI")
_EOCD = struct.Struct("<4sHHHHIIH")
_ZIP64_EXTRA, _PAD_EXTRA = 0x0001, 0x4246  # zip64 sizes; torch's alignment padding "FB", filled with b"Z"


def _extras(blob: bytes) -> dict[int, bytes] | None:
    """The extra-field records of a zip header, or None if they do not tile ``blob`` exactly."""
    out: dict[int, bytes] = {}
    i = 0
    while i < len(blob):
        if i + 4 > len(blob):
            return None
        tag, n = struct.unpack_from("<HH", blob, i)
        if tag in out or i + 4 + n > len(blob):
            return None
        out[tag] = blob[i + 4:i + 4 + n]
        i += 4 + n
    return out


def _zip_problem(path: Path) -> str | None:
    """What is wrong with the zip archive torch.save wrote at ``path``, or None.

    Torch's own reader only looks at the central directory and the members' data,
    and checks no CRC, so a flipped bit in a local header, a data descriptor, the
    alignment padding or a CRC would load unnoticed. Here every byte is checked:
    the members' CRC-32s, the local headers and data descriptors against the central
    directory, the padding, the end records against each other, and that the
    members, the directory and the end records tile the file with nothing between
    or after them."""
    import zlib

    data = Path(path).read_bytes()
    size = len(data)
    if not data.startswith(b"PK\x03\x04"):
        return "not a zip archive, the format torch.save writes"
    if size < _EOCD.size + _LOCATOR.size + _EOCD64.size:
        return "too short for a zip archive"
    eocd_at = size - _EOCD.size  # torch writes no archive comment, so the end record ends the file
    sig, disk, cd_disk, n_disk, n_total, cd_size32, cd_off32, comment = _EOCD.unpack_from(data, eocd_at)
    if sig != b"PK\x05\x06" or comment:
        return "no end-of-archive record at the end of the file"
    zip64 = data[eocd_at - _LOCATOR.size:eocd_at - _LOCATOR.size + 4] == b"PK\x06\x07"
    if zip64:
        sig, l_disk, e64_at, l_disks = _LOCATOR.unpack_from(data, eocd_at - _LOCATOR.size)
        if (l_disk, l_disks) != (0, 1) or e64_at != eocd_at - _LOCATOR.size - _EOCD64.size:
            return "bad zip64 locator"
        (sig, rec, made, need, d64, cdd64, n_disk64, n_total64, cd_size, cd_off) = _EOCD64.unpack_from(data, e64_at)
        # The "made by" / "needed" versions are the writer's (they may differ between torch
        # releases) and nothing reads them, so they are the one field not checked.
        if sig != b"PK\x06\x06" or rec != _EOCD64.size - 12 or d64 or cdd64:
            return "bad zip64 end record"
        if n_disk64 != n_total64:
            return "bad entry count"
        n_entries, cd_end = n_total64, e64_at
        for value, actual, full in ((disk, 0, 0xFFFF), (cd_disk, 0, 0xFFFF), (n_disk, n_entries, 0xFFFF),
                                    (n_total, n_entries, 0xFFFF), (cd_size32, cd_size, 0xFFFFFFFF),
                                    (cd_off32, cd_off, 0xFFFFFFFF)):
            if value != actual and value != full:
                return "end record disagrees with the zip64 end record"
    else:
        if disk or cd_disk or n_disk != n_total:
            return "bad end record"
        n_entries, cd_size, cd_off, cd_end = n_total, cd_size32, cd_off32, eocd_at
    if cd_off + cd_size != cd_end:
        return "the central directory does not end where the end records begin"
    pos, cd, made_by = 0, cd_off, None
    for k in range(n_entries):
        if cd + _CENTRAL.size > cd_end:
            return "central directory cut short"
        (sig, made, need, flags, method, mtime, mdate, crc, csize, usize, nlen, xlen, clen, dstart, iattr, eattr,
         offset) = _CENTRAL.unpack_from(data, cd)
        name = data[cd + _CENTRAL.size:cd + _CENTRAL.size + nlen]
        extra = _extras(data[cd + _CENTRAL.size + nlen:cd + _CENTRAL.size + nlen + xlen])
        cd += _CENTRAL.size + nlen + xlen + clen
        if sig != b"PK\x01\x02" or extra is None or clen or dstart or iattr or eattr or set(extra) - {_ZIP64_EXTRA}:
            return f"bad central directory entry {k}"
        if made_by is None:
            made_by = made
        if made != made_by:
            return f"central directory entry {k} disagrees with the others"
        if _ZIP64_EXTRA in extra:  # the 8-byte values of the fields set to 0xFFFFFFFF, in this order
            big = iter(struct.unpack(f"<{len(extra[_ZIP64_EXTRA]) // 8}Q", extra[_ZIP64_EXTRA])), []
            try:
                usize = next(big) if usize == 0xFFFFFFFF else usize
                csize = next(big) if csize == 0xFFFFFFFF else csize
                offset = next(big) if offset == 0xFFFFFFFF else offset
            except StopIteration:
                return f"bad zip64 sizes in entry {k}"
        if method != 0 or csize != usize or offset != pos:  # torch stores members uncompressed, back to back
            return f"central directory entry {k} does not describe the member at {pos}"
        lead = _LOCAL.unpack_from(data, pos) if pos + _LOCAL.size <= size else None
        if lead is None:
            return f"member {k} cut short"
        lsig, lneed, lflags, lmethod, ltime, ldate, lcrc, lcsize, lusize, lnlen, lxlen = lead
        small = (0, 0, 0) if flags & 8 else (crc, csize & 0xFFFFFFFF, usize & 0xFFFFFFFF)
        if (lsig, lneed, lflags, lmethod, ltime, ldate, lnlen) != (b"PK\x03\x04", need, flags, method, mtime, mdate,
                                                                   nlen) or \
                ((lcrc, lcsize, lusize) != small and not (lcsize == lusize == 0xFFFFFFFF and lcrc == small[0])):
            return f"local header of member {k} disagrees with the central directory"
        start = pos + _LOCAL.size
        lextra = _extras(data[start + nlen:start + nlen + lxlen])
        if data[start:start + nlen] != name or lextra is None or set(lextra) - {_ZIP64_EXTRA, _PAD_EXTRA} or \
                lextra.get(_PAD_EXTRA, b"").strip(b"Z"):
            return f"bad local header of member {k}"
        body = start + nlen + lxlen
        if body + usize > cd_off or zlib.crc32(data[body:body + usize]) != crc:
            return f"member {name.decode(errors='replace')!r} fails its CRC-32"
        pos = body + usize
        if flags & 8:
            wide = _ZIP64_EXTRA in lextra
            desc = b"PK\x07\x08" + struct.pack("<IQQ" if wide else "<III", crc, csize, usize)
            if data[pos:pos + len(desc)] != desc:
                return f"data descriptor of member {k} disagrees with the central directory"
            pos += len(desc)
    if pos != cd_off or cd != cd_end:
        return "bytes outside any member or directory entry"
    return None


def _load_raw(path: Path, what: str) -> object:
    if not path.is_file():
        raise TwinError(f"{what} {path} not found")
    problem = _zip_problem(path)  # twin writes torch's zip format only
    if problem:
        raise TwinError(f"{what} {path} is corrupt or truncated (zip archive: {problem}); retrain it or restore "
                        "the file")
    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": the error below is the one line
            warnings.simplefilter("ignore")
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
