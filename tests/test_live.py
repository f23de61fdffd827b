"""The live link's parts without a network: the mapping file, the shadow, the forecast, the drift
detector, the write-back's rules, the plant log, the credentials and the payload decoder."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from twin.errors import TwinError
from twin.live.drift import Cusum
from twin.live.mapping import SIGNALS, WriteBack, load_mapping
from twin.live.predict import forecast
from twin.live.shadow import Event, Shadow
from twin.live.writeback import Governor

ROOT = Path(__file__).resolve().parents[1]
T0 = 1_772_431_200.0  # Monday 2 March 2026 06:00 UTC


@pytest.mark.parametrize("cell", sorted(p.parent.name for p in (ROOT / "cells").glob("*/cell.toml")))
def test_every_shipped_cell_has_a_mapping_naming_every_signal(cell):
    m = load_mapping(ROOT / "cells" / cell / "live.toml")
    assert m.cell == cell
    assert set(m.opcua.nodes) == set(SIGNALS) and set(m.mqtt.signals) == set(SIGNALS)
    assert m.write.enabled is False  # write-back off by default
    assert m.opcua.security == "Basic256Sha256_SignAndEncrypt" and m.mqtt.tls


GOOD = (ROOT / "cells" / "glue-join" / "live.toml").read_text()


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace('cell = "glue-join"', ""), "cell is missing"),
    (lambda s: s.replace('"ns=2;s=Cell.Buffer.Level"', '"Cell.Buffer.Level"'), "opcua.nodes.buffer_level"),
    (lambda s: s.replace("[opcua.nodes]", "[opcua.nodes]\nbufer_level = \"ns=2;s=x\""), "bufer_level"),
    (lambda s: s.replace("max_sf = 1.5", "max_sf = 3.5"), "write.max_sf"),
    (lambda s: s.replace("max_step = 0.1", "max_step = nan"), "write.max_step"),
    (lambda s: s.replace("enabled = false", "enabled = true").replace('node = "ns=2;s=Cell.Robot.SpeedFactorSetpoint"',
                                                                      "").replace('topic = "plant/glue-join/twin/speed_setpoint"', ""),
     "write.enabled"),
    (lambda s: s.replace('field = "level"', 'field = 3'), "mqtt.topics.buffer_level.field"),
    (lambda s: s.replace("port = 8883", "port = 70000"), "mqtt.port"),
    (lambda s: s + "\n[[broken", "not valid TOML"),
])
def test_a_bad_mapping_is_one_line_naming_the_key(tmp_path, edit, message):
    p = tmp_path / "live.toml"
    p.write_text(edit(GOOD))
    with pytest.raises(TwinError) as e:
        load_mapping(p)
    assert message in str(e.value) and "\n" not in str(e.value)


def _ev(signal, t, value=None, recv_offset=0.0):
    v = t if value is None else value
    return Event(signal, v, t, t + recv_offset)


def _feed_cycles(shadow, cts, station="robot", t0=T0, offset=0.0):
    sig = ("robot_cycle_start", "robot_cycle_end") if station == "robot" else ("operator_start", "operator_end")
    t = t0
    for ct in cts:
        shadow.ingest(_ev(sig[0], t, recv_offset=offset))
        shadow.ingest(_ev(sig[1], t + ct, recv_offset=offset))
        t += ct
    return t


def test_the_shadow_pairs_cycles_and_drops_duplicates():
    cycles = []
    sh = Shadow(10, on_cycle=cycles.append)
    for s, t in [("robot_cycle_start", 0), ("robot_cycle_end", 50), ("robot_cycle_end", 50),  # a duplicate
                 ("robot_cycle_start", 50), ("robot_cycle_start", 50), ("robot_cycle_end", 98)]:
        sh.ingest(_ev(s, T0 + t))
    assert [round(c.ct, 9) for c in cycles] == [50.0, 48.0]
    assert sh.counts["duplicates"] == 2 and sh.counts["events"] == 4


def test_a_late_start_still_pairs_with_its_end():
    cycles = []
    sh = Shadow(10, on_cycle=cycles.append)
    # the second cycle's start arrives after its end
    for s, t in [("operator_start", 0), ("operator_end", 40), ("operator_end", 85), ("operator_start", 41)]:
        sh.ingest(_ev(s, T0 + t))
    assert [(c.start - T0, c.ct) for c in cycles] == [(0.0, 40.0), (41.0, 44.0)]
    assert sh.counts["out_of_order"] == 1


def test_clock_skew_changes_only_the_reported_offset():
    a, b = [], []
    cts = [50.0, 51.5, 49.0, 50.25]
    sa, sb = Shadow(10, on_cycle=a.append), Shadow(10, on_cycle=b.append)
    _feed_cycles(sa, cts)
    _feed_cycles(sb, cts, offset=-3600.0)  # the plant's clock an hour ahead of the twin's
    assert [c.ct for c in a] == [c.ct for c in b] == cts
    assert sa.clock_offset_s == 0.0 and sb.clock_offset_s == -3600.0


def test_buffer_level_keeps_the_newest_by_plant_time():
    sh = Shadow(10)
    sh.ingest(_ev("buffer_level", T0 + 10, 4))
    sh.ingest(_ev("buffer_level", T0 + 5, 7))  # older: does not overwrite
    assert sh.buffer_level == 4


def _brute_force(level, cap, rct, oct_, horizon):
    """The line's rule stepped every 10 ms on an integer clock (the operator's take first at a tie,
    as twin.line.sim runs the human up to the robot's place): the reference for the forecast."""
    r, o, hz = round(rct * 100), round(oct_ * 100), round(horizon * 100)
    r_done, o_done, o_busy, blocked, starve, block = r, 0, False, False, None, None
    for t in range(hz + 1):
        if o_busy and t >= o_done:
            o_busy = False
        if not o_busy:
            if level > 0:
                level -= 1
                o_busy, o_done = True, t + o
            elif starve is None:
                starve = t / 100
        if blocked and level < cap:
            level, blocked, r_done = level + 1, False, t + r
        if not blocked and t >= r_done:
            if level < cap:
                level, r_done = level + 1, t + r
                if not o_busy:
                    level -= 1
                    o_busy, o_done = True, t + o
            else:
                blocked = True
                block = t / 100 if block is None else block
    return level, starve, block


