"""The live link's figures (docs/benchmarks.md, "The live link"): event-to-shadow latency on
loopback, events per second one process follows, and the round trip of an SF write; over OPC UA
(asyncua's server in a thread of this process, no security) and MQTT (a broker you start).

``python -m twin.live.bench [--broker HOST:PORT] [--json]``. The plant's timestamp of each
event is the machine's clock when it was published, so the latency is the shadow's clock
when it took the event minus that (one clock, no skew).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import threading
import time
from pathlib import Path

import numpy as np

from twin.live.mapping import LiveMapping, load_mapping
from twin.live.session import run_live
from twin.live.shadow import Shadow

__all__ = ["measure_opcua", "measure_mqtt", "main"]

_CELL = Path(__file__).resolve().parents[2] / "cells" / "glue-join" / "live.toml"


def _mapping(tmp: Path, opcua_port: int | None = None, mqtt: tuple[str, int] | None = None) -> LiveMapping:
    text = _CELL.read_text()
    text = text.replace('security = "Basic256Sha256_SignAndEncrypt"', 'security = "none"').replace("tls = true ",
                                                                                                  "tls = false ")
    text = text.replace("enabled = false", "enabled = true")
    if opcua_port:
        text = text.replace("opc.tcp://127.0.0.1:4840/twin/glue-join", f"opc.tcp://127.0.0.1:{opcua_port}/bench")
    if mqtt:
        text = text.replace('host = "127.0.0.1"', f'host = "{mqtt[0]}"').replace("port = 8883", f"port = {mqtt[1]}")
        text = text.replace('client_id = "twin-live-glue-join"', f'client_id = "twin-bench-{time.time_ns()}"')
    p = tmp / "live.toml"
    p.write_text(text)
    return load_mapping(p)


class _Timed(Shadow):
    """A shadow that books, for every event signal, its clock minus the event's timestamp [s]."""

    def __init__(self) -> None:
        super().__init__(10, drift=False)
        self.lat: list[float] = []
        self.first = self.last = None
        self.since = time.time()
        """Events stamped before this [s] (the nodes' values from an earlier run) are not booked."""

    def ingest(self, ev, now_perf=None):
        now = time.time()
        out = super().ingest(ev, now_perf)
        if ev.signal.endswith(("_start", "_end")) and ev.received_perf and ev.plant_t >= self.since:
            self.lat.append(now - ev.plant_t)
            self.first = now if self.first is None else self.first
            self.last = now
        return out


def _stats(lat: list[float]) -> dict:
    a = np.asarray(lat) * 1000.0
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max())}


RATES = (1000.0, 2000.0, 5000.0)
"""Event rates [1/s] the throughput runs publish at, 3 s each."""


def _runs(n_latency: int, rate: float, rates) -> list[tuple[str, int, float]]:
    return [("latency", n_latency, rate)] + [(f"{r:.0f}/s", int(3 * r), r) for r in rates]


def _events(n: int):
    """``n`` robot and operator edges, alternating (start, end) pairs."""
    sig = ("robot_cycle_start", "robot_cycle_end", "operator_start", "operator_end")
    return [sig[i % 4] for i in range(n)]




def _rate_stats(shadow, n: int, publish_s: float, wall0: float, rated: bool) -> dict:
    """One rate's figures: the latencies' statistics, what was sent and received, and (``rated``)
    the events per second from the first publish to the last taken."""
    st = _stats(shadow.lat)
    st.update(received=len(shadow.lat), publish_s=publish_s, sent=n)
    if rated:
        st["events_per_s"] = len(shadow.lat) / (shadow.last - wall0)
    return st

async def _write_round_trips(client, got: "asyncio.Queue", n_writes: int) -> list[float]:
    """Seconds from each of ``n_writes`` SF writes to the plant's echo of that value on ``got``
    ((sf, perf_counter) pairs, filled by the client's acknowledgement callback)."""
    rtts = []
    for i in range(n_writes):
        sf = round(0.8 + 0.01 * (i % 40), 3)
        t0 = time.perf_counter()
        await client.write("setpoint", sf)
        while True:
            v, perf = await asyncio.wait_for(got.get(), 10)
            if abs(v - sf) < 1e-9:
                rtts.append(perf - t0)
                break
    return rtts

async def _follow(link, shadow, until, limit_s):
    stop = asyncio.Event()
    task = asyncio.create_task(run_live(link, shadow, None, 0, stop=stop))
    return stop, task


