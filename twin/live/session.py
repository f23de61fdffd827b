"""A live session: the link's events into the shadow, its state and forecast on the terminal,
drift alerts, the plant log, and the SF write-back (:func:`run_live`); and the virtual plant's
loop (:func:`serve_plant`).
"""

from __future__ import annotations

import asyncio
import json
import sys
import time

from twin.live.predict import forecast
from twin.live.shadow import Shadow
from twin.live.writeback import Governor, Write

__all__ = ["run_live", "serve_plant", "Status", "PlantWrite"]


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


class Status:
    """What a session prints: one line of the shadow, one of the forecast (or a JSON object)."""

    def __init__(self, shadow: Shadow, as_json: bool = False, out=None) -> None:
        self.shadow, self.as_json = shadow, as_json
        self.out = out or (lambda s: print(s, flush=True))
        self.last: dict | None = None

    def snapshot(self) -> dict:
        s = self.shadow
        state = s.state()
        r, o = s.mean_ct("robot"), s.mean_ct("operator")
        if r and o and s.buffer_level is not None and state["plant_t"] is not None:
            f = forecast(state["plant_t"], min(max(s.buffer_level, 0), s.capacity), s.capacity, r, o,
                         s.open_since("robot"), s.open_since("operator"))
            state["forecast"] = {"level_end": f.level_end, "starve_in_s": f.starve_at_s, "block_in_s": f.block_at_s,
                                 "line": f.line()}
        self.last = state
        return state

    def show(self) -> None:
        st = self.snapshot()
        if self.as_json:
            self.out(json.dumps(st))
            return

        def fmt(v, spec):
            return "-" if v is None else format(v, spec)
        self.out(f"shadow: buffer {fmt(st['buffer_level'], 'd')}/{st['capacity']}  SF {fmt(st['speed_factor'], '.2f')}  "
                 f"robot CT {fmt(st['robot_mean_ct_s'], '.2f')} s ({st['robot_cycles']} cycles)  operator CT "
                 f"{fmt(st['operator_mean_ct_s'], '.2f')} s = {fmt(st['operator_pace_per_h'], '.1f')}/h  "
                 f"events {st['events']} (dup {st['duplicates']}, late {st['out_of_order']})")
        if "forecast" in st:
            self.out(st["forecast"]["line"])


async def run_live(link: "OpcuaClient | MqttClient", shadow: Shadow, duration_s: float | None,
                   status_every_s: float = 5.0, as_json: bool = False, governor: Governor | None = None,
                   controller: "Callable | None" = None, write_log: "WriteLog | None" = None,
                   stop: asyncio.Event | None = None, on_state: "Callable[[dict], None] | None" = None,
                   max_events: int | None = None) -> Status:
    """Follow the plant through ``link`` (an :class:`~twin.live.opcua.OpcuaClient` or a started
    :class:`~twin.live.mqtt.MqttClient` wrapper with ``queue``, ``run(stop)`` and ``write``).

    Args:
        link: the transport.
        shadow: the shadow to keep.
        duration_s: stop after this many seconds of wall time; None: until ``stop`` is set.
        status_every_s: print the shadow this often [s].
        governor: the write-back's rules; None: write-back off.
        controller: Observation -> SF, asked at every robot cycle start (with ``governor``).
        write_log: a :class:`~twin.live.plantlog.WriteLog`.
        on_state: called with the status dict after each print (the live page).
        max_events: stop after this many events (benchmarks).
    """
    stop = stop or asyncio.Event()
    status = Status(shadow, as_json)
    queue: asyncio.Queue = link.queue
    link_stop = asyncio.Event()  # the link stays up after ``stop`` until the fallback is written
    runner = asyncio.create_task(link.run(link_stop))
    heartbeat = [0]
    t_start = time.monotonic()

    async def write(w: Write) -> None:
        try:
            await link.write("setpoint", w.sf)
        except Exception as exc:  # the link dropped under the write: the plant's watchdog falls back
            _say(f"twin: warning: the SF write of {w.sf:g} failed ({type(exc).__name__}); the plant falls back "
                 "on its heartbeat watchdog")
            return
        governor.written(w, time.monotonic())
        if write_log is not None:
            write_log.write(time.time(), w.requested, w.sf, w.reason)

    def on_ack(sf: float, perf: float | None = None) -> None:
        rtt = governor.acked(sf, time.monotonic())
        if rtt is not None and write_log is not None:
            write_log.ack(time.time(), sf, rtt)

    if governor is not None:
        link.on_ack = on_ack

    async def beat() -> None:
        while not stop.is_set():
            await asyncio.sleep(governor.cfg.heartbeat_s)
            heartbeat[0] = (heartbeat[0] + 1) % 2**32
            try:
                await link.write("heartbeat", heartbeat[0])
            except Exception:
                continue
            w = governor.check(time.monotonic())
            if w is not None:
                _say(f"twin: {w.reason}; SF {w.sf:g} written")
                await write(w)

    beater = asyncio.create_task(beat()) if governor is not None else None
    last_show = time.monotonic()
    robot_starts = shadow.stations["robot"]
    try:
        while not stop.is_set():
            if runner.done():
                runner.result()  # a link's error (the first connection failing) is the session's
                break
            timeout = 0.2
            if duration_s is not None:
                left = duration_s - (time.monotonic() - t_start)
                if left <= 0:
                    break
                timeout = min(timeout, left)
            try:
                ev = await asyncio.wait_for(queue.get(), timeout)
            except asyncio.TimeoutError:
                ev = None
            if ev is not None:
                n_starts = len(robot_starts.starts)
                for alert in shadow.ingest(ev, time.perf_counter()):
                    _say(f"twin: {alert.line()}")
                if governor is not None and controller is not None and len(robot_starts.starts) > n_starts:
                    w = governor.propose(controller(shadow), time.monotonic(), shadow.speed_factor)
                    if w is not None:
                        await write(w)
                if max_events is not None and shadow.counts["events"] >= max_events:
                    break
            if status_every_s and time.monotonic() - last_show >= status_every_s:
                last_show = time.monotonic()
                status.show()
                if on_state is not None:
                    on_state(status.last)
    finally:
        if governor is not None and governor.current is not None:
            w = governor.to_fallback("the twin stops")
            try:
                await asyncio.wait_for(link.write("setpoint", w.sf), 3.0)
                if write_log is not None:
                    write_log.write(time.time(), None, w.sf, w.reason)
            except Exception:
                _say("twin: warning: the fallback SF could not be written; the plant's heartbeat watchdog falls back")
        stop.set()
        link_stop.set()
        if beater is not None:
            beater.cancel()
        try:
            await asyncio.wait_for(runner, 5.0)
        except Exception:
            pass
    status.show()
    return status


