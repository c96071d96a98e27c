"""Issue 15: entry vertices, travel, timed paths and the travel model's plans."""
from __future__ import annotations

import hashlib
import itertools
import json
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from helpers import grid

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from stc.checker import check_plan
from stc.entries import CellGraph, assign, bfs_from, choose_entries, walking_bound
from stc.graph import build_graph
from stc.maps import docked_starts, load_map, random_starts
from stc.timing import cut_lengths, time_paths
from stc.trajectory import coverage_path

DATA = Path(__file__).parent / "data"
WAREHOUSE = Path(__file__).resolve().parent.parent / "benchmarks" / "maps" / "warehouse.map"

# Two rooms joined by a one-cell door; every robot starts in the left one.
ROOMS = """
........#........
........#........
........#........
.................
........#........
........#........
........#........
"""


def _bfs(free, sources):
    """Plain breadth-first distances (not stc's), -1 where unreachable."""
    d = -np.ones(free.shape, dtype=int)
    q = deque()
    for s in sources:
        d[s] = 0
        q.append(s)
    while q:
        r, c = q.popleft()
        for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
            if 0 <= y[0] < free.shape[0] and 0 <= y[1] < free.shape[1] and free[y] and d[y] < 0:
                d[y] = d[r, c] + 1
                q.append(y)
    return d


# -- distances ----------------------------------------------------------------------

def test_walking_bound_is_the_farthest_walk_from_the_nearest_start():
    free = grid(ROOMS)
    starts = [(0, 0), (6, 0)]
    assert walking_bound(free, starts) == _bfs(free, starts).max() == 22   # 3 down, 16 across, 3 up
    gm = load_map("bar-maze")
    starts = docked_starts(gm, 3)
    assert walking_bound(gm.free, starts) == _bfs(gm.free, starts).max()


def test_bfs_with_offsets_is_the_least_offset_plus_walk():
    free = load_map("random:20x20:0.2:unit:3").free
    cg = CellGraph(free)
    rng = np.random.default_rng(5)
    src = [int(x) for x in rng.choice(len(cg), 4, replace=False)]
    off = [int(x) for x in rng.integers(0, 9, 4)]
    got = bfs_from(cg.nbr, src, off)
    cells = [tuple(int(v) for v in cg.cells[s]) for s in src]
    each = [_bfs(free, [c]) for c in cells]
    for k, (r, c) in enumerate(cg.cells):
        want = min((o + d[r, c] for o, d in zip(off, each) if d[r, c] >= 0), default=-1)
        assert got[k] == want


