"""Lower bounds on the makespan that depend on where the robots start.

The paper's LB (free cells / robots) ignores the starts.  But in an STC-style
plan every robot owns a connected set of vertices holding its start, the sets
are disjoint, and its closed tour visits each of its cells, so its path has at
least as many steps as it has cells, and an even number of them (a closed walk
on the grid).  Where a few vertices C cut off a part K of the map, the only
robots that can cover K and C are the ones starting in K and the owners of C's
vertices (a robot from outside must cross C to reach K), so

    makespan >= (cells of K and C) / (robots starting in K + |C|).

``CutBound`` tries every cut of one or two vertices (articulation points of G
and of G minus each vertex, Hopcroft and Tarjan 1973).  The cut structure
depends on the map alone, so it is found once and then scored for many sets
of starts.  The bound holds for any planner whose robots own disjoint
connected areas, the paper's A-STC included.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .graph import StcGraph


def _steps(cells: float) -> int:
    """The fewest steps of a closed tour over ``cells`` cells: one cell is a
    path of 1, more make a closed walk on the grid, whose length is even."""
    k = math.ceil(cells - 1e-9)
    return k if k <= 1 else k + k % 2


@dataclass(frozen=True)
class Bound:
    makespan: int     # no plan with disjoint connected areas does better
    cut: tuple        # the cut's vertices as plan.json names ((): none, LB over the robots)
    cells: int        # cells of the part and the cut
    robots: int       # robots that can cover them


class _Scan:
    """One depth-first search of the graph minus ``skip``: the order, and for
    each articulation point b the parts it cuts off, as ranges of the order."""

    def __init__(self, nbr: list[list[int]], vertices: list[int], skip: int):
        disc = {skip: -1}
        self.order: list[int] = []
        self.components: list[tuple[int, int]] = []  # ranges of the order
        self.cuts: list[tuple[int, list[tuple[int, int]], tuple[int, int]]] = []
        for s in vertices:
            if s not in disc:
                self._component(nbr, s, disc)

    def _component(self, nbr, s, disc):
        order, low, size = self.order, {}, {}
        first = len(order)
        disc[s] = low[s] = first
        order.append(s)
        cut_off: dict[int, list[tuple[int, int]]] = {}
        stack = [(s, -1, iter(nbr[s]))]
        while stack:
            v, parent, it = stack[-1]
            for u in it:
                if u not in disc:
                    disc[u] = low[u] = len(order)
                    order.append(u)
                    stack.append((u, v, iter(nbr[u])))
                    break
                if u != parent and disc[u] >= 0:
                    low[v] = min(low[v], disc[u])
            else:
                stack.pop()
                size[v] = len(order) - disc[v]
                if parent >= 0:
                    low[parent] = min(low[parent], low[v])
                    if low[v] >= disc[parent]:
                        cut_off.setdefault(parent, []).append((disc[v], disc[v] + size[v]))
        self.components.append((first, len(order)))
        # s cuts only if it has two or more children (then each child is a part)
        for b, parts in cut_off.items():
            if b == s and len(parts) < 2:
                continue
            self.cuts.append((b, parts, (first, len(order))))


class CutBound:
    """The makespan bound from one- and two-vertex cuts of G_s's part that the
    starts reach (``reach``: its vertices).  A part of G - {a, b} counts only
    if it touches both a and b; a part that touches one of them alone is cut
    off by that one, which bounds it at least as well."""

    def __init__(self, g: StcGraph, reach: list[int]):
        self.g = g
        keep = set(reach)
        nbr = {v: [int(u) for u in g.nbr[v] if u >= 0 and int(u) in keep] for v in reach}
        weight = {v: bin(int(g.cells[v])).count("1") for v in reach}
        self.total = sum(weight.values())
        # per search: its order, and pieces (cells of part and cut, cut, ranges
        # of the order whose roots count, with signs)
        self.scans: list[tuple[list[int], list[tuple[int, tuple, list[tuple[int, int, int]]]]]] = []
        for a in [-1, *reach]:
            sc = _Scan(nbr, reach, a)
            w = np.zeros(len(sc.order) + 1, dtype=np.int64)
            w[1:] = np.cumsum([weight[v] for v in sc.order])
            touch = np.zeros(len(sc.order) + 1, dtype=np.int64)  # neighbours of a
            if a >= 0:
                touch[1:] = np.cumsum([v in nbr[a] for v in sc.order])
            pos = {v: i for i, v in enumerate(sc.order)}
            # the starts may reach several components: each is covered by its own robots
            pieces = [] if a >= 0 else [(int(w[q] - w[p]), (), [(p, q, 1)]) for p, q in sc.components]
            for b, parts, (lo, hi) in sc.cuts:
                cut = (a, b) if a >= 0 else (b,)
                wc = sum(weight[x] for x in cut)
                ib = pos[b]
                rest = [(lo, hi, 1), (ib, ib + 1, -1)] + [(p, q, -1) for p, q in parts]
                for ranges in [[(p, q, 1)] for p, q in parts] + [rest]:
                    cells = sum(sgn * int(w[q] - w[p]) for p, q, sgn in ranges)
                    near = sum(sgn * int(touch[q] - touch[p]) for p, q, sgn in ranges)
                    if cells > 0 and (a < 0 or near > 0):
                        pieces.append((cells + wc, cut, ranges))
            self.scans.append((sc.order, pieces))

    def bound(self, roots: list[int]) -> Bound:
        n = len(roots)
        best = Bound(_steps(self.total / n), (), self.total, n)
        rootset = set(roots)
        for order, pieces in self.scans:
            k = np.zeros(len(order) + 1, dtype=np.int64)
            k[1:] = np.cumsum([v in rootset for v in order])
            for cells, cut, ranges in pieces:
                robots = min(sum(sgn * int(k[q] - k[p]) for p, q, sgn in ranges) + len(cut), n)
                m = _steps(cells / robots)
                if m > best.makespan:
                    best = Bound(m, tuple(self.g.name(x) for x in cut), cells, robots)
        return best


def reachable_vertices(g: StcGraph, roots: list[int]) -> list[int]:
    """Vertices joined to a root, in the order they are found."""
    seen = set(roots)
    out = list(dict.fromkeys(roots))
    i = 0
    while i < len(out):
        for u in g.nbr[out[i]]:
            u = int(u)
            if u >= 0 and u not in seen:
                seen.add(u)
                out.append(u)
        i += 1
    return out


def start_bound(g: StcGraph, roots: list[int]) -> Bound:
    """The cut bound for one set of root vertices."""
    return CutBound(g, reachable_vertices(g, roots)).bound(roots)
