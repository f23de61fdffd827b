"""A throw-away PostgreSQL server for the tests: initdb into a temporary folder, start on a free port.

``python tests/pg_server.py start`` prints ``export TWIN_TEST_POSTGRES_URL=... TWIN_TEST_POSTGRES_DIR=...``
for a shell to ``eval`` (``.ci/run`` does); ``python tests/pg_server.py stop DIR`` stops that server and
removes its folder. The tests' fixture (``tests/conftest.py``) starts one the same way when no URL is
given. The server runs as the user running this, or, under root (which PostgreSQL refuses), as
``nobody``; it trusts local connections, listens on 127.0.0.1 only, and writes nothing durable
(``fsync=off``); its time zone is UTC, whatever the machine's.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

URL_VAR = "TWIN_TEST_POSTGRES_URL"
"""The URL of the server the PostgreSQL tests use."""
NO_SERVER_VAR = "TWIN_TEST_NO_POSTGRES"
"""Set to 1 where no PostgreSQL server is expected: the PostgreSQL tests skip (never in CI)."""
USER = "twin"


def binaries() -> tuple[str, str] | None:
    """(initdb, pg_ctl) on PATH or in Debian's /usr/lib/postgresql/<version>/bin; None if neither."""
    initdb, pg_ctl = shutil.which("initdb"), shutil.which("pg_ctl")
    if initdb and pg_ctl:
        return initdb, pg_ctl
    for folder in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True):
        if os.access(f"{folder}/initdb", os.X_OK) and os.access(f"{folder}/pg_ctl", os.X_OK):
            return f"{folder}/initdb", f"{folder}/pg_ctl"
    return None


def _as_server_user(cmd: list[str]) -> list[str]:
    return ["runuser", "-u", "nobody", "--", *cmd] if os.geteuid() == 0 else cmd


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start() -> tuple[str, Path]:
    """Start a server; (its URL, its folder)."""
    found = binaries()
    if found is None:
        raise RuntimeError("PostgreSQL's initdb and pg_ctl are not installed (Debian: apt-get install postgresql)")
    initdb, pg_ctl = found
    folder = Path(tempfile.mkdtemp(prefix="twin-pg-"))
    if os.geteuid() == 0:
        shutil.chown(folder, "nobody")
    data = folder / "data"
    run = dict(check=True, capture_output=True, text=True, cwd=folder)
    try:
        subprocess.run(_as_server_user([initdb, "-D", str(data), "-U", USER, "--auth=trust", "-E", "UTF8",
                                        "--no-sync"]), **run)
        port = _free_port()
        options = f"-p {port} -k {folder} -c listen_addresses=127.0.0.1 -c fsync=off -c full_page_writes=off " \
            "-c timezone=UTC"
        subprocess.run(_as_server_user([pg_ctl, "-D", str(data), "-o", options, "-l", str(folder / "server.log"),
                                        "-w", "-t", "60", "start"]), **run)
    except subprocess.CalledProcessError as exc:
        log = (folder / "server.log").read_text() if (folder / "server.log").exists() else ""
        shutil.rmtree(folder, ignore_errors=True)
        raise RuntimeError(f"PostgreSQL did not start: {exc.stderr.strip()[-400:]} {log[-400:]}") from None
    return f"postgresql://{USER}@127.0.0.1:{port}/postgres", folder


def stop(folder: str | Path) -> None:
    """Stop the server in ``folder`` (at once) and remove the folder."""
    found = binaries()
    folder = Path(folder)
    if found is not None and (folder / "data" / "postmaster.pid").exists():
        subprocess.run(_as_server_user([found[1], "-D", str(folder / "data"), "-m", "immediate", "-w", "stop"]),
                       capture_output=True, cwd=folder)
    shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    if sys.argv[1:2] == ["start"]:
        url, where = start()
        print(f"export {URL_VAR}={url} TWIN_TEST_POSTGRES_DIR={where}")
    elif sys.argv[1:2] == ["stop"] and len(sys.argv) == 3:
        stop(sys.argv[2])
    else:
        sys.exit("usage: python tests/pg_server.py start | stop DIR")
