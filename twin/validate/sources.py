"""Where a plant keeps its log: a CSV file, an Excel sheet, a Parquet file or a database table.

Every source is read as one stream: first the header (the column names), then the rows,
each with the number that errors name (:attr:`Source.word` and the number: ``line 7`` of a
CSV file as an editor counts it, ``row 7`` of a sheet as the spreadsheet numbers it, or the
7th row of a Parquet file or a database's result, the header not counted). Nothing is held
but the row being read: a CSV file is streamed, a sheet is read in openpyxl's read-only mode,
a Parquet file batch by batch, a database's result through a server-side cursor in chunks of
:data:`FETCH_ROWS` (SQLAlchemy's ``stream_results``).

* **CSV**: any separator of ``, ; tab |``, sniffed from the header and the first lines
  (:func:`sniff_separator`) unless given; a decimal comma where the separator is not a comma,
  sniffed likewise (:func:`sniff_decimal`) unless given; UTF-8 unless a byte order mark
  (UTF-8, UTF-16, UTF-32) or ``--encoding`` says otherwise.
* **Excel** ``.xlsx`` (openpyxl), its first sheet or ``--sheet``; **Parquet** (pyarrow);
  a **database** by SQLAlchemy URL (``sqlite:///plant.db``, ``postgresql://user@host/db``,
  the latter through psycopg 3) with ``--table`` or ``--query``.

A database is read, never written (:class:`SqlSource`): ``--query`` must be one SELECT (or
WITH ... SELECT), checked before anything is sent (:func:`check_select`); SQLite is opened
read-only (``mode=ro``, ``PRAGMA query_only``, and an authorizer that lets only reads be
prepared), PostgreSQL reads in a ``READ ONLY`` transaction; and every read carries a row cap
(``--max-rows``, :data:`MAX_ROWS`) and a time limit on the database's work
(``--query-timeout``, :data:`QUERY_TIMEOUT_S`).

These come with the ``plant`` extra (``pip install 'twin[plant]'``); without it, opening
such a source is a one-line error with the command. The cells of a typed source keep their
types (numbers, datetimes, text, None for an empty cell); :mod:`twin.validate.logs` reads
them and refuses a wrong type in one line.
"""

from __future__ import annotations

import codecs
import csv
import io
import math
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from twin.errors import TwinError
from twin.progress import bar

__all__ = ["LogOptions", "Source", "open_source", "log_options", "parse_columns", "sniff_separator",
           "sniff_decimal", "is_url", "check_select", "SEPARATORS", "FETCH_ROWS", "PLANT_EXTRA", "SNIFF_BYTES",
           "MAX_ROWS", "QUERY_TIMEOUT_S"]

SEPARATORS = {",": "comma", ";": "semicolon", "\t": "tab", "|": "bar"}
"""The separators a CSV log may use, and their names in messages."""
FETCH_ROWS = 20_000
"""Rows fetched from a database (or a Parquet batch) at a time."""
MAX_ROWS = 10_000_000
"""The most rows a database read gives before it is refused (``--max-rows``)."""
QUERY_TIMEOUT_S = 300.0
"""The longest the database may work on a read [s] (``--query-timeout``), summed over its fetches."""
SNIFF_BYTES = 64 * 1024
"""Bytes of a CSV file's beginning read to sniff its separator and decimal mark."""
PLANT_EXTRA = "pip install 'twin[plant]' (in a checkout: .venv/bin/pip install -e '.[plant]')"
"""The command that installs the readers of Excel, Parquet and databases."""
LARGE_LOG_ROWS = 200_000
"""From this many rows on, reading shows a progress bar (on a terminal)."""
_PROGRESS_EVERY = 50_000
_PLAIN_BLOCK_BYTES = 8 << 20
"""Bytes a block of :meth:`CsvSource.plain_blocks` reads at most (then to the block's last whole line)."""
_PLAIN_LINE_BYTES = 1 << 16
"""The longest line [bytes] :meth:`CsvSource.plain_blocks` carries from one block to the next; a
longer one ends the fast path (a block of None), so that a file without newlines is not held whole."""
_URL = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*://")
_BOMS = ((codecs.BOM_UTF32_LE, "utf-32"), (codecs.BOM_UTF32_BE, "utf-32"), (codecs.BOM_UTF8, "utf-8-sig"),
         (codecs.BOM_UTF16_LE, "utf-16"), (codecs.BOM_UTF16_BE, "utf-16"))
"""Byte order marks and the codec that reads past them (UTF-32's first: its LE mark starts as UTF-16's)."""
_COMMA_NUMBER = re.compile(r"[+-]?[0-9]+,[0-9]+")
_POINT_NUMBER = re.compile(r"[+-]?[0-9]*\.[0-9]+(?:[eE][+-]?[0-9]+)?")


@dataclass
class LogOptions:
    """How to read a log: where it is and what its columns, numbers and times look like.
    Each option comes from a flag or from the config's ``[log]`` table (:func:`log_options`);
    ``origin`` names where, for the messages."""

    columns: dict[str, str] = field(default_factory=dict)
    """The twin's column name -> the plant's."""
    ignore: tuple[str, ...] = ()
    separator: str | None = None
    decimal: str | None = None
    encoding: str | None = None
    time_format: str | None = None
    timezone: str | None = None
    shift_by: str = "either"
    operators: dict[str, int] = field(default_factory=dict)
    """The plant's operator id -> the config's operator number."""
    sheet: str | None = None
    energy_booking: str = "since_previous"
    """What a robot row's energy reading covers (:class:`twin.config.LogConfig`)."""
    table: str | None = None
    query: str | None = None
    max_rows: int = MAX_ROWS
    """A database read giving more rows than this is refused (``--max-rows``)."""
    timeout_s: float = QUERY_TIMEOUT_S
    """The longest the database may work on a read [s] (``--query-timeout``)."""
    origin: dict[str, str] = field(default_factory=dict)

    def named(self, key: str) -> str:
        """The flag or config key that set option ``key``, as a message names it."""
        return self.origin.get(key, "--" + key.replace("_", "-"))