def measure_opcua(tmp: Path, n_latency: int = 2000, rate: float = 500.0, rates=RATES, n_writes: int = 50) -> dict:
    """The three figures over OPC UA on loopback (see the module)."""
    import socket

    from twin.live.opcua import OpcuaClient, PlantServer

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    m = _mapping(tmp, opcua_port=port)
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, daemon=True).start()
    server = PlantServer(m, insecure=True)

    def call(coro, timeout=60):
        return asyncio.run_coroutine_threadsafe(coro, loop).result(timeout)

    call(server.start(time.time()))
    acker = {"on": True}

    async def plant_acks():  # the plant's side of the write-back: echo every new setpoint at once
        last = None
        while acker["on"]:
            sp, _ = await server.read_write_nodes()
            if sp != last:
                last = sp
                await server.ack(sp)
            await asyncio.sleep(0.001)

    async def publish(signals, rate_hz):
        t0 = time.perf_counter()
        for i, s in enumerate(signals):
            t = time.time()
            await server.publish(t, s, t)
            if rate_hz:
                wait = t0 + (i + 1) / rate_hz - time.perf_counter()
                if wait > 0:
                    await asyncio.sleep(wait)

    async def twin():
        out = {}
        for name, n, r in _runs(n_latency, rate, rates):
            shadow = _Timed()
            client = OpcuaClient(m, asyncio.Queue(), None, True, notice=print, security="none",
                                 endpoint=f"opc.tcp://127.0.0.1:{port}/bench")
            stop, task = await _follow(client, shadow, n, 60)
            await asyncio.wait_for(client.connected.wait(), 10)
            t0, wall0 = time.perf_counter(), time.time()
            await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(publish(_events(n), r), loop))
            pub_s = time.perf_counter() - t0
            deadline = time.monotonic() + 30
            while len(shadow.lat) < n and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            stop.set()
            await task
            out[name] = _rate_stats(shadow, n, pub_s, wall0, rated=name != "latency")
        # SF write round trip: write, wait for the plant's echo on the subscribed ack node
        client = OpcuaClient(m, asyncio.Queue(), None, True, notice=lambda s: None, security="none",
                             endpoint=f"opc.tcp://127.0.0.1:{port}/bench")
        stop = asyncio.Event()
        task = asyncio.create_task(client.run(stop))
        await asyncio.wait_for(client.connected.wait(), 10)
        got = asyncio.Queue()
        client.on_ack = lambda sf, perf: got.put_nowait((sf, perf))
        rtts = await _write_round_trips(client, got, n_writes)
        stop.set()
        await task
        out["write"] = _stats(rtts)
        return out

    ack_task = asyncio.run_coroutine_threadsafe(plant_acks(), loop)
    try:
        return asyncio.run(twin())
    finally:
        acker["on"] = False
        ack_task.result(10)
        call(server.stop())
        loop.call_soon_threadsafe(loop.stop)


def measure_mqtt(tmp: Path, host: str, port: int, n_latency: int = 2000, rate: float = 500.0, rates=RATES,
                 n_writes: int = 50) -> dict:
    """The three figures through the MQTT broker at ``host``:``port`` (anonymous, no TLS)."""
    from twin.live.mqtt import MqttClient, MqttPublisher

    m = _mapping(tmp, mqtt=(host, port))

    async def twin():
        out = {}
        pub = MqttPublisher(m, host, port)
        for name, n, r in _runs(n_latency, rate, rates):
            shadow = _Timed()
            client = MqttClient(m, asyncio.Queue(), asyncio.get_running_loop(), None, notice=lambda s: None,
                                host=host, port=port)
            client.start()
            await asyncio.sleep(0.3)  # the subscription's SUBACK
            stop, task = await _follow(client, shadow, n, 60)

            def publish(signals=_events(n), rate_hz=r):
                t0 = time.perf_counter()
                for i, s in enumerate(signals):
                    t = time.time()
                    pub.publish(t, s, t)
                    if rate_hz:
                        wait = t0 + (i + 1) / rate_hz - time.perf_counter()
                        if wait > 0:
                            time.sleep(wait)

            t0, wall0 = time.perf_counter(), time.time()
            await asyncio.to_thread(publish)
            pub_s = time.perf_counter() - t0
            deadline = time.monotonic() + 30
            while len(shadow.lat) < n and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            stop.set()
            await task
            client.stop()
            out[name] = _rate_stats(shadow, n, pub_s, wall0, rated=name != "latency")
        # SF write round trip: the plant's publisher echoes every setpoint at once
        import json as _json

        orig = pub.client.on_message

        def echo(c, userdata, msg):
            orig(c, userdata, msg)
            if msg.topic == m.write.topic:
                pub.ack(_json.loads(msg.payload)["sf"])

        pub.client.on_message = echo
        client = MqttClient(m, asyncio.Queue(), asyncio.get_running_loop(), None, notice=lambda s: None,
                            host=host, port=port)
        got = asyncio.Queue()
        client.on_ack = lambda sf, perf: got.put_nowait((sf, perf))
        client.start()
        await asyncio.sleep(0.3)
        rtts = await _write_round_trips(client, got, n_writes)
        client.stop()
        pub.close()
        out["write"] = _stats(rtts)
        return out

    return asyncio.run(twin())


def main(argv=None) -> int:
    import tempfile

    p = argparse.ArgumentParser(prog="python -m twin.live.bench", description=__doc__.splitlines()[0])
    p.add_argument("--broker", default=None, help="an MQTT broker as HOST:PORT (anonymous, plain) to measure too")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        out = {"opcua": measure_opcua(Path(d))}
        if args.broker:
            host, _, port = args.broker.rpartition(":")
            out["mqtt"] = measure_mqtt(Path(d), host, int(port))
    if args.json:
        print(json.dumps(out))
    else:
        for link, figs in out.items():
            for what, st in figs.items():
                print(f"{link:5s} {what:7s} " + "  ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                                           for k, v in st.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
