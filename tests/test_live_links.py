"""The live link end to end: the virtual plant (twin.live.plant) served by asyncua's own server
and through a real Mosquitto broker (tests/mosquitto_server.py), followed by the twin's clients;
and the faults: a dropped connection, duplicates and disorder, clock skew, a missing node, a
payload of the wrong type, a broker that never answers, and the link's security."""

from __future__ import annotations

import asyncio
import json
import os
import time

import numpy as np
import pytest

from live_helpers import Proxy, Silent, free_port, line_setup, mapping_file, reference_cycles
from twin.errors import TwinError
from twin.live.mapping import load_mapping
from twin.live.plant import DEFAULT_ANCHOR, LineEvents
from twin.live.session import run_live, serve_plant
from twin.live.shadow import Shadow

HORIZON_S = 1800.0
SPEED = 3000.0  # 30 plant minutes in 0.6 s


@pytest.fixture(scope="module")
def line():
    return line_setup()


@pytest.fixture(scope="module")
def reference(line):
    return reference_cycles(*line, seed=3, horizon_s=HORIZON_S, anchor=DEFAULT_ANCHOR)


@pytest.fixture(scope="module")
def broker():
    from mosquitto_server import NO_BROKER_VAR, Broker

    if os.environ.get(NO_BROKER_VAR) == "1":
        pytest.skip(f"{NO_BROKER_VAR}=1: no Mosquitto broker expected")
    try:
        b = Broker()
    except RuntimeError as exc:
        pytest.fail(f"{exc}; or set {NO_BROKER_VAR}=1 where no broker is expected")
    yield b
    b.stop()


def _source(line, skew_s=0.0):
    cfg, backend = line
    return LineEvents(cfg, backend, np.random.default_rng(3), HORIZON_S, lambda: 1.0, skew_s=skew_s)


def _cycles(shadow_cycles, station, shift=0.0):
    return sorted((c.start - shift, c.end - shift) for c in shadow_cycles if c.station == station)


def _same(got, want):
    assert len(got) == len(want)
    np.testing.assert_allclose(np.asarray(got, float), np.asarray(want, float), rtol=0, atol=1e-6)


async def _quiet(shadow, client, quiet_s=0.4, limit_s=8.0):
    """Wait until the link is up and no event has come for ``quiet_s`` (at most ``limit_s``)."""
    t0 = time.monotonic()
    last, since = -1, time.monotonic()
    while time.monotonic() - t0 < limit_s:
        n = shadow.counts["events"] + shadow.counts["duplicates"]
        if n != last:
            last, since = n, time.monotonic()
        elif time.monotonic() - since >= quiet_s and getattr(client, "connected", None) is None or \
                time.monotonic() - since >= quiet_s and client.connected.is_set():
            return
        await asyncio.sleep(0.05)


@pytest.fixture(scope="module")
def opcua_plant(tmp_path_factory):
    """One virtual plant's OPC UA server for the module (no security: the clients pass ``insecure``)."""
    from live_helpers import ServerThread

    port = free_port()
    m = load_mapping(mapping_file(tmp_path_factory.mktemp("opcua"), opcua_port=port))
    srv = ServerThread(m, insecure=True)
    srv.mapping, srv.port = m, port
    yield srv
    srv.stop()


async def _follow_opcua(plant, source, speed=SPEED, cut=None, endpoint=None):
    from twin.live.opcua import OpcuaClient

    cycles, notices = [], []
    queue = asyncio.Queue()
    client = OpcuaClient(plant.mapping, queue, None, True, notice=notices.append, endpoint=endpoint, security="none",
                         timeout_s=2.0)
    client.BACKOFF = (0.2, 1.0)
    shadow = Shadow(10, on_cycle=cycles.append)
    stop = asyncio.Event()
    live = asyncio.create_task(run_live(client, shadow, None, 0, stop=stop))
    await asyncio.wait_for(client.connected.wait(), 5)
    plant_task = asyncio.create_task(serve_plant(source, speed, None, [plant.publisher()]))
    if cut is not None:
        await asyncio.sleep(0.3)
        cut()
    sent = await plant_task
    await _quiet(shadow, client)
    stop.set()
    await live
    return shadow, cycles, client, notices, sent


