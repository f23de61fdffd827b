"""The live mapping: which OPC UA node or MQTT topic carries which signal of the cell.

A cell's mapping is ``cells/<name>/live.toml`` (docs/live.md describes every key). It names,
for each of the :data:`SIGNALS`, an OPC UA node id (``ns=2;s=Cell.Robot.CycleStart``) and an
MQTT topic with the JSON field of its payload that holds the value, plus the link's security
and the write-back of the speed factor (off unless ``[write] enabled = true``).

Values by signal (:data:`SIGNALS`):

* ``robot_cycle_start``, ``robot_cycle_end``, ``operator_start``, ``operator_end``: the
  plant's timestamp of the event, seconds since the Unix epoch (OPC UA ``Double``; MQTT a
  JSON number, or an ISO 8601 text with a UTC offset);
* ``buffer_level``: products in the buffer (an integer, 0 .. the buffer's slots);
* ``operator_present``: the operator is in the shared zone (a Boolean);
* ``speed_factor``: the robot's speed slider as the plant reports it (a ``Double``, the SF).

Every problem is a one-line :class:`~twin.errors.TwinError` naming the file and the key.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from twin.errors import TwinError

__all__ = ["SIGNALS", "TIME_SIGNALS", "OPCUA_TYPES", "Signal", "OpcuaLink", "MqttLink", "WriteBack", "LiveMapping",
           "load_mapping", "mapping_path", "MAX_MAPPING_BYTES"]

TIME_SIGNALS = ("robot_cycle_start", "robot_cycle_end", "operator_start", "operator_end")
"""The event signals: each value is the plant's timestamp of the event [s since the epoch]."""
SIGNALS = TIME_SIGNALS + ("buffer_level", "operator_present", "speed_factor")
"""Every signal a mapping names, in this order."""
KIND = {**{s: "time" for s in TIME_SIGNALS}, "buffer_level": "int", "operator_present": "bool",
        "speed_factor": "float"}
"""The kind of value each signal carries."""
OPCUA_TYPES = {"time": ("Double",), "int": ("Int16", "Int32", "Int64", "UInt16", "UInt32", "UInt64", "Byte"),
               "bool": ("Boolean",), "float": ("Double", "Float")}
"""The OPC UA built-in data types a node of each kind may have (the first is what the virtual plant makes)."""
SECURITY = ("Basic256Sha256_SignAndEncrypt", "none")
"""OPC UA security modes a mapping may ask for: Basic256Sha256 with Sign & Encrypt, or none (refused
without ``--insecure``)."""
MAX_MAPPING_BYTES = 1_000_000
"""Largest mapping file read [bytes]."""
_NODE_ID = re.compile(r"^ns=\d{1,5};[sig]=.{1,200}$")
_TOPIC = re.compile(r"^[^#+\x00]{1,200}$")
_FIELD = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}(\.[A-Za-z_][A-Za-z0-9_]{0,63}){0,4}$")


@dataclass(frozen=True)
class Signal:
    """Where one signal is: an OPC UA node id, or an MQTT topic and the JSON field of its payload."""

    name: str
    kind: str
    node: str | None = None
    topic: str | None = None
    field: str | None = None


@dataclass(frozen=True)
class OpcuaLink:
    """The OPC UA side: ``endpoint`` (``opc.tcp://host:port/path``), the namespace URI the node ids'
    ``ns`` index stands for, the security mode and, for Sign & Encrypt, the client's certificate
    (DER or PEM) and private key (PEM), paths relative to the mapping file."""

    endpoint: str
    namespace: str
    security: str
    certificate: Path | None
    private_key: Path | None
    server_certificate: Path | None
    nodes: dict[str, Signal]
    history: dict[str, str] = field(default_factory=dict)
    """Optional ring-buffer nodes (``Double[]`` of the last timestamps) per event signal, read after a
    reconnection so that events the link missed are recovered."""


@dataclass(frozen=True)
class MqttLink:
    """The MQTT side: broker ``host``:``port``, TLS (``tls = true``, the CA file), the client id
    (a persistent session, so that the broker keeps QoS 1 messages across a dropped link) and the topics."""

    host: str
    port: int
    tls: bool
    ca_file: Path | None
    client_id: str
    qos: int
    signals: dict[str, Signal]


@dataclass(frozen=True)
class WriteBack:
    """The speed factor's write-back (off unless ``enabled``): where it is written, its bounds (inside
    the cell's physical range), its rate limits, the heartbeat and the fallback."""

    enabled: bool = False
    node: str | None = None
    """OPC UA node the SF is written to (``Double``)."""
    topic: str | None = None
    """MQTT topic the SF is published to, as ``{"sf": ..., "seq": ...}``."""
    ack_node: str | None = None
    """OPC UA node where the plant echoes the SF it applied."""
    ack_topic: str | None = None
    heartbeat_node: str | None = None
    """OPC UA node the twin increments every ``heartbeat_s`` (``UInt32``)."""
    heartbeat_topic: str | None = None
    sf_min: float = 0.5
    sf_max: float = 1.5
    fallback_sf: float = 1.0
    max_changes_per_min: int = 6
    max_step: float = 0.1
    heartbeat_s: float = 1.0
    ack_timeout_s: float = 3.0


