"""Property tests of the whole in-process planner (hypothesis).

Random unit-cell maps (partially blocked mega cells everywhere) and random
mega-cell maps (whole 2x2 blocks blocked; odd sizes leave partial mega cells
along the edge), 1..8 random starts, sometimes two in one mega cell, both
auctioneer policies.  Every property is checked here from the plan itself,
not only through ``stc.checker``.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, note, settings
from hypothesis import strategies as st

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from stc.checker import check_plan
from stc.errors import InputError
from stc.graph import build_graph
from stc.grid import GridMap
from stc.roots import assign_roots
from helpers import reach_cells, reach_vertices

POLICIES = ("round-robin", "min-cost")
METRIC_KEYS = ("makespan", "lower_bound", "coverage_rate", "repeated_coverage", "bias_ratio")
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])
# Only these InputErrors are legitimate for a valid map and distinct free starts.
TOO_MANY = ("robots but the map has only", "no free vertex is left")

Cell = tuple[int, int]


# -- strategies ------------------------------------------------------------------

@st.composite
def unit_maps(draw) -> np.ndarray:
    rows, cols = draw(st.integers(2, 24)), draw(st.integers(2, 24))
    p = draw(st.floats(0.0, 0.45))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    free = rng.random((rows, cols)) >= p
    assume(free.any())
    return free


@st.composite
def mega_maps(draw, even: bool = False) -> np.ndarray:
    if even:
        rows, cols = 2 * draw(st.integers(1, 12)), 2 * draw(st.integers(1, 12))
    else:
        rows, cols = draw(st.integers(2, 24)), draw(st.integers(2, 24))
    p = draw(st.floats(0.0, 0.45))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    mega = rng.random(((rows + 1) // 2, (cols + 1) // 2)) >= p
    free = np.kron(mega, np.ones((2, 2), dtype=bool))[:rows, :cols].copy()
    assume(free.any())
    return free


def mega_of(x: Cell) -> Cell:
    return (x[0] // 2, x[1] // 2)


@st.composite
def starts_for(draw, free: np.ndarray, distinct_megas: bool = False) -> list[Cell]:
    cells = [(int(r), int(c)) for r, c in np.argwhere(free)]
    if distinct_megas:
        by_mega: dict[Cell, list[Cell]] = {}
        for x in cells:
            by_mega.setdefault(mega_of(x), []).append(x)
        megas = sorted(by_mega)
        n = draw(st.integers(1, min(8, len(megas))))
        picks = draw(st.lists(st.sampled_from(megas), min_size=n, max_size=n, unique=True))
        return [draw(st.sampled_from(by_mega[m])) for m in picks]
    n = draw(st.integers(1, min(8, len(cells))))
    starts = [cells[i] for i in draw(st.lists(st.integers(0, len(cells) - 1),
                                              min_size=n, max_size=n, unique=True))]
    if len(starts) < 8 and draw(st.booleans()):
        # a second robot in the mega cell of one of them
        k = draw(st.integers(0, len(starts) - 1))
        mates = [x for x in cells if mega_of(x) == mega_of(starts[k]) and x not in starts]
        if mates:
            starts.insert(draw(st.integers(0, len(starts))), draw(st.sampled_from(mates)))
    return starts


def plan_or_skip(free: np.ndarray, starts: list[Cell], policy: str):
    note("map:\n" + "\n".join("".join("." if f else "#" for f in row) for row in free))
    note(f"starts={starts} policy={policy}")
    try:
        return plan_in_process(GridMap(name="hyp", free=free), starts, RunConfig(auctioneer=policy))
    except InputError as e:
        # too many robots, or robots sharing a mega cell with no way out that
        # keeps clear of each other (see the tests of refusals below)
        if any(s in str(e) for s in TOO_MANY) or "cannot walk out" in str(e):
            assume(False)
        raise


# -- independent derivations --------------------------------------------------------

def border_cells(rows: int, cols: int) -> int:
    """Cells (free or not) in the grid's first/last row or column."""
    return rows * cols - max(0, rows - 2) * max(0, cols - 2)


def free_boundary_cells(free: np.ndarray, reach: set[Cell]) -> int:
    """Reachable free cells sharing at least a point with an obstacle or the
    grid's outside (Gabriely and Rimon's boundary cells)."""
    rows, cols = free.shape
    pad = np.zeros((rows + 2, cols + 2), dtype=bool)
    pad[1:-1, 1:-1] = free
    return sum(1 for r, c in reach if not pad[r:r + 3, c:c + 3].all())


