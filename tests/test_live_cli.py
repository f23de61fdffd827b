"""``twin live`` and ``twin plant serve`` as a user runs them: refusals in one line (fast), and
a whole session against the virtual plant whose log ``twin validate`` then reads (slow)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from live_helpers import free_port, mapping_file
from twin.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _err(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err
    return code, err


def test_an_unencrypted_link_is_refused_without_insecure(capsys, tmp_path):
    m = mapping_file(tmp_path, opcua_port=free_port())
    code, err = _err(capsys, ["live", "--mapping", str(m), "--safety", "off", "--check"])
    assert code == 2 and err.count("\n") == 1 and "--insecure" in err and "unencrypted" in err


def test_the_shipped_mapping_needs_a_client_certificate(capsys):
    code, err = _err(capsys, ["live", "--cell", "glue-join", "--safety", "off", "--check"])
    assert code == 2 and "opcua.certificate" in err and err.count("\n") == 1


def test_mqtt_without_tls_or_user_is_refused(capsys, tmp_path):
    m = mapping_file(tmp_path, mqtt_port=free_port())
    code, err = _err(capsys, ["live", "--mapping", str(m), "--transport", "mqtt", "--safety", "off"])
    assert code == 2 and "without TLS and anonymous" in err and err.count("\n") == 1


def test_write_is_refused_where_the_mapping_does_not_enable_it(capsys, tmp_path):
    m = mapping_file(tmp_path, opcua_port=free_port())
    code, err = _err(capsys, ["live", "--mapping", str(m), "--safety", "off", "--insecure", "--write"])
    assert code == 2 and "enabled = false" in err


def test_a_bad_mapping_is_one_line(capsys, tmp_path):
    p = tmp_path / "live.toml"
    p.write_text('cell = "glue-join"\n[opcua]\nendpoint = "http://x"\nnamespace = "n"\n[opcua.nodes]\n')
    code, err = _err(capsys, ["live", "--mapping", str(p), "--safety", "off"])
    assert code == 2 and "opcua.endpoint" in err and err.count("\n") == 1


def test_the_opcua_server_not_there_is_one_line(capsys, tmp_path):
    m = mapping_file(tmp_path, opcua_port=free_port())
    code, err = _err(capsys, ["live", "--mapping", str(m), "--safety", "off", "--insecure", "--check",
                              "--connect-timeout", "1"])
    assert code == 2 and "did not answer" in err and "twin: warning: --insecure" in err


@pytest.mark.slow
def test_a_session_against_the_virtual_plant_is_validation_data(tmp_path):
    port = free_port()
    m = mapping_file(tmp_path, opcua_port=port)
    env = {**os.environ, "MUJOCO_GL": "disable"}
    twin = [sys.executable, "-m", "twin"]
    plant = subprocess.Popen(twin + ["plant", "serve", "--mapping", str(m), "--safety", "off", "--insecure",
                                     "--speed", "600", "--hours", "2"], env=env, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        check = None
        while time.monotonic() < deadline:
            check = subprocess.run(twin + ["live", "--mapping", str(m), "--safety", "off", "--insecure", "--check",
                                           "--connect-timeout", "1"], env=env, capture_output=True, text=True)
            if check.returncode == 0:
                break
            time.sleep(0.5)
        assert check.returncode == 0 and "all 7 nodes" in check.stdout, check.stderr
        log = tmp_path / "session.csv"
        live = subprocess.run(twin + ["live", "--mapping", str(m), "--safety", "off", "--insecure", "--duration", "8",
                                      "--every", "2", "--log", str(log)], env=env, capture_output=True, text=True,
                              timeout=120)
        assert live.returncode == 0, live.stderr
        assert "shadow: buffer" in live.stdout and "forecast 30 min" in live.stdout
        assert "cycles written to" in live.stderr
    finally:
        plant.terminate()
        plant.wait(20)
    rows = log.read_text().splitlines()
    assert rows[0] == "station,start,end,speed_factor" and len(rows) > 20
    # The plant ran with safety off: the twin validates it under the same (since the SSM of
    # 2026-12-25 slows the default cell's arm by about 4 s a cycle, a twin with it on is another robot).
    alone = tmp_path / "robot_alone.toml"
    alone.write_text('[safety]\nmode = "off"\n', encoding="utf-8")
    v = subprocess.run(twin + ["validate", "--log", str(log), "--config", str(alone)], env=env, capture_output=True,
                       text=True, timeout=300, cwd=tmp_path)
    # the virtual plant is the twin's own line: the session's log validates against it
    assert v.returncode == 0 and v.stdout.rstrip().endswith("PASS"), v.stderr


@pytest.mark.slow
def test_interrupting_a_writing_session_writes_the_fallback(tmp_path):
    import csv
    import signal

    port = free_port()
    m = mapping_file(tmp_path, opcua_port=port, extra={"enabled = false": "enabled = true"})
    env = {**os.environ, "MUJOCO_GL": "disable"}
    twin = [sys.executable, "-m", "twin"]
    plant = subprocess.Popen(twin + ["plant", "serve", "--mapping", str(m), "--safety", "off", "--insecure",
                                     "--speed", "100", "--hours", "2"], env=env, stderr=subprocess.DEVNULL)
    writes = tmp_path / "writes.csv"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if subprocess.run(twin + ["live", "--mapping", str(m), "--safety", "off", "--insecure", "--check",
                                      "--connect-timeout", "1"], env=env, capture_output=True).returncode == 0:
                break
            time.sleep(0.5)
        live = subprocess.Popen(twin + ["live", "--mapping", str(m), "--safety", "off", "--insecure", "--write",
                                        "--policy", "feedback", "--write-log", str(writes), "--every", "1"],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not any(p.name.startswith(".writes") for p in tmp_path.iterdir()):
            time.sleep(0.2)
        time.sleep(6)
        live.send_signal(signal.SIGINT)
        err = live.communicate(timeout=30)[1]
    finally:
        plant.terminate()
        plant.wait(20)
    assert live.returncode == 130 and "twin: interrupted" in err, err
    rows = list(csv.reader(writes.open()))
    assert rows[0][:4] == ["wall_time", "requested_sf", "written_sf", "reason"]
    writes_only = [r for r in rows[1:] if r[3] != "ack"]
    assert writes_only[-1][3] == "fallback: the twin stops" and float(writes_only[-1][2]) == 1.0, err
    assert len(writes_only) >= 2, err  # the controller wrote before the interrupt