def test_opcua_the_shadow_follows_the_plant_cycle_for_cycle(opcua_plant, line, reference):
    opcua_plant.reset()
    shadow, cycles, _, _, sent = asyncio.run(_follow_opcua(opcua_plant, _source(line)))
    assert sent > 100
    for station in ("robot", "operator"):
        _same(_cycles(cycles, station), reference[station])
    assert shadow.buffer_level is not None and shadow.speed_factor == 1.0


def test_opcua_a_dropped_link_reconnects_and_loses_no_event(opcua_plant, line, reference):
    opcua_plant.reset()
    proxy = Proxy(opcua_plant.port)
    try:
        endpoint = f"opc.tcp://127.0.0.1:{proxy.port}/twin"
        shadow, cycles, client, notices, _ = asyncio.run(
            _follow_opcua(opcua_plant, _source(line), speed=1500.0, cut=lambda: proxy.cut(0.5), endpoint=endpoint))
    finally:
        proxy.close()
    assert client.connections >= 2 and client.lost >= 1
    assert any("dropped" in n for n in notices) and any("reconnected" in n for n in notices)
    for station in ("robot", "operator"):  # the history nodes gave back what the link missed
        _same(_cycles(cycles, station), reference[station])


def test_opcua_clock_skew_shifts_timestamps_not_cycle_times(opcua_plant, line, reference):
    opcua_plant.reset()
    shadow, cycles, _, _, _ = asyncio.run(_follow_opcua(opcua_plant, _source(line, skew_s=3600.0)))
    _same(_cycles(cycles, "robot", shift=3600.0), reference["robot"])  # every timestamp the plant's, an hour on
    _same(_cycles(cycles, "operator", shift=3600.0), reference["operator"])


def test_opcua_check_lists_missing_and_mistyped_nodes_one_line_each(tmp_path, opcua_plant):
    from twin.live.opcua import OpcuaClient

    wanted = load_mapping(mapping_file(tmp_path, opcua_port=opcua_plant.port, extra={
        '"ns=2;s=Cell.Buffer.Level"': '"ns=2;s=Cell.Buffer.Nope"',
        '"ns=2;s=Cell.SharedZone.OperatorPresent"': '"ns=2;s=Cell.Robot.CycleEnd"'}))
    assert asyncio.run(OpcuaClient(opcua_plant.mapping, asyncio.Queue(), None, True, security="none").check()) == []
    lines = asyncio.run(OpcuaClient(wanted, asyncio.Queue(), None, True, security="none").check())
    assert len(lines) == 2, lines
    assert lines[0].startswith("buffer_level: node ns=2;s=Cell.Buffer.Nope is missing")
    assert lines[1] == "operator_present: node ns=2;s=Cell.Robot.CycleEnd is Double, expected Boolean"


def test_opcua_a_server_that_is_not_there_is_one_line(tmp_path):
    from twin.live.opcua import OpcuaClient

    m = load_mapping(mapping_file(tmp_path, opcua_port=free_port()))
    with pytest.raises(TwinError) as e:
        asyncio.run(OpcuaClient(m, asyncio.Queue(), None, True, security="none", timeout_s=1.0).connect())
    assert "did not answer" in str(e.value) and "\n" not in str(e.value)


