"""Seeded random maps: ``random[:ROWSxCOLS[:DENSITY[:KIND[:SEED]]]]``.

Obstacles are whole mega cells (``mega``, the paper's Section 4.4 setting) or
single unit cells (``unit``).  Free cells always form one 4-connected
component, so every free cell is coverable and the cell count is exact.
"""
from __future__ import annotations

import math
import re
from collections import deque

import numpy as np

from stc.errors import InputError
from stc.grid import GridMap

FORMAT = "random[:ROWSxCOLS[:DENSITY[:KIND[:SEED]]]]"
DEFAULTS = ("40x40", "0.2", "mega", "0")
MAX_SIDE = 1024


def _parse(spec: str) -> tuple[int, int, str, str, int]:
    fields = spec.split(":")
    if fields[0] != "random" or len(fields) > 5:
        raise InputError(f"random map: bad spec {spec!r} (expected {FORMAT})")
    vals = [f.strip() or d for f, d in zip(fields[1:] + [""] * 4, DEFAULTS)]
    size, density, kind, seed = vals
    m = re.fullmatch(r"(\d+)[xX](\d+)", size)
    if not m:
        raise InputError(f"random map: bad size {size!r} (expected ROWSxCOLS)")
    rows, cols = int(m[1]), int(m[2])
    if not (1 <= rows <= MAX_SIDE and 1 <= cols <= MAX_SIDE):
        raise InputError(f"random map: bad size {size!r} (rows and columns must be 1..{MAX_SIDE})")
    if kind not in ("mega", "unit"):
        raise InputError(f"random map: bad kind {kind!r} (expected mega or unit)")
    if not seed.isdigit():
        raise InputError(f"random map: bad seed {seed!r} (expected a non-negative integer)")
    return rows, cols, density, kind, int(seed)


def _blocked_target(density: str, rows: int, cols: int) -> tuple[int, bool]:
    """Number of unit cells to block, and whether the user gave it exactly."""
    if density.isdigit():
        return int(density), True
    try:
        f = float(density)
    except ValueError:
        f = math.nan
    if not 0.0 <= f < 1.0:
        raise InputError(f"random map: bad density {density!r} "
                         "(expected a fraction in [0, 1) or a count of blocked cells)")
    return round(f * rows * cols), False


def _blocks(rows: int, cols: int, kind: str) -> list[tuple[int, int, int, int]]:
    """Candidate obstacles as (r, c, h, w); in odd grids edge mega cells are smaller."""
    if kind == "unit":
        return [(r, c, 1, 1) for r in range(rows) for c in range(cols)]
    return [(r, c, min(2, rows - r), min(2, cols - c))
            for r in range(0, rows, 2) for c in range(0, cols, 2)]


