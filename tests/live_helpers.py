"""Helpers for the live-link tests: a TCP proxy that can cut a link (a dropped connection while
both ends stay up), a port that accepts and never answers, a mapping for a test port, and the
virtual plant's line."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GOOD = (ROOT / "cells" / "glue-join" / "live.toml").read_text()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mapping_file(tmp_path: Path, opcua_port: int | None = None, mqtt_port: int | None = None, secure: bool = False,
                 extra: dict[str, str] | None = None, name: str = "live.toml") -> Path:
    """The glue-join mapping pointed at the test's ports; ``secure`` False: OPC UA without
    security, MQTT without TLS (the tests pass ``insecure``); ``extra`` text replacements."""
    text = GOOD
    if opcua_port:
        text = text.replace("opc.tcp://127.0.0.1:4840/twin/glue-join", f"opc.tcp://127.0.0.1:{opcua_port}/twin")
    if mqtt_port:
        text = text.replace("port = 8883", f"port = {mqtt_port}")
    if not secure:
        text = text.replace('security = "Basic256Sha256_SignAndEncrypt"', 'security = "none"')
        text = text.replace("tls = true ", "tls = false ")
    for a, b in (extra or {}).items():
        assert a in text, a
        text = text.replace(a, b)
    p = tmp_path / name
    p.write_text(text)
    return p


class Proxy:
    """Forwards 127.0.0.1:``port`` to ``target_port``; :meth:`cut` drops every connection and
    refuses new ones for ``seconds`` (a network drop: the server and its state stay)."""

    def __init__(self, target_port: int) -> None:
        self.target = target_port
        self.port = free_port()
        self._sock = socket.socket()
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind(("127.0.0.1", self.port))
        self._sock.listen(16)
        self._sock.settimeout(0.1)
        self._pairs: list[tuple[socket.socket, socket.socket]] = []
        self._down_until = 0.0
        self._stop = False
        self.cuts = 0
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while not self._stop:
            try:
                c, _ = self._sock.accept()
            except (socket.timeout, OSError):
                continue
            if time.monotonic() < self._down_until:
                c.close()
                continue
            try:
                s = socket.create_connection(("127.0.0.1", self.target), 2.0)
            except OSError:
                c.close()
                continue
            self._pairs.append((c, s))
            for a, b in ((c, s), (s, c)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    @staticmethod
    def _pipe(a: socket.socket, b: socket.socket) -> None:
        try:
            while True:
                data = a.recv(65536)
                if not data:
                    break
                b.sendall(data)
        except OSError:
            pass
        for x in (a, b):
            try:
                x.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            x.close()

    def cut(self, seconds: float) -> None:
        self.cuts += 1
        self._down_until = time.monotonic() + seconds
        for a, b in self._pairs:
            for x in (a, b):
                try:
                    x.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
        self._pairs.clear()

    def close(self) -> None:
        self._stop = True
        self.cut(0)
        self._sock.close()


class Silent:
    """A port that accepts connections and never says a word (a broker that never answers)."""

    def __init__(self) -> None:
        self._sock = socket.socket()
        self._sock.bind(("127.0.0.1", 0))
        self._sock.listen(16)
        self.port = self._sock.getsockname()[1]

    def close(self) -> None:
        self._sock.close()


def line_setup():
    """(config, calibrated backend) of glue-join with safety off (no slowdown sweep needed)."""
    from twin.config import load_config
    from twin.robot.backends import cycle_table, make_backend

    cfg = load_config(None, {"safety": {"mode": "off"}})
    return cfg, make_backend("calibrated", cfg, None, table=cycle_table(cfg, None))


def reference_cycles(cfg, backend, seed: int, horizon_s: float, anchor: float):
    """The robot's and the operator's (start, end) [s since the epoch] from the line itself (its trace)."""
    from twin.line import Line

    line = Line(cfg, backend, np.random.default_rng(seed), trace=True, horizon_s=horizon_s)
    line.run(lambda obs: 1.0)
    out = {"robot": [], "operator": []}
    for r in line.trace:
        out["robot" if r.station == "robot" else "operator"].append((anchor + r.t_start_s, anchor + r.t_end_s))
    return {k: sorted(v) for k, v in out.items()}


class ServerThread:
    """An asyncua server (the virtual plant's :class:`twin.live.opcua.PlantServer`) on its own event
    loop in a thread, so that one server, a few seconds to start, serves a module's tests; each
    test's ``asyncio.run`` publishes through :meth:`publisher`."""

    def __init__(self, mapping, **kw) -> None:
        import asyncio

        from twin.live.opcua import PlantServer

        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()
        self.server = PlantServer(mapping, **kw)
        self.call(self.server.start(0.5))

    def call(self, coro, timeout: float = 30.0):
        import asyncio

        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def reset(self) -> None:
        """Forget the history nodes' timestamps and zero the time nodes (a fresh plant)."""
        self.call(self.server.reset())

    def publisher(self):
        import asyncio

        outer = self

        class _Pub:
            def publish(self, t, signal, value):
                return asyncio.wrap_future(asyncio.run_coroutine_threadsafe(outer.server.publish(t, signal, value),
                                                                            outer.loop))

        return _Pub()

    def stop(self) -> None:
        import asyncio

        async def cancel_rest():  # the sessions' timers asyncua leaves behind
            rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for t in rest:
                t.cancel()
            await asyncio.gather(*rest, return_exceptions=True)

        self.call(self.server.stop())
        self.call(cancel_rest())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5)