@dataclass(frozen=True)
class LiveMapping:
    """A cell's live mapping (:func:`load_mapping`)."""

    path: Path
    cell: str
    opcua: OpcuaLink | None
    mqtt: MqttLink | None
    write: WriteBack


def mapping_path(cell: str | Path) -> Path:
    """The mapping file of ``cell``: a shipped cell's name or a cell folder -> its ``live.toml``."""
    from twin.cell.spec import find_cell

    return find_cell(cell) / "live.toml"


def _fail(path: Path, key: str, msg: str) -> TwinError:
    return TwinError(f"{path}: {key} {msg}")


def _str(path: Path, table: dict, key: str, where: str, required: bool = True, pattern=None) -> str | None:
    v = table.get(key)
    if v is None:
        if required:
            raise _fail(path, f"{where}.{key}", "is missing")
        return None
    if not isinstance(v, str) or not v.strip():
        raise _fail(path, f"{where}.{key}", f"must be a non-empty string, not {v!r}")
    if pattern is not None and not pattern.match(v):
        raise _fail(path, f"{where}.{key}", f"{v!r} is not a valid value here (docs/live.md)")
    return v


def _num(path: Path, table: dict, key: str, where: str, default: float, lo: float, hi: float,
         integer: bool = False) -> float:
    v = table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        raise _fail(path, f"{where}.{key}", f"must be {'an integer' if integer else 'a number'}, not {v!r}")
    if not (math.isfinite(v) and lo <= v <= hi):
        raise _fail(path, f"{where}.{key}", f"= {v} is out of range; give {lo} to {hi}")
    return v


def _unknown(path: Path, table: dict, known: set[str], where: str) -> None:
    extra = sorted(set(table) - known)
    if extra:
        raise _fail(path, f"{where}.{extra[0]}", f"is not a key of [{where}] (known: {', '.join(sorted(known))})")


def _file(path: Path, table: dict, key: str, where: str) -> Path | None:
    v = _str(path, table, key, where, required=False)
    if v is None:
        return None
    p = Path(v).expanduser()
    return p if p.is_absolute() else path.parent / p


def _opcua(path: Path, t: dict) -> OpcuaLink:
    w = "opcua"
    _unknown(path, t, {"endpoint", "namespace", "security", "certificate", "private_key", "server_certificate",
                       "nodes", "history"}, w)
    endpoint = _str(path, t, "endpoint", w)
    if not endpoint.startswith("opc.tcp://"):
        raise _fail(path, "opcua.endpoint", f"{endpoint!r} must start with opc.tcp://")
    security = _str(path, t, "security", w, required=False) or SECURITY[0]
    if security not in SECURITY:
        raise _fail(path, "opcua.security", f"{security!r} is not one of {', '.join(SECURITY)}")
    nodes_t = t.get("nodes")
    if not isinstance(nodes_t, dict):
        raise _fail(path, "opcua.nodes", "is missing: a table naming each signal's node id")
    _unknown(path, nodes_t, set(SIGNALS), "opcua.nodes")
    nodes = {}
    for s in SIGNALS:
        node = _str(path, nodes_t, s, "opcua.nodes", required=False, pattern=_NODE_ID)
        if node is not None:
            nodes[s] = Signal(s, KIND[s], node=node)
    if not nodes:
        raise _fail(path, "opcua.nodes", "names no signal")
    hist_t = t.get("history", {})
    if not isinstance(hist_t, dict):
        raise _fail(path, "opcua.history", "must be a table")
    _unknown(path, hist_t, set(TIME_SIGNALS), "opcua.history")
    history = {s: _str(path, hist_t, s, "opcua.history", pattern=_NODE_ID) for s in hist_t}
    return OpcuaLink(endpoint, _str(path, t, "namespace", w), security, _file(path, t, "certificate", w),
                     _file(path, t, "private_key", w), _file(path, t, "server_certificate", w), nodes, history)