def _compose(n: int, have: dict[int, int]) -> dict[int, int] | None:
    """How many blocks of 4, 2 and 1 cells make n cells (most 4s), or None."""
    ones = n % 2
    if ones > have[1]:
        return None
    halves = (n - ones) // 2
    fours = min(have[4], halves // 2)
    twos = halves - 2 * fours
    if twos > have[2]:
        return None
    return {4: fours, 2: twos, 1: ones}


def _quota(n, exact, cands, kind, rows, cols) -> dict[int, int]:
    """Blocks to place per size (4, 2 or 1 cells) for n blocked cells."""
    if kind == "unit":
        return {4: 0, 2: 0, 1: n}
    have = {4: 0, 2: 0, 1: 0}
    for _, _, h, w in cands:
        have[h * w] += 1
    # A fraction only asks for about n cells: take the nearest count that
    # whole mega cells can make.
    tries = [0] if exact else [0, 1, -1, 2, -2, 3, -3]
    for d in tries:
        if 0 <= n + d < rows * cols and (q := _compose(n + d, have)) is not None:
            return q
    raise InputError(f"random map: {n} blocked cells cannot be made of whole mega cells "
                     f"on a {rows}x{cols} map (use a multiple of 4, or kind unit)")


def _ring(h: int, w: int) -> tuple[list[tuple[int, int]], list[bool]]:
    """The cells round an h x w block in circular order, and which touch its sides."""
    ring = ([(-1, c) for c in range(-1, w + 1)] + [(r, w) for r in range(h)]
            + [(h, c) for c in range(w, -2, -1)] + [(r, -1) for r in range(h - 1, -1, -1)])
    side = [(0 <= r < h) or (0 <= c < w) for r, c in ring]
    return ring, side


def _locally_safe(blocked: np.ndarray, r: int, c: int, ring, side) -> bool:
    """True if the free cells next to the block stay linked through its ring.

    Consecutive ring cells are 4-adjacent, so free runs along the ring are
    connected; if one run holds every free side neighbour, blocking cannot
    split the free space.  (False does not prove a split: see _neighbours_linked.)
    """
    free = [not blocked[r + dr, c + dc] for dr, dc in ring]
    if all(free):
        return True
    start = free.index(False)  # walk runs starting just after a blocked cell
    runs_with_side, in_run, hit = 0, False, False
    for i in range(1, len(free) + 1):
        j = (start + i) % len(free)
        if free[j]:
            in_run = True
            hit = hit or side[j]
        else:
            if in_run and hit:
                runs_with_side += 1
            in_run, hit = False, False
    return runs_with_side <= 1


def _neighbours_linked(blocked: np.ndarray, r: int, c: int, ring, side) -> bool:
    """Exact test, run after the block is marked: are its free side
    neighbours still in one component?

    One BFS per neighbour, in lock step; searches that meet are merged.  A
    split is found as soon as the smaller side (usually a small pocket) is
    used up, so this rarely walks the whole map.
    """
    starts = [(r + dr, c + dc) for (dr, dc), s in zip(ring, side)
              if s and not blocked[r + dr, c + dc]]
    if len(starts) <= 1:
        return True
    parent = list(range(len(starts)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner = {p: i for i, p in enumerate(starts)}
    queues = [deque([p]) for p in starts]
    groups = len(starts)
    while True:
        for i, q in enumerate(queues):
            if not q:
                continue
            a, b = q.popleft()
            for p in ((a + 1, b), (a - 1, b), (a, b + 1), (a, b - 1)):
                if blocked[p]:
                    continue
                j = owner.get(p)
                if j is None:
                    owner[p] = i
                    q.append(p)
                elif find(j) != find(i):
                    parent[find(j)] = find(i)
                    groups -= 1
                    if groups == 1:
                        return True
            if not q:
                # A merged group whose searches are all used up is a whole
                # component that misses the other neighbours.
                root = find(i)
                if all(not queues[k] for k in range(len(starts)) if find(k) == root):
                    return False


def load_random(spec: str) -> GridMap:
    rows, cols, density, kind, seed = _parse(spec)
    n, exact = _blocked_target(density, rows, cols)
    if n >= rows * cols:
        raise InputError(f"random map: {n} blocked cells leave no free cell on a "
                         f"{rows}x{cols} map")
    cands = _blocks(rows, cols, kind)
    quota = _quota(n, exact, cands, kind, rows, cols)
    rng = np.random.default_rng(seed)
    blocked = np.ones((rows + 2, cols + 2), dtype=bool)  # padded: outside = blocked
    blocked[1:-1, 1:-1] = False
    rings = {(h, w): _ring(h, w) for h, w in {(h, w) for _, _, h, w in cands}}
    deferred = []
    # Pass 1 uses the cheap local test; what it cannot clear waits for
    # later passes, which retry it locally and then with exact searches
    # (blocking one cell can make its neighbour safe, as at a corridor's end).
    for i in rng.permutation(len(cands)):
        if not any(quota.values()):
            break
        r, c, h, w = cands[i]
        if quota[h * w] == 0:
            continue
        if _locally_safe(blocked, r + 1, c + 1, *rings[(h, w)]):
            blocked[r + 1:r + 1 + h, c + 1:c + 1 + w] = True
            quota[h * w] -= 1
        else:
            deferred.append((r, c, h, w))
    progress = True
    while progress and any(quota.values()):
        progress, left = False, []
        for r, c, h, w in deferred:
            if quota[h * w] == 0:
                continue
            local = _locally_safe(blocked, r + 1, c + 1, *rings[(h, w)])
            blocked[r + 1:r + 1 + h, c + 1:c + 1 + w] = True
            if local or _neighbours_linked(blocked, r + 1, c + 1, *rings[(h, w)]):
                quota[h * w] -= 1
                progress = True
            else:
                blocked[r + 1:r + 1 + h, c + 1:c + 1 + w] = False
                left.append((r, c, h, w))
        deferred = left
    if any(quota.values()):
        raise InputError(f"random map: cannot block {n} cells of a {rows}x{cols} map "
                         "and keep the free cells connected")
    return GridMap(name=spec, free=~blocked[1:-1, 1:-1], source=spec)