def parse_columns(text: str, flag: str = "--columns") -> dict[str, str]:
    """``station=Station,start=StartTime`` -> {"station": "Station", "start": "StartTime"}."""
    out: dict[str, str] = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key, value = key.strip().lower(), value.strip()
        if not sep or not key or not value:
            raise TwinError(f"{flag} must look like station=Station,start=StartTime (the twin's name = the plant's "
                            f"column), got {text!r}")
        if key in out:
            raise TwinError(f"{flag} maps {key} twice in {text!r}; give each of the twin's columns once")
        out[key] = value
    return out


def _check_zone(name: str, where: str) -> str:
    from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

    try:
        ZoneInfo(name)
    except (ZoneInfoNotFoundError, ValueError):
        raise TwinError(f"{where} {name!r} is not a time zone this machine knows; give an IANA name such as "
                        "Europe/Berlin or America/Chicago") from None
    return name


def check_limits(max_rows, timeout_s) -> tuple[int, float]:
    """``max_rows`` (``--max-rows``, a whole number >= 1) and ``timeout_s`` (``--query-timeout``,
    finite seconds > 0), checked; None stands for the default (:data:`MAX_ROWS`,
    :data:`QUERY_TIMEOUT_S`)."""
    max_rows = MAX_ROWS if max_rows is None else max_rows
    timeout_s = QUERY_TIMEOUT_S if timeout_s is None else timeout_s
    if isinstance(max_rows, bool) or not isinstance(max_rows, int) or max_rows < 1:
        raise TwinError(f"--max-rows must be a whole number of rows of at least 1, got {max_rows!r}")
    if isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float)) or not math.isfinite(timeout_s) \
            or timeout_s <= 0:
        raise TwinError(f"--query-timeout must be a finite number of seconds > 0, got {timeout_s!r}")
    return max_rows, float(timeout_s)


def log_options(cfg, config_file: str | None, *, max_rows: int | None = MAX_ROWS,
                timeout_s: float | None = QUERY_TIMEOUT_S, **flags) -> LogOptions:
    """The :class:`LogOptions` of the config's ``[log]`` table (a :class:`twin.config.LogConfig`,
    from ``config_file``), each overridden by the flag of the same name when it is given
    (not None). ``flags`` may also carry ``table``, ``query`` and ``columns`` (the text of
    ``--columns``, whose pairs replace the config's of the same twin name).

    Args:
        max_rows: a database read giving more rows is refused (``--max-rows``; None: :data:`MAX_ROWS`).
        timeout_s: the longest the database may work on a read [s] (``--query-timeout``, also taken
            as ``query_timeout``; None: :data:`QUERY_TIMEOUT_S`).
    """
    if flags.get("query_timeout") is not None:
        timeout_s = flags["query_timeout"]
    max_rows, timeout_s = check_limits(max_rows, timeout_s)
    where = f"config {config_file or 'twin/configs/default.toml'}:"
    opts = LogOptions()
    origin = {}
    columns = {k.lower(): v for k, v in cfg.columns.items()}
    if cfg.columns:
        origin["columns"] = f"{where} log.columns"
    if flags.get("columns") is not None:
        columns.update(parse_columns(flags["columns"]))
        origin["columns"] = "--columns"
    opts.columns = columns
    opts.ignore = tuple(cfg.ignore)
    if flags.get("ignore_columns") is not None:
        items = [c.strip() for c in flags["ignore_columns"].split(",")]
        if not all(items):
            raise TwinError(f"--ignore-columns must be the plant's column names separated by commas, got "
                            f"{flags['ignore_columns']!r}")
        opts.ignore = tuple(items)
    for key in ("separator", "decimal", "encoding", "time_format", "timezone", "sheet"):
        value = flags.get(key)
        if value is not None:
            origin[key] = "--" + key.replace("_", "-")
        elif getattr(cfg, key):
            value = getattr(cfg, key)
            origin[key] = f"{where} log.{key}"
        setattr(opts, key, value)
    opts.origin = origin
    if opts.separator is not None:
        sep = "\t" if opts.separator in ("\\t", "tab") else opts.separator
        if sep not in SEPARATORS:
            raise TwinError(f"{opts.named('separator')} must be one of , ; | or \\t (a tab), got {opts.separator!r}")
        opts.separator = sep
    if opts.decimal is not None and opts.decimal not in (".", ","):
        raise TwinError(f"{opts.named('decimal')} must be . or , (the decimal mark), got {opts.decimal!r}")
    if opts.decimal == "," and opts.separator == ",":
        raise TwinError(f"{opts.named('decimal')} , needs a separator other than a comma "
                        f"({opts.named('separator')} is one); give --separator ';'")
    if opts.encoding is not None:
        try:
            info = codecs.lookup(opts.encoding)
        except LookupError:
            raise TwinError(f"{opts.named('encoding')} {opts.encoding!r} is not an encoding Python knows; give one "
                            "such as utf-8, cp1252, latin-1 or utf-16") from None
        if not getattr(info, "_is_text_encoding", True):  # rot13, base64, zlib: codecs, not text encodings
            raise TwinError(f"{opts.named('encoding')} {opts.encoding!r} is a codec ({info.name}) but not a text "
                            "encoding; give one such as utf-8, cp1252, latin-1 or utf-16")
    if opts.time_format is not None and "%" not in opts.time_format:
        raise TwinError(f"{opts.named('time_format')} {opts.time_format!r} is no strptime format; give one such as "
                        "'%d/%m/%Y %H:%M:%S'")
    if opts.timezone is not None:
        _check_zone(opts.timezone, opts.named("timezone"))
    opts.shift_by = flags.get("shift_by") or cfg.shift_by
    opts.energy_booking = flags.get("energy_booking") or cfg.energy_booking
    opts.operators = dict(cfg.operators)
    opts.table, opts.query = flags.get("table"), flags.get("query")
    opts.max_rows, opts.timeout_s = max_rows, timeout_s
    return opts


def is_url(spec: str) -> bool:
    """Whether ``--log`` names a database by URL (``scheme://...``) rather than a file."""
    return bool(_URL.match(str(spec)))


class Source:
    """A log's rows (module docstring). ``name`` is how messages name the source (a database
    URL without its password), ``word`` what they call a row (``line`` or ``row``), ``typed``
    whether its cells keep their types (all but CSV)."""

    kind = "CSV"
    word = "line"
    typed = False
    separator: str | None = None
    decimal = "."

    def __init__(self, name: str) -> None:
        self.name = name

    def fail(self, message: str) -> TwinError:
        return TwinError(f"log {self.name} {message}")

    def rows(self, progress: bool) -> Iterator[tuple[int, list]]:
        """(number, cells) of the header, then of every row; blank rows dropped at the end."""
        raise NotImplementedError


