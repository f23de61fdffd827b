"""A 3-million-row log is read in bounded memory from every place a plant keeps it: a CSV file, a
SQLite table and a PostgreSQL table (a server-side cursor, fetched in chunks). Each is read in a
fresh interpreter whose peak resident memory must stay under 0.5 GB; the figures are in
docs/benchmarks.md ("Reading a plant's log").

The peak is the interpreter's own ``VmHWM`` (``/proc/self/status``), not ``ru_maxrss``: Linux carries
``ru_maxrss`` across ``execve`` and ``subprocess`` starts the child with ``vfork``, so ``ru_maxrss`` there
reports the pytest process's own peak (0.53 GB late in the slow suite) before a row is read."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import time

import pytest

ROWS = 3_000_000
LIMIT_GB = 0.5
_READ = """
import json, sys, time
def peak_kib():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
from twin.validate.logs import read_log
from twin.validate.sources import LogOptions
base = peak_kib()
t0 = time.perf_counter()
log = read_log(sys.argv[1], options=LogOptions(**json.loads(sys.argv[2])), progress=False)
wall = time.perf_counter() - t0
peak = peak_kib()
print(json.dumps({"rows": log.rows_read, "peak_gb": peak / 1024**2, "imports_gb": base / 1024**2, "wall_s": wall,
                  "robot": int(log.rows_of("robot").sum())}))
"""


def _row(k: int) -> tuple:
    """Row ``k`` of the big log: robot and human cycles of 50 s on the twin's clock, the plant's operator ids."""
    station = "robot" if k % 2 == 0 else "human"
    t = (k // 2) * 50
    return station, t, t + 50, f"OP-{1 + (k // 2) % 3}", 1.0 if station == "robot" else None


def _read(spec: str, **options) -> dict:
    proc = subprocess.run([sys.executable, "-c", _READ, spec, json.dumps(options)], capture_output=True, text=True,
                          timeout=1800)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def _check(result: dict, what: str) -> None:
    print(f"\n{what}: {result['rows']:,} rows in {result['wall_s']:.1f} s, peak {result['peak_gb']:.3f} GB "
          f"(imports {result['imports_gb']:.3f} GB)")
    assert result["rows"] == ROWS and result["robot"] == ROWS // 2
    assert result["peak_gb"] <= LIMIT_GB, result


@pytest.fixture(scope="module")
def big_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("big") / "big.csv"
    with open(path, "w") as f:
        f.write("station,start,end,operator,speed_factor\n")
        for k in range(ROWS):
            st, a, b, op, sf = _row(k)
            f.write(f"{st},{a},{b},{op},{'' if sf is None else sf}\n")
    return path


@pytest.mark.slow
def test_a_3_million_row_csv_is_read_in_bounded_memory(big_csv):
    _check(_read(str(big_csv), operators={"OP-1": 1, "OP-2": 2, "OP-3": 3}), f"CSV ({big_csv.stat().st_size / 1e6:.0f} MB)")


@pytest.mark.slow
def test_a_3_million_row_sqlite_table_is_read_in_bounded_memory(tmp_path):
    db = tmp_path / "big.db"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE cycles (station TEXT, start REAL, \"end\" REAL, operator TEXT, speed_factor REAL)")
    con.executemany("INSERT INTO cycles VALUES (?, ?, ?, ?, ?)", (_row(k) for k in range(ROWS)))
    con.commit()
    con.close()
    _check(_read(f"sqlite:///{db}", table="cycles", operators={"OP-1": 1, "OP-2": 2, "OP-3": 3}), "SQLite")


@pytest.mark.slow
@pytest.mark.xdist_group("postgres")
def test_a_3_million_row_postgresql_table_is_read_through_a_server_side_cursor(postgres_url, big_csv):
    import psycopg

    t0 = time.perf_counter()
    with psycopg.connect(postgres_url, autocommit=True) as conn:
        conn.execute("DROP TABLE IF EXISTS big")
        conn.execute("CREATE TABLE big (station TEXT, start DOUBLE PRECISION, \"end\" DOUBLE PRECISION, operator TEXT, "
                     "speed_factor DOUBLE PRECISION)")
        with conn.cursor().copy("COPY big FROM STDIN WITH (FORMAT csv, HEADER true)") as copy, open(big_csv, "rb") as f:
            while chunk := f.read(1 << 20):
                copy.write(chunk)
    print(f"\nloaded {ROWS:,} rows into PostgreSQL in {time.perf_counter() - t0:.1f} s")
    _check(_read(postgres_url, query="SELECT * FROM big", operators={"OP-1": 1, "OP-2": 2, "OP-3": 3}),
           "PostgreSQL")
    with psycopg.connect(postgres_url, autocommit=True) as conn:
        conn.execute("DROP TABLE big")
