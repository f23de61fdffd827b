"""OPC UA, both sides, with asyncua: the virtual plant's server (:class:`PlantServer`) and the
twin's client (:class:`OpcuaClient`).

Security: the server offers Basic256Sha256 Sign & Encrypt only (and no security only with
``insecure``); it checks a user and password when it has some. The client connects with the
mapping's security, its certificate and key, and the user and password of
:mod:`twin.live.credentials`; an anonymous, unencrypted link is refused unless ``insecure``.
"""

from __future__ import annotations

import asyncio
import logging
import time
from datetime import datetime, timezone

from twin.errors import TwinError
from twin.live.credentials import Credentials, warn_insecure
from twin.live.mapping import KIND, OPCUA_TYPES, TIME_SIGNALS, LiveMapping
from twin.live.plant import HISTORY
from twin.live.shadow import Event

__all__ = ["PlantServer", "OpcuaClient", "check_security", "QUEUE_SIZE"]

QUEUE_SIZE = 10_000
"""Values the server queues per monitored node between two publishes (every 20 ms)."""
_OVERFLOW = 0x0480
"""A DataValue's status bits: info type "data value" with the overflow bit (OPC UA Part 4, 7.39.1)."""

for _name in ("asyncua", "asyncua.client", "asyncua.server", "asyncua.common", "asyncua.uaprotocol"):
    logging.getLogger(_name).setLevel(logging.CRITICAL)  # its warnings print credentials' user names


def _ua():
    from asyncua import ua

    return ua


def _variant_type(kind: str):
    ua = _ua()
    return getattr(ua.VariantType, OPCUA_TYPES[kind][0])


def _dt(t: float) -> datetime:
    return datetime.fromtimestamp(t, timezone.utc)


def check_security(mapping: LiveMapping, creds: Credentials | None, insecure: bool) -> str:
    """The security mode the link will use: the mapping's; an OPC UA link without encryption is
    refused unless ``insecure`` (then a warning), and so is one whose mapping asks for encryption
    but names no client certificate (with ``insecure``: unencrypted, warned)."""
    link = mapping.opcua
    encrypted = link.security != "none"
    if encrypted and (link.certificate is None or link.private_key is None):
        if not insecure:
            raise TwinError(f"{mapping.path}: opcua.security = {link.security!r} needs opcua.certificate and "
                            "opcua.private_key (the client's); or give --insecure on a test bench")
        encrypted = False
    if not encrypted:
        if not insecure:
            raise TwinError(f"the OPC UA link to {link.endpoint} would be unencrypted "
                            f"(opcua.security = \"none\"{' and anonymous' if creds is None else ''}); "
                            "use Basic256Sha256_SignAndEncrypt, or --insecure on a test bench")
        warn_insecure(f"the OPC UA link to {link.endpoint} is unencrypted"
                      + (" and anonymous" if creds is None else " (its password travels in the clear)"))
    return link.security if encrypted else "none"


def _certificate_uri(path) -> str | None:
    """The application URI in a certificate's subject alternative names (DER or PEM); None without one."""
    from cryptography import x509

    try:
        data = open(path, "rb").read()
    except OSError as exc:
        raise TwinError(f"opcua.certificate {path}: cannot be read ({exc.strerror})") from None
    try:
        cert = x509.load_pem_x509_certificate(data) if data.startswith(b"-----") else x509.load_der_x509_certificate(data)
    except ValueError:
        raise TwinError(f"opcua.certificate {path}: is not a DER or PEM certificate") from None
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return None
    uris = san.get_values_for_type(x509.UniformResourceIdentifier)
    return uris[0] if uris else None


