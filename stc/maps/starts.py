"""Robot start cells: parsed from ``--starts`` / .starts files, or drawn at random.

Random starts sit in distinct mega cells because STC plans on mega cells:
two robots in one mega cell would start on the same tree node.
"""
from __future__ import annotations

import re
from collections import deque
from pathlib import Path

import numpy as np

from stc.errors import InputError
from stc.grid import GridMap
from stc.metrics import reachable_cells

_CELL = re.compile(r"\s*(-?\d+)\s*,\s*(-?\d+)\s*")
_ITEM = re.compile(r"[^;\s]+")


def _located(text: str, where: str, line: int | None = None) -> list[tuple[tuple[int, int], str]]:
    """Cells from 'R,C' items split by ';' or whitespace, each with where it
    was written: ``where`` alone, or ``where:LINE:COL`` for a file's line."""
    out = []
    for m in _ITEM.finditer(text):
        at = where if line is None else f"{where}:{line}:{m.start() + 1}"
        cell = _CELL.fullmatch(m[0])
        if not cell:
            raise InputError(f"{at}: bad cell {m[0]!r} (expected ROW,COL)")
        out.append(((int(cell[1]), int(cell[2])), at))
    return out


def _read_starts(path: str | Path) -> list[tuple[tuple[int, int], str]]:
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a starts file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    out = []
    for n, line in enumerate(text.splitlines(), start=1):
        out += _located(line, str(path), n)
    if not out:
        raise InputError(f"{path}: no starts in file")
    return out


def load_starts_file(path: str | Path) -> list[tuple[int, int]]:
    """Cells of a benchmark .starts file: ``r,c;r,c;...`` (one or more lines)."""
    return [cell for cell, _ in _read_starts(path)]


def parse_starts(tokens: list[str], grid: GridMap) -> list[tuple[int, int]]:
    """Validate ``--starts`` tokens ('R,C', 'R,C;R,C' or '@FILE') against the map.
    An error in a start from a file names the file, line and column."""
    located: list[tuple[tuple[int, int], str]] = []
    for tok in tokens:
        if tok.startswith("@"):
            try:
                located += _read_starts(tok[1:])
            except InputError as e:
                raise InputError(f"--starts: {e}") from None
        else:
            located += _located(tok, "--starts")
    if not located:
        raise InputError("--starts: no robots")

    def where(at: str) -> str:  # the option, then the file position when there is one
        return "--starts: " if at == "--starts" else f"--starts: {at}: "

    seen: dict[tuple[int, int], int] = {}
    for i, ((r, c), at) in enumerate(located):
        if not (0 <= r < grid.rows and 0 <= c < grid.cols):
            raise InputError(f"{where(at)}robot {i} at [{r}, {c}] is off the "
                             f"{grid.rows}x{grid.cols} map")
        if not grid.free[r, c]:
            raise InputError(f"{where(at)}robot {i} at [{r}, {c}] is on an obstacle")
        if (r, c) in seen:
            raise InputError(f"{where(at)}robots {seen[(r, c)]} and {i} share cell [{r}, {c}]")
        seen[(r, c)] = i
    return [cell for cell, _ in located]


def random_starts(grid: GridMap, n: int, seed: int) -> list[tuple[int, int]]:
    """n random free cells in distinct mega cells, the same for the same seed."""
    if n < 1:
        raise InputError("--robots: need at least 1 robot")
    cells = np.argwhere(grid.free)                  # row-major, so the order is fixed
    mega = (cells[:, 0] // 2) * ((grid.cols + 1) // 2) + cells[:, 1] // 2
    megas = np.unique(mega)
    if n > len(megas):
        raise InputError(f"--robots: {n} robots but only {len(megas)} mega cells "
                         "have a free cell")
    rng = np.random.default_rng(seed)
    out = []
    for k in rng.choice(len(megas), size=n, replace=False):
        inside = cells[mega == megas[k]]
        r, c = inside[rng.integers(len(inside))]
        out.append((int(r), int(c)))
    return out


def docked_starts(grid: GridMap, n: int, dock: tuple[int, int] | None = None
                  ) -> list[tuple[int, int]]:
    """n starts packed round one dock cell: a fleet that starts together.

    The free cells nearest ``dock`` (breadth-first over free cells, ties in
    the search's fixed N, E, S, W order), one per mega cell while there are
    mega cells within reach, then the nearest cells left.  ``dock`` defaults
    to the free cell nearest the top-left corner (smallest r + c, then r) of
    the largest free area.  Deterministic: the same map and n give the same
    starts.
    """
    if n < 1:
        raise InputError("--robots: need at least 1 robot")
    free = grid.free
    rows, cols = free.shape
    if dock is None:
        dock = _default_dock(free)
    r0, c0 = dock
    if not (0 <= r0 < rows and 0 <= c0 < cols) or not free[r0, c0]:
        raise InputError(f"dock [{r0}, {c0}] is not a free cell of the map")
    order = _bfs_order(free, (int(r0), int(c0)))
    if n > len(order):
        raise InputError(f"--robots: {n} robots but only {len(order)} free cells "
                         f"are reachable from the dock")
    out: list[tuple[int, int]] = []
    megas: set[tuple[int, int]] = set()
    for x in order:
        m = (x[0] // 2, x[1] // 2)
        if m not in megas:
            megas.add(m)
            out.append(x)
            if len(out) == n:
                return out
    taken = set(out)
    for x in order:
        if x not in taken:
            out.append(x)
            if len(out) == n:
                break
    return out


def _bfs_order(free: np.ndarray, s: tuple[int, int]) -> list[tuple[int, int]]:
    rows, cols = free.shape
    seen = np.zeros_like(free, dtype=bool)
    seen[s] = True
    q = deque([s])
    order = []
    while q:
        x = q.popleft()
        order.append(x)
        r, c = x
        for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
            if 0 <= y[0] < rows and 0 <= y[1] < cols and free[y] and not seen[y]:
                seen[y] = True
                q.append(y)
    return order


def _default_dock(free: np.ndarray) -> tuple[int, int]:
    """The free cell nearest the top-left corner of the largest free area."""
    left = free.copy()
    best: np.ndarray | None = None
    while left.any():
        r, c = (int(v) for v in np.argwhere(left)[0])
        comp = reachable_cells(left, [(r, c)])
        if best is None or comp.sum() > best.sum():
            best = comp
        left &= ~comp
    if best is None:
        raise InputError("the map has no free cell")
    cells = np.argwhere(best)
    k = int(np.lexsort((cells[:, 0], cells[:, 0] + cells[:, 1]))[0])
    return int(cells[k, 0]), int(cells[k, 1])
