"""The mission's record: ``timeline.csv`` and ``failures.csv``.

``timeline.csv`` is ``t,robot,row,col``: robot ``robot`` entered cell
``(row, col)`` at mission time ``t`` seconds; every robot's start is a row
at t=0.  A robot is in its last-entered cell until its next row.  Rows are
appended as the mission runs, in the order they are learnt (not sorted
across robots; each robot's rows are in its own order).

``failures.csv`` is ``t,robot,kind,may_be_in``: when a robot was taken for
lost and why ("killed", "lease", "stuck", "silent", ...), and the cells past
its last row it may have driven into unheard before it stopped (``row col``
pairs joined by ``;``, empty when it said where it stopped).  A file of the
three first columns (older runs) reads too.

The writers take the wall clock as an argument (no clock inside): call
``tick(wall)`` regularly and rows are flushed at least every
``flush_every`` seconds.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import IO, Iterable, NamedTuple

TIMELINE_HEADER = ("t", "robot", "row", "col")
FAILURES_HEADER = ("t", "robot", "kind", "may_be_in")
_OLD_FAILURES_HEADER = ("t", "robot", "kind")


class Entry(NamedTuple):
    """A robot entered a cell at mission time ``t`` (s)."""
    t: float
    robot: int
    row: int
    col: int


class Failure(NamedTuple):
    t: float
    robot: int
    kind: str
    # cells past its last reported one where it may stand (it drove on
    # unheard): nobody may enter them after ``t`` (execution.check)
    may_be_in: tuple[tuple[int, int], ...] = ()


class TimelineError(ValueError):
    """A timeline or failures file that cannot be read; one line, with file and line."""


def _fmt_t(t: float) -> str:
    return f"{t:.3f}"   # the wire's resolution (ms)


class _CsvAppender:
    def __init__(self, path: str | Path, header: tuple[str, ...], flush_every: float):
        self.path = Path(path)
        self._f: IO[str] = self.path.open("w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(header)
        self.flush_every = flush_every
        self._flushed_at = -math.inf
        self._dirty = True
        self.rows = 0

    def _row(self, row: Iterable, wall: float) -> None:
        self._w.writerow(row)
        self.rows += 1
        self._dirty = True
        self.tick(wall)

    def tick(self, wall: float) -> None:
        """Flush if rows wait and the last flush is ``flush_every`` s old."""
        if self._dirty and wall - self._flushed_at >= self.flush_every:
            self.flush(wall)

    def flush(self, wall: float) -> None:
        self._f.flush()
        self._flushed_at = wall
        self._dirty = False

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class TimelineWriter(_CsvAppender):
    def __init__(self, path: str | Path, flush_every: float = 1.0):
        super().__init__(path, TIMELINE_HEADER, flush_every)

    def write(self, entries: Iterable[Entry], wall: float) -> None:
        for e in entries:
            self._row((_fmt_t(e.t), e.robot, e.row, e.col), wall)
        self.tick(wall)


class FailuresWriter(_CsvAppender):
    def __init__(self, path: str | Path, flush_every: float = 1.0):
        super().__init__(path, FAILURES_HEADER, flush_every)

    def write(self, failures: Iterable[Failure], wall: float) -> None:
        for f in failures:
            self._row((_fmt_t(f.t), f.robot, f.kind, _fmt_cells(f.may_be_in)), wall)
        self.tick(wall)


def _fmt_cells(cells) -> str:
    return ";".join(f"{r} {c}" for r, c in cells)


def _cells(x: str) -> tuple[tuple[int, int], ...]:
    out = []
    for item in filter(None, (p.strip() for p in x.split(";"))):
        rc = item.split()
        if len(rc) != 2:
            raise ValueError(f"bad cell {item!r} (row col)")
        out.append((_nat(rc[0], "row"), _nat(rc[1], "col")))
    return tuple(out)


def _read(path: str | Path, header: tuple[str, ...], parse,
          also: tuple[str, ...] | None = None) -> list:
    """Rows under ``header`` (or the older ``also``: a row then has its fields)."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise TimelineError(f"{path}: cannot read: {e}") from None
    rows = list(csv.reader(text.splitlines()))
    got = tuple(x.strip() for x in rows[0]) if rows else ()
    if also is not None and got == also:
        header = also
    if not rows or got != header:
        raise TimelineError(f"{path}:1: expected the header {','.join(header)}")
    out = []
    for n, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise TimelineError(f"{path}:{n}: {len(row)} fields, expected {len(header)}")
        try:
            out.append(parse(row))
        except ValueError as e:
            raise TimelineError(f"{path}:{n}: {e}") from None
    return out


def _time(x: str) -> float:
    t = float(x)
    if not (t >= 0 and math.isfinite(t)):
        raise ValueError(f"bad time {x!r}")
    return t


def _nat(x: str, what: str) -> int:
    try:
        v = int(x)
    except ValueError:
        raise ValueError(f"bad {what} {x!r}") from None
    if v < 0:
        raise ValueError(f"bad {what} {x!r}")
    return v


def read_timeline(path: str | Path) -> list[Entry]:
    return _read(path, TIMELINE_HEADER, lambda r: Entry(
        _time(r[0]), _nat(r[1], "robot"), _nat(r[2], "row"), _nat(r[3], "col")))


def read_failures(path: str | Path) -> list[Failure]:
    return _read(path, FAILURES_HEADER, lambda r: Failure(
        _time(r[0]), _nat(r[1], "robot"), r[2].strip(), _cells(r[3]) if len(r) > 3 else ()),
        also=_OLD_FAILURES_HEADER)