async def serve_plant(source: "LineEvents | ReplayEvents", speed: float, duration_s: float | None, publishers,
                      write: "object | None" = None,
                      stop: asyncio.Event | None = None, watchdog_s: float | None = None, notice=_say) -> int:
    """Run ``source``'s events onto ``publishers`` (each an async or plain ``publish(t, signal, value)``)
    at ``speed`` times real time; returns the number of events sent.

    Args:
        source: a :class:`~twin.live.plant.LineEvents` or :class:`~twin.live.plant.ReplayEvents`.
        speed: plant seconds per wall second (1: real time).
        duration_s: wall seconds to run; None: to the source's end.
        write: the plant side of the write-back: an object with ``poll()`` -> (setpoint, heartbeat),
            ``ack(sf)`` and ``apply(sf)``, or None.
        watchdog_s: with ``write``, a heartbeat unchanged this long [s] returns the plant to its own SF.
    """
    stop = stop or asyncio.Event()
    first = source.next_time()
    if first is None:
        return 0
    wall0 = time.monotonic()
    sent = 0
    last_hb, hb_at, applied = None, time.monotonic(), None
    while not stop.is_set():
        now = time.monotonic()
        if duration_s is not None and now - wall0 >= duration_s:
            break
        plant_now = first + (now - wall0) * speed
        for t, signal, value in source.until(plant_now):
            for p in publishers:
                r = p.publish(t, signal, value)
                if asyncio.iscoroutine(r):
                    await r
            sent += 1
        if write is not None:
            sp, hb = await write.poll()
            if hb != last_hb:
                last_hb, hb_at = hb, now
            fresh = watchdog_s is None or now - hb_at <= watchdog_s
            if sp is not None and fresh and sp != applied and last_hb:
                applied = write.apply(sp)
                await write.ack(applied)
            elif not fresh and applied is not None:
                notice(f"twin: plant: no heartbeat for {watchdog_s:g} s; SF back to the plant's own")
                applied = None
                write.apply(None)
        nxt = source.next_time()
        if nxt is None:
            break
        wait = max(0.0, (nxt - first) / speed - (time.monotonic() - wall0))
        await asyncio.sleep(min(wait, 0.05 if write is None else 0.005))
    return sent


class PlantWrite:
    """The virtual plant's side of the write-back for :func:`serve_plant`: reads the twin's setpoint
    and heartbeat from an OPC UA :class:`~twin.live.opcua.PlantServer` or an MQTT
    :class:`~twin.live.mqtt.MqttPublisher`, applies the setpoint clipped to ``[lo, hi]`` and echoes
    it; ``state["sf"]`` is the SF the plant runs at (``own_sf`` without the twin)."""

    def __init__(self, state: dict, lo: float, hi: float, own_sf: float, server=None, mqtt=None) -> None:
        self.state, self.lo, self.hi, self.own_sf = state, lo, hi, own_sf
        self.server, self.mqtt = server, mqtt

    async def poll(self):
        if self.server is not None:
            return await self.server.read_write_nodes()
        return self.mqtt.setpoint, self.mqtt.heartbeat

    async def ack(self, sf: float) -> None:
        if self.server is not None:
            await self.server.ack(sf)
        if self.mqtt is not None:
            self.mqtt.ack(sf)

    def apply(self, sf):
        self.state["sf"] = self.own_sf if sf is None else min(max(float(sf), self.lo), self.hi)
        return self.state["sf"]