def open_source(spec: str | Path, options: LogOptions, *, max_rows: int | None = None,
                timeout_s: float | None = None) -> Source:
    """The source ``--log`` names: a database URL, else a file by its suffix (``.xlsx``,
    ``.parquet``, anything else a CSV). Options that do not fit the source are refused.
    ``max_rows`` and ``timeout_s`` [s], when given, replace the options' row cap and time
    limit of a database read."""
    if max_rows is not None or timeout_s is not None:
        import dataclasses

        options = dataclasses.replace(options, **{k: v for k, v in (("max_rows", max_rows), ("timeout_s", timeout_s))
                                                  if v is not None})
    if is_url(str(spec)):
        if options.sheet is not None and options.origin.get("sheet") == "--sheet":
            raise TwinError(f"--sheet picks a sheet of an Excel workbook; --log {_masked(str(spec))} is a database")
        return SqlSource(str(spec), options)
    path = Path(spec)
    if options.table is not None or options.query is not None:
        flag = "--table" if options.table is not None else "--query"
        raise TwinError(f"{flag} reads a database table; --log {path} is a file (give a database URL such as "
                        "sqlite:///plant.db)")
    if not path.is_file():
        raise TwinError(f"log file {path} not found" if not path.exists() else f"log {path} is not a file")
    suffix = path.suffix.lower()
    if suffix in (".xls", ".xlsb", ".ods"):
        raise TwinError(f"log {path}: {suffix} workbooks are not read; save the sheet as .xlsx or CSV")
    if suffix in (".xlsx", ".xlsm"):
        return ExcelSource(path, options)
    if options.sheet is not None and options.origin.get("sheet") == "--sheet":
        raise TwinError(f"--sheet picks a sheet of an Excel workbook; --log {path} is no .xlsx file")
    if suffix in (".parquet", ".pq"):
        return ParquetSource(path, options)
    return CsvSource(path, options)