def tree_of(g, rob: dict) -> tuple[set[int], list[tuple[int, int]]]:
    edges = [(g.vertex_by_name(a), g.vertex_by_name(b)) for a, b in rob["tree"]]
    verts = {v for e in edges for v in e}
    if not edges:
        # a one-vertex tree has no edges: its vertex is where the closed tour ends
        verts = {int(g.vertex_of_cell[tuple(rob["path"][-1])])}
    return verts, edges


def assert_plan_properties(free: np.ndarray, starts: list[Cell], res) -> dict:
    """Everything that must hold of any plan; returns facts for further checks."""
    plan = res.plan
    rows, cols = free.shape
    robots = plan["robots"]
    assert [tuple(r["start"]) for r in robots] == starts
    assert all(r["alive"] for r in robots)

    # the checker passes, and its metrics agree with the planner's
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    for key in METRIC_KEYS:
        assert abs(chk.metrics[key] - plan["metrics"][key]) <= 1e-6, key

    # coverage, worked out here: every reachable cell, no obstacle, no jump
    reach = reach_cells(free, starts)
    covered = set()
    for rob in robots:
        path = [tuple(x) for x in rob["path"]]
        assert path[0] == tuple(rob["start"])
        for a, b in zip(path, path[1:]):
            assert abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1, (rob["id"], a, b)
        for x in path:
            assert 0 <= x[0] < rows and 0 <= x[1] < cols and free[x], (rob["id"], x)
        covered |= set(path)
    assert covered == reach
    assert plan["metrics"]["coverage_rate"] == 1.0
    assert abs(plan["metrics"]["lower_bound"] - len(reach) / len(starts)) <= 1e-6
    assert sorted(res.pockets, reverse=True) == res.pockets
    assert sum(res.pockets) == int(free.sum()) - len(reach)

    # trees: real STC edges, connected, acyclic, disjoint, jointly all of V_s
    g = build_graph(free)
    trees = []
    for rob in robots:
        verts, edges = tree_of(g, rob)
        adj: dict[int, list[int]] = {v: [] for v in verts}
        for a, b in edges:
            assert b in {int(u) for u in g.nbr[a]}, (rob["id"], g.name(a), g.name(b))
            adj[a].append(b)
            adj[b].append(a)
        assert len(edges) == len(verts) - 1, rob["id"]
        first = next(iter(verts))
        seen, stack = {first}, [first]
        while stack:
            for y in adj[stack.pop()]:
                if y not in seen:
                    seen.add(y)
                    stack.append(y)
        assert seen == verts, f"robot {rob['id']}'s tree is not connected"
        trees.append(verts)
    union = set().union(*trees)
    assert sum(len(t) for t in trees) == len(union), "trees overlap"
    start_vertices = [int(g.vertex_of_cell[s]) for s in starts]
    assert union == reach_vertices(g, start_vertices)

    # each start vertex is in a tree; a robot whose start vertex is not in its own
    # tree shares that vertex with the robot whose tree holds it, and walks a lead-in
    roots = assign_roots(g, starts)
    leads = []
    for i, rob in enumerate(robots):
        path = [tuple(x) for x in rob["path"]]
        sv = start_vertices[i]
        holder = next(j for j, t in enumerate(trees) if sv in t)
        mine = trees[i]
        inside = [int(g.vertex_of_cell[x]) in mine for x in path]
        lead = len(path)
        while lead > 0 and inside[lead - 1]:
            lead -= 1
        assert lead < len(path)
        if holder == i:
            assert lead == 0, f"robot {i} starts in its own tree but walks a lead-in"
        else:
            assert start_vertices[holder] == sv, \
                f"robot {i}'s start vertex belongs to robot {holder}, who did not start there"
            assert lead > 0
        # the planner's root agrees: its lead-in is the walk, its tour starts at the
        # entry; unless that walk would meet another robot, when it is re-timed
        # (then it still starts at the start and ends next to the robot's own cells)
        assert roots[i].vertex in mine
        if path[:lead] != list(roots[i].lead_in):
            assert roots[i].lead_in and path[0] == starts[i]
        else:
            assert path[lead] == roots[i].entry
        # after the lead-in the robot covers exactly the cells of its own vertices
        own = {x for v in mine for x in g.unit_cells(v)}
        assert set(path[lead:]) == own
        leads.append(lead)

    # Lemma 2, with y = boundary cells of the free area (Gabriely and Rimon, 2003),
    # over the STC tours: the walk of a robot out of a start mega cell it shares
    # with another robot is not a tour
    total = sum(len(r["path"]) - lead for r, lead in zip(robots, leads))
    assert total <= len(reach) + free_boundary_cells(free, reach), total
    return {"g": g, "trees": trees, "leads": leads, "reach": reach, "total": total}