@pytest.mark.parametrize("level, rct, oct_", [(5, 40.0, 50.0), (5, 50.0, 40.0), (0, 45.0, 45.5), (10, 30.0, 60.0)])
def test_the_forecast_matches_the_line_rule_stepped_finely(level, rct, oct_):
    f = forecast(T0, level, 10, rct, oct_)
    end, starve, block = _brute_force(level, 10, rct, oct_, 1800.0)
    assert f.level_end == end
    for got, want in ((f.starve_at_s, starve), (f.block_at_s, block)):
        assert (got is None) == (want is None)
        if got is not None:
            assert got == pytest.approx(want, abs=0.05)


def test_a_bad_forecast_input_is_one_line():
    with pytest.raises(TwinError, match="robot_ct"):
        forecast(T0, 1, 10, math.nan, 40.0)
    with pytest.raises(TwinError, match="buffer level"):
        forecast(T0, 11, 10, 40.0, 40.0)


def test_cusum_finds_a_step_its_size_and_its_start():
    rng = np.random.default_rng(7)
    ref = 50.0
    cts = ref * (1.0 + 0.02 * rng.standard_normal(200))
    cts[120:] *= 1.10  # 10% slower from cycle 120 on
    c = Cusum("robot")
    alerts = [a for i, ct in enumerate(cts) if (a := c.update(float(ct), ref, T0 + 50.0 * i)) is not None]
    assert len(alerts) >= 1
    a = alerts[0]
    assert a.direction == "slower" and 115 <= a.began_cycle <= 125
    assert a.size_s == pytest.approx(5.0, rel=0.3) and a.detected_at <= T0 + 50.0 * 135
    assert "recalibrate" in a.line() and "\n" not in a.line()


def test_cusum_is_quiet_on_an_unchanged_line():
    rng = np.random.default_rng(8)
    c = Cusum("operator")
    for i in range(500):
        assert c.update(45.0 * (1.0 + 0.03 * rng.standard_normal()), 45.0, T0 + i) is None


