"""A throw-away Mosquitto broker for the live-link tests: a config in a temporary folder, a free
port on 127.0.0.1, started and stopped by the tests (as tests/pg_server.py starts PostgreSQL).

Without the ``mosquitto`` binary (Debian: ``apt-get install mosquitto``) the tests fail, unless
``TWIN_TEST_NO_MOSQUITTO=1`` says that none is expected (never in CI), where they skip.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

NO_BROKER_VAR = "TWIN_TEST_NO_MOSQUITTO"


def binary() -> str | None:
    """The mosquitto binary on PATH or in Debian's /usr/sbin; None if neither."""
    found = shutil.which("mosquitto")
    if found:
        return found
    return "/usr/sbin/mosquitto" if os.access("/usr/sbin/mosquitto", os.X_OK) else None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Broker:
    """One broker process; ``port`` its plain listener. ``users`` {name: password} makes it check
    them; ``tls`` (certificate, key) adds a TLS listener on ``tls_port``."""

    def __init__(self, users: dict[str, str] | None = None, tls: tuple[Path, Path] | None = None) -> None:
        exe = binary()
        if exe is None:
            raise RuntimeError("the mosquitto binary is not installed (Debian: apt-get install mosquitto)")
        self.folder = Path(tempfile.mkdtemp(prefix="twin-mqtt-"))
        self.port = free_port()
        self.tls_port = free_port() if tls else None
        lines = [f"listener {self.port} 127.0.0.1", "persistence false", "log_dest none", "set_tcp_nodelay true"]
        if os.geteuid() == 0:  # under root mosquitto drops to its own user, which cannot read our files
            import pwd

            lines.append(f"user {pwd.getpwuid(0).pw_name}")
        if users:
            pw = self.folder / "passwd"
            pw.write_text("")
            for u, p in users.items():
                subprocess.run(["mosquitto_passwd", "-b", str(pw), u, p], check=True, capture_output=True)
            os.chmod(pw, 0o600)
            lines += ["allow_anonymous false", f"password_file {pw}"]
        else:
            lines += ["allow_anonymous true"]
        if tls:
            lines += [f"listener {self.tls_port} 127.0.0.1", f"certfile {tls[0]}", f"keyfile {tls[1]}"]
        if users:
            lines.insert(0, "per_listener_settings false")
        conf = self.folder / "mosquitto.conf"
        conf.write_text("\n".join(lines) + "\n")
        self.proc = subprocess.Popen([exe, "-c", str(conf)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self._wait(self.port)

    def _wait(self, port: int) -> None:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"mosquitto exited: {self.proc.stderr.read().decode()[-400:]}")
            try:
                socket.create_connection(("127.0.0.1", port), 0.2).close()
                return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not listen within 10 s")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        shutil.rmtree(self.folder, ignore_errors=True)

    def restart(self) -> None:
        """Stop the process and start it again on the same port (a dropped link)."""
        self.proc.terminate()
        self.proc.wait(5)
        self.proc = subprocess.Popen([binary(), "-c", str(self.folder / "mosquitto.conf")],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self._wait(self.port)
