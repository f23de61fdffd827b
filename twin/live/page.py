"""The live page: the shadow in a browser, updated without a reload by server-sent events.

:class:`LivePage` serves, on 127.0.0.1 only, ``/`` (one self-contained HTML page, no request
leaves the machine), ``/state`` (the latest shadow as JSON) and ``/events`` (an
``text/event-stream``: one ``data:`` line of JSON per update, a comment every 15 s to keep
proxies from closing it). :meth:`LivePage.publish` sends an update to every open page.
"""

from __future__ import annotations

import json
import queue
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from twin.errors import TwinError

__all__ = ["LivePage", "PAGE"]

KEEPALIVE_S = 15.0

PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>twin live: %(cell)s</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body{font:15px/1.4 system-ui,sans-serif;margin:24px;color:#1b1f24;background:#fafbfc}
h1{font-size:20px;margin:0 0 16px}
.grid{display:grid;grid-template-columns:repeat(auto-fit,minmax(180px,1fr));gap:12px;max-width:980px}
.card{background:#fff;border:1px solid #d5dae0;border-radius:6px;padding:12px}
.label{color:#57606a;font-size:12px;text-transform:uppercase;letter-spacing:.04em}
.value{font-size:28px;font-variant-numeric:tabular-nums;margin-top:4px}
#bar{height:10px;background:#e6e9ed;border-radius:5px;margin-top:8px;overflow:hidden}
#bar div{height:100%%;width:0;background:#2f81f7;transition:width .3s}
#forecast,#alertbox,#link{max-width:980px;margin-top:14px;box-sizing:border-box}
#alerts li{color:#a40e26;margin:4px 0}
#link{color:#57606a;font-size:13px}
</style></head><body>
<h1>twin live &middot; %(cell)s</h1>
<div class="grid">
 <div class="card"><div class="label">buffer</div><div class="value" id="buffer">-</div><div id="bar"><div></div></div></div>
 <div class="card"><div class="label">speed factor</div><div class="value" id="sf">-</div></div>
 <div class="card"><div class="label">operator pace</div><div class="value" id="pace">-</div></div>
 <div class="card"><div class="label">robot cycle</div><div class="value" id="robot">-</div></div>
</div>
<div class="card" id="forecast">forecast: waiting for cycles</div>
<div class="card" id="alertbox"><div class="label">drift alerts</div><ul id="alerts"><li style="color:#57606a">none</li></ul></div>
<div id="link">connecting</div>
<script>
"use strict";
const $ = id => document.getElementById(id);
let updates = 0;
function fmt(v, d) { return v === null || v === undefined ? "-" : Number(v).toFixed(d); }
function show(s) {
  updates += 1;
  $("buffer").textContent = (s.buffer_level === null ? "-" : s.buffer_level) + " / " + s.capacity;
  $("bar").firstElementChild.style.width = (100 * (s.buffer_level || 0) / s.capacity) + "%%";
  $("sf").textContent = fmt(s.speed_factor, 2);
  $("pace").textContent = s.operator_pace_per_h ? fmt(s.operator_pace_per_h, 1) + " /h" : "-";
  $("robot").textContent = s.robot_mean_ct_s ? fmt(s.robot_mean_ct_s, 2) + " s" : "-";
  $("forecast").textContent = s.forecast ? s.forecast.line : "forecast: waiting for cycles";
  const ul = $("alerts");
  ul.replaceChildren();
  for (const a of (s.alerts && s.alerts.length ? s.alerts : ["none"])) {
    const li = document.createElement("li"); li.textContent = a; ul.appendChild(li);
  }
  $("link").textContent = "events " + s.events + " (duplicates " + s.duplicates + ", late " + s.out_of_order +
    ") · update " + updates;
}
const es = new EventSource("/events");
es.onmessage = e => show(JSON.parse(e.data));
es.onerror = () => { $("link").textContent = "the twin is not answering; retrying"; };
</script></body></html>
"""


class LivePage:
    """The page's server on 127.0.0.1:``port`` (0: a free one), in a thread of its own.

    Args:
        cell: the cell's name, for the title.
        port: the TCP port (0: any free one; :attr:`port` then says which).
    """

    def __init__(self, cell: str, port: int = 0) -> None:
        self.cell = cell
        self._clients: list[queue.Queue] = []
        self._lock = threading.Lock()
        self._last: str | None = None
        page = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # no request log on the terminal
                pass

            def do_GET(self) -> None:
                if self.path == "/":
                    body = (PAGE % {"cell": _html(page.cell)}).encode()
                    self._send(200, "text/html; charset=utf-8", body)
                elif self.path == "/state":
                    self._send(200, "application/json", (page._last or "null").encode())
                elif self.path == "/events":
                    self._events()
                else:
                    self._send(404, "text/plain", b"not found")

            def _send(self, code, kind, body) -> None:
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.send_header("Content-Security-Policy", "default-src 'none'; script-src 'unsafe-inline'; "
                                 "style-src 'unsafe-inline'; connect-src 'self'")
                self.end_headers()
                self.wfile.write(body)

            def _events(self) -> None:
                q: queue.Queue = queue.Queue(maxsize=100)
                with page._lock:
                    page._clients.append(q)
                    last = page._last
                try:
                    self.send_response(200)
                    self.send_header("Content-Type", "text/event-stream")
                    self.send_header("Cache-Control", "no-store")
                    self.end_headers()
                    if last is not None:
                        self.wfile.write(f"data: {last}\n\n".encode())
                        self.wfile.flush()
                    while True:
                        try:
                            msg = q.get(timeout=KEEPALIVE_S)
                        except queue.Empty:
                            msg = ": keep-alive"
                        if msg is None:
                            return
                        self.wfile.write((msg if msg.startswith(":") else f"data: {msg}").encode() + b"\n\n")
                        self.wfile.flush()
                except (BrokenPipeError, ConnectionResetError):
                    return
                finally:
                    with page._lock:
                        if q in page._clients:
                            page._clients.remove(q)

        try:
            self.server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        except OSError as exc:
            raise TwinError(f"--page {port}: cannot listen on 127.0.0.1:{port} ({exc.strerror})") from None
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/"
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self._thread.start()

    def publish(self, state: dict) -> None:
        """Send ``state`` (the shadow's JSON-ready dict) to every open page; a page too slow to take
        100 updates loses the oldest."""
        msg = json.dumps(_finite(state), allow_nan=False, default=str)
        with self._lock:
            self._last = msg
            clients = list(self._clients)
        for q in clients:
            try:
                q.put_nowait(msg)
            except queue.Full:
                try:
                    q.get_nowait()
                    q.put_nowait(msg)
                except (queue.Empty, queue.Full):
                    pass

    def close(self) -> None:
        with self._lock:
            for q in self._clients:
                try:
                    q.put_nowait(None)
                except queue.Full:
                    pass
        self.server.shutdown()
        self.server.server_close()


def _finite(v):
    """``v`` with every non-finite float as None (JSON has no NaN or infinity)."""
    import math

    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


def _html(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")