def test_the_governor_bounds_steps_and_rate_limits():
    g = Governor(WriteBack(enabled=True, sf_min=0.5, sf_max=1.5, fallback_sf=1.0, max_changes_per_min=3,
                           max_step=0.1, ack_timeout_s=2.0))
    w = g.propose(2.7, 0.0)  # above the bound: clipped, then one step of 0.1
    assert w.sf == pytest.approx(1.1) and "clipped" in w.reason and "step" in w.reason
    g.written(w, 0.0)
    g.acked(1.1, 0.1)
    for t in (1.0, 2.0):
        w = g.propose(1.5, t)
        g.written(w, t)
        g.acked(w.sf, t)
    assert g.current == pytest.approx(1.3)
    assert g.propose(1.5, 30.0) is None  # three changes in the last minute
    assert g.propose(1.5, 60.5).sf == pytest.approx(1.4)
    with pytest.raises(TwinError):
        g.propose(math.inf, 61.0)


def test_the_governor_falls_back_without_an_acknowledgement():
    g = Governor(WriteBack(enabled=True, fallback_sf=0.8, sf_min=0.5, sf_max=1.5, ack_timeout_s=2.0))
    w = g.propose(1.05, 0.0)
    g.written(w, 0.0)
    assert g.check(1.0) is None
    fb = g.check(2.5)
    assert fb.sf == 0.8 and "no acknowledgement" in fb.reason
    assert g.propose(1.2, 3.0) is None  # nothing but the fallback until resumed


def test_the_plant_log_is_one_twin_validate_reads(tmp_path):
    from twin.live.plantlog import PlantLog
    from twin.live.shadow import Cycle
    from twin.validate.logs import read_log

    p = tmp_path / "live.csv"
    with PlantLog(p) as log:
        for i in range(5):
            log.cycle(Cycle("robot", T0 + 50 * i, T0 + 50 * i + 49.5, 1.0))
            log.cycle(Cycle("operator", T0 + 50 * i + 49.5, T0 + 50 * i + 93.0))
    got = read_log(p, progress=False)
    assert got.format == "cycles" and len(got.start) == 10
    ends = sorted(float(e - s) for e, s in zip(got.end, got.start))
    assert ends[:5] == pytest.approx([43.5] * 5) and ends[5:] == pytest.approx([49.5] * 5)


def test_credentials_are_never_shown(tmp_path, capsys):
    from twin.live.credentials import load_credentials

    p = tmp_path / "creds.toml"
    p.write_text('user = "op"\npassword = "s3cr3t-pw"\n')
    p.chmod(0o600)
    c = load_credentials(p)
    assert c.password.reveal() == "s3cr3t-pw"
    assert "s3cr3t-pw" not in f"{c} {c!r} {c.password} {c.password!r}"
    e = load_credentials(None, {"TWIN_LIVE_USER": "u", "TWIN_LIVE_PASSWORD": "pw-env"})
    assert e.user == "u" and "pw-env" not in repr(e)
    assert load_credentials(None, {}) is None
    with pytest.raises(TwinError, match="TWIN_LIVE_PASSWORD"):
        load_credentials(None, {"TWIN_LIVE_USER": "u"})


def test_plain_links_are_refused_unless_insecure(capsys):
    from twin.live import mqtt, opcua

    m = load_mapping(ROOT / "cells" / "glue-join" / "live.toml")
    with pytest.raises(TwinError, match="--insecure"):
        opcua.check_security(m, None, insecure=False)  # no client certificate named
    with pytest.raises(TwinError, match="anonymous"):
        mqtt.check_security(m, None, insecure=False)
    assert opcua.check_security(m, None, insecure=True) == "none"
    mqtt.check_security(m, None, insecure=True)
    err = capsys.readouterr().err
    assert err.count("twin: warning: --insecure") == 2


@pytest.mark.parametrize("signal, payload, what", [
    ("buffer_level", b'{"level": "three"}', "not a count"),
    ("buffer_level", b'{"level": 2.5}', "not a count"),
    ("operator_present", b'{"present": 1}', "not a boolean"),
    ("robot_cycle_start", b'{"t": "2026-03-02T06:00:00"}', "UTC offset"),
    ("speed_factor", b'{"sf": NaN}', "not a finite number"),
    ("buffer_level", b'not json', "not JSON"),
    ("buffer_level", b'{"lvl": 2}', "no field"),
])
def test_a_wrong_payload_is_one_line(signal, payload, what):
    from twin.live.mapping import KIND
    from twin.live.mqtt import decode

    field = {"buffer_level": "level", "operator_present": "present", "robot_cycle_start": "t",
             "speed_factor": "sf"}[signal]
    assert signal in KIND
    with pytest.raises(ValueError) as e:
        decode(signal, field, payload, T0)
    assert what in str(e.value) and "\n" not in str(e.value)


