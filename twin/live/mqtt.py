"""MQTT, both sides, with paho-mqtt: the virtual plant's publisher and the twin's subscriber.

Each signal is a topic whose JSON payload holds the value in the mapping's field (and the
plant's timestamp in ``t``, seconds since the epoch or ISO 8601 with an offset). The twin
subscribes with QoS 1 on a persistent session (``clean_session`` off, the mapping's client
id), so that the broker keeps what it publishes while the link is down; paho reconnects with
back-off (0.5 s doubling to 10 s). User and password, and TLS (the mapping's CA file), come
from the mapping and :mod:`twin.live.credentials`; a plain or anonymous link is refused
unless ``insecure``.
"""

from __future__ import annotations

import asyncio
import json
import math
import ssl
import threading
import time
from datetime import datetime

from twin.errors import TwinError
from twin.live.credentials import Credentials, warn_insecure
from twin.live.mapping import KIND, LiveMapping
from twin.live.shadow import Event

__all__ = ["MqttPublisher", "MqttClient", "decode", "check_security"]


def check_security(mapping: LiveMapping, creds: Credentials | None, insecure: bool) -> None:
    """Refuse an MQTT link without TLS or without a user unless ``insecure`` (then warn)."""
    link = mapping.mqtt
    weak = [w for w, bad in (("without TLS", not link.tls), ("anonymous", creds is None)) if bad]
    if weak:
        if not insecure:
            raise TwinError(f"the MQTT link to {link.host}:{link.port} would be {' and '.join(weak)}; set "
                            "mqtt.tls = true and give --credentials (or TWIN_LIVE_USER/TWIN_LIVE_PASSWORD), "
                            "or --insecure on a test bench")
        warn_insecure(f"the MQTT link to {link.host}:{link.port} is {' and '.join(weak)}")


def _field(payload: dict, path: str):
    v = payload
    for part in path.split("."):
        if not isinstance(v, dict) or part not in v:
            raise KeyError(path)
        v = v[part]
    return v


def _time(v) -> float:
    if isinstance(v, bool):
        raise ValueError("a boolean")
    if isinstance(v, (int, float)):
        if not math.isfinite(v):
            raise ValueError("not finite")
        return float(v)
    if isinstance(v, str):
        d = datetime.fromisoformat(v)
        if d.tzinfo is None:
            raise ValueError("an ISO time without its UTC offset")
        return d.timestamp()
    raise ValueError(type(v).__name__)


def decode(signal: str, field: str, payload: bytes, received_t: float, perf: float = 0.0) -> Event:
    """The :class:`Event` of one message, or ValueError with the one-line reason (wrong type, no field)."""
    try:
        data = json.loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ValueError(f"{signal}: the payload is not JSON ({payload[:40]!r})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{signal}: the payload is not a JSON object")
    try:
        v = _field(data, field)
    except KeyError:
        raise ValueError(f"{signal}: the payload has no field {field!r}") from None
    kind = KIND[signal]
    try:
        if kind == "time":
            value = _time(v)
            plant_t = value
        else:
            if kind == "bool":
                if not isinstance(v, bool):
                    raise ValueError(f"{type(v).__name__} {v!r}, not a boolean")
                value = v
            elif kind == "int":
                if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                    raise ValueError(f"{type(v).__name__} {v!r}, not a count")
                value = v
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ValueError(f"{type(v).__name__} {v!r}, not a finite number")
                value = float(v)
            plant_t = _time(data["t"]) if "t" in data else received_t
    except ValueError as exc:
        raise ValueError(f"{signal}: field {field!r} is {exc}; dropped") from None
    return Event(signal, value, plant_t, received_t, perf)


def _client(client_id: str, clean: bool):
    import paho.mqtt.client as mqtt

    return mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=client_id, clean_session=clean,
                       protocol=mqtt.MQTTv311)


def _setup(client, mapping: LiveMapping, creds: Credentials | None) -> None:
    link = mapping.mqtt
    if creds is not None:
        client.username_pw_set(creds.user, creds.password.reveal())
    if link.tls:
        client.tls_set(ca_certs=str(link.ca_file) if link.ca_file else None, cert_reqs=ssl.CERT_REQUIRED,
                       tls_version=ssl.PROTOCOL_TLS_CLIENT)


def _nodelay(client) -> None:
    """Send small packets at once (no Nagle delay: an SF write is a few dozen bytes)."""
    import socket

    sock = client.socket()
    try:
        sock = getattr(sock, "_sock", sock)  # paho's TLS wrapper
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    except (AttributeError, OSError):
        pass


def _connect(client, host: str, port: int, timeout_s: float, what: str) -> None:
    """Connect and wait for the broker's CONNACK; a one-line TwinError when it never answers."""
    done = threading.Event()
    result = {}

    def on_connect(c, userdata, flags, reason, props=None):
        result["rc"] = reason
        _nodelay(c)
        done.set()

    client.on_connect = on_connect
    try:
        client.connect_async(host, port, keepalive=10)
        client.loop_start()
    except OSError as exc:
        raise TwinError(f"the MQTT broker at {host}:{port} cannot be reached ({exc.strerror or exc})") from None
    if not done.wait(timeout_s):
        client.loop_stop()
        client.disconnect()
        raise TwinError(f"the MQTT broker at {host}:{port} did not answer within {timeout_s:g} s ({what})")
    rc = result["rc"]
    if getattr(rc, "is_failure", False):
        client.loop_stop()
        raise TwinError(f"the MQTT broker at {host}:{port} refused the connection ({rc})")