# -- assignment ----------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(12))
def test_assignment_is_a_bottleneck_then_least_walk_assignment(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    P = int(rng.integers(1, n + 1))
    walk = rng.integers(0, 9, (n, P))
    pay = walk + rng.integers(0, 9, P)[None, :]
    got = assign(pay, walk)
    parts = [j for j in got if j >= 0]
    assert sorted(parts) == list(range(P))          # every part gets one robot
    best = None
    for perm in itertools.permutations(range(n), P):   # perm[j]: robot of part j
        key = (max(pay[r, j] for j, r in enumerate(perm)),
               sum(walk[r, j] for j, r in enumerate(perm)))
        best = key if best is None or key < best else best
    mine = (max(pay[i, j] for i, j in enumerate(got) if j >= 0),
            sum(walk[i, j] for i, j in enumerate(got) if j >= 0))
    assert mine == best


# -- entries --------------------------------------------------------------------------

def _docked(spec, n, dock=None):
    gm = load_map(spec)
    return gm, docked_starts(gm, n, dock)


@pytest.mark.parametrize("spec,n,dock", [("office", 4, None), ("bar-maze", 3, None),
                                          (str(WAREHOUSE), 10, (32, 6)),
                                          ("random:40x40:0.3:mega:2", 12, None)])
def test_entries_are_valid_and_reproducible(spec, n, dock):
    gm, starts = _docked(spec, n, dock)
    g = build_graph(gm.free)
    e = choose_entries(g, gm.free, starts)
    again = choose_entries(build_graph(gm.free.copy()), gm.free.copy(), list(starts))
    assert e == again
    assert len(e.roots) == len(e.travel) == n
    assert len({r.vertex for r in e.roots}) == n            # distinct roots
    assert e.travels                                         # docked: someone walks
    assert e.parts <= n
    label = np.array(e.label)
    near = _bfs(gm.free, starts)
    for s, r, t, j in zip(starts, e.roots, e.travel, e.part):
        assert r.entry in g.unit_cells(r.vertex) and not r.lead_in
        assert j >= 0 and label[r.vertex] == j             # the root lies in its part
        cells = [x for v in np.nonzero(label == j)[0] for x in g.unit_cells(int(v))]
        # the offset prices a walk to the part: no shorter than the walk
        # there from the nearest start, nothing if the start is in it
        assert t >= min(near[x] for x in cells)
        if label[g.vertex_of_cell[s]] == j:
            assert t == 0


def test_scattered_robots_in_their_own_rooms_do_not_travel():
    # one robot in the middle of each room: nothing to gain from walking
    free = grid(ROOMS)
    starts = [(3, 3), (3, 13)]
    e = choose_entries(build_graph(free), free, starts)
    assert not e.travels


# -- tours cut after their last new cell, and timing ----------------------------------

def test_cut_lengths_match_brute_force():
    gm = load_map("living-room")
    g = build_graph(gm.free)
    vs = list(range(g.size))
    # a tour over a chain of vertices of the map (any tree will do)
    from stc.tree import GraphTables, SpanningTree

    t = GraphTables(g)
    tree = SpanningTree(t, vs[0])
    for _ in range(25):
        v = min(tree.frontier)
        tree.add(v, tree.attach_option(v)[1])
    tour = coverage_path(g, tree.mask, vs[0], g.unit_cells(vs[0])[0])
    got = cut_lengths(tour)
    cells = set(tour)
    for k in range(len(tour)):
        rot = tour[k:] + tour[:k]
        need = next(m for m in range(1, len(rot) + 1) if set(rot[:m]) == cells)
        assert got[k] == need


def test_timed_paths_keep_clear_and_cover_each_area():
    gm, starts = _docked(str(WAREHOUSE), 10, (32, 6))
    res = plan_in_process(gm, starts, RunConfig(improve=True, travel="always"))
    plan = res.plan
    assert plan["config"]["model"] == "travel"
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    g = build_graph(gm.free)
    tours = []
    for rob in plan["robots"]:
        k = rob["travel"]
        path = [tuple(x) for x in rob["path"]]
        assert path[0] == tuple(rob["start"])
        tours.append(path[k:])
    # timing the robots' closed STC tours (from their trees) afresh gives
    # paths that are as clean
    closed = []
    for rob in plan["robots"]:
        root = g.vertex_by_name(rob["entry"])
        mask = {root: 0}
        for a, b in rob["tree"]:
            va, vb = g.vertex_by_name(a), g.vertex_by_name(b)
            mask[va] = mask.get(va, 0) | 1 << g.direction(va, vb)
            mask[vb] = mask.get(vb, 0) | 1 << g.direction(vb, va)
        closed.append(coverage_path(g, mask, root, g.unit_cells(root)[0]))
    paths, pre = time_paths(gm.free, starts, closed)
    again = dict(plan, robots=[{**{x: y for x, y in r.items() if x != "tour_start"},
                                "path": [list(x) for x in p], "travel": k}
                               for r, p, k in zip(plan["robots"], paths, pre)])
    again["metrics"] = {}
    assert check_plan(again).ok
    for rob in plan["robots"]:
        verts = {g.vertex_by_name(x) for e in rob["tree"] for x in e} | {
            g.vertex_by_name(rob["entry"])}
        assert {tuple(x) for x in rob["path"][rob["travel"]:]} == {
            x for v in verts for x in g.unit_cells(v)}     # its tour covers its area


def _tiny_plan(p0, p1, travel0):
    """2x4 free map: robot 0 walks from the left mega cell to the right
    one and covers it; robot 1 covers the left one."""
    return {"format": "astc-plan/1",
            "map": {"name": "tiny", "rows": 2, "cols": 4, "grid": ["....", "...."]},
            "robots": [{"id": 0, "start": [0, 0], "alive": True, "tree": [], "path": p0,
                        "travel": travel0, "entry": [0, 1], "tour_start": [0, 1]},
                       {"id": 1, "start": [1, 0], "alive": True, "tree": [], "path": p1}],
            "metrics": {}}


def test_checker_allows_waits_but_not_jumps_or_leaving_the_area():
    p0 = [[0, 0], [0, 1], [0, 2], [0, 3], [1, 3], [1, 2]]
    p1 = [[1, 0], [1, 0], [1, 1], [0, 1], [0, 0]]          # waits one step
    ok = check_plan(_tiny_plan(p0, p1, 2))
    assert ok.ok, ok.problems
    jump = check_plan(_tiny_plan(p0, [[1, 0], [0, 1], [0, 0], [1, 1]], 2))
    assert any("jump" in x for x in jump.problems)
    early = check_plan(_tiny_plan(p0, p1, 1))               # (0, 1) is robot 1's
    assert any("leaves its own cells" in x for x in early.problems)
    # robot 0 waits once at its start, so both are in (0, 1) at step 2
    met = check_plan(_tiny_plan([[0, 0], *p0], [[1, 0], [1, 1], [0, 1], [0, 0]], 3))
    assert any("both in [0, 1] at step 2" in x for x in met.problems)
    late = check_plan(_tiny_plan([[0, 0], [0, 1], [0, 2], [0, 3], [1, 3], [1, 2]], p1, 5))
    assert late.ok                                          # the last step is its own


def test_checker_checks_tour_start_and_entry():
    """``tour_start``: the vertex the tour starts in; ``entry``: the tree's
    root (plan-format.md's foreseen field), a vertex of the tree."""
    p1 = [[1, 0], [1, 0], [1, 1], [0, 1], [0, 0]]
    two = {"format": "astc-plan/1",
           "map": {"name": "w", "rows": 2, "cols": 6, "grid": ["......", "......"]},
           "robots": [{"id": 0, "start": [0, 0], "alive": True, "tree": [[[0, 1], [0, 2]]],
                       "path": [[0, 0], [0, 1], [0, 2], [0, 3], [0, 4], [0, 5], [1, 5],
                                [1, 4], [1, 3], [1, 2]], "travel": 2,
                       "entry": [0, 2], "tour_start": [0, 1]},
                      {"id": 1, "start": [1, 0], "alive": True, "tree": [], "path": p1}],
           "metrics": {}}
    assert check_plan(two).ok, check_plan(two).problems
    wrong_start = json.loads(json.dumps(two))
    wrong_start["robots"][0]["tour_start"] = [0, 2]
    assert any("not in its tour_start vertex" in x for x in check_plan(wrong_start).problems)
    wrong_entry = json.loads(json.dumps(two))
    wrong_entry["robots"][0]["entry"] = [0, 0]
    assert any("its entry [0, 0] (its tree's root) is not in its tree" in x
               for x in check_plan(wrong_entry).problems)


# -- plans ----------------------------------------------------------------------------

@pytest.mark.parametrize("spec,n,dock", [("office", 4, None), ("bar-maze", 3, None),
                                          ("free-40", 6, None), (str(WAREHOUSE), 10, (32, 6))])
def test_docked_plans_travel_and_beat_the_start_model(spec, n, dock):
    gm, starts = _docked(spec, n, dock)
    today = plan_in_process(gm, starts, RunConfig(improve=True, travel="never")).plan
    plan = plan_in_process(gm, starts, RunConfig(improve=True)).plan
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    assert plan["config"]["model"] == "travel"
    assert all(tuple(r["path"][0]) == tuple(r["start"]) for r in plan["robots"])
    assert plan["metrics"]["makespan"] < today["metrics"]["makespan"]
    assert any(r["travel"] > 0 for r in plan["robots"])


def test_the_default_keeps_the_start_model_when_travel_cannot_pay():
    gm = load_map("random:40x40:0.2:mega:3")
    starts = random_starts(gm, 10, 1)
    res = plan_in_process(gm, starts, RunConfig(improve=True))
    today = plan_in_process(gm, starts, RunConfig(improve=True, travel="never"))
    assert res.plan["config"]["model"] == "start"
    assert res.plan["metrics"]["makespan"] <= today.plan["metrics"]["makespan"]
    # plan.json says what was asked beside what was chosen
    assert res.plan["config"]["travel"] == "auto" and today.plan["config"]["travel"] == "never"
    paper = plan_in_process(gm, starts, RunConfig()).plan
    assert "travel" not in paper["config"] and paper["config"]["model"] == "start"


def test_the_travel_model_alone_is_reproducible():
    gm, starts = _docked("outdoor", 4)
    a = plan_in_process(gm, starts, RunConfig(improve=True, travel="always")).plan
    b = plan_in_process(gm, starts, RunConfig(improve=True, travel="always")).plan
    assert [r["path"] for r in a["robots"]] == [r["path"] for r in b["robots"]]


# -- the paper's model is untouched ---------------------------------------------------

def _golden():
    data = json.loads((DATA / "plan_hashes.json").read_text())
    return sorted(data["plans"].items())


@pytest.mark.parametrize("key,want", _golden())
def test_plans_without_travel_are_bit_identical_to_before(key, want):
    """Paths of the paper mode and of the start model (``travel="never"``)
    hash as they did before travel existed (tests/data/make_plan_hashes.py,
    run on the commit named in the file)."""
    spec, starts, mode = key.split("|")
    gm = load_map(spec)
    starts = [tuple(x) for x in json.loads(starts)]
    cfg = RunConfig(improve=mode == "improved", travel="never", concurrent=False)  # (as made)
    plan = plan_in_process(gm, starts, cfg).plan
    paths = [r["path"] for r in plan["robots"]]
    assert hashlib.sha256(json.dumps(paths).encode()).hexdigest()[:16] == want["sha256_16"]
    assert plan["metrics"]["makespan"] == want["makespan"]
    if mode == "paper":
        # --paper never travels, whatever the travel setting says
        p2 = plan_in_process(gm, starts, RunConfig(improve=False)).plan
        assert [r["path"] for r in p2["robots"]] == paths
        assert "travel" not in p2["robots"][0] and p2["config"]["model"] == "start"


# -- docked starts --------------------------------------------------------------------

def test_docked_starts_are_the_nearest_cells_one_per_mega_cell():
    gm = load_map("office")
    a = docked_starts(gm, 6)
    assert a == docked_starts(gm, 6)
    assert len(set(a)) == 6 and all(gm.free[s] for s in a)
    assert len({(r // 2, c // 2) for r, c in a}) == 6
    d = _bfs(gm.free, [a[0]])
    assert d[a[0]] == 0 and max(d[s] for s in a) <= 8       # packed round the dock
    # more robots than nearby mega cells: the nearest cells left are used too
    free = grid("....\n....")
    s = docked_starts(type(gm)(name="tiny", free=free), 5, (0, 0))
    assert len(set(s)) == 5 and s[:2] == [(0, 0), (0, 2)]


def test_every_cost_the_agents_compare_includes_the_travel():
    from agents.improver import plain_quote
    from coordinator.inprocess import make_agents, run_in_memory

    gm, starts = _docked("free-40", 6)
    g = build_graph(gm.free)
    e = choose_entries(g, gm.free, starts)
    agents = make_agents(g, list(e.roots), auctioneer="round-robin", max_iter=600, improve=True,
                         travel=e.travel)
    reports = run_in_memory(agents)
    view = agents[0].view
    for a in agents:
        tree, me = a.tree, a.me
        fig3 = sum(a.t.cost[v][m] for v, m in tree.mask.items())
        assert tree.offset == e.travel[me]
        assert tree.cost == tree.recompute_cost() == fig3 + e.travel[me]
        assert view.cost[me] == tree.cost == reports[me].cost   # awards stated it so
        # free-40's vertices are plain: the view quotes exactly, offset included
        ok, gain, final = plain_quote(view, me, (), ())
        assert ok and gain == final == tree.cost
    floor = agents[0]._top_floor()
    leaf = sum(agents[0].t.leaf_min[v] for v in range(g.size))
    assert floor == -(-(leaf + sum(e.travel)) // len(agents))
    # and with no travel, nothing changes: the root alone costs its Fig. 3 cost
    plain = make_agents(g, list(e.roots), auctioneer="round-robin", max_iter=600)
    assert [a.tree.cost for a in plain] == [a.t.cost[r.vertex][0] for a, r in zip(plain, e.roots)]


def test_the_travel_models_auction_is_one_at_a_time_by_default():
    """Issue 17's rule, per model: rounds are the default where they plan as
    well (the start model); a small fleet's travel model keeps one at a time
    (the docked warehouse: 214 in rounds, 1.125 (LB + E); 196 one at a time,
    1.030).  --auctions concurrent still holds rounds in both."""
    from protocol.runspec import RunSpec, decode_spec, encode_spec
    from stc.entries import walking_bound
    from stc.metrics import reachable_cells

    gm, starts = _docked(str(WAREHOUSE), 10, (32, 6))
    plan = plan_in_process(gm, starts, RunConfig(improve=True)).plan
    assert plan["config"]["model"] == "travel" and plan["config"]["auctions"] == "sequential"
    lb = reachable_cells(gm.free, starts).sum() / len(starts)
    assert plan["metrics"]["makespan"] <= 1.1 * (lb + walking_bound(gm.free, starts))
    rounds = plan_in_process(gm, starts, RunConfig(improve=True, concurrent=True)).plan
    assert rounds["config"]["auctions"] == "concurrent"
    assert rounds["metrics"]["makespan"] > plan["metrics"]["makespan"]
    scattered = load_map("free-40")
    start_plan = plan_in_process(scattered, random_starts(scattered, 8, 0),
                                 RunConfig(improve=True)).plan
    assert start_plan["config"]["model"] == "start"
    assert start_plan["config"]["auctions"] == "concurrent"
    # the agents over Zenoh learn both from the run spec
    spec = RunSpec(run="r", map_name="m", grid=("..",), starts=((0, 0),), auctioneer="round-robin",
                   max_iter=1, batch=1, concurrent=True, concurrent_travel=False)
    back = decode_spec(encode_spec(spec))
    assert (back.concurrent, back.concurrent_travel) == (True, False)


def test_a_small_fleet_plans_the_travel_model_both_ways_and_keeps_the_best():
    """Under TRAVEL_ROUNDS_MIN robots the travel model's auction is one at a
    time by default, and in rounds too: a different plan, better on some
    starts (issue 15's Table 2 rows).  The built-in office: the start model
    360, the travel model 358 one at a time, 356 in rounds, which is kept."""
    from coordinator.models import TRAVEL_ROUNDS

    gm = load_map("office")
    starts = list(gm.default_starts)
    res = plan_in_process(gm, starts, RunConfig(improve=True))
    alone = {mode: plan_in_process(gm, starts, RunConfig(improve=True, **kw)).plan
             for mode, kw in (("start", {"travel": "never"}),
                              ("travel", {"travel": "always", "concurrent": False}),
                              ("rounds", {"travel": "always", "concurrent": True}))}
    got = {m: p["metrics"]["makespan"] for m, p in alone.items()}
    assert got["rounds"] < got["travel"] < got["start"]     # (this map's case)
    assert res.stats["start_model_makespan"] == got["start"]
    assert res.stats["travel_model_makespan"] == got["travel"]
    assert f"{TRAVEL_ROUNDS}_model_makespan" not in res.stats   # (it is the kept one)
    assert res.plan["metrics"]["makespan"] == got["rounds"]
    assert (res.plan["config"]["model"], res.plan["config"]["auctions"]) == ("travel", "concurrent")
    assert [r["path"] for r in res.plan["robots"]] == [r["path"] for r in alone["rounds"]["robots"]]
    # --travel always plans both ways too; --auctions one way, and still plans travel
    always = plan_in_process(gm, starts, RunConfig(improve=True, travel="always"))
    assert always.plan["metrics"]["makespan"] == got["rounds"]
    assert "start_model_makespan" not in always.stats
    one_way = plan_in_process(gm, starts, RunConfig(improve=True, concurrent=False))
    assert one_way.plan["metrics"]["makespan"] == got["travel"]
    assert f"{TRAVEL_ROUNDS}_model_makespan" not in one_way.stats


def test_a_large_fleets_travel_model_auctions_in_rounds():
    """From TRAVEL_ROUNDS_MIN robots the travel model's auction is held in
    rounds by default: as good a plan there (here the same makespan as one
    at a time) on a fraction of the critical path."""
    from coordinator.plan import TRAVEL_ROUNDS_MIN

    gm = load_map("random:64x64:0.31:mega:0")
    starts = random_starts(gm, 20, 0)
    assert len(starts) >= TRAVEL_ROUNDS_MIN
    plan = plan_in_process(gm, starts, RunConfig(improve=True, travel="always")).plan
    assert plan["config"]["model"] == "travel" and plan["config"]["auctions"] == "concurrent"
    seq = plan_in_process(gm, starts, RunConfig(improve=True, travel="always",
                                                concurrent=False)).plan
    assert seq["config"]["auctions"] == "sequential"
    assert plan["metrics"]["makespan"] == seq["metrics"]["makespan"]
    assert plan["metrics"]["critical_path_hops"] < seq["metrics"]["critical_path_hops"] / 3
    assert check_plan(plan).ok


def test_the_agents_over_zenoh_are_told_the_same_rule():
    """The run spec the coordinator serves says rounds in the travel model
    from TRAVEL_ROUNDS_MIN robots, as plan.json does; and the CLI's help
    names the same threshold."""
    from cli.parser import build_parser
    from coordinator.plan import TRAVEL_ROUNDS_MIN
    from coordinator.swarm import SwarmOptions, run_spec

    gm = load_map("random:64x64:0.31:mega:0")
    for n, rounds in ((TRAVEL_ROUNDS_MIN, True), (TRAVEL_ROUNDS_MIN - 1, False)):
        starts = random_starts(gm, n, 0)
        spec = run_spec(gm, starts, RunConfig(improve=True), SwarmOptions(), "r", 10, "travel",
                        None)
        assert (spec.concurrent, spec.concurrent_travel) == (True, rounds)
    spec = run_spec(gm, starts, RunConfig(improve=True, concurrent=False), SwarmOptions(), "r",
                    10, "travel", None)
    assert (spec.concurrent, spec.concurrent_travel) == (False, False)
    run = next(a for a in build_parser()._subparsers._group_actions[0].choices["run"]._actions
               if "--auctions" in a.option_strings)
    assert f"under {TRAVEL_ROUNDS_MIN} robots" in run.help
    # an agent builds the model a Replan names, and refuses a name it does not know
    from agents.process import build_agent
    from coordinator.models import ModelChoice

    office, small = _docked("office", 4)
    cfg = RunConfig(improve=True)
    e = ModelChoice(build_graph(office.free), office.free, small, cfg).entries
    spec = run_spec(office, small, cfg, SwarmOptions(), "r", 10, "travel", e)
    assert not spec.concurrent_travel
    assert build_agent(spec, 0, None, "travel-rounds")[0].cfg.concurrent
    assert not build_agent(spec, 0, None, "travel")[0].cfg.concurrent
    with pytest.raises(ValueError, match="unknown model"):
        build_agent(spec, 0, None, "travel-round")
