"""A real browser for the report tests: headless Chromium driven over the Chrome DevTools Protocol.

:class:`Chromium` starts the system's Chromium (``$TWIN_TEST_BROWSER``, else ``chromium`` on PATH)
headless, without a sandbox, GPU, background networking, component updates, sync or first-run
screens, in a fresh profile folder, and talks to it over its DevTools websocket
(the ``websocket-client`` package). :meth:`Chromium.load` opens a page at a window of 1280 x 800
CSS pixels and returns what the tests check: console errors, uncaught exceptions, every request
the page made, the bounding boxes of the verdict and the KPI table, every image's decoded size,
and a screenshot.

``python tests/browser.py shoot`` writes the docs' screenshots (docs/img/report-*.png) of the
four kinds of report, made by tests/test_report.py's commands.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

BROWSER_VAR = "TWIN_TEST_BROWSER"
"""The browser the tests start (default: chromium on PATH)."""
NO_BROWSER_VAR = "TWIN_TEST_NO_BROWSER"
"""Set to 1 where no browser is expected: the browser tests skip (never in CI)."""
WIDTH, HEIGHT = 1280, 800
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--no-default-browser-check",
         "--disable-extensions", "--mute-audio", "--hide-scrollbars")


def executable() -> str | None:
    return os.environ.get(BROWSER_VAR) or shutil.which("chromium") or shutil.which("chromium-browser")


class Chromium:
    """One headless Chromium and one DevTools session on its first page."""

    def __init__(self, path: str | None = None, timeout: float = 60.0) -> None:
        import websocket

        path = path or executable()
        if path is None:
            raise RuntimeError("no Chromium found (Debian: apt-get install chromium; or set TWIN_TEST_BROWSER)")
        self.profile = Path(tempfile.mkdtemp(prefix="twin-chromium-"))
        self.proc = subprocess.Popen([path, *FLAGS, f"--user-data-dir={self.profile}", "--remote-debugging-port=0",
                                      f"--window-size={WIDTH},{HEIGHT}", "about:blank"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = self.profile / "DevToolsActivePort"
        deadline = time.monotonic() + timeout
        while not (port_file.exists() and port_file.read_text().count("\n") >= 1):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"Chromium did not open its DevTools port (exit {self.proc.returncode})")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        while True:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
                pages = [t for t in json.load(r) if t.get("type") == "page"]
            if pages or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        if not pages:
            self.close()
            raise RuntimeError("Chromium opened no page")
        self.ws = websocket.create_connection(pages[0]["webSocketDebuggerUrl"], timeout=timeout, suppress_origin=True)
        self._id = 0
        self.events: list[dict] = []
        for method in ("Page.enable", "Runtime.enable", "Log.enable", "Network.enable"):
            self.call(method)
        self.call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT, deviceScaleFactor=1, mobile=False)

    def call(self, method: str, **params) -> dict:
        """Send a DevTools command and wait for its answer (events that come first are kept)."""
        self._id += 1
        mine = self._id
        self.ws.send(json.dumps({"id": mine, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == mine:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def _wait_event(self, method: str, timeout: float = 60.0) -> dict:
        for e in self.events:
            if e["method"] == method:
                return e
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = json.loads(self.ws.recv())
            if "method" in msg:
                self.events.append(msg)
                if msg["method"] == method:
                    return msg
        raise TimeoutError(method)

    def load(self, path: Path) -> dict:
        """Open ``path`` and return ``{"console_errors", "requests", "boxes", "images", "screenshot"}``."""
        self.events.clear()
        self.call("Page.navigate", url=Path(path).resolve().as_uri())
        self._wait_event("Page.loadEventFired")
        time.sleep(0.2)  # late console messages
        self.call("Runtime.evaluate", expression="1")  # drain events that arrived meanwhile
        probe = """JSON.stringify({
          boxes: Object.fromEntries(['verdict', 'kpis', 'figures', 'config'].map(id => {
            const e = document.getElementById(id); if (!e) return [id, null];
            const r = e.getBoundingClientRect(); const s = getComputedStyle(e);
            return [id, {top: r.top, bottom: r.bottom, left: r.left, right: r.right, width: r.width,
                         height: r.height, visible: s.visibility !== 'hidden' && s.display !== 'none'}];
          })),
          images: Array.from(document.images).map(i => ({complete: i.complete, width: i.naturalWidth,
                                                          height: i.naturalHeight, src: i.src.slice(0, 22)})),
          scripts: document.scripts.length,
          verdict_text: (document.getElementById('verdict') || {}).innerText || '',
          kpi_header: Array.from(document.querySelectorAll('#kpis th')).map(t => t.innerText),
          kpi_overflow: (() => { const s = document.querySelector('#kpis .scroll');
                                 return s ? s.scrollWidth - s.clientWidth : 0; })(),
          inner: [window.innerWidth, window.innerHeight]
        })"""
        result = json.loads(self.call("Runtime.evaluate", expression=probe, returnByValue=True)["result"]["value"])
        shot = self.call("Page.captureScreenshot", format="png")
        errors = []
        for e in self.events:
            p = e.get("params", {})
            if e["method"] == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                errors.append(" ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
            elif e["method"] == "Runtime.exceptionThrown":
                errors.append(p.get("exceptionDetails", {}).get("text", "exception"))
            elif e["method"] == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                errors.append(p["entry"].get("text", ""))
        requests = [e["params"]["request"]["url"] for e in self.events if e["method"] == "Network.requestWillBeSent"]
        result.update(console_errors=errors, requests=requests, screenshot=base64.b64decode(shot["data"]))
        return result

    def close(self) -> None:
        ws = getattr(self, "ws", None)
        if ws is not None:
            try:
                ws.close()
            except Exception:  # noqa: BLE001 (closing anyway)
                pass
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> "Chromium":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


if __name__ == "__main__":
    import sys

    if sys.argv[1:2] != ["shoot"]:
        sys.exit("usage: python tests/browser.py shoot  (writes docs/img/report-*.png)")
    sys.path.insert(0, str(Path(__file__).parent))
    from test_report import make_reports

    out = Path(__file__).resolve().parents[1] / "docs" / "img"
    out.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp, Chromium() as browser:
        for kind, page in make_reports(Path(tmp)).items():
            (out / f"report-{kind}.png").write_bytes(browser.load(page)["screenshot"])
            print(f"wrote {out / f'report-{kind}.png'}")