def _need(module: str, what: str):
    """Import ``module`` of the plant extra, or a one-line error with the install command."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise TwinError(f"reading {what} needs the {module.split('.')[0]} package of the plant extra: "
                        f"{PLANT_EXTRA}") from None


def _blank(cells) -> bool:
    for c in cells:  # (a loop, not any() over a generator: it runs for every row of a log)
        if c.strip() if isinstance(c, str) else c is not None:
            return False
    return True


def _filtered(source: Source, numbered: Iterator[tuple[int, list]], blank_header: str) -> Iterator[tuple[int, list]]:
    """Drop blank rows at the end; a blank header, or a blank row before more rows, is an error."""
    blank = 0
    first = True
    for number, cells in numbered:
        if _blank(cells):
            if first:
                raise source.fail(f"{source.word} {number}: {blank_header}")
            blank = blank or number
            continue
        if blank:
            raise _blank_before_more(source, blank)
        first = False
        yield number, cells


def _blank_before_more(source: Source, blank: int) -> TwinError:
    return source.fail(f"{source.word} {blank}: a blank {source.word} before more rows (mixed formats or a "
                       "broken row)")


# -- CSV ---------------------------------------------------------------------------------

def sniff_separator(lines: list[str]) -> str | None:
    """The separator of ``lines`` (the header first): of :data:`SEPARATORS`, the one that
    splits every line into the same number of fields, two or more, the most fields first;
    None when none does."""
    best, score = None, (False, 0)
    for sep in SEPARATORS:
        try:
            widths = [len(r) for r in csv.reader(lines, delimiter=sep) if any(c.strip() for c in r)]
        except csv.Error:
            continue
        if not widths or widths[0] < 2:
            continue
        s = (all(w == widths[0] for w in widths), widths[0])
        if s > score:
            best, score = sep, s
    return best


def sniff_decimal(lines: list[str], separator: str) -> tuple[str, str | None]:
    """(the decimal mark of ``lines`` after the header, a conflict): ``,`` where the separator is
    not a comma and a cell is a number with a decimal comma (``49,97``), else ``.``. A conflict
    (cells of both kinds) is named as "line N 'cell' and line M 'cell'"."""
    if separator == ",":
        return ".", None
    comma = point = None
    reader = csv.reader(lines[1:], delimiter=separator)
    for k, cells in enumerate(reader, 2):
        for c in cells:
            c = c.strip()
            if comma is None and _COMMA_NUMBER.fullmatch(c):
                comma = (k, c)
            elif point is None and _POINT_NUMBER.fullmatch(c):
                point = (k, c)
    if comma and point:
        return ",", f"line {comma[0]} has {comma[1]!r} and line {point[0]} {point[1]!r}"
    return ("," if comma else "."), None


class CsvSource(Source):
    """A CSV text file (module docstring)."""

    def __init__(self, path: Path, options: LogOptions) -> None:
        super().__init__(str(path))
        self.path = path
        try:
            with open(path, "rb") as f:
                head = f.read(SNIFF_BYTES)
        except OSError as exc:
            raise TwinError(f"log {path} cannot be read ({exc.strerror})") from None
        self.encoding, self.declared = options.encoding, options.encoding is not None
        if self.encoding is None:
            self.encoding = next((enc for bom, enc in _BOMS if head.startswith(bom)), "utf-8-sig")
        elif self.encoding.lower().replace("-", "").replace("_", "") in ("utf8", "utf8sig"):
            self.encoding = "utf-8-sig"
        if not self.declared and self.encoding == "utf-8-sig" and b"\x00" in head:
            at = head.index(b"\x00")
            even = head[0:200:2].count(0) > head[1:200:2].count(0)
            raise TwinError(f"log {path}: byte {at + 1} is 0x00: the file looks like UTF-16 without a byte order "
                            f"mark, not text in UTF-8; give --encoding {'utf-16-be' if even else 'utf-16-le'}")
        text = head.decode(self.encoding, errors="replace")
        lines = text.splitlines()
        if len(head) == SNIFF_BYTES and len(lines) > 1:
            lines = lines[:-1]  # the last line may be cut off
        lines = lines[:200]
        self.header_text = lines[0] if lines else ""
        sep = options.separator
        if sep is None:
            sep = sniff_separator(lines) if lines else ","
            if sep is None:
                if len(lines) > 0 and self.header_text.strip():
                    raise TwinError(f"log {path} line 1: cannot tell the field separator of the header "
                                    f"{self.header_text[:80]!r} (tried comma, semicolon, tab and bar); give it with "
                                    "--separator (e.g. --separator ';')")
                sep = ","
        else:
            fields = next(csv.reader([self.header_text], delimiter=sep), [])
            if len(fields) < 2 and self.header_text.strip():
                found = sniff_separator(lines)
                hint = (f"; the file's separator looks like {found!r} ({SEPARATORS[found]}): give --separator "
                        f"{found!r}, or leave it out to sniff it" if found else "")
                raise TwinError(f"log {path} line 1: with {options.named('separator')} {sep!r} ({SEPARATORS[sep]}) "
                                f"the header is one column, {self.header_text[:80]!r}{hint}")
        self.separator = sep
        decimal = options.decimal
        if decimal is None:
            decimal, conflict = sniff_decimal(lines, sep)
            if conflict:
                raise TwinError(f"log {path}: numbers with a decimal comma and with a decimal point ({conflict}); "
                                "give the decimal mark with --decimal , or --decimal .")
        elif decimal == "," and sep == ",":
            raise TwinError(f"log {path}: {options.named('decimal')} , needs a separator other than a comma; the "
                            "file's is a comma")
        self.decimal = decimal

    def rows(self, progress: bool) -> Iterator[tuple[int, list]]:
        path = self.path
        try:
            raw = open(path, "rb")
        except OSError as exc:
            raise TwinError(f"log {path} cannot be read ({exc.strerror})") from None
        size = max(path.stat().st_size, 1)
        line = 0
        with raw, io.TextIOWrapper(raw, encoding=self.encoding, newline="") as text:
            records = csv.reader(text, delimiter=self.separator)
            pbar = None
            k, blank = -1, 0
            try:
                # _filtered's rules, inline: this loop runs for every row (10 million in issue 34), and a
                # row whose first cell has text is not blank without looking further.
                for cells in records:
                    line = records.line_num
                    if not (cells and cells[0].strip()) and _blank(cells):
                        if k < 0:
                            raise self.fail(f"{self.word} {line}: the header is blank; it names the columns, e.g. "
                                            "station,start,end")
                        blank = blank or line
                        continue
                    if blank:
                        raise _blank_before_more(self, blank)
                    k += 1
                    yield line, cells
                    if k % _PROGRESS_EVERY == 0 and k:
                        if pbar is None and k >= LARGE_LOG_ROWS:
                            estimate = int(k * size / max(raw.tell(), 1))  # rows, from the bytes read so far
                            pbar = bar(estimate, f"reading {path.name}", "rows", progress, initial=k)
                        elif pbar is not None:
                            pbar.update(_PROGRESS_EVERY)
            except UnicodeDecodeError as exc:
                if self.declared or self.encoding != "utf-8-sig":
                    raise TwinError(f"log {path} line {records.line_num + 1}: not {self.encoding} text (byte "
                                    f"0x{exc.object[exc.start]:02x}); check --encoding") from None
                raise _not_utf8(path, records.line_num + 1, self.separator) from None
            except csv.Error as exc:
                raise TwinError(f"log {path} line {records.line_num}: not valid CSV ({exc})") from None
            finally:
                if pbar is not None:
                    pbar.close()

    def plain_blocks(self) -> Iterator[tuple[int, bytes | None]] | None:
        """The lines after the header as (first line's number, block of whole lines), each block
        ending in ``\\n`` and trailing newlines at the end of the file dropped (blank lines
        there are no rows), for a reader's fast path over a file that needs no CSV rules:
        UTF-8 (or ASCII) whose header is line 1, with no quote or carriage return. None where
        the file is not such. A block may still hold what needs the rules (a quote, a carriage
        return, a byte beyond ASCII, a blank line): the caller must look for it and then read
        the file with :meth:`rows` instead, as it must on a block of None (a line longer than
        :data:`_PLAIN_LINE_BYTES`). About 8 MB a block (:data:`_PLAIN_BLOCK_BYTES`), so memory
        stays bounded."""
        if self.encoding != "utf-8-sig":
            return None
        try:
            with open(self.path, "rb") as f:
                raw = f.readline(SNIFF_BYTES)
        except OSError as exc:
            raise TwinError(f"log {self.path} cannot be read ({exc.strerror})") from None
        head = raw[len(codecs.BOM_UTF8):] if raw.startswith(codecs.BOM_UTF8) else raw
        if not head.endswith(b"\n") or not head.isascii() or b'"' in head or b"\r" in head:
            return None
        return self._blocks(len(raw))

    def _blocks(self, offset: int) -> Iterator[tuple[int, bytes | None]]:
        """:meth:`plain_blocks`' blocks from byte ``offset``, the start of line 2."""
        line, tail, pending = 2, b"", None
        try:
            with open(self.path, "rb") as f:
                f.seek(offset)
                while True:
                    chunk = f.read(_PLAIN_BLOCK_BYTES)
                    if not chunk:
                        break
                    chunk = tail + chunk
                    cut = chunk.rfind(b"\n") + 1
                    block, tail = chunk[:cut], chunk[cut:]
                    if len(tail) > _PLAIN_LINE_BYTES:  # no row is that long: the row loop says what it is
                        yield line, None
                        return
                    if block:
                        if pending is not None:  # a block is held back until the next: the last loses its blank end
                            yield line, pending
                            line += pending.count(b"\n")
                        pending = block
        except OSError as exc:
            raise TwinError(f"log {self.path} cannot be read ({exc.strerror})") from None
        last = ((pending or b"") + tail).rstrip(b"\n")
        if last:
            yield line, last + b"\n"

_UTF16_BOMS = (b"\xff\xfe", b"\xfe\xff")


def _not_utf8(path: Path, fallback_line: int, separator: str = ",") -> TwinError:
    """The error for the first byte of ``path`` that is not UTF-8: its line (as the csv
    reader counts them: ``\\n``, ``\\r\\n`` or a lone ``\\r`` end one), its column (the
    header's name, when the header is text) and its character in the line. (The text
    decoder reads ahead in blocks, so the file is scanned again, as bytes.)"""
    header = None
    with open(path, "rb") as raw:
        line = 0
        for chunk in raw:  # up to and including a b"\n"
            for piece in re.split(rb"\r(?!\n)", chunk) if b"\r" in chunk else (chunk,):
                line += 1
                if line == 1 and piece.startswith(codecs.BOM_UTF8):
                    piece = piece[3:]
                try:
                    text = piece.decode("utf-8")
                except UnicodeDecodeError as exc:
                    return _not_utf8_at(path, header, line, piece, exc.start, separator)
                if line == 1:
                    header = [c.strip() for c in next(csv.reader([text], delimiter=separator), [])]
    return TwinError(f"log {path} line {fallback_line}: not UTF-8 text; a CSV log is read as UTF-8 unless "
                     "--encoding names its encoding")


def _not_utf8_at(path: Path, header: list[str] | None, line: int, piece: bytes, at: int, separator: str) -> TwinError:
    before = piece[:at].decode("utf-8")
    char = len(before) + 1
    byte = piece[at]
    where = f"line {line}, character {char}"
    if header is not None and line > 1:
        field_no = max(len(next(csv.reader([before], delimiter=separator), [])), 1) - 1  # fields begun before the byte
        name = header[field_no] if field_no < len(header) else f"{field_no + 1} (past the header's {len(header)})"
        where = f"line {line}, column {name}, character {char}"
    latin = bytes([byte]).decode("latin-1")
    hint = f" ({latin!r} in Latin-1)" if byte >= 0xA1 and latin.isprintable() else ""
    if line == 1 and at == 0 and piece[:2] in _UTF16_BOMS:
        hint = " (the file looks like UTF-16)"
    return TwinError(f"log {path} {where}: byte 0x{byte:02x}{hint} is not UTF-8 text; a CSV log is read as UTF-8: "
                     "give its encoding with --encoding (e.g. --encoding cp1252) or save it as UTF-8")


# -- Excel -------------------------------------------------------------------------------

class ExcelSource(Source):
    """A sheet of an ``.xlsx`` workbook, read in openpyxl's read-only mode (a row at a time)."""

    kind = "Excel sheet"
    word = "row"
    typed = True

    def __init__(self, path: Path, options: LogOptions) -> None:
        self.sheet_name = options.sheet
        super().__init__(str(path) + (f" (sheet {options.sheet})" if options.sheet else ""))
        self.path = path
        self._sheet_flag = options.named("sheet")

    def rows(self, progress: bool) -> Iterator[tuple[int, list]]:
        openpyxl = _need("openpyxl", "an Excel workbook")
        import zipfile

        try:
            book = openpyxl.load_workbook(self.path, read_only=True, data_only=True)
        except (zipfile.BadZipFile, KeyError, OSError, ValueError) as exc:
            raise TwinError(f"log {self.path} is not an .xlsx workbook openpyxl can read "
                            f"({' '.join(str(exc).split())[:120]}); save it from Excel as .xlsx, or as CSV") from None
        try:
            if self.sheet_name is None:
                sheet = book.worksheets[0]
            elif self.sheet_name in book.sheetnames:
                sheet = book[self.sheet_name]
            else:
                raise TwinError(f"log {self.path}: {self._sheet_flag} {self.sheet_name!r} is not a sheet of the "
                                f"workbook; its sheets are {', '.join(book.sheetnames)}")
            numbered = ((k, list(cells)) for k, cells in enumerate(sheet.iter_rows(values_only=True), 1))
            # Rows before the header that are blank are skipped (a sheet may start lower down).
            numbered = _skip_leading_blank(numbered)
            width = None
            with bar(None, f"reading {self.path.name}", "rows", progress) as b:
                for k, (number, cells) in enumerate(_filtered(self, numbered, "the header is blank")):
                    if width is None:
                        while cells and cells[-1] is None:
                            cells.pop()
                        width = len(cells)
                    elif len(cells) != width:
                        cells = cells[:width] + [None] * (width - len(cells)) if all(
                            c is None for c in cells[width:]) else cells
                    yield number, cells
                    if k % _PROGRESS_EVERY == 0 and k:
                        b.update(_PROGRESS_EVERY)
        finally:
            book.close()


def _skip_leading_blank(numbered):
    for number, cells in numbered:
        if not _blank(cells):
            yield number, cells
            break
    yield from numbered


# -- Parquet -----------------------------------------------------------------------------

class ParquetSource(Source):
    """A Parquet file, read a batch of :data:`FETCH_ROWS` rows at a time (pyarrow)."""

    kind = "Parquet file"
    word = "row"
    typed = True

    def __init__(self, path: Path, options: LogOptions) -> None:
        super().__init__(str(path))
        self.path = path

    def rows(self, progress: bool) -> Iterator[tuple[int, list]]:
        _need("pyarrow", "a Parquet file")
        import pyarrow
        import pyarrow.parquet as pq

        try:
            f = pq.ParquetFile(self.path)
        except (pyarrow.ArrowException, OSError) as exc:
            raise TwinError(f"log {self.path} is not a Parquet file pyarrow can read "
                            f"({' '.join(str(exc).split())[:120]})") from None
        with f, bar(f.metadata.num_rows, f"reading {self.path.name}", "rows", progress) as b:
            yield 0, list(f.schema_arrow.names)
            number = 0
            try:
                for batch in f.iter_batches(batch_size=FETCH_ROWS):
                    columns = [batch.column(i).to_pylist() for i in range(batch.num_columns)]
                    for cells in zip(*columns):
                        number += 1
                        yield number, list(cells)
                    b.update(batch.num_rows)
            except (pyarrow.ArrowException, ValueError, OverflowError) as exc:
                raise TwinError(f"log {self.path} row {number + 1}: cannot be read "
                                f"({' '.join(str(exc).split())[:160]})") from None


# -- Databases ---------------------------------------------------------------------------

_WRITE_WORDS = frozenset(
    "INSERT UPDATE DELETE MERGE DROP ALTER CREATE ATTACH DETACH VACUUM PRAGMA REPLACE COPY GRANT REVOKE TRUNCATE "
    "CALL DO LOCK SET RETURNING INTO".split())
"""Words refused anywhere in ``--query`` outside its literals: each writes, or starts a statement that
is no SELECT (``replace(...)``, the string function, aside)."""
_SERVER_FUNCTIONS = frozenset((
    # PostgreSQL: they act on the server (settings, sessions, files, large objects, locks) or run SQL from a string
    "set_config", "pg_terminate_backend", "pg_cancel_backend", "pg_reload_conf", "pg_rotate_logfile", "pg_promote",
    "pg_read_file", "pg_read_binary_file", "pg_ls_dir", "pg_stat_file", "pg_file_write", "pg_switch_wal",
    "pg_create_restore_point", "pg_backup_start", "pg_start_backup", "pg_stop_backup", "pg_notify",
    "pg_logical_emit_message", "pg_advisory_lock", "pg_advisory_xact_lock", "pg_advisory_lock_shared",
    "pg_try_advisory_lock", "lo_import", "lo_export", "lo_unlink", "lo_create", "lo_creat", "lo_from_bytea",
    "lo_put", "nextval", "setval", "query_to_xml", "query_to_xml_and_xmlschema", "query_to_xmlschema",
    "cursor_to_xml", "dblink", "dblink_exec", "dblink_connect", "dblink_send_query",
    # SQLite: they load code or touch files
    "load_extension", "readfile", "writefile", "edit", "fts3_tokenizer",
))
"""Functions refused in ``--query``: they do more than compute from what is read."""
_QUERY_CHARS = 100_000
"""The longest ``--query`` read [characters]."""
_SQLITE_READ_PRAGMAS = frozenset(("table_info", "table_xinfo", "index_list", "index_info", "index_xinfo",
                                  "foreign_key_list", "database_list"))
"""The PRAGMAs SQLite may prepare on the twin's read-only connection: those SQLAlchemy reads a table's
schema with (never one that sets anything), and ``read_uncommitted`` read without a value (SQLAlchemy
reads the isolation level on connecting)."""
_WORD = re.compile(r"[^\W\d]\w*")


def _refuse(message: str) -> TwinError:
    return TwinError(f"--query {message}; give one SELECT (or WITH ... SELECT) statement: the twin only reads "
                     "the database")


def _blank_literals(sql: str) -> str:
    """``sql`` with its comments and its quoted literals and identifiers blanked out (same length):
    what is left is the statement's own words. An unterminated literal or comment is refused."""
    out = list(sql)
    i, n = 0, len(sql)
    while i < n:
        c = sql[i]
        if sql.startswith("--", i):
            j = sql.find("\n", i)
            j = n if j < 0 else j
            out[i:j] = " " * (j - i)
            i = j
        elif sql.startswith("/*", i):
            depth, j = 1, i + 2  # PostgreSQL nests block comments: count them
            while j < n and depth:
                if sql.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif sql.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            if depth:
                raise _refuse("has a /* comment that is never closed")
            out[i:j] = " " * (j - i)
            i = j
        elif c in "'\"`":
            # E'...' (PostgreSQL) reads backslash escapes; every other literal doubles its quote
            escapes = c == "'" and i > 0 and sql[i - 1] in "eE" and (i < 2 or not (sql[i - 2].isalnum()
                                                                                   or sql[i - 2] == "_"))
            j = i + 1
            while True:
                if j >= n:
                    raise _refuse(f"has a {c}-quoted literal that is never closed")
                if escapes and sql[j] == "\\":
                    j += 2
                    continue
                if sql[j] == c:
                    if j + 1 < n and sql[j + 1] == c:
                        j += 2
                        continue
                    break
                j += 1
            out[i:j + 1] = "0" * (j + 1 - i)
            i = j + 1
        elif c == "$":
            raise _refuse("holds a $ (a dollar-quoted string or a parameter), which the twin does not read; "
                          "quote text with '...'")
        else:
            i += 1
    return "".join(out)


def check_select(query: str) -> str:
    """``query`` checked to be one SELECT (or WITH ... SELECT) before it goes anywhere near a database,
    and returned without its trailing ``;``. Conservative: comments and quoted literals and identifiers
    are set aside, and then any of :data:`_WRITE_WORDS` as a word, a ``;`` followed by anything, a
    statement that does not start with SELECT or WITH, a row lock (``FOR SHARE``) or a call of one of
    :data:`_SERVER_FUNCTIONS` is refused. The read-only connection (:class:`SqlSource`) still guards
    anything this misses.

    Raises:
        TwinError: one line naming what was found.
    """
    if len(query) > _QUERY_CHARS:
        raise _refuse(f"is {len(query)} characters long, more than the {_QUERY_CHARS} read")
    if any(ord(ch) < 32 and ch not in "\t\n\r" or 0x7F <= ord(ch) < 0xA0 for ch in query):
        raise _refuse("holds a control character")
    bare = _blank_literals(query)
    cut = bare.find(";")
    if cut >= 0:
        if bare[cut + 1:].strip():
            raise _refuse("holds more than one statement (a ; with more after it)")
        query, bare = query[:cut], bare[:cut]
    words = [(m.group().upper(), m.end()) for m in _WORD.finditer(bare)]
    if not words or bare.lstrip(" \t\r\n(")[:len(words[0][0])].upper() != words[0][0] or \
            words[0][0] not in ("SELECT", "WITH"):
        first = words[0][0] if words else bare.strip()[:20]
        raise _refuse(f"starts with {first or 'nothing'}, not SELECT or WITH")
    for k, (word, end) in enumerate(words):
        call = bare[end:].lstrip().startswith("(")
        if word in _WRITE_WORDS and not (word == "REPLACE" and call):
            raise _refuse(f"holds {word}, which is no part of a SELECT (a column of that name goes in double "
                          f'quotes: "{word.lower()}")')
        if call and word.lower() in _SERVER_FUNCTIONS:
            raise _refuse(f"calls {word.lower()}(), which acts on the server rather than reading")
        if word == "FOR" and k + 1 < len(words) and words[k + 1][0] in ("SHARE", "KEY", "NO"):
            raise _refuse("locks rows (FOR SHARE)")
    return query.strip()


class _Clock:
    """The database's time on one read [s], summed over its statements and fetches, against ``limit_s``."""

    def __init__(self, limit_s: float) -> None:
        self.limit_s, self.used_s = limit_s, 0.0
        self.deadline = math.inf
        self.tripped = False
        self._t0 = 0.0

    def remaining_s(self) -> float:
        return max(self.limit_s - self.used_s, 0.001)

    def start(self) -> None:
        self._t0 = time.monotonic()
        self.deadline = self._t0 + self.remaining_s()

    def stop(self) -> None:
        self.used_s += time.monotonic() - self._t0
        self.deadline = math.inf

    def sqlite_progress(self) -> int:
        """SQLite's progress handler: non-zero (interrupt) once the deadline has passed."""
        if time.monotonic() > self.deadline:
            self.tripped = True
            return 1
        return 0


def _sqlite_authorizer(action: int, arg1, arg2, _db, _trigger) -> int:
    """SQLite's authorizer on the twin's connection: a statement is prepared only if it reads
    (SELECT, reading a column, a recursive CTE, a function that is no :data:`_SERVER_FUNCTIONS`,
    a schema PRAGMA of :data:`_SQLITE_READ_PRAGMAS`); anything else (a write, ATTACH, VACUUM INTO,
    a transaction, a setting) is denied before it runs."""
    import sqlite3

    if action in (sqlite3.SQLITE_SELECT, sqlite3.SQLITE_READ, getattr(sqlite3, "SQLITE_RECURSIVE", 33)):
        return sqlite3.SQLITE_OK
    if action == sqlite3.SQLITE_FUNCTION:
        return sqlite3.SQLITE_DENY if str(arg2 or "").lower() in _SERVER_FUNCTIONS else sqlite3.SQLITE_OK
    if action == sqlite3.SQLITE_PRAGMA:
        name = str(arg1 or "").lower()
        if name in _SQLITE_READ_PRAGMAS or (name == "read_uncommitted" and arg2 is None):
            return sqlite3.SQLITE_OK
    return sqlite3.SQLITE_DENY


def sqlite_read_only(path: str | Path | None, clock: _Clock | None = None):
    """A sqlite3 connection to the file ``path`` (None: an empty in-memory database) that can only
    read: opened with ``mode=ro``, ``PRAGMA query_only = ON``, :func:`_sqlite_authorizer`, and, with
    ``clock``, a progress handler that interrupts the statement at ``clock``'s deadline.

    A database in WAL mode whose ``-wal`` and ``-shm`` files are both absent (no connection has it
    open, everything is in the file) is opened ``immutable`` as well: otherwise SQLite would make
    those two files beside it, even on a read-only connection."""
    import sqlite3
    from urllib.parse import quote

    if path is None:
        conn = sqlite3.connect(":memory:", check_same_thread=False)
    else:
        path = Path(path).resolve()
        uri = "file:" + quote(str(path)) + "?mode=ro"
        if _wal_at_rest(path):
            uri += "&immutable=1"
        conn = sqlite3.connect(uri, uri=True, timeout=10, check_same_thread=False)
    conn.execute("PRAGMA query_only = ON")
    conn.set_authorizer(_sqlite_authorizer)
    if clock is not None:
        conn.set_progress_handler(clock.sqlite_progress, 10_000)
    return conn


def _wal_at_rest(path: Path) -> bool:
    """Whether the SQLite file ``path`` is in WAL mode (its header's read and write versions are 2)
    with neither its ``-wal`` nor its ``-shm`` file beside it."""
    try:
        with open(path, "rb") as f:
            header = f.read(20)
    except OSError:
        return False
    return header[:16] == b"SQLite format 3\x00" and header[18:20] == b"\x02\x02" and \
        not Path(f"{path}-wal").exists() and not Path(f"{path}-shm").exists()


class SqlSource(Source):
    """A database table or query by SQLAlchemy URL (SQLite or PostgreSQL), read, never written:
    ``--query`` is checked to be one SELECT before anything is sent (:func:`check_select`); SQLite
    opens read-only (:func:`sqlite_read_only`), PostgreSQL reads in a ``READ ONLY`` transaction
    (checked); a read giving more than ``options.max_rows`` rows, or on which the database works
    longer than ``options.timeout_s`` [s] (SQLite: a progress handler; PostgreSQL: ``statement_timeout``
    before each fetch, both over what is left of the budget), is refused in one line. Rows are
    streamed (a server-side cursor) in chunks of :data:`FETCH_ROWS`."""

    kind = "database"
    word = "row"
    typed = True

    def __init__(self, url: str, options: LogOptions) -> None:
        if (options.table is None) == (options.query is None):
            raise TwinError(f"--log {_masked(url)} is a database: give the table with --table NAME or the rows "
                            "with --query 'SELECT ...' (one of them)")
        self.url, self.table, self.query = url, options.table, options.query
        what = f"table {self.table}" if self.table is not None else "query"
        super().__init__(f"{_masked(url)} ({what})")
        if options.query is not None and not options.query.strip():
            raise TwinError("--query is empty; give a SELECT statement")
        if options.query is not None:
            self.query = check_select(options.query)
        self.max_rows, self.timeout_s = check_limits(options.max_rows, options.timeout_s)

    def _url(self):
        sa = _need("sqlalchemy", "a database")
        from sqlalchemy.exc import ArgumentError

        try:
            url = sa.engine.make_url(self.url)
        except ArgumentError:
            raise TwinError(f"--log {_masked(self.url)} is not a database URL SQLAlchemy reads; give one such as "
                            "sqlite:///plant.db or postgresql://user@host:5432/plant") from None
        backend = url.get_backend_name()
        if backend not in ("sqlite", "postgresql"):
            raise TwinError(f"--log {_masked(self.url)}: {backend} databases are not read; the twin reads SQLite "
                            "and PostgreSQL, where it can make sure that it only reads")
        if backend == "postgresql" and url.drivername == "postgresql":
            url = url.set(drivername="postgresql+psycopg")  # psycopg 3, of the plant extra
        if backend == "sqlite":
            if url.query:
                raise TwinError(f"--log {_masked(self.url)}: give the SQLite file as sqlite:///path/plant.db, without "
                                "?options: the twin opens it read-only itself")
            if url.database and url.database != ":memory:" and not Path(url.database).is_file():
                raise TwinError(f"--log {_masked(self.url)}: the SQLite file {url.database} does not exist")
        return sa, url

    def _engine(self, clock: _Clock):
        sa, url = self._url()
        from sqlalchemy.exc import NoSuchModuleError

        try:
            if url.get_backend_name() == "sqlite":
                path = url.database if url.database and url.database != ":memory:" else None
                return sa.create_engine("sqlite://", creator=lambda: sqlite_read_only(path, clock))
            return sa.create_engine(url, connect_args={"connect_timeout": 10})  # a silent server fails in seconds
        except (NoSuchModuleError, ImportError) as exc:
            driver = "psycopg" if url.get_backend_name() == "postgresql" else url.drivername
            raise TwinError(f"--log {_masked(self.url)} needs the database driver {driver} "
                            f"({' '.join(str(exc).split())[:80]}): {PLANT_EXTRA}") from None

    def _statement(self, sa, conn) -> str:
        if self.query is not None:
            return self.query
        schema, _, name = self.table.rpartition(".")
        inspector = sa.inspect(conn)
        if not inspector.has_table(name, schema=schema or None):
            tables = inspector.get_table_names(schema=schema or None)
            listed = f"its tables are {', '.join(tables)}" if tables else "it has no tables"
            raise TwinError(f"log {self.name}: no table {self.table!r} in the database; {listed}")
        prep = conn.dialect.identifier_preparer
        return f"SELECT * FROM {(prep.quote(schema) + '.') if schema else ''}{prep.quote(name)}"

    def _timed(self, conn, clock: _Clock, work):
        """``work()`` on the database's clock: PostgreSQL's ``statement_timeout`` set to what is left of
        the budget first; the time it took is added up, and past the budget it is refused."""
        if conn.dialect.name == "postgresql":
            _plain(conn, f"SET LOCAL statement_timeout = {max(1, math.ceil(clock.remaining_s() * 1000))}")
        clock.start()
        try:
            return work()
        finally:
            clock.stop()
            if clock.used_s > clock.limit_s:
                clock.tripped = True
                raise self._timeout() from None

    def _timeout(self) -> TwinError:
        what = "query" if self.query is not None else f"read of table {self.table}"
        return TwinError(f"log {self.name}: the {what} ran longer than the query timeout (--query-timeout "
                         f"{self.timeout_s:g} s); raise it with --query-timeout SECONDS (or narrow the query)")

    def _read_only(self, conn) -> None:
        """Make the connection's transaction read-only (PostgreSQL; SQLite's connection is, by
        :func:`sqlite_read_only`), and check that it is."""
        if conn.dialect.name != "postgresql":
            return
        _plain(conn, "SET TRANSACTION READ ONLY")
        state = _plain(conn, "SHOW transaction_read_only").scalar()
        if str(state).lower() != "on":
            raise TwinError(f"log {self.name}: the server did not make the transaction read-only "
                            f"(transaction_read_only is {state}); nothing was read")

    def rows(self, progress: bool) -> Iterator[tuple[int, list]]:
        sa = _need("sqlalchemy", "a database")
        from sqlalchemy import exc as sa_exc

        clock = _Clock(self.timeout_s)
        engine = self._engine(clock)
        number = 0
        try:
            with engine.connect() as conn:
                self._read_only(conn)
                statement = self._timed(conn, clock, lambda: self._statement(sa, conn))
                # no_parameters: the statement goes to the driver as written, so that a % in it (LIKE 'rob%')
                # is no placeholder.
                streamed = {"stream_results": True, "max_row_buffer": FETCH_ROWS, "no_parameters": True}
                result = self._timed(conn, clock, lambda: conn.exec_driver_sql(statement, execution_options=streamed))
                if not result.returns_rows:
                    raise TwinError(f"log {self.name}: the query returns no rows (it is no SELECT); give a "
                                    "SELECT statement")
                yield 0, list(result.keys())
                with bar(None, "reading the database", "rows", progress) as b:
                    while True:
                        chunk = self._timed(conn, clock, lambda: result.fetchmany(FETCH_ROWS))
                        if not chunk:
                            break
                        for row in chunk:
                            if number >= self.max_rows:
                                raise TwinError(f"log {self.name}: the {'query' if self.query is not None else 'table'}"
                                                f" gives more rows than the row cap (--max-rows {self.max_rows}); "
                                                "raise it with --max-rows N (or narrow the query)")
                            number += 1
                            yield number, list(row)
                        b.update(len(chunk))
                result.close()
        except sa_exc.DBAPIError as exc:
            if clock.tripped or _timed_out(exc):
                raise self._timeout() from None
            raise _database_error(self, exc, number) from None
        except sa_exc.SQLAlchemyError as exc:
            raise TwinError(f"log {self.name}: {' '.join(str(exc).split())[:200]}") from None
        finally:
            engine.dispose()
        if number == 0:
            raise TwinError(f"log {self.name}: the {'table' if self.table is not None else 'query'} returned no "
                            "rows; a log needs at least one")


def _plain(conn, sql: str):
    """The twin's own statement ``sql`` on ``conn``, on a plain (client-side) cursor."""
    return conn.exec_driver_sql(sql, execution_options={"stream_results": False, "no_parameters": True})


def _timed_out(exc) -> bool:
    """Whether a driver's error is PostgreSQL's statement timeout."""
    return type(exc.orig).__name__ == "QueryCanceled" or "statement timeout" in str(exc.orig or exc)


def _masked(url: str) -> str:
    """``url`` with its password, if any, hidden (messages never show it)."""
    return re.sub(r"(://[^/:@]*:)[^@/]*@", r"\1***@", url)


def _database_error(source: SqlSource, exc, number: int) -> TwinError:
    """One line for a driver's error: a refused connection, a bad query, a row that cannot be read."""
    text = str(exc.orig) if exc.orig is not None else str(exc)
    lines = [x.strip() for x in text.strip().splitlines() if x.strip()]
    first = (lines[0] if lines else type(exc.orig).__name__)[:240]
    if first.lower().startswith("connection failed") and len(lines) > 1:  # psycopg: the reason is on the next line
        first = " ".join(lines[:2])[:240]
    low = first.lower()
    if any(s in low for s in ("connection refused", "could not connect", "connection failed", "timeout expired",
                              "could not translate host", "no such host", "unable to open database")):
        return TwinError(f"log {source.name}: cannot connect to the database ({first}); check that the server runs "
                         "and the URL's host, port, user and database")
    if number:
        return TwinError(f"log {source.name} row {number + 1}: the database failed reading it ({first})")
    what = "--query" if source.query is not None else f"--table {source.table}"
    if "not authorized" in low or "authorization denied" in low or "read-only" in low or "readonly" in low:
        return TwinError(f"log {source.name}: the database refused {what} ({first}): the twin only reads, and "
                         "its connection is read-only")
    return TwinError(f"log {source.name}: the database refused {what} ({first})")
