"""Estimated cost of a vertex in a spanning tree (section 3, Fig. 3), in units of D.

The cost of a vertex depends only on its kind and on which of its four sides
carry tree edges (a 4-bit mask), so it is a table lookup, and a tree's cost
C_i is kept incrementally as the sum over its vertices.
"""
from __future__ import annotations

import numpy as np

from .graph import DOUBLE, FREE, OPP, SINGLE, TRIPLE, StcGraph


def vertex_cost(kind: int, side: int, mask: int) -> int:
    """Fig. 3: the estimated cost of one vertex with tree edges on sides ``mask``.

    Free vertex 4D and single-obstacle vertex 6D, always.  A double-obstacle
    vertex costs 2D as a leaf whose edge is perpendicular to its obstacle side
    (the edge leaves from the side opposite the obstacles), else 4D.  A
    triple-obstacle vertex costs 2D as a leaf, else 4D.  A vertex alone in its
    tree (no edge) is costed as the cheapest leaf, which is what its tour costs.
    """
    if kind == FREE:
        return 4
    if kind == SINGLE:
        return 6
    degree = bin(mask).count("1")
    if kind == DOUBLE:
        return 2 if mask == 0 or mask == 1 << OPP[side] else 4
    if kind == TRIPLE:
        return 2 if degree <= 1 else 4
    raise ValueError(f"unknown vertex kind {kind}")


def cost_table(g: StcGraph) -> np.ndarray:
    """(V, 16) int table: cost of vertex v with edge mask m."""
    kinds = {}
    table = np.empty((g.size, 16), dtype=np.int32)
    for v in range(g.size):
        key = (int(g.kind[v]), int(g.side[v]))
        row = kinds.get(key)
        if row is None:
            row = kinds[key] = [vertex_cost(key[0], key[1], m) for m in range(16)]
        table[v] = row
    return table


__all__ = ["vertex_cost", "cost_table", "FREE", "SINGLE", "DOUBLE", "TRIPLE"]
