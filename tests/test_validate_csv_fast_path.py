"""A plain completions CSV is read by a fast path (issue 34 part 5): whole blocks of bytes split
and parsed at once instead of one CSV row at a time. It must give what the row loop gives, to
the bit, and hand every file it cannot judge, whole, to the row loop, so that errors name the
same line.

References the code does not compute: Python's ``csv`` module and ``float`` over the file, a
few lines in the test, and the row loop itself (the fast path switched off)."""

import csv
import dataclasses
import io

import numpy as np
import pytest

from twin.errors import TwinError
from twin.validate import logs, sources
from twin.validate.logs import read_log


def _read(path, monkeypatch, fast: bool):
    with monkeypatch.context() as m:
        if not fast:
            m.setattr(sources.CsvSource, "plain_blocks", lambda self: None)
        return read_log(path, progress=False)


def _same(a, b):
    """Every field of two RealLogs the same, arrays to the bit and of the same dtype."""
    for key in (f.name for f in dataclasses.fields(a)):
        x, y = getattr(a, key), getattr(b, key)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), key
        else:
            assert x == y, key


def _reference(text: str, sep: str = ","):
    """(station, seconds, line) of every row, by Python's csv module and float."""
    rows = list(csv.reader(io.StringIO(text, newline=""), delimiter=sep))
    head = rows[0]
    i_st, i_ts = head.index("station"), head.index("timestamp")
    return [(r[i_st].strip(), float(r[i_ts]), k + 1) for k, r in enumerate(rows) if k and r]


def _log(rng, rows: int, names=("robot", "human"), sep=",", station_first=True, end="\n"):
    t = {n: 0.0 for n in names}
    lines = [f"station{sep}timestamp" if station_first else f"timestamp{sep}station"]
    for k in range(rows):
        name = names[k % len(names)]
        t[name] += float(rng.uniform(40.0, 60.0))
        stamp = f"{t[name]:.{int(rng.integers(0, 7))}f}"
        lines.append(f"{name}{sep}{stamp}" if station_first else f"{stamp}{sep}{name}")
    return "\n".join(lines) + end


@pytest.mark.parametrize("block", [64, 1 << 20])
@pytest.mark.parametrize("shape", ["comma", "semicolon-timestamp-first", "three-stations-blank-end", "no-final-newline"])
def test_a_plain_log_reads_to_the_bit_as_the_row_loop_and_csv_read_it(tmp_path, monkeypatch, shape, block):
    rng = np.random.default_rng(7)
    kwargs = {"comma": {}, "semicolon-timestamp-first": {"sep": ";", "station_first": False},
              "three-stations-blank-end": {"names": ("robot", "human", " press 2"), "end": "\n\n\n"},
              "no-final-newline": {"end": ""}}[shape]
    text = _log(rng, 2_000, **kwargs)
    path = tmp_path / "log.csv"
    path.write_text(text)
    monkeypatch.setattr(sources, "_PLAIN_BLOCK_BYTES", block)  # many blocks, lines cut at their edges
    assert _plain_used(path, monkeypatch)
    fast, slow = _read(path, monkeypatch, True), _read(path, monkeypatch, False)
    _same(fast, slow)
    ref = _reference(text, kwargs.get("sep", ","))
    assert fast.rows_read == len(ref) == 2_000
    # Each kept gap ends at a row of the file: its station, instant and line, as csv and float read them.
    by_line = {line: (name, t) for name, t, line in ref}
    for code, end, line in zip(fast.codes.tolist(), fast.end.tolist(), fast.line.tolist()):
        name, t = by_line[line]
        assert fast.names[code] == name and end == t


def _plain_used(path, monkeypatch, options=None) -> bool:
    """Whether read_log took the fast path for ``path`` (read with ``options``)."""
    seen = []
    real = logs._plain_completions

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        seen.append(out is not None)
        return out

    with monkeypatch.context() as m:
        m.setattr(logs, "_plain_completions", spy)
        try:
            read_log(path, progress=False, options=options)
        except TwinError:
            pass
    return seen == [True]