def _mqtt(path: Path, t: dict) -> MqttLink:
    w = "mqtt"
    _unknown(path, t, {"host", "port", "tls", "ca_file", "client_id", "qos", "topics"}, w)
    tls = t.get("tls", True)
    if not isinstance(tls, bool):
        raise _fail(path, "mqtt.tls", f"must be true or false, not {tls!r}")
    topics_t = t.get("topics")
    if not isinstance(topics_t, dict):
        raise _fail(path, "mqtt.topics", "is missing: a table naming each signal's topic and field")
    _unknown(path, topics_t, set(SIGNALS), "mqtt.topics")
    signals = {}
    for s, v in topics_t.items():
        where = f"mqtt.topics.{s}"
        if not isinstance(v, dict):
            raise _fail(path, where, 'must be a table {topic = "...", field = "..."}')
        _unknown(path, v, {"topic", "field"}, where)
        signals[s] = Signal(s, KIND[s], topic=_str(path, v, "topic", where, pattern=_TOPIC),
                            field=_str(path, v, "field", where, pattern=_FIELD))
    if not signals:
        raise _fail(path, "mqtt.topics", "names no signal")
    client_id = _str(path, t, "client_id", w, required=False) or "twin-live"
    return MqttLink(_str(path, t, "host", w), int(_num(path, t, "port", w, 8883, 1, 65535, integer=True)), tls,
                    _file(path, t, "ca_file", w), client_id, int(_num(path, t, "qos", w, 1, 0, 2, integer=True)),
                    signals)


def _write(path: Path, t: dict, sf_range: tuple[float, float]) -> WriteBack:
    w = "write"
    known = {f for f in WriteBack.__dataclass_fields__} - {"sf_min", "sf_max"} | {"min_sf", "max_sf"}
    _unknown(path, t, known, w)
    enabled = t.get("enabled", False)
    if not isinstance(enabled, bool):
        raise _fail(path, "write.enabled", f"must be true or false, not {enabled!r}")
    lo, hi = sf_range
    sf_min = _num(path, t, "min_sf", w, lo, lo, hi)
    sf_max = _num(path, t, "max_sf", w, hi, lo, hi)
    if sf_min > sf_max:
        raise _fail(path, "write.min_sf", f"({sf_min}) is above write.max_sf ({sf_max})")
    fallback = _num(path, t, "fallback_sf", w, min(max(1.0, sf_min), sf_max), sf_min, sf_max)
    out = WriteBack(
        enabled=enabled,
        node=_str(path, t, "node", w, False, _NODE_ID), topic=_str(path, t, "topic", w, False, _TOPIC),
        ack_node=_str(path, t, "ack_node", w, False, _NODE_ID), ack_topic=_str(path, t, "ack_topic", w, False, _TOPIC),
        heartbeat_node=_str(path, t, "heartbeat_node", w, False, _NODE_ID),
        heartbeat_topic=_str(path, t, "heartbeat_topic", w, False, _TOPIC),
        sf_min=sf_min, sf_max=sf_max, fallback_sf=fallback,
        max_changes_per_min=int(_num(path, t, "max_changes_per_min", w, 6, 1, 600, integer=True)),
        max_step=_num(path, t, "max_step", w, 0.1, 1e-3, hi - lo if hi > lo else 1.0),
        heartbeat_s=_num(path, t, "heartbeat_s", w, 1.0, 0.05, 60.0),
        ack_timeout_s=_num(path, t, "ack_timeout_s", w, 3.0, 0.05, 600.0),
    )
    if enabled and not ((out.node and out.ack_node and out.heartbeat_node)
                        or (out.topic and out.ack_topic and out.heartbeat_topic)):
        raise _fail(path, "write.enabled", "= true needs node, ack_node and heartbeat_node (OPC UA) or topic, "
                                           "ack_topic and heartbeat_topic (MQTT)")
    return out


def load_mapping(path: str | Path, sf_range: tuple[float, float] = (0.5, 3.0)) -> LiveMapping:
    """Read and check the mapping at ``path``; ``sf_range`` is the cell's physical SF range
    (``motion.speed_factor_min`` .. ``_max``), which the write-back's bounds must lie in."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise TwinError(f"{path}: no live mapping there; write one (docs/live.md) or give --mapping") from None
    except OSError as exc:
        raise TwinError(f"{path}: cannot be read ({exc.strerror})") from None
    if len(raw) > MAX_MAPPING_BYTES:
        raise TwinError(f"{path}: {len(raw)} bytes is larger than a mapping may be ({MAX_MAPPING_BYTES})")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise TwinError(f"{path}: is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise TwinError(f"{path}: is not valid TOML ({exc})") from None
    _unknown(path, data, {"cell", "opcua", "mqtt", "write"}, "live.toml")
    for key in ("opcua", "mqtt", "write"):
        if key in data and not isinstance(data[key], dict):
            raise _fail(path, key, "must be a table")
    if "opcua" not in data and "mqtt" not in data:
        raise _fail(path, "[opcua] or [mqtt]", "is missing: a mapping names at least one link")
    cell = _str(path, data, "cell", "live.toml")
    return LiveMapping(path, cell, _opcua(path, data["opcua"]) if "opcua" in data else None,
                       _mqtt(path, data["mqtt"]) if "mqtt" in data else None,
                       _write(path, data.get("write", {}), sf_range))
