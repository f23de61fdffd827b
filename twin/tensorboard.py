"""TensorBoard event files of a run: its scalars, hyper-parameters and training plot, rewritten whole.

An event file is a TFRecord stream of ``Event`` protocol buffers
(tensorflow/core/util/event.proto). Each record is::

    uint64 length | uint32 masked_crc32c(length) | data | uint32 masked_crc32c(data)

little-endian, with ``masked(crc) = ((crc >> 15) | (crc << 17)) + 0xa282ead8``
(mod 2^32) over CRC-32C (Castagnoli). The first event carries ``file_version =
"brain.Event:2"``; each further one a ``Summary`` of ``simple_value`` scalars:

    Event   { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5; }
    Summary { repeated Value value = 1; }
    Value   { string tag = 1; float simple_value = 2; }

:class:`ScalarLog` (and :func:`write_scalars`, all at once) writes a whole file,
atomically (a run rewrites it whenever it rewrites ``metrics.csv``, so a stopped
run never leaves half a record, a resumed run writes the very file an uninterrupted
one would, and each point is encoded once); :func:`read_scalars` reads one back,
checking every CRC. Scalars are encoded here; the hyper-parameters (TensorBoard's
HPARAMS tab, :meth:`ScalarLog.set_hparams`) and the training plot (IMAGES,
:meth:`ScalarLog.add_image`) use tensorboardX's maintained message definitions.
TensorBoard finds a file whose name holds ``tfevents`` (:data:`EVENT_FILE`):
``tensorboard --logdir RUN_DIR``, or the folder of ``twin train --seeds`` to see
the seeds' runs side by side.

Why a writer of the twin's own rather than tensorboardX's ``SummaryWriter``: that
appends to a new, time-stamped file as it goes, so a run stopped mid-write leaves a
torn record and a resumed run a second file with the episodes since its checkpoint
twice; rewriting one named file atomically from ``metrics.csv`` keeps the run folder
a pure function of the run.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from pathlib import Path

from twin.errors import TwinError
from twin.io import write_bytes_atomic

__all__ = ["EVENT_FILE", "crc32c", "encode_event", "ScalarLog", "write_scalars", "read_scalars"]

EVENT_FILE = "events.out.tfevents.twin"
"""The event file's name in a run folder."""
FILE_VERSION = "brain.Event:2"


def _crc_table() -> list[int]:
    table = []
    for n in range(256):
        c = n
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_TABLE = _crc_table()


def crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli, reflected polynomial 0x82F63B78) of ``data``."""
    crc = 0xFFFFFFFF
    table = _TABLE
    for b in data:
        crc = table[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def _masked(crc: int) -> int:
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _varint(n: int) -> bytes:
    n &= (1 << 64) - 1  # int64 as protobuf writes it: two's complement, 10 bytes if negative
    out = bytearray()
    while True:
        byte = n & 0x7F
        n >>= 7
        if n:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def _field_bytes(number: int, payload: bytes) -> bytes:
    return _varint(number << 3 | 2) + _varint(len(payload)) + payload


def encode_event(wall_time: float, step: int = 0, scalars: dict[str, float] | None = None,
                 file_version: str | None = None) -> bytes:
    """One ``Event`` message: ``wall_time`` [s since the epoch], ``step``, and either
    ``file_version`` or a summary of ``scalars`` (tag -> value, stored as float32)."""
    msg = b"\x09" + struct.pack("<d", wall_time) + b"\x10" + _varint(int(step))
    if file_version is not None:
        msg += _field_bytes(3, file_version.encode())
    if scalars:
        values = b"".join(_field_bytes(1, _field_bytes(1, tag.encode()) + b"\x15" + struct.pack("<f", value))
                          for tag, value in scalars.items())
        msg += _field_bytes(5, values)
    return msg


def _record(data: bytes) -> bytes:
    length = struct.pack("<Q", len(data))
    return length + struct.pack("<I", _masked(crc32c(length))) + data + struct.pack("<I", _masked(crc32c(data)))


class ScalarLog:
    """An event file that grows point by point and is rewritten whole, atomically, on
    :meth:`flush`; each point is encoded (and its CRCs computed) once, so a run that
    flushes after every episode pays for its new points only, not for the whole file.

    Args:
        path: the event file.
        start_time: the version event's wall time [s since the epoch].
    """

    def __init__(self, path: str | Path, start_time: float) -> None:
        self.path = Path(path)
        self.start_time = start_time
        self._chunks = [_record(encode_event(start_time, 0, file_version=FILE_VERSION))]
        self._hparams: list[bytes] = []
        self._images: list[bytes] = []

    def set_hparams(self, hparams: dict[str, float | int | str | bool], metrics: dict[str, float],
                    step: int, wall_time: float) -> None:
        """The run's hyper-parameters and its final ``metrics`` (tag -> value, also written as
        scalars at ``step``), for TensorBoard's HPARAMS tab; replaces any set before."""
        from tensorboardX.proto.event_pb2 import Event
        from tensorboardX.summary import hparams as hparams_summaries

        clean = {k: (v if isinstance(v, (bool, str)) else float(v)) for k, v in hparams.items()}
        kept = {t: float(v) for t, v in metrics.items() if v is not None and math.isfinite(float(v))}
        self._hparams = [_record(Event(wall_time=self.start_time, step=0, summary=summary).SerializeToString())
                         for summary in hparams_summaries(clean, kept)]
        self._hparams.append(_record(encode_event(wall_time, step, kept)))

    def add_image(self, tag: str, step: int, wall_time: float, png: bytes, height: int, width: int) -> None:
        """A PNG image (``png``, ``height`` x ``width`` pixels, RGBA) under ``tag`` at ``step``."""
        from tensorboardX.proto.event_pb2 import Event
        from tensorboardX.proto.summary_pb2 import Summary

        image = Summary.Image(height=height, width=width, colorspace=4, encoded_image_string=png)
        summary = Summary(value=[Summary.Value(tag=tag, image=image)])
        self._images.append(_record(Event(wall_time=wall_time, step=step, summary=summary).SerializeToString()))

    def add(self, step: int, wall_time: float, scalars: dict[str, float | None]) -> None:
        """One event of ``scalars`` (tag -> value); a value that is None or not finite is
        left out (TensorBoard would draw it as a gap anyway)."""
        kept = {t: float(v) for t, v in scalars.items() if v is not None and math.isfinite(float(v))}
        self._chunks.append(_record(encode_event(wall_time, step, kept)))

    def flush(self) -> Path:
        write_bytes_atomic(self.path, b"".join(self._chunks + self._hparams + self._images))
        return self.path