@pytest.mark.parametrize("bad, where", [
    ("robot,-5.0", "line 4"),                       # negative: the row loop's message
    ("robot,", "line 4"),                           # an empty timestamp
    ("robot,1.2.3", "line 4"),                      # two points
    ("robot,2.5e2", None),                          # an exponent: read by the row loop, fine
    ("robot, 250", None),                           # a space: the row loop strips it
    ('"robot",250', None),                          # a quote: CSV rules
    ("robot,250\r", None),                          # a carriage return
    ("robot,250,3", "line 4"),                      # three cells
    ("", "line 4"),                                 # a blank line before more rows
    ("ro\x0bbot,250", None),                        # a control character (a vertical tab): the row loop's
    ("robot,400000000", "line 4"),                  # beyond ten years
    ("röbot,250", None),                            # beyond ASCII
    (",250", "line 4"),                             # an empty station name
    ("robot,2026-03-02T06:00:00", "line 4"),        # a date among seconds
])
def test_what_the_fast_path_cannot_judge_goes_to_the_row_loop_whole(tmp_path, monkeypatch, bad, where):
    text = "station,timestamp\nrobot,100\nhuman,120\n" + bad + "\nrobot,300\nhuman,320\n"
    path = tmp_path / "log.csv"
    path.write_text(text, encoding="utf-8")
    assert not _plain_used(path, monkeypatch)
    try:
        fast = _read(path, monkeypatch, True)
    except TwinError as exc:
        assert where is not None and f"{where}" in str(exc), str(exc)
        with pytest.raises(TwinError) as slow:
            _read(path, monkeypatch, False)
        assert str(slow.value) == str(exc)  # the same one line
        return
    assert where is None
    _same(fast, _read(path, monkeypatch, False))


def test_a_line_longer_than_the_fast_path_carries_ends_it_and_the_row_loop_reads_the_file(tmp_path, monkeypatch):
    """A block holds whole lines: a line longer than _PLAIN_LINE_BYTES (a file with no newline
    at all, say) is not gathered in memory by the fast path, which hands the file to the row loop."""
    name = "cell-" + "x" * 300  # a long but valid station name
    text = "station,timestamp\n" + "".join(f"{name},{50 * k}\nhuman,{50 * k + 20}\n" for k in range(1, 40))
    path = tmp_path / "log.csv"
    path.write_text(text)
    monkeypatch.setattr(sources, "_PLAIN_BLOCK_BYTES", 64)
    monkeypatch.setattr(sources, "_PLAIN_LINE_BYTES", 100)
    blocks = list(sources.CsvSource(path, sources.LogOptions()).plain_blocks())
    assert blocks[-1][1] is None and all(len(b) <= 64 + 100 for _, b in blocks[:-1])
    assert not _plain_used(path, monkeypatch)
    log = _read(path, monkeypatch, True)
    assert log.names == (name, "human") and log.rows_read == 78
    monkeypatch.setattr(sources, "_PLAIN_LINE_BYTES", 1 << 16)  # carried: the fast path reads it, the same
    assert _plain_used(path, monkeypatch)
    _same(_read(path, monkeypatch, True), log)


hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_CELL = st.text(alphabet="0123456789..,;- \"\r\téx\x00", max_size=6)
_ROW = st.one_of(
    st.tuples(st.sampled_from(["robot", "human", " robot", "", "7"]), st.floats(0, 4e8).map(lambda x: f"{x:.2f}"))
    .map(lambda r: f"{r[0]},{r[1]}"),
    _CELL, st.just(""))


@given(rows=st.lists(_ROW, min_size=1, max_size=12), end=st.sampled_from(["", "\n", "\n\n", "\r\n"]))
@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_the_fast_path_and_the_row_loop_agree_on_generated_logs(tmp_path_factory, rows, end):
    """Whatever the file holds, the fast path gives the row loop's log or the row loop's one-line error."""
    path = tmp_path_factory.mktemp("fuzz") / "log.csv"
    path.write_bytes(("station,timestamp\n" + "\n".join(rows) + end).encode("utf-8"))
    outcomes = []
    for fast in (True, False):
        mp = pytest.MonkeyPatch()
        try:
            outcomes.append(_read(path, mp, fast))
        except TwinError as exc:
            outcomes.append(str(exc))
        finally:
            mp.undo()
    a, b = outcomes
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
    else:
        _same(a, b)


@pytest.mark.parametrize("case", ["bom", "mapped-columns", "latin-1-declared"])
def test_a_bom_mapped_columns_and_a_declared_encoding_read_as_the_row_loop_reads_them(tmp_path, monkeypatch, case):
    """A UTF-8 byte order mark is skipped by the fast path as by the row loop; a plant's own column
    names mapped with --columns reach it mapped; a declared other encoding goes to the row loop."""
    rng = np.random.default_rng(3)
    text = _log(rng, 500)
    options = sources.LogOptions()
    if case == "mapped-columns":
        text = text.replace("station,timestamp", "Cell,Time", 1)
        options = sources.LogOptions(columns={"station": "Cell", "timestamp": "Time"})
    path = tmp_path / "log.csv"
    path.write_bytes((b"\xef\xbb\xbf" if case == "bom" else b"") + text.encode("ascii"))
    if case == "latin-1-declared":
        options = sources.LogOptions(encoding="latin-1")
    assert _plain_used(path, monkeypatch, options) == (case != "latin-1-declared")
    fast = read_log(path, progress=False, options=options)
    with monkeypatch.context() as m:
        m.setattr(sources.CsvSource, "plain_blocks", lambda self: None)
        _same(fast, read_log(path, progress=False, options=options))
    assert fast.rows_read == 500
