"""The live page: served on 127.0.0.1, it shows the buffer, the SF, the operator's pace and the
drift alerts, and updates without a reload (server-sent events), in a real headless Chromium."""

from __future__ import annotations

import json
import os
import time
import urllib.request

import pytest

from twin.live.page import LivePage


def _state(level, sf, pace_ct, alerts=()):
    return {"plant_t": 1.0, "buffer_level": level, "capacity": 10, "speed_factor": sf, "operator_present": False,
            "robot_mean_ct_s": 50.0, "robot_cycles": 3, "operator_mean_ct_s": pace_ct, "operator_cycles": 3,
            "operator_pace_per_h": 3600.0 / pace_ct, "clock_offset_s": float("nan"), "events": 12, "duplicates": 1,
            "out_of_order": 0, "rejected": 0, "alerts": list(alerts),
            "forecast": {"line": "forecast 30 min: buffer 4 -> 9; operator starves not within 30 min; robot blocks in 21.0 min"}}


def test_the_page_serves_its_state_and_an_event_stream():
    page = LivePage("glue-join")
    try:
        html = urllib.request.urlopen(page.url, timeout=5).read().decode()
        assert 'new EventSource("/events")' in html and "glue-join" in html and "http" not in html.split("<script>")[1]
        page.publish(_state(4, 1.1, 45.0))
        got = json.loads(urllib.request.urlopen(page.url + "state", timeout=5).read())
        assert got["buffer_level"] == 4 and got["clock_offset_s"] is None  # NaN sent as null
        with urllib.request.urlopen(page.url + "events", timeout=5) as r:
            assert r.headers["Content-Type"] == "text/event-stream"
            first = r.readline().decode()
            assert first.startswith("data: ") and json.loads(first[6:])["speed_factor"] == 1.1
    finally:
        page.close()


@pytest.fixture(scope="module")
def browser():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from browser import NO_BROWSER_VAR, Chromium, executable

    if os.environ.get(NO_BROWSER_VAR) == "1":
        pytest.skip(f"{NO_BROWSER_VAR}=1: no browser expected")
    if executable() is None:
        pytest.fail(f"no Chromium found (Debian: apt-get install chromium); or set {NO_BROWSER_VAR}=1")
    with Chromium() as b:
        b.call("Page.enable")
        b.call("Runtime.enable")
        b.call("Log.enable")
        yield b


def _text(b, js):
    return b.call("Runtime.evaluate", expression=js, returnByValue=True)["result"]["value"]


def _until(b, js, want, timeout=10.0):
    deadline = time.monotonic() + timeout
    got = None
    while time.monotonic() < deadline:
        got = _text(b, js)
        if got == want:
            return got
        time.sleep(0.05)
    return got


@pytest.mark.slow
def test_the_page_updates_without_a_reload_in_chromium(browser):
    page = LivePage("glue-join")
    try:
        page.publish(_state(4, 1.1, 45.0))
        browser.events.clear()
        browser.call("Page.navigate", url=page.url)
        browser._wait_event("Page.loadEventFired")
        assert _until(browser, "document.getElementById('buffer').textContent", "4 / 10") == "4 / 10"
        _text(browser, "window.notReloaded = 1")
        page.publish(_state(7, 1.3, 40.0, ["drift: robot cycle time slower by 5.00 s (+10.0% of 50.00 s)"]))
        assert _until(browser, "document.getElementById('buffer').textContent", "7 / 10") == "7 / 10"
        assert _text(browser, "document.getElementById('sf').textContent") == "1.30"
        assert _text(browser, "document.getElementById('pace').textContent") == "90.0 /h"
        assert "slower by 5.00 s" in _text(browser, "document.getElementById('alerts').textContent")
        assert "robot blocks in 21.0 min" in _text(browser, "document.getElementById('forecast').textContent")
        assert _text(browser, "window.notReloaded") == 1  # the same document: no reload
        errors = [e for e in browser.events if e["method"] in ("Runtime.exceptionThrown",)
                  or (e["method"] == "Log.entryAdded" and e["params"]["entry"]["level"] == "error")]
        assert errors == []
    finally:
        page.close()