def write_scalars(path: str | Path, points: Iterable[tuple[int, float, dict[str, float]]],
                  start_time: float) -> Path:
    """Write the event file ``path`` atomically: the version event at ``start_time``
    [s since the epoch], then one event per ``(step, wall_time, {tag: value})`` of
    ``points`` (:meth:`ScalarLog.add`)."""
    log = ScalarLog(path, start_time)
    for step, wall_time, scalars in points:
        log.add(step, wall_time, scalars)
    return log.flush()


def _read_varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = n = 0
    while True:
        if i >= len(buf):
            raise ValueError("truncated varint")
        b = buf[i]
        i += 1
        n |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return n, i


def _fields(buf: bytes):
    """(field number, wire type, value) of a protobuf message; value is an int or bytes."""
    i = 0
    while i < len(buf):
        key, i = _read_varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _read_varint(buf, i)
        elif wire == 1:
            value, i = buf[i:i + 8], i + 8
        elif wire == 2:
            n, i = _read_varint(buf, i)
            value, i = buf[i:i + n], i + n
        elif wire == 5:
            value, i = buf[i:i + 4], i + 4
        else:
            raise ValueError(f"wire type {wire}")
        yield number, wire, value


def read_scalars(path: str | Path) -> dict[str, list[tuple[int, float]]]:
    """The scalars of an event file: tag -> [(step, value), ...] in file order. Every
    record's length and CRCs are checked; a damaged file is a one-line TwinError."""
    path = Path(path)
    try:
        buf = path.read_bytes()
    except OSError as exc:
        raise TwinError(f"event file {path} cannot be read ({exc.strerror or exc})") from None
    out: dict[str, list[tuple[int, float]]] = {}
    i, k = 0, 0
    try:
        while i < len(buf):
            if len(buf) - i < 12:
                raise ValueError("a truncated record header")
            header = buf[i:i + 8]
            (n,) = struct.unpack("<Q", header)
            (crc,) = struct.unpack("<I", buf[i + 8:i + 12])
            if crc != _masked(crc32c(header)):
                raise ValueError("a bad length CRC")
            data = buf[i + 12:i + 12 + n]
            if len(data) != n or len(buf) < i + 16 + n:
                raise ValueError("a truncated record")
            (crc,) = struct.unpack("<I", buf[i + 12 + n:i + 16 + n])
            if crc != _masked(crc32c(data)):
                raise ValueError("a bad data CRC")
            i += 16 + n
            step = 0
            for number, _, value in _fields(data):
                if number == 2:
                    step = value - (1 << 64) if value >= 1 << 63 else value
                elif number == 5:
                    for vnum, _, vbytes in _fields(value):
                        if vnum != 1:
                            continue
                        tag, simple = None, None
                        for fnum, _, fval in _fields(vbytes):
                            if fnum == 1:
                                tag = fval.decode()
                            elif fnum == 2:
                                (simple,) = struct.unpack("<f", fval)
                        if tag is not None and simple is not None:
                            out.setdefault(tag, []).append((step, simple))
            k += 1
    except (ValueError, UnicodeDecodeError, struct.error) as exc:
        raise TwinError(f"event file {path} is damaged at record {k} (byte {i}: {exc}); write it again") from None
    return out