class PlantServer:
    """The virtual plant's OPC UA server: the mapping's nodes, written as the plant's events come.

    Args:
        mapping: the cell's mapping (its ``[opcua]`` table).
        endpoint: the URL to listen on (default: the mapping's).
        certificate: the server's certificate, for Basic256Sha256.
        private_key: the server's private key, for Basic256Sha256.
        users: {user: password} the server accepts; None: any (anonymous too, with ``insecure``).
        insecure: offer an unencrypted endpoint too.
    """

    def __init__(self, mapping: LiveMapping, endpoint: str | None = None, certificate: "str | Path | None" = None,
                 private_key: "str | Path | None" = None,
                 users: dict[str, str] | None = None, insecure: bool = False, trusted_client_certs=None) -> None:
        if mapping.opcua is None:
            raise TwinError(f"{mapping.path}: has no [opcua] table to serve")
        self.mapping = mapping
        self.endpoint = endpoint or mapping.opcua.endpoint
        self.certificate, self.private_key = certificate, private_key
        self.users, self.insecure = users, insecure
        self.server = None
        self.nodes: dict[str, object] = {}
        self._history: dict[str, list[float]] = {s: [] for s in TIME_SIGNALS}
        self.write_nodes: dict[str, object] = {}

    async def start(self, t0: float | None = None) -> None:
        """Start serving; ``t0`` is the plant's clock now [s since the epoch], the source timestamp of
        the nodes' first values (default: the machine's clock)."""
        from asyncua import Server, ua
        from asyncua.crypto.permission_rules import User, UserRole
        from asyncua.server.user_managers import UserManager

        users = self.users

        class _Users(UserManager):
            def get_user(self, iserver, username=None, password=None, certificate=None):
                if users is None:
                    return User(role=UserRole.User)
                if username is not None and users.get(username) == password:
                    return User(role=UserRole.User)
                if username is None and certificate is not None:
                    return User(role=UserRole.User)
                return None

        server = Server(user_manager=_Users())
        await server.init()
        server.set_endpoint(self.endpoint)
        server.set_server_name(f"twin virtual plant {self.mapping.cell}")
        policies = []
        if self.certificate is not None:
            await server.load_certificate(str(self.certificate))
            await server.load_private_key(str(self.private_key))
            policies.append(ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt)
        if self.insecure or self.certificate is None:
            policies.append(ua.SecurityPolicyType.NoSecurity)
        server.set_security_policy(policies)
        if users is not None:
            server.set_identity_tokens([ua.UserNameIdentityToken])
        idx = await server.register_namespace(self.mapping.opcua.namespace)
        objects = server.nodes.objects
        folder = await objects.add_folder(idx, "Cell")
        for s, sig in self.mapping.opcua.nodes.items():
            init = {"time": 0.0, "int": 0, "bool": False, "float": 1.0}[sig.kind]
            node = await folder.add_variable(ua.NodeId.from_string(sig.node), f"{idx}:{s}", init,
                                             varianttype=_variant_type(sig.kind))
            self.nodes[s] = node
        for s, nid in self.mapping.opcua.history.items():
            self.nodes[f"history:{s}"] = await folder.add_variable(ua.NodeId.from_string(nid), f"{idx}:{s}_history",
                                                                   [], varianttype=ua.VariantType.Double)
        w = self.mapping.write
        for key, nid, vt, init in (("setpoint", w.node, ua.VariantType.Double, w.fallback_sf),
                                   ("ack", w.ack_node, ua.VariantType.Double, w.fallback_sf),
                                   ("heartbeat", w.heartbeat_node, ua.VariantType.UInt32, 0)):
            if nid:
                node = await folder.add_variable(ua.NodeId.from_string(nid), f"{idx}:{key}", init, varianttype=vt)
                if key != "ack":
                    await node.set_writable()
                self.write_nodes[key] = node
        await server.start()
        self.server = server
        if t0 is not None:
            for s, node in self.nodes.items():
                if s.startswith("history:") or KIND[s] == "time":
                    continue
                init = {"int": 0, "bool": False, "float": self.mapping.write.fallback_sf}[KIND[s]]
                dv = ua.DataValue(ua.Variant(init, _variant_type(KIND[s])), SourceTimestamp=_dt(t0),
                                  ServerTimestamp=_dt(t0))
                await server.write_attribute_value(node.nodeid, dv)

    async def publish(self, t: float, signal: str, value) -> None:
        """Write ``value`` to the signal's node with source timestamp ``t`` (the plant's clock) [s]."""
        ua = _ua()
        node = self.nodes.get(signal)
        if node is None:
            return
        kind = KIND[signal]
        v = float(value) if kind in ("time", "float") else bool(value) if kind == "bool" else int(value)
        dv = ua.DataValue(ua.Variant(v, _variant_type(kind)), SourceTimestamp=_dt(t), ServerTimestamp=_dt(t))
        await self.server.write_attribute_value(node.nodeid, dv)
        if signal in self._history and f"history:{signal}" in self.nodes:
            h = self._history[signal]
            h.append(v)
            del h[:-HISTORY]
            await self.server.write_attribute_value(self.nodes[f"history:{signal}"].nodeid, ua.DataValue(
                ua.Variant(list(h), ua.VariantType.Double), SourceTimestamp=_dt(t)))

    async def reset(self) -> None:
        """Empty the history nodes and zero the time nodes (the plant starts afresh)."""
        ua = _ua()
        for s in self._history:
            self._history[s] = []
        for s, node in self.nodes.items():
            if s.startswith("history:"):
                await self.server.write_attribute_value(node.nodeid, ua.DataValue(ua.Variant([], ua.VariantType.Double)))
            elif KIND[s] == "time":
                await self.server.write_attribute_value(node.nodeid, ua.DataValue(ua.Variant(0.0, ua.VariantType.Double),
                                                                                  SourceTimestamp=_dt(0.5)))

    async def read_write_nodes(self) -> tuple[float | None, int | None]:
        """(setpoint SF, heartbeat count) as the twin last wrote them; None where not mapped."""
        sp = self.write_nodes.get("setpoint")
        hb = self.write_nodes.get("heartbeat")
        return (await sp.read_value() if sp else None, await hb.read_value() if hb else None)

    async def ack(self, sf: float) -> None:
        node = self.write_nodes.get("ack")
        if node is not None:
            await node.write_value(_ua().Variant(float(sf), _ua().VariantType.Double))

    async def stop(self) -> None:
        if self.server is not None:
            await self.server.stop()
            self.server = None