class MqttPublisher:
    """The virtual plant's side: publishes each signal as the mapping names it, and hears the twin's
    setpoint and heartbeat topics."""

    def __init__(self, mapping: LiveMapping, host: str | None = None, port: int | None = None,
                 creds: Credentials | None = None, timeout_s: float = 5.0) -> None:
        self.mapping = mapping
        self.host, self.port = host or mapping.mqtt.host, port or mapping.mqtt.port
        self.client = _client(f"{mapping.mqtt.client_id}-plant", True)
        _setup(self.client, mapping, creds)
        self.setpoint: float | None = None
        self.heartbeat: int | None = None
        w = mapping.write

        def on_message(c, userdata, msg):
            try:
                data = json.loads(msg.payload)
                if msg.topic == w.topic:
                    self.setpoint = float(data["sf"])
                elif msg.topic == w.heartbeat_topic:
                    self.heartbeat = int(data["seq"])
            except (ValueError, KeyError, TypeError):
                pass

        self.client.on_message = on_message
        _connect(self.client, self.host, self.port, timeout_s, "the plant's publisher")
        for topic in (w.topic, w.heartbeat_topic):
            if topic:
                self.client.subscribe(topic, qos=1)

    def publish(self, t: float, signal: str, value) -> None:
        sig = self.mapping.mqtt.signals.get(signal)
        if sig is None:
            return
        payload = {"t": t}
        payload[sig.field] = value
        self.client.publish(sig.topic, json.dumps(payload), qos=self.mapping.mqtt.qos)

    def ack(self, sf: float) -> None:
        if self.mapping.write.ack_topic:
            self.client.publish(self.mapping.write.ack_topic, json.dumps({"sf": sf, "t": time.time()}), qos=1)

    def close(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()


class MqttClient:
    """The twin's subscriber: puts :class:`Event` s on ``queue`` (from paho's thread, through ``loop``)."""

    def __init__(self, mapping: LiveMapping, queue: asyncio.Queue, loop: asyncio.AbstractEventLoop,
                 creds: Credentials | None = None, notice=print, timeout_s: float = 5.0, host: str | None = None,
                 port: int | None = None) -> None:
        self.mapping, self.queue, self.loop, self.notice = mapping, queue, loop, notice
        self.host, self.port = host or mapping.mqtt.host, port or mapping.mqtt.port
        self.timeout_s = timeout_s
        self.by_topic = {sig.topic: sig for sig in mapping.mqtt.signals.values()}
        self.client = _client(mapping.mqtt.client_id, False)
        self.client.reconnect_delay_set(min_delay=1, max_delay=10)
        _setup(self.client, mapping, creds)
        self.connections = 0
        self.lost = 0
        self.on_ack = None
        self.good: dict[str, int] = {}
        """Messages decoded per signal."""
        self.bad: dict[str, str] = {}
        """The first wrong payload's one-line reason per signal."""

    def start(self) -> None:
        link = self.mapping.mqtt
        w = self.mapping.write
        topics = [(t, link.qos) for t in self.by_topic] + ([(w.ack_topic, 1)] if w.ack_topic else [])

        def on_message(c, userdata, msg):
            now, perf = time.time(), time.perf_counter()
            if msg.topic == w.ack_topic:
                try:
                    sf = float(json.loads(msg.payload)["sf"])
                except (ValueError, KeyError, TypeError):
                    return
                if self.on_ack is not None:
                    self.loop.call_soon_threadsafe(self.on_ack, sf, perf)
                return
            sig = self.by_topic.get(msg.topic)
            if sig is None:
                return
            try:
                ev = decode(sig.name, sig.field, msg.payload, now, perf)
            except ValueError as exc:
                self.bad.setdefault(sig.name, str(exc))
                self.loop.call_soon_threadsafe(self.notice, f"twin: warning: {exc}")
                return
            self.good[sig.name] = self.good.get(sig.name, 0) + 1
            self.loop.call_soon_threadsafe(self.queue.put_nowait, ev)

        def on_connect(c, userdata, flags, reason, props=None):
            if getattr(reason, "is_failure", False):
                return
            _nodelay(c)
            self.connections += 1
            c.subscribe(topics)
            if self.connections > 1:
                self.loop.call_soon_threadsafe(self.notice, f"twin: reconnected to the MQTT broker at "
                                                            f"{self.host}:{self.port}")

        def on_disconnect(c, userdata, flags, reason, props=None):
            self.lost += 1
            self.loop.call_soon_threadsafe(self.notice, f"twin: the MQTT link to {self.host}:{self.port} dropped "
                                                        f"({reason}); reconnecting with back-off")

        self.client.on_message = on_message
        _connect(self.client, self.host, self.port, self.timeout_s, "the twin's subscriber")
        on_connect(self.client, None, None, None)
        self.client.on_connect = on_connect
        self.client.on_disconnect = on_disconnect

    async def check(self, wait_s: float) -> list[str]:
        """Listen ``wait_s`` seconds; one line per mapped topic that sent nothing or a wrong payload
        (MQTT has no address space to read: a topic exists once something is published on it)."""
        await asyncio.sleep(wait_s)
        lines = []
        for sig in self.mapping.mqtt.signals.values():
            if sig.name in self.bad:
                lines.append(self.bad[sig.name])
            elif not self.good.get(sig.name):
                lines.append(f"{sig.name}: no message on {sig.topic} within {wait_s:g} s")
        return lines

    async def run(self, stop: asyncio.Event) -> None:
        """Wait for ``stop`` (paho's own thread receives and reconnects)."""
        await stop.wait()

    async def write(self, key: str, value) -> None:
        """Publish the SF (``key`` "setpoint") or the heartbeat count ("heartbeat")."""
        w = self.mapping.write
        if key == "setpoint":
            self.client.publish(w.topic, json.dumps({"sf": value, "t": time.time()}), qos=1)
        else:
            self.client.publish(w.heartbeat_topic, json.dumps({"seq": value, "t": time.time()}), qos=1)

    def stop(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()
