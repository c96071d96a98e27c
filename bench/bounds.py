"""Bounds on a row's makespan: the paper's LB, issue 6's mega-cell bound and
target, and ``stc.bounds``' start bound."""
from __future__ import annotations

import math

import numpy as np

from stc.grid import GridMap
from stc.metrics import reachable_cells

TARGET_FACTOR = 1.05      # issue 6: makespan <= max(1.05 LB, mega-cell bound)


def lower_bound(gm: GridMap, starts) -> float:
    """The paper's LB: reachable free cells / robots."""
    return float(reachable_cells(gm.free, list(starts)).sum()) / len(starts)


def mega_cells(free: np.ndarray) -> int:
    """Mega cells (2x2 blocks, outside counts as blocked) with a free cell."""
    rows, cols = free.shape
    pad = np.zeros((rows + rows % 2, cols + cols % 2), dtype=bool)
    pad[:rows, :cols] = free
    blocks = pad.reshape(pad.shape[0] // 2, 2, pad.shape[1] // 2, 2).any(axis=(1, 3))
    return int(blocks.sum())


def mega_bound(free: np.ndarray, starts) -> int:
    """Issue 6's mega-cell bound 4 ceil(M / n), M = mega cells holding a
    reachable free cell: the best an STC-style plan can do on a map whose mega
    cells are all wholly free (each of a robot's mega cells costs 4 steps)."""
    reach = reachable_cells(free, list(starts))
    return 4 * math.ceil(mega_cells(reach) / len(starts))


def target(lb: float, mb: int) -> float:
    """Issue 6's target for a row: max(1.05 LB, mega-cell bound)."""
    return round(max(TARGET_FACTOR * lb, mb), 6)


_CUT_BOUNDS: dict = {}



def start_bound(gm: GridMap, starts):
    """``stc.bounds``' cut bound for these starts (issue 6's Table 2 rows): no
    plan whose robots own disjoint connected areas has a smaller makespan.  The
    map's cut structure is kept, so many start sets on one map cost little."""
    from stc.bounds import CutBound, reachable_vertices
    from stc.graph import build_graph
    from stc.roots import assign_roots

    g = build_graph(gm.free)
    roots = [r.vertex for r in assign_roots(g, list(starts))]
    reach = reachable_vertices(g, roots)
    key = (gm.free.shape, gm.free.tobytes(), frozenset(reach))
    if key not in _CUT_BOUNDS:
        if len(_CUT_BOUNDS) >= 8:
            _CUT_BOUNDS.clear()
        _CUT_BOUNDS[key] = CutBound(g, reach)
    return _CUT_BOUNDS[key].bound(roots)