# -- MQTT -------------------------------------------------------------------------------------
async def _follow_mqtt(mapping, broker_port, source=None, publish=None, cut_proxy=None, notices=None):
    from twin.live.mqtt import MqttClient, MqttPublisher

    cycles = []
    notices = [] if notices is None else notices
    queue = asyncio.Queue()
    twin_port = cut_proxy.port if cut_proxy else broker_port
    client = MqttClient(mapping, queue, asyncio.get_running_loop(), None, notice=notices.append, host="127.0.0.1",
                        port=twin_port, timeout_s=3.0)
    client.start()
    shadow = Shadow(10, on_cycle=cycles.append)
    stop = asyncio.Event()
    live = asyncio.create_task(run_live(client, shadow, None, 0, stop=stop))
    pub = MqttPublisher(mapping, "127.0.0.1", broker_port)
    try:
        sent = 0
        if source is not None:
            task = asyncio.create_task(serve_plant(source, 1500.0, None, [pub]))
            if cut_proxy is not None:
                await asyncio.sleep(0.3)
                cut_proxy.cut(1.0)
            sent = await task
        if publish is not None:
            sent = publish(pub)
        await _quiet(shadow, client)
    finally:
        stop.set()
        await live
        pub.close()
        client.stop()
    return shadow, cycles, client, notices, sent


def test_mqtt_the_shadow_follows_the_plant_through_mosquitto(tmp_path, line, reference, broker):
    m = load_mapping(mapping_file(tmp_path, mqtt_port=broker.port, extra={
        'client_id = "twin-live-glue-join"': 'client_id = "t-follow"'}))
    shadow, cycles, *_ = asyncio.run(_follow_mqtt(m, broker.port, source=_source(line)))
    for station in ("robot", "operator"):
        _same(_cycles(cycles, station), reference[station])


def test_mqtt_a_dropped_link_reconnects_and_the_session_keeps_the_events(tmp_path, line, reference, broker):
    m = load_mapping(mapping_file(tmp_path, mqtt_port=broker.port, extra={
        'client_id = "twin-live-glue-join"': 'client_id = "t-drop"'}))
    proxy = Proxy(broker.port)
    try:
        shadow, cycles, client, notices, _ = asyncio.run(
            _follow_mqtt(m, broker.port, source=_source(line), cut_proxy=proxy))
    finally:
        proxy.close()
    assert client.lost >= 1 and client.connections >= 2
    assert any("dropped" in n for n in notices) and any("reconnected" in n for n in notices)
    for station in ("robot", "operator"):  # QoS 1 on a persistent session: the broker kept them
        _same(_cycles(cycles, station), reference[station])


T0 = DEFAULT_ANCHOR


def _raw(pub, topic, payload):
    pub.client.publish(topic, payload if isinstance(payload, (bytes, str)) else json.dumps(payload), qos=1)


def test_mqtt_duplicates_and_disorder_give_the_right_cycles(tmp_path, broker):
    m = load_mapping(mapping_file(tmp_path, mqtt_port=broker.port, extra={
        'client_id = "twin-live-glue-join"': 'client_id = "t-dup"'}))
    base = "plant/glue-join/robot/"
    msgs = [("cycle_start", 0), ("cycle_end", 50), ("cycle_end", 50), ("cycle_end", 98.5), ("cycle_start", 50),
            ("cycle_start", 0), ("cycle_start", 98.5), ("cycle_end", 150)]

    def publish(pub):
        for topic, t in msgs:
            _raw(pub, base + topic, {"t": T0 + t})
        return len(msgs)

    shadow, cycles, *_ = asyncio.run(_follow_mqtt(m, broker.port, publish=publish))
    assert _cycles(cycles, "robot", shift=T0) == [(0.0, 50.0), (50.0, 98.5), (98.5, 150.0)]
    assert shadow.counts["duplicates"] == 2 and shadow.counts["out_of_order"] >= 1