def test_an_iso_timestamp_with_offset_is_read():
    from twin.live.mqtt import decode

    ev = decode("robot_cycle_end", "t", b'{"t": "2026-03-02T07:00:00+01:00"}', T0)
    assert ev.plant_t == T0


def test_replay_gives_back_the_logged_cycles(tmp_path):
    from twin.live.plant import ReplayEvents
    from twin.live.plantlog import PlantLog
    from twin.live.shadow import Cycle

    want = {"robot": [], "operator": []}
    with PlantLog(tmp_path / "rec.csv") as log:
        t = T0
        for i in range(8):
            r = Cycle("robot", t, t + 50.0 + i, 1.0 + 0.05 * i)
            h = Cycle("operator", t + 50.0 + i, t + 95.0 + i)
            log.cycle(r)
            log.cycle(h)
            want["robot"].append((r.start, r.end))
            want["operator"].append((h.start, h.end))
            t = r.end
    src = ReplayEvents(tmp_path / "rec.csv")
    got = []
    sh = Shadow(10, on_cycle=got.append)
    for t, signal, value in src.until(math.inf):
        sh.ingest(Event(signal, value, t, t))
    for station in ("robot", "operator"):
        cyc = sorted((c.start, c.end) for c in got if c.station == station)
        np.testing.assert_allclose(cyc, want[station], atol=1e-5)
    assert [round(c.speed_factor, 6) for c in got if c.station == "robot"] == [round(1.0 + 0.05 * i, 6) for i in range(8)]


class _FakeSource:
    """One event every plant second for ``n`` seconds."""

    def __init__(self, n):
        self.events = [(T0 + i, "buffer_level", i % 3) for i in range(n)]

    def next_time(self):
        return self.events[0][0] if self.events else None

    def until(self, t):
        out = [e for e in self.events if e[0] <= t]
        self.events = self.events[len(out):]
        return out


class _FakeWrite:
    def __init__(self):
        self.hb, self.sp, self.applied, self.acked = 0, None, [], []

    async def poll(self):
        return self.sp, self.hb

    async def ack(self, sf):
        self.acked.append(sf)

    def apply(self, sf):
        self.applied.append(sf)
        return 1.0 if sf is None else sf


def test_the_plant_falls_back_when_the_heartbeat_stops():
    import asyncio

    from twin.live.session import serve_plant

    w = _FakeWrite()

    async def twin_side():
        for _ in range(4):  # a heartbeat every 0.05 s with a setpoint, then silence (the link dropped)
            w.hb += 1
            w.sp = 1.3
            await asyncio.sleep(0.05)

    async def go():
        beat = asyncio.create_task(twin_side())
        await serve_plant(_FakeSource(100), 100.0, None, [], w, watchdog_s=0.25)
        await beat

    asyncio.run(go())
    assert w.applied == [1.3, None]  # applied once while the heartbeat ran, then the plant's own SF
    assert w.acked == [1.3]


def test_a_long_session_keeps_bounded_memory_and_pairs_on(monkeypatch):
    import twin.live.shadow as shadow_mod

    monkeypatch.setattr(shadow_mod, "MAX_EDGES", 100)
    monkeypatch.setattr(shadow_mod, "MAX_SEEN", 300)
    cycles = []
    sh = Shadow(10, on_cycle=cycles.append)
    _feed_cycles(sh, [10.0] * 1000)
    assert len(cycles) == 1000 and all(c.ct == 10.0 for c in cycles)
    st = sh.stations["robot"]
    assert len(st.starts) <= 101 and len(sh.seen) <= 300


def test_the_first_write_steps_from_the_plants_sf():
    g = Governor(WriteBack(enabled=True, sf_min=0.5, sf_max=1.5, fallback_sf=1.0, max_step=0.1))
    assert g.propose(0.5, 0.0, plant_sf=0.8).sf == pytest.approx(0.7)
    assert g.propose(0.5, 0.0, plant_sf=2.5).sf == pytest.approx(0.9)  # outside the bounds: from the fallback
