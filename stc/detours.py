"""A survivor's price for a stretch of a dead robot's walk (issue 16): its
finish if it walks the stretch as a detour of its remaining path.

Its load is what the issue names: its remaining path (it ends at step
``end``), plus the way from its path to the stretch, plus the stretch, plus
the way back to its path.  It leaves its path after some step between
``lo`` (the first it can still be told to leave at) and ``hi`` (the last
before a dead robot's cell), whichever makes the detour shortest, and
walks the stretch whichever way ends sooner (``reverse``).  Steps are one
cell each, or ticks for a mixed fleet (``q``: its ticks per cell).

The coordinator prices the stretches with it (coordinator.handover), from
distances it searches for itself or, in a re-auction, from each survivor's
bid: its ``travel_table``, the steps from each cell of the work to its
path and to the other cells of the work, which that survivor searched for
(agents.handover_bids).
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from .entries import CellGraph, bfs_many

Cell = tuple[int, int]
UNREACHED = 1 << 30


def walkable(free: np.ndarray, obstacles) -> np.ndarray:
    """The free cells without the obstacles (where lost robots may stand)."""
    w = free.copy()
    for x in obstacles:
        w[x] = False
    return w


class Offer(NamedTuple):
    """A stretch ``walk[k:j]`` a survivor offers to take under a limit."""
    j: int                 # the stretch ends before walk[j]
    finish: int            # the survivor's finish, its way back included
    at: int                # the step of its path it leaves after
    back: int              # the part of its load that is the way back
    rev: bool              # walked from its last cell to its first


class Taker:
    def __init__(self, cg: CellGraph, path_ix: np.ndarray, lo: int, hi: int, end: int,
                 q: int, dist_from: Callable[[Cell], np.ndarray], reverse: bool = True):
        """``path_ix``: the cells (cg indices, -1 for a cell not in cg) of its
        path from step ``lo`` to ``hi + 1`` (fewer where the path ends)."""
        self.cg, self.ix, self.lo, self.hi = cg, path_ix, lo, hi
        self.end, self.q, self.dist_from, self.reverse = end, q, dist_from, reverse
        self._detours: dict = {}

    def detour(self, a: Cell, b: Cell) -> tuple[int, int, int] | None:
        """(extra steps, the step after which it leaves its path, the part of
        the extra that is the way back) for a stretch a..b, or None."""
        key = (a, b)
        if key not in self._detours:
            self._detours[key] = self._detour(a, b)
        return self._detours[key]

    def _detour(self, a: Cell, b: Cell) -> tuple[int, int, int] | None:
        lo, hi, q = self.lo, self.hi, self.q
        if hi < lo:
            return None
        # every step it may leave its path after at once (numpy): in to a
        # from p[i], back from b to p[i + 1] (none after its path's end)
        here, nxt = self.ix[:hi - lo + 1], self.ix[1:hi - lo + 2]
        da = self.dist_from(a)
        ka = np.where(here >= 0, da[np.maximum(here, 0)], -1)
        db = self.dist_from(b)
        kb = np.where(nxt >= 0, db[np.maximum(nxt, 0)], -1)
        back = np.zeros(len(here), dtype=np.int64)
        back[:len(nxt)] = (kb - 1) * q
        ok = ka >= 0
        ok[:len(nxt)] &= kb >= 0
        if q > 1:   # (a slow robot leaves a cell only once it has held it its pace)
            ok[:len(nxt)] &= nxt != here[:len(nxt)]
        cost = np.where(ok, ka * q + back, UNREACHED)
        i = int(np.argmin(cost))   # (the first of the least: the earliest step)
        if cost[i] >= UNREACHED:
            return None
        return int(cost[i]), lo + i, int(back[i])

    def stretch_cost(self, w: list[Cell], i: int, j: int):
        """(its finish, the step it leaves its path after, its way back, the
        piece as walked) for stretch w[i:j] as its one piece, either way."""
        got = self._stretch(w, i, j)
        if got is None:
            return None
        fin, at, back, rev = got
        return fin, at, back, w[i:j][::-1] if rev else w[i:j]

    def _stretch(self, w: list[Cell], i: int, j: int):
        best = None
        for rev in ((False, True) if self.reverse and j - i > 1 else (False,)):
            a, b = (w[j - 1], w[i]) if rev else (w[i], w[j - 1])
            dt = self.detour(a, b)
            if dt is not None:
                fin = self.end + dt[0] + (j - i) * self.q
                if best is None or fin < best[0]:
                    best = (fin, dt[1], dt[2], rev)
        return best

    def offer(self, w: list[Cell], k: int, limit: int) -> Offer | None:
        """The stretch from w[k] it offers under ``limit``: as long as its way
        in and the stretch keep it within the limit (its way back may end it
        past the limit), or None."""
        dt = self.detour(w[k], w[k])
        if dt is None:
            return None
        base = self.end + dt[0] - dt[2]
        j = min(len(w), k + (limit - base) // self.q)
        if j <= k:
            return None
        cost = self._stretch(w, k, j)
        return None if cost is None else Offer(j, *cost)

    def offer_after(self, w: list[Cell], k: int, limit: int,
                    after: tuple[int, Cell, int, int]) -> Offer | None:
        """The stretch from w[k] it offers as one more, after the stretches
        it takes already: ``after`` (the step it leaves its path after, the
        last cell it walks, its finish, the part of it that is the way
        back).  It walks there from that cell, and back to its path from
        the new stretch instead, within ``limit`` but for the way back."""
        at, last, fin0, back0 = after
        q = self.q
        dl = self.dist_from(last)
        k0 = int(dl[self.cg.of(w[k])])
        if k0 < 0:
            return None
        j = min(len(w), k + (limit - (fin0 - back0 + k0 * q)) // q)
        if j <= k:
            return None
        best = None
        for rev in ((False, True) if self.reverse and j - k > 1 else (False,)):
            a, b = (w[j - 1], w[k]) if rev else (w[k], w[j - 1])
            back = self._back_to(at, b)
            k1 = int(dl[self.cg.of(a)])
            if back is None or k1 < 0:
                continue
            fin = fin0 - back0 + (k1 + j - k) * q + back
            if best is None or fin < best[0]:
                best = (fin, back, rev)
        return None if best is None else Offer(j, best[0], at, best[1], best[2])

    def _back_to(self, at: int, b: Cell) -> int | None:
        """Its way from b back to its path after step ``at``, less the step
        from p[at] to p[at + 1] it replaces (0 after its path's end)."""
        i = at - self.lo + 1
        if i >= len(self.ix):
            return 0
        if self.ix[i] < 0:
            return None
        kb = int(self.dist_from(b)[self.ix[i]])
        return (kb - 1) * self.q if kb >= 0 else None


def _columns(cg: CellGraph, cells: list[Cell], path: list[Cell]) -> np.ndarray:
    """A bid's columns: the cg index of each cell of ``path``, then of each
    of ``cells`` (-1: a cell not in cg)."""
    return np.array([cg.of(x) for x in path] + [cg.of(x) for x in cells], dtype=np.int64)


def travel_table(cg: CellGraph, cells: list[Cell], path: list[Cell], horizon: int,
                 rows: np.ndarray | None = None) -> np.ndarray:
    """A bidder's travel costs (agents.handover_bids): row k, the steps
    from cells[k] to each cell of ``path``, then to each of ``cells``, over
    cg, up to ``horizon`` (-1 beyond it, or where a cell is not in cg);
    int16, so ``horizon`` is at most TABLE_MAX.  ``rows``: those distances
    to every cell of cg, searched already (bidders that share them)."""
    cols = _columns(cg, cells, path)
    ok = cols >= 0
    table = np.full((len(cells), len(cols)), -1, dtype=np.int16)
    if cells and ok.any():
        table[:, ok] = rows[:, cols[ok]] if rows is not None else bfs_many(
            cg.index, [cg.of(x) for x in cells], cols[ok], depth=min(horizon, TABLE_MAX))
    return table


TABLE_MAX = 32000   # the farthest a bid's table says (int16)
TABLE_ENTRIES = 1 << 22   # the largest bid called for or made (8 MB; the codec takes 16)


class _Row:
    """Distances from one cell of the work at the cells a bid holds (the
    bidder's path and the work), read as a whole row over cg is: by cell
    index, -1 at any other (a full row for each cell and bidder would cost
    the coordinator cells x bidders x cg's size)."""
    __slots__ = ("row", "col")

    def __init__(self, row: np.ndarray, col: np.ndarray):
        self.row, self.col = row, col

    def __getitem__(self, ix):
        c = self.col[ix]
        return np.where(c >= 0, self.row[np.maximum(c, 0)], -1)


def table_distances(cg: CellGraph, cells: list[Cell], path: list[Cell], table: np.ndarray,
                    other: Callable[[Cell], np.ndarray]) -> Callable[[Cell], np.ndarray]:
    """``Taker``'s distances from a bidder's ``travel_table``: from each cell
    of ``cells``, the steps to every cell of cg, where only the cells of
    ``path`` and ``cells`` are known (-1 elsewhere: what its taker asks of
    a stretch of the work); from any other cell, ``other``'s."""
    cols = _columns(cg, cells, path)
    col = np.full(len(cg) + 1, -1, dtype=np.int64)   # cell index -> its column (-1: none)
    ok = cols >= 0
    col[cols[ok]] = np.flatnonzero(ok)
    col[-1] = -1   # (index -1, a cell not in cg: none)
    row = {x: k for k, x in enumerate(cells)}
    memo: dict[Cell, _Row] = {}

    def dist_from(x: Cell):
        got = memo.get(x)
        if got is None:
            k = row.get(x)
            if k is None:
                return other(x)
            got = memo[x] = _Row(table[k].astype(np.int64), col)
        return got
    return dist_from