def test_mqtt_a_payload_of_the_wrong_type_is_a_warning_not_a_crash(tmp_path, broker):
    m = load_mapping(mapping_file(tmp_path, mqtt_port=broker.port, extra={
        'client_id = "twin-live-glue-join"': 'client_id = "t-type"'}))

    def publish(pub):
        _raw(pub, "plant/glue-join/buffer", {"level": "three", "t": T0})
        _raw(pub, "plant/glue-join/buffer", b"\xff not json")
        _raw(pub, "plant/glue-join/buffer", {"level": 4, "t": T0 + 1})
        return 1

    notices = []
    shadow, *_ = asyncio.run(_follow_mqtt(m, broker.port, publish=publish, notices=notices))
    assert shadow.buffer_level == 4
    bad = [n for n in notices if "buffer_level" in n]
    assert len(bad) == 2 and all("\n" not in n for n in bad) and "not a count" in bad[0]


def test_mqtt_a_broker_that_never_answers_is_one_line(tmp_path):
    from twin.live.mqtt import MqttClient

    silent = Silent()
    try:
        m = load_mapping(mapping_file(tmp_path, mqtt_port=silent.port))
        t0 = time.monotonic()
        with pytest.raises(TwinError) as e:
            MqttClient(m, asyncio.Queue(), None, None, host="127.0.0.1", port=silent.port, timeout_s=1.0).start()
        assert time.monotonic() - t0 < 3.0
    finally:
        silent.close()
    assert f"127.0.0.1:{silent.port} did not answer within 1 s" in str(e.value) and "\n" not in str(e.value)


# -- write-back ---------------------------------------------------------------------------------
class _ThreadServer:
    """PlantWrite's server calls, run on the ServerThread's loop."""

    def __init__(self, plant) -> None:
        self.plant = plant

    async def read_write_nodes(self):
        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(self.plant.server.read_write_nodes(),
                                                                          self.plant.loop))

    async def ack(self, sf):
        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(self.plant.server.ack(sf), self.plant.loop))


def test_opcua_write_back_bounded_stepped_acknowledged_and_back_to_fallback(tmp_path, opcua_plant, line):
    from twin.live.opcua import OpcuaClient
    from twin.live.plantlog import WriteLog
    from twin.live.session import PlantWrite
    from twin.live.writeback import Governor

    opcua_plant.reset()
    twin_map = load_mapping(mapping_file(tmp_path, opcua_port=opcua_plant.port, extra={
        "enabled = false": "enabled = true", "heartbeat_s = 1.0": "heartbeat_s = 0.2"}))
    cfg, backend = line
    state = {"sf": 1.0}
    applied = []
    plant_write = PlantWrite(state, 0.5, 1.5, 1.0, server=_ThreadServer(opcua_plant))
    apply = plant_write.apply
    plant_write.apply = lambda sf: applied.append(apply(sf)) or applied[-1]
    source = LineEvents(cfg, backend, np.random.default_rng(3), 3600.0, lambda: state["sf"])

    async def go():
        queue = asyncio.Queue()
        client = OpcuaClient(twin_map, queue, None, True, security="none")
        shadow = Shadow(10)
        gov = Governor(twin_map.write)
        log = WriteLog(tmp_path / "writes.csv")
        stop = asyncio.Event()
        live = asyncio.create_task(run_live(client, shadow, 2.5, 0, governor=gov, controller=lambda sh: 2.9,
                                            write_log=log, stop=stop))
        await asyncio.wait_for(client.connected.wait(), 5)
        plant_stop = asyncio.Event()
        plant = asyncio.create_task(serve_plant(source, 200.0, None, [opcua_plant.publisher()], plant_write,
                                                stop=plant_stop, watchdog_s=0.6))
        await live
        await asyncio.sleep(0.3)
        plant_stop.set()
        await plant
        log.close()
        return gov, shadow

    gov, shadow = asyncio.run(go())
    import csv

    rows = list(csv.reader((tmp_path / "writes.csv").open()))[1:]
    writes = [r for r in rows if r[3] != "ack"]
    acks = [r for r in rows if r[3] == "ack"]
    written = [float(w[2]) for w in writes]
    # the controller asks for 2.9: clipped to max_sf 1.5, 0.1 a step, at most 6 changes a minute
    assert written[:5] == pytest.approx([1.1, 1.2, 1.3, 1.4, 1.5])
    assert len([w for w in writes if w[3].startswith("controller")]) <= 6
    assert "clipped" in writes[0][3] and "step" in writes[0][3]
    assert writes[-1][2] == "1" and writes[-1][3] == "fallback: the twin stops"
    assert len(acks) >= 5 and all(float(a[5]) < 1000.0 for a in acks)  # round trips in ms
    assert applied[:5] == pytest.approx([1.1, 1.2, 1.3, 1.4, 1.5]) and applied[-1] == 1.0
    assert max(applied) <= 1.5