def plan_drawn_starts(data, free: np.ndarray, policy: str):
    """Starts in distinct mega cells drawn on free, planned with policy, and
    every property of assert_plan_properties checked; returns (res, facts)."""
    starts = data.draw(starts_for(free, distinct_megas=True))
    res = plan_or_skip(free, starts, policy)
    return res, assert_plan_properties(free, starts, res)


# -- properties ------------------------------------------------------------------------

@settings(max_examples=200, **SETTINGS)
@given(data=st.data(), policy=st.sampled_from(POLICIES))
def test_unit_cell_maps(data, policy):
    free = data.draw(unit_maps())
    plan_drawn_starts(data, free, policy)


@settings(max_examples=150, **SETTINGS)
@given(data=st.data(), policy=st.sampled_from(POLICIES))
def test_mega_cell_maps(data, policy):
    free = data.draw(mega_maps())
    _, facts = plan_drawn_starts(data, free, policy)
    # Lemma 2 read literally (y = cells on the grid's border) holds here: repeats
    # only come from the partial mega cells an odd size leaves along the border
    # and from lead-ins.
    rows, cols = free.shape
    assert facts["total"] <= len(facts["reach"]) + border_cells(rows, cols)


@settings(max_examples=50, **SETTINGS)
@given(data=st.data(), policy=st.sampled_from(POLICIES))
def test_whole_mega_cells_give_no_repeats(data, policy):
    free = data.draw(mega_maps(even=True))
    q = free.reshape(free.shape[0] // 2, 2, free.shape[1] // 2, 2).sum(axis=(1, 3))
    assert set(np.unique(q)) <= {0, 4}
    res, facts = plan_drawn_starts(data, free, policy)
    for rob, verts, lead in zip(res.plan["robots"], facts["trees"], facts["leads"]):
        path = [tuple(x) for x in rob["path"]]
        assert lead == 0
        assert len(set(path)) == len(path), f"robot {rob['id']} repeats a cell"
        assert len(path) == 4 * len(verts)
        # closed tour: the last cell is next to the start
        assert abs(path[-1][0] - path[0][0]) + abs(path[-1][1] - path[0][1]) == 1 or len(path) == 1
    assert res.plan["metrics"]["repeated_coverage"] == 0.0
    assert facts["total"] == len(facts["reach"])


@settings(max_examples=150, **SETTINGS)
@given(data=st.data(), policy=st.sampled_from(POLICIES))
def test_two_robots_in_one_mega_cell(data, policy):
    free = data.draw(st.one_of(unit_maps(), mega_maps()))
    cells = [(int(r), int(c)) for r, c in np.argwhere(free)]
    by_mega: dict[Cell, list[Cell]] = {}
    for x in cells:
        by_mega.setdefault(mega_of(x), []).append(x)
    shared = [m for m in sorted(by_mega) if len(by_mega[m]) >= 2]
    assume(shared)
    m = data.draw(st.sampled_from(shared))
    pair = data.draw(st.lists(st.sampled_from(by_mega[m]), min_size=2, max_size=2, unique=True))
    rest = data.draw(st.lists(st.sampled_from(cells), max_size=4, unique=True))
    starts = data.draw(st.permutations(pair + [x for x in rest if x not in pair]))
    res = plan_or_skip(free, starts, policy)
    facts = assert_plan_properties(free, starts, res)
    # of the robots starting in one vertex exactly one keeps it and starts its tour at once
    g = facts["g"]
    groups: dict[int, list[int]] = {}
    for i, s in enumerate(starts):
        groups.setdefault(int(g.vertex_of_cell[s]), []).append(i)
    for v, ids in groups.items():
        assert sum(1 for i in ids if facts["leads"][i] == 0) == 1, (g.name(v), ids)


# Two robots in one mega cell, where the lead-in of the robot that moves out
# would meet the robot that keeps the vertex (or walk into a parked robot): the
# lead-in is re-timed (stc.roots.retime_lead_ins) and the plan is clean.
SHARED_CONFLICTS = [
    pytest.param(["..", "..", "..", "..", ".."], [(0, 0), (1, 0), (0, 1)], id="5x2-free-three-robots"),
]


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("rows,starts", SHARED_CONFLICTS)
def test_shared_mega_cell_starts_do_not_collide(rows, starts, policy):
    free = np.array([[ch == "." for ch in r] for r in rows], dtype=bool)
    res = plan_in_process(GridMap(name="shared", free=free), starts, RunConfig(auctioneer=policy))
    chk = check_plan(res.plan)
    assert chk.ok, chk.problems
    assert_plan_properties(free, starts, res)


@pytest.mark.parametrize("policy", POLICIES)
def test_shared_mega_cell_with_no_way_out_is_refused(policy):
    # A corridor of 7 cells with three robots at one end: robot 1 must walk out
    # through robots 0 and 2, whose tours park them in its way.
    free = np.array([[ch == "." for ch in r] for r in [".#.", ".#.", "..."]], dtype=bool)
    with pytest.raises(InputError, match="cannot walk out"):
        plan_in_process(GridMap(name="corridor", free=free), [(1, 0), (0, 0), (2, 0)],
                        RunConfig(auctioneer=policy))
    # Both robots' only free neighbour is [1, 1], and a robot must move every
    # step: at step 1 they would meet there, whatever the plan.
    rows, starts = ["#.#", "..."], [(0, 1), (1, 0)]
    free = np.array([[ch == "." for ch in r] for r in rows], dtype=bool)
    for r, c in starts:
        nbrs = [(r + dr, c + dc) for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
                if 0 <= r + dr < 2 and 0 <= c + dc < 3 and free[r + dr, c + dc]]
        assert nbrs == [(1, 1)]
    with pytest.raises(InputError, match="cannot walk out"):
        plan_in_process(GridMap(name="shared", free=free), starts, RunConfig(auctioneer=policy))


@settings(max_examples=40, **SETTINGS)
@given(data=st.data(), policy=st.sampled_from(POLICIES))
def test_planning_is_deterministic(data, policy):
    free = data.draw(st.one_of(unit_maps(), mega_maps()))
    starts = data.draw(starts_for(free))
    a = plan_or_skip(free, starts, policy)
    b = plan_or_skip(free.copy(), list(starts), policy)
    pa, pb = a.plan, b.plan
    for p in (pa, pb):
        assert isinstance(p["metrics"].pop("runtime_s"), float)
    assert pa == pb
    assert a.pockets == b.pockets


# -- Lemma 2 read literally does not hold on unit-cell maps --------------------------

def comb(n: int = 20) -> np.ndarray:
    """An n x n grid: border blocked, a spine along row n-2 and one-cell-wide
    teeth up every odd column: free cells form a tree (no 4-cycles)."""
    free = np.zeros((n, n), dtype=bool)
    free[n - 2, 1:n - 1] = True
    for c in range(1, n - 1, 2):
        free[1:n - 2, c] = True
    return free


def test_lemma2_with_grid_border_cells_is_unattainable():
    """The paper's Lemma 2 with y = "cells that share a point with the grid
    boundary" taken as the grid's border: on a tree-shaped free area any closed
    tour crosses every cell-to-cell edge twice, so a single robot's path has at
    least 2(x-1) cells, which exceeds x + y here.  The planner meets the 2(x-1)
    floor and the Gabriely-Rimon reading (y = free cells touching an obstacle),
    so the literal reading is the paper's wording, not a planner defect."""
    free = comb()
    rows, cols = free.shape
    x = int(free.sum())
    assert x == 18 + 9 * 17
    res = plan_in_process(GridMap(name="comb", free=free), [(18, 1)], RunConfig())
    assert check_plan(res.plan).ok
    total = len(res.plan["robots"][0]["path"])
    assert total >= 2 * (x - 1)
    assert total > x + border_cells(rows, cols)          # the literal reading fails
    reach = reach_cells(free, [(18, 1)])
    assert total <= x + free_boundary_cells(free, reach)  # the free-area reading holds


def test_property_helper_rejects_broken_plans():
    """The shared assertions can fail: feed them plans with one defect each."""
    import copy

    free = np.ones((6, 6), dtype=bool)
    free[2, 3] = False
    starts = [(0, 0), (5, 5)]
    res = plan_in_process(GridMap(name="six", free=free), starts, RunConfig())
    assert_plan_properties(free, starts, res)
    broken = []
    b = copy.deepcopy(res)
    b.plan["robots"][0]["path"].pop()            # a missed cell
    b.plan["metrics"] = {}
    broken.append(b)
    b = copy.deepcopy(res)
    b.plan["robots"][1]["tree"].pop(0)           # a tree loses an edge
    broken.append(b)
    b = copy.deepcopy(res)
    b.pockets = [1]                              # a pocket that does not exist
    broken.append(b)
    for b in broken:
        with pytest.raises(AssertionError):
            assert_plan_properties(free, starts, b)