class OpcuaClient:
    """The twin's OPC UA client: subscribes to the mapping's nodes and puts :class:`Event` s on ``queue``;
    reconnects with back-off (0.5 s doubling to 10 s) when the link drops, and reads the history
    nodes after each reconnection so that the events it missed are recovered.

    Args:
        mapping: the cell's mapping.
        queue: an ``asyncio.Queue`` the events go to.
        creds: user and password, or None.
        insecure: allow an unencrypted, anonymous link (after :func:`check_security`'s warning).
        notice: a callable taking one line for the terminal (reconnections, problems).
        timeout_s: how long a connection attempt may take [s].
    """

    BACKOFF = (0.5, 10.0)

    def __init__(self, mapping: LiveMapping, queue: asyncio.Queue, creds: Credentials | None = None,
                 insecure: bool = False, notice: "Callable[[str], None]" = print, timeout_s: float = 5.0,
                 endpoint: str | None = None,
                 security: str | None = None) -> None:
        self.mapping, self.queue, self.creds, self.insecure = mapping, queue, creds, insecure
        self.security = security or mapping.opcua.security
        self.notice, self.timeout_s = notice, timeout_s
        self.endpoint = endpoint or mapping.opcua.endpoint
        self.client = None
        self.connected = asyncio.Event()
        self.connections = 0
        self.lost = 0
        self._by_node: dict[str, str] = {}
        self.on_ack = None
        """Called with (SF, perf counter) when the plant's acknowledgement node changes."""
        self.overflows = 0
        self._recover_due = False

    def _make_client(self):
        from asyncua import Client

        client = Client(self.endpoint, timeout=self.timeout_s)
        if self.creds is not None:
            client.set_user(self.creds.user)
            client.set_password(self.creds.password.reveal())
        return client

    async def _secure(self, client) -> None:
        link = self.mapping.opcua
        if self.security == "none":
            return
        uri = _certificate_uri(link.certificate)
        if uri:  # the session's application URI must be the one the certificate names
            client.application_uri = uri
        from asyncua.crypto import security_policies
        from asyncua import ua

        await client.set_security(security_policies.SecurityPolicyBasic256Sha256, str(link.certificate),
                                  str(link.private_key), None,
                                  str(link.server_certificate) if link.server_certificate else None,
                                  ua.MessageSecurityMode.SignAndEncrypt)

    async def connect(self):
        """One connection attempt; a one-line TwinError on failure (never the password)."""
        client = self._make_client()
        try:
            await self._secure(client)
            await asyncio.wait_for(client.connect(), self.timeout_s + 1.0)
        except (OSError, asyncio.TimeoutError, TimeoutError) as exc:
            raise TwinError(f"the OPC UA server at {self.endpoint} did not answer ({type(exc).__name__}: "
                            f"{exc or 'timed out'})") from None
        except Exception as exc:  # asyncua's UaError, BadUserAccessDenied, a certificate refused
            msg = str(exc).replace(self.creds.password.reveal(), "***") if self.creds else str(exc)
            raise TwinError(f"the OPC UA server at {self.endpoint} refused the connection "
                            f"({type(exc).__name__}: {msg.splitlines()[0] if msg else ''})") from None
        self.client = client
        return client

    async def check(self) -> list[str]:
        """Every mapped node that is missing or of the wrong type, one line each (empty: all fine)."""
        from asyncua import ua

        client = await self.connect()
        lines = []
        try:
            ns = await client.get_namespace_array()
            if self.mapping.opcua.namespace not in ns:
                lines.append(f"namespace {self.mapping.opcua.namespace!r} is not on the server (it has "
                             f"{', '.join(ns)})")
            items = [(s, sig.node, sig.kind) for s, sig in self.mapping.opcua.nodes.items()]
            items += [(f"history {s}", nid, "time") for s, nid in self.mapping.opcua.history.items()]
            w = self.mapping.write
            if w.enabled:
                items += [(f"write {k}", nid, kind) for k, nid, kind in (("node", w.node, "float"),
                                                                        ("ack_node", w.ack_node, "float"),
                                                                        ("heartbeat_node", w.heartbeat_node, "int"))
                          if nid]
            for name, nid, kind in items:
                node = client.get_node(nid)
                try:
                    dtype = await node.read_data_type_as_variant_type()
                except ua.UaStatusCodeError as exc:
                    lines.append(f"{name}: node {nid} is missing ({type(exc).__name__})")
                    continue
                if dtype.name not in OPCUA_TYPES[kind]:
                    lines.append(f"{name}: node {nid} is {dtype.name}, expected {' or '.join(OPCUA_TYPES[kind])}")
        finally:
            await client.disconnect()
        return lines

    class _Handler:
        def __init__(self, outer: "OpcuaClient") -> None:
            self.outer = outer

        def datachange_notification(self, node, val, data) -> None:
            dv = data.monitored_item.Value
            if dv.StatusCode is not None and dv.StatusCode.value & _OVERFLOW:
                self.outer._overflowed(node.nodeid.to_string())
            self.outer._on_value(node.nodeid.to_string(), val, dv.SourceTimestamp)

    def _overflowed(self, nid: str) -> None:
        """The server's queue of a node overflowed: values were lost there; recover from the history."""
        self.overflows += 1
        self._recover_due = True
        self.notice(f"twin: warning: the server's queue for {self._by_node.get(nid, nid)} overflowed (more than "
                    f"{QUEUE_SIZE} values between publishes); reading the history nodes")

    def _on_value(self, nid: str, val, source_ts) -> None:
        signal = self._by_node.get(nid)
        if signal is None:
            return
        now, perf = time.time(), time.perf_counter()
        if signal == "ack":
            if self.on_ack is not None and isinstance(val, (int, float)) and not isinstance(val, bool):
                self.on_ack(float(val), perf)
            return
        kind = KIND[signal]
        ok = (isinstance(val, (int, float)) and not isinstance(val, bool)) if kind in ("time", "float", "int") \
            else isinstance(val, bool)
        if not ok:
            self.notice(f"twin: warning: {signal} (node {nid}) sent {type(val).__name__} {val!r}, not a "
                        f"{kind}; dropped")
            return
        if kind == "time":
            if val == 0.0:  # the node's initial value, before any event
                return
            plant_t = float(val)
        else:
            plant_t = source_ts.replace(tzinfo=timezone.utc).timestamp() if source_ts else now
        self.queue.put_nowait(Event(signal, val, plant_t, now, perf))

    async def _recover(self, client) -> None:
        """Read the history nodes: every recent event timestamp, the missed ones among them."""
        now = time.time()
        got = []
        for s, nid in self.mapping.opcua.history.items():
            try:
                values = await client.get_node(nid).read_value()
            except Exception:
                continue
            got += [(s.endswith("_end"), float(v), s) for v in values or [] if v]
        # every start before any end: each end then finds its own start, whatever went missing
        for _, v, s in sorted(got):
            self.queue.put_nowait(Event(s, v, v, now, 0.0))

    async def run(self, stop: asyncio.Event) -> None:
        """Follow the plant until ``stop`` is set, reconnecting as needed."""
        delay = self.BACKOFF[0]
        first = True
        while not stop.is_set():
            try:
                client = await self.connect()
            except TwinError as exc:
                if first:
                    raise
                self.notice(f"twin: {exc}; retrying in {delay:g} s")
                try:
                    await asyncio.wait_for(stop.wait(), delay)
                except asyncio.TimeoutError:
                    pass
                delay = min(delay * 2.0, self.BACKOFF[1])
                continue
            first = False
            delay = self.BACKOFF[0]
            self.connections += 1
            if self.connections > 1:
                self.notice(f"twin: reconnected to {self.endpoint} (connection {self.connections})")
            try:
                await self._recover(client)  # before the live values, so that they pair with what was missed
                sub = await client.create_subscription(20, self._Handler(self))
                nodes = []
                for s, sig in self.mapping.opcua.nodes.items():
                    node = client.get_node(sig.node)
                    self._by_node[node.nodeid.to_string()] = s
                    nodes.append(node)
                if self.mapping.write.enabled and self.mapping.write.ack_node:
                    node = client.get_node(self.mapping.write.ack_node)
                    self._by_node[node.nodeid.to_string()] = "ack"
                    nodes.append(node)
                await sub.subscribe_data_change(nodes, queuesize=QUEUE_SIZE)
                self.connected.set()
                while not stop.is_set():
                    try:
                        await asyncio.wait_for(stop.wait(), 0.5)
                    except asyncio.TimeoutError:
                        pass
                    await client.check_connection()
                    if self._recover_due:
                        self._recover_due = False
                        await self._recover(client)
            except Exception as exc:  # the link dropped: ConnectionError, asyncua's errors
                if stop.is_set():
                    break
                self.lost += 1
                self.connected.clear()
                self.notice(f"twin: the OPC UA link to {self.endpoint} dropped ({type(exc).__name__}); "
                            f"reconnecting in {delay:g} s")
                try:
                    await client.disconnect()
                except Exception:
                    pass
                try:
                    await asyncio.wait_for(stop.wait(), delay)
                except asyncio.TimeoutError:
                    pass
                continue
        if self.client is not None:
            try:
                await self.client.disconnect()
            except Exception:
                pass

    async def write(self, key: str, value) -> None:
        """Write the SF (``key`` "setpoint", a float) or the heartbeat ("heartbeat", an int)."""
        from asyncua import ua

        w = self.mapping.write
        nid = w.node if key == "setpoint" else w.heartbeat_node
        vt = ua.VariantType.Double if key == "setpoint" else ua.VariantType.UInt32
        await self.client.get_node(nid).write_value(ua.DataValue(ua.Variant(value, vt)))