def test_mqtt_check_names_silent_topics_and_wrong_payloads(tmp_path, broker):
    from twin.live.mqtt import MqttClient, MqttPublisher

    m = load_mapping(mapping_file(tmp_path, mqtt_port=broker.port, extra={
        'client_id = "twin-live-glue-join"': 'client_id = "t-check"'}))

    async def go():
        client = MqttClient(m, asyncio.Queue(), asyncio.get_running_loop(), None, notice=lambda s: None,
                            host="127.0.0.1", port=broker.port)
        client.start()
        await asyncio.sleep(0.2)
        pub = MqttPublisher(m, "127.0.0.1", broker.port)
        for s in ("robot_cycle_start", "robot_cycle_end", "operator_start", "operator_end", "speed_factor"):
            pub.publish(T0, s, T0 if "cycle" in s or "operator" in s else 1.0)
        _raw(pub, "plant/glue-join/buffer", {"level": "three", "t": T0})
        lines = await client.check(0.8)
        pub.close()
        client.stop()
        return lines

    lines = asyncio.run(go())
    assert lines == ["buffer_level: field 'level' is str 'three', not a count; dropped",
                     "operator_present: no message on plant/glue-join/zone within 0.8 s"]


def test_mqtt_write_back_acknowledged_and_back_to_fallback(tmp_path, line, broker):
    from twin.live.mqtt import MqttClient, MqttPublisher
    from twin.live.session import PlantWrite
    from twin.live.writeback import Governor

    m = load_mapping(mapping_file(tmp_path, mqtt_port=broker.port, extra={
        "enabled = false": "enabled = true", "heartbeat_s = 1.0": "heartbeat_s = 0.2",
        'client_id = "twin-live-glue-join"': 'client_id = "t-write"'}))
    cfg, backend = line
    state = {"sf": 1.0}
    applied = []

    async def go():
        client = MqttClient(m, asyncio.Queue(), asyncio.get_running_loop(), None, notice=lambda s: None,
                            host="127.0.0.1", port=broker.port)
        client.start()
        pub = MqttPublisher(m, "127.0.0.1", broker.port)
        pw = PlantWrite(state, 0.5, 1.5, 1.0, mqtt=pub)
        apply = pw.apply
        pw.apply = lambda sf: applied.append(apply(sf)) or applied[-1]
        source = LineEvents(cfg, backend, np.random.default_rng(3), 3600.0, lambda: state["sf"])
        gov = Governor(m.write)
        plant_stop = asyncio.Event()
        plant = asyncio.create_task(serve_plant(source, 200.0, None, [pub], pw, stop=plant_stop, watchdog_s=0.6))
        await run_live(client, Shadow(10), 2.0, 0, governor=gov, controller=lambda sh: 0.2)
        await asyncio.sleep(0.4)
        plant_stop.set()
        await plant
        client.stop()
        pub.close()
        return gov

    gov = asyncio.run(go())
    assert applied[:3] == pytest.approx([0.9, 0.8, 0.7])  # towards 0.2, 0.1 a step
    assert min(applied) >= 0.5 and applied[-1] == 1.0  # never below min_sf; the fallback at the end
