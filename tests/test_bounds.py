"""stc.bounds: the start-dependent cut bound against a brute-force search of
every cut, against the exact optimum of tiny maps, and against real plans."""
from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import assume, given, settings, strategies as st

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from helpers import grid, reach_vertices
from stc.errors import InputError
from stc.bounds import CutBound, reachable_vertices, start_bound
from stc.graph import build_graph
from stc.grid import GridMap
from stc.maps import random_starts
from stc.roots import assign_roots


def steps(cells: int) -> int:
    return cells if cells <= 1 else cells + cells % 2


def weight(g, v) -> int:
    return bin(int(g.cells[v])).count("1")


def brute_bound(g, roots) -> int:
    """Every set C of one or two reachable vertices, every part K of the rest
    that touches all of C: the cells of K and C over the robots starting in K
    plus |C|."""
    reach = reach_vertices(g, roots)
    n = len(roots)
    best = steps(math.ceil(sum(weight(g, v) for v in reach) / n))
    for r in roots:  # each component the starts reach, by the robots starting in it
        comp = reach_vertices(g, [r])
        best = max(best, steps(math.ceil(sum(weight(g, v) for v in comp)
                                         / sum(x in comp for x in roots))))
    for size in (1, 2):
        for cut in itertools.combinations(sorted(reach), size):
            left = reach - set(cut)
            while left:
                part = grown(g, min(left), left)
                left -= part
                if not all(any(int(u) in part for u in g.nbr[c]) for c in cut):
                    continue  # cut off by one of the two alone: that bounds it
                cells = sum(weight(g, v) for v in part | set(cut))
                robots = min(sum(r in part for r in roots) + size, n)
                best = max(best, steps(math.ceil(cells / robots)))
    return best


def optimum(g, roots) -> int:
    """The best makespan bound over every split into disjoint connected areas
    holding the roots (exhaustive: tiny graphs only)."""
    reach = sorted(reach_vertices(g, roots))
    n = len(roots)
    free = [v for v in reach if v not in roots]
    best = None
    for owners in itertools.product(range(n), repeat=len(free)):
        area = {i: {roots[i]} for i in range(n)}
        for v, i in zip(free, owners):
            area[i].add(v)
        if all(grown(g, roots[i], area[i]) == area[i] for i in range(n)):
            m = max(steps(sum(weight(g, v) for v in area[i])) for i in range(n))
            best = m if best is None else min(best, m)
    return best


def grown(g, root, area) -> set[int]:
    """The vertices of ``area`` joined to ``root`` inside it."""
    seen, stack = {root}, [root]
    while stack:
        x = stack.pop()
        for u in g.nbr[x]:
            u = int(u)
            if u in area and u not in seen:
                seen.add(u)
                stack.append(u)
    return seen


def roots_of(g, starts):
    return [r.vertex for r in assign_roots(g, starts)]


@st.composite
def cases(draw, sides, robots, p=(0.0, 0.4)):
    """A random map with random starts in distinct mega cells:
    (free, graph, starts, roots)."""
    rows, cols = draw(st.integers(*sides)), draw(st.integers(*sides))
    seed = draw(st.integers(0, 2**31))
    free = np.random.default_rng(seed).random((rows, cols)) >= draw(st.floats(*p))
    try:
        starts = random_starts(GridMap("m", free), draw(st.integers(*robots)), seed % 1000)
    except InputError:  # fewer mega cells than robots
        assume(False)
    g = build_graph(free)
    return free, g, starts, roots_of(g, starts)


DUMBBELL = """
........##........
........##........
..................
..................
........##........
........##........
........##........
........##........
"""


def test_a_room_behind_a_door_needs_the_robot_that_goes_through_it():
    """Both robots start in the left room: whoever takes the mega cell in
    front of the door takes the door and the right room too."""
    free = grid(DUMBBELL)
    g = build_graph(free)
    b = start_bound(g, roots_of(g, [(0, 0), (7, 0)]))
    right = int(free[:, 10:].sum())
    assert b.makespan == right + 4 + 4 and b.robots == 1  # door and the mega cell before it
    assert b.cut == ([1, 3],)
    assert b.makespan > math.ceil(free.sum() / 2)
    gm = GridMap("dumbbell", free)
    for improve in (False, True):
        res = plan_in_process(gm, [(0, 0), (7, 0)], RunConfig(improve=improve))
        assert res.plan["metrics"]["makespan"] >= b.makespan
    # one robot in each room: the cut bound is no better than LB
    assert start_bound(g, roots_of(g, [(0, 0), (0, 17)])).makespan == steps(math.ceil(free.sum() / 2))


@settings(max_examples=60, deadline=None)
@given(cases((2, 10), (1, 4)))
def test_the_cut_bound_is_the_best_single_or_double_cut(case):
    _, g, _, roots = case
    assert start_bound(g, roots).makespan == brute_bound(g, roots)


@settings(max_examples=40, deadline=None)
@given(cases((2, 7), (1, 3)))
def test_no_split_into_connected_areas_beats_the_bound(case):
    _, g, _, roots = case
    assume(len(reach_vertices(g, roots)) - len(roots) <= 8)
    assert start_bound(g, roots).makespan <= optimum(g, roots)


@settings(max_examples=15, deadline=None)
@given(cases((6, 16), (2, 6), (0.05, 0.35)))
def test_plans_are_never_under_the_bound(case):
    free, g, starts, roots = case
    gm = GridMap("m", free)
    b = start_bound(g, roots).makespan
    # (the bound is the start model's: a robot that travels is not bound by it)
    for improve in (False, True):
        cfg = RunConfig(improve=improve, travel="never")
        assert plan_in_process(gm, starts, cfg).plan["metrics"]["makespan"] >= b


def test_one_cut_structure_scores_many_start_sets():
    free = grid(DUMBBELL)
    g = build_graph(free)
    gm = GridMap("dumbbell", free)
    first = roots_of(g, [(0, 0), (7, 0)])
    cb = CutBound(g, reachable_vertices(g, first))
    for s in range(10):
        roots = roots_of(g, random_starts(gm, 3, s))
        assert cb.bound(roots) == start_bound(g, roots)
