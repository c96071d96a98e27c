"""Mixed fleets (issue 16, item 3): robots of different speeds, costs in time."""
from __future__ import annotations

import copy
import json
import random
import subprocess
import sys

import numpy as np
import pytest

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from protocol.codec import DecodeError
from protocol.runspec import RunSpec, decode_spec, encode_spec
from stc.checker import check_plan
from stc.entries import choose_entries, vertex_weights
from stc.errors import InputError
from stc.graph import build_graph
from stc.maps import load_map, random_starts
from stc.maps.starts import docked_starts
from stc.metrics import reachable_cells
from helpers import view_bids_checked
from stc.speeds import (check_speeds, mission_time, paces, retime, ticks_per_second,
                        time_lower_bound, timed_conflicts)
from stc.tree import GraphTables, SpanningTree

HALF = (1.0, 2.0)   # issue 16's fleet: half the robots at 1, half at 2 cells/s


def half_and_half(n: int) -> tuple[float, ...]:
    return tuple(HALF[i >= n // 2] for i in range(n))


def robots_only(plan: dict) -> list[dict]:
    """The robots without the speed field (what a plan had before speeds)."""
    return [{k: v for k, v in r.items() if k != "speed"} for r in plan["robots"]]


# -- paces -----------------------------------------------------------------------

@pytest.mark.parametrize("speeds, want", [
    ((1.0, 2.0), (2, 1)), ((1.0, 1.5), (3, 2)), ((0.5, 1.0), (2, 1)), ((2.0, 2.0, 2.0), (1, 1, 1)),
    ((0.3, 0.3), (1, 1)), ((1.0, 3.0, 2.0), (6, 2, 3)), ((0.25, 1.0, 2.5), (20, 5, 2)),
])
def test_paces_are_exact_for_simple_ratios(speeds, want):
    got = paces(speeds)
    assert got == want
    # a pace times its speed is the same for every robot: ticks per second
    tps = ticks_per_second(speeds)
    assert all(abs(p * v - tps) < 1e-9 * tps for p, v in zip(got, speeds))


def test_paces_without_speeds_are_one():
    assert paces(None, 3) == (1, 1, 1)
    assert paces((), 2) == (1, 1)
    assert ticks_per_second(None) == 1.0


def test_paces_of_other_ratios_are_close():
    speeds = (1.0, 1.37, 0.91)
    p = paces(speeds)
    for a, b in [(0, 1), (0, 2), (1, 2)]:
        assert abs(p[a] / p[b] - speeds[b] / speeds[a]) < 1e-5


@pytest.mark.parametrize("speeds, n, words", [
    ((1.0, 2.0), 3, "2 speeds for 3 robots"),
    ((1.0, 0.0), 2, "robot 1's speed 0 is not a positive number"),
    ((-1.0, 1.0), 2, "robot 0's speed -1"),
    ((1.0, 1e4), 2, "more than 1000 times faster"),
])
def test_bad_speeds_are_refused(speeds, n, words):
    with pytest.raises(InputError, match=words):
        check_speeds(speeds, n)


def test_tree_costs_are_times():
    """A tree's cost is its pace times (offset + Fig. 3 costs), kept exact
    by every add and removal."""
    gm = load_map("living-room")
    g = build_graph(gm.free)
    t = GraphTables(g)
    rng = random.Random(3)
    root = int(g.vertex_of_cell[gm.default_starts[0]])
    slow = SpanningTree(t, root, offset=5, pace=3)
    unit = SpanningTree(t, root, offset=5)
    for _ in range(60):
        v = rng.choice(sorted(slow.frontier))
        c, d = slow.attach_option(v)
        c1, d1 = unit.attach_option(v)
        assert d == d1 and c - slow.cost == 3 * (c1 - unit.cost)
        slow.add(v, d)
        unit.add(v, d)
        assert slow.cost == c == slow.recompute_cost() == 3 * unit.cost
    for _ in range(20):
        v = rng.choice(sorted(x for x in slow.mask if x != root))
        rem = slow.plan_removal(v)
        if rem is None:
            continue
        assert rem.cost == 3 * unit.plan_removal(v).cost
        slow.apply_removal(rem)
        unit.apply_removal(unit.plan_removal(v))
        assert slow.cost == slow.recompute_cost() == 3 * unit.cost


# -- plans -------------------------------------------------------------------------

@pytest.mark.parametrize("improve", [True, False])
def test_a_fast_robot_takes_about_twice_the_cells(improve):
    """On an open map, a robot at 2 cells/s covers about twice the cells of
    one at 1 cell/s, whichever of the two it is; their times are about
    equal."""
    gm = load_map("random:20x20:0:mega:0")
    starts = random_starts(gm, 2, 0)
    for speeds in [(1.0, 2.0), (2.0, 1.0)]:
        plan = plan_in_process(gm, starts, RunConfig(improve=improve, speeds=speeds)).plan
        cells = [len(r["path"]) for r in plan["robots"]]
        fast, slow = (1, 0) if speeds[1] > speeds[0] else (0, 1)
        assert 1.8 <= cells[fast] / cells[slow] <= 2.2, (speeds, cells)
        times = [c / v for c, v in zip(cells, speeds)]
        assert max(times) / min(times) < 1.1
        assert check_plan(plan).ok


def test_speeds_spread_areas_by_speed_in_a_larger_fleet():
    gm = load_map("random:64x44:0:mega:1")
    starts = random_starts(gm, 10, 1)
    speeds = half_and_half(10)
    plan = plan_in_process(gm, starts, RunConfig(improve=True, speeds=speeds)).plan
    cells = [len(r["path"]) for r in plan["robots"]]
    slow, fast = np.mean(cells[:5]), np.mean(cells[5:])
    assert 1.8 <= fast / slow <= 2.2
    free = int(reachable_cells(gm.free, starts).sum())
    assert plan["metrics"]["mission_time_s"] <= 1.05 * time_lower_bound(free, speeds)


def test_plan_json_records_speeds_and_the_mission_time():
    gm = load_map("office")
    starts = list(gm.default_starts)
    speeds = (1.0, 2.0, 1.5, 0.5)
    res = plan_in_process(gm, starts, RunConfig(improve=True, speeds=speeds))
    plan = res.plan
    assert [r["speed"] for r in plan["robots"]] == list(speeds)
    m = plan["metrics"]
    want = max(len(r["path"]) / r["speed"] for r in plan["robots"])
    assert m["mission_time_s"] == pytest.approx(want, abs=1e-6)
    assert m["makespan"] == max(len(r["path"]) for r in plan["robots"])   # still in cells
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    assert chk.metrics["mission_time_s"] == pytest.approx(m["mission_time_s"], abs=1e-6)
    # the slow robot has the fewest cells, the fast one the most
    cells = [len(r["path"]) for r in plan["robots"]]
    assert cells[3] == min(cells) and cells[1] == max(cells)
    json.dumps(plan)


def test_estimated_costs_stay_in_cells():
    """plan.json's estimated_cost is in cells (the robots' costs are in
    ticks): on an open map each tour is its tree's Fig. 3 cost."""
    gm = load_map("random:30x30:0:mega:2")
    starts = random_starts(gm, 4, 2)
    plan = plan_in_process(gm, starts, RunConfig(speeds=(1.0, 3.0, 1.0, 1.5))).plan
    for r in plan["robots"]:
        assert r["estimated_cost"] == len(r["path"])


def test_default_plans_have_speed_one():
    gm = load_map("living-room")
    plan = plan_in_process(gm, list(gm.default_starts), RunConfig()).plan
    assert all(r["speed"] == 1.0 for r in plan["robots"])
    assert plan["metrics"]["mission_time_s"] == plan["metrics"]["makespan"]


@pytest.mark.parametrize("case", ["office-travel", "office-paper", "random-obstacles"])
def test_equal_speeds_leave_plans_unchanged(case):
    """All speeds 1, or all speeds 2, plan exactly what no speeds plan
    (trees, paths, costs), with the mission time scaled."""
    if case == "office-travel":
        gm = load_map("office")
        starts = docked_starts(gm, 6)
        cfg = RunConfig(improve=True)
    elif case == "office-paper":
        gm = load_map("office")
        starts = random_starts(gm, 6, 2)
        cfg = RunConfig(improve=False)
    else:
        gm = load_map("random:40x40:0.15:unit:3")
        starts = random_starts(gm, 7, 3)
        cfg = RunConfig(improve=True)
    base = plan_in_process(gm, starts, cfg).plan
    n = len(starts)
    for v in (1.0, 2.0):
        cfg_v = RunConfig(**{**cfg.__dict__, "speeds": (v,) * n})
        plan = plan_in_process(gm, starts, cfg_v).plan
        assert robots_only(plan) == robots_only(base)
        assert plan["config"] == base["config"]
        assert plan["metrics"]["mission_time_s"] == pytest.approx(base["metrics"]["makespan"] / v)


def test_docked_mixed_fleet_travels_and_stays_clear():
    """The travel model with speeds: robots walk out of the dock at their
    own paces without meeting (checked in time)."""
    gm = load_map("office")
    starts = docked_starts(gm, 6)
    speeds = (1.0, 2.0) * 3
    plan = plan_in_process(gm, starts, RunConfig(improve=True, speeds=speeds)).plan
    assert plan["config"]["model"] == "travel"
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    assert chk.metrics["coverage_rate"] == 1.0


def test_travel_assignment_is_priced_in_time():
    """Robots go to parts by their payment in time: the largest time is at
    most what the assignment made in cells would take, and less on a docked
    office (a fast robot takes a bigger or a farther part)."""
    gm = load_map("office")
    g = build_graph(gm.free)
    starts = docked_starts(gm, 6)
    pace = paces((1.0, 2.0) * 3)
    cells = choose_entries(g, gm.free, starts)
    timed = choose_entries(g, gm.free, starts, pace=pace)
    assert cells.label == timed.label           # the parts do not depend on speeds
    w = vertex_weights(g)
    lab = np.asarray(cells.label)
    weight = [int(w[lab == j].sum()) for j in range(cells.parts)]

    def worst(e):
        return max(pace[i] * (e.travel[i] + weight[e.part[i]]) for i in range(6)
                   if e.part[i] >= 0)

    assert timed.estimate == worst(timed)
    assert worst(timed) < worst(cells)


def test_shared_mega_cells_with_mixed_speeds():
    """Robots that share a mega cell walk out (lead-ins); at different
    speeds their paths are re-timed so they do not meet."""
    gm = load_map("free")
    for starts in ([(0, 0), (0, 1), (1, 0), (1, 1)], [(4, 4), (4, 5), (5, 4), (5, 5), (10, 10)]):
        for speeds in (tuple(HALF[i % 2] for i in range(len(starts))),
                       tuple(HALF[1 - i % 2] for i in range(len(starts)))):
            for improve in (False, True):
                plan = plan_in_process(gm, starts, RunConfig(improve=improve,
                                                             speeds=speeds)).plan
                chk = check_plan(plan)
                assert chk.ok, (starts, speeds, chk.problems)


# -- what the view tells, in time ----------------------------------------------------

def _mixed_agents(spec: str, n: int, seed: int, **kw):
    from coordinator.inprocess import make_agents
    from stc.roots import assign_roots

    gm = load_map(spec)
    g = build_graph(gm.free)
    speeds = tuple((1.0, 2.0, 1.5, 0.5)[i % 4] for i in range(n))
    return g, make_agents(g, assign_roots(g, random_starts(gm, n, seed)),
                          auctioneer=kw.pop("auctioneer", "round-robin"), speeds=speeds, **kw)


@pytest.mark.parametrize("spec,n,seed", [("random:30x30:0.15:unit:2", 6, 7),
                                         ("random:40x40:0.1:mega:2", 8, 3)])
def test_bids_from_the_view_are_the_trees_own_at_mixed_speeds(spec, n, seed):
    """Where the view tells a bid (plain vertices), it is the robot's own
    tree's, in ticks, all through a run with mixed speeds."""
    _, agents = _mixed_agents(spec, n, seed, max_iter=10 ** 6, concurrent=True)
    assert view_bids_checked(agents, seed) > 50


def test_sleep_oracle_is_exact_at_mixed_speeds():
    """"Surely asleep" is never said of a robot that would hold an auction
    (its cost with a vertex is in its own time)."""
    from agents import agent as agent_mod
    from agents.auctioneer import choose_rule2, rule1_candidates
    from coordinator.inprocess import run_in_memory

    g, agents = _mixed_agents("random:30x30:0.2:unit:9", 8, 2, auctioneer="min-cost",
                              max_iter=10 ** 6)
    view = agents[0].view
    said = [0]
    orig = agent_mod.Agent._take_turn

    def spy(self, k, passes, out):
        for a in agents:
            view._asleep[a.me] = None
            if view.surely_asleep(a.me, k, a.cfg.max_iter, a.alive):
                said[0] += 1
                assert not rule1_candidates(a.tree, view, a.t)[0]
                assert choose_rule2(a.me, a.tree, view, a.t, a.root_vertices, g.pos,
                                    a.alive) is None
        return orig(self, k, passes, out)

    agent_mod.Agent._take_turn = spy
    try:
        run_in_memory(agents)
    finally:
        agent_mod.Agent._take_turn = orig
    assert said[0] > 0


def test_quotes_from_the_view_and_the_floor_at_mixed_speeds():
    """After a run with mixed speeds: each robot's cost is its pace times
    its cells, the view's quote on plain vertices is the tree's own, and the
    top floor is a lower bound on the largest time (the cells over the sum
    of 1 / pace)."""
    from math import ceil

    from agents.improver import plain_quote
    from coordinator.inprocess import run_in_memory

    g, agents = _mixed_agents("random:40x40:0:mega:5", 8, 5, max_iter=600, improve=True)
    reports = run_in_memory(agents)
    view = agents[0].view
    rng = random.Random(1)
    for a in agents:
        tree, me = a.tree, a.me
        fig3 = sum(a.t.cost[v][m] for v, m in tree.mask.items())
        assert tree.cost == tree.recompute_cost() == a.pace[me] * fig3
        assert view.cost[me] == tree.cost == reports[me].cost
        outside = sorted(y for y in view.frontier[me] if view.owner[y] >= 0)
        for _ in range(10):
            gains = (rng.choice(outside),)
            gives = (rng.choice(sorted(view.members[me])),)
            q = plain_quote(view, me, gains, gives)
            exact = a._quote(gains, gives)
            assert q == exact or (not q[0] and not exact[0]), (me, gains, gives, q, exact)
    a = agents[0]
    a.floor = None
    floor = a._top_floor()
    leaf = sum(a.t.leaf_min[v] for v in range(g.size))
    assert floor == ceil(leaf / sum(1 / p for p in a.pace) - 1e-9)
    assert floor <= max(view.cost)
    assert max(view.cost) < 1.05 * floor


# -- timing in ticks ----------------------------------------------------------------

def test_retime_keeps_the_order_in_every_cell():
    """A fast robot behind a slow one in a corridor: one step apart is
    clear in steps, not in time; the re-timed fast robot waits behind."""
    slow = [(0, 1), (0, 2), (0, 3), (0, 4), (0, 5)]
    fast = [(0, 0), (0, 1), (0, 2), (0, 3)]
    pace = (2, 1)
    assert not timed_conflicts([0, 1], [slow, fast], (1, 1))   # fine in steps
    assert timed_conflicts([0, 1], [slow, fast], pace)        # not in time
    (a, b), _ = retime([slow, fast], pace)
    assert a == [list(x) for x in slow]
    assert [tuple(x) for i, x in enumerate(b) if i == 0 or b[i - 1] != x] == fast
    assert not timed_conflicts([0, 1], [a, b], pace)
    # the fast robot enters each cell once the slow one has left it
    assert len(b) == 7


def test_retime_moves_the_travel_with_the_waits():
    slow = [(0, 1), (0, 2), (0, 3), (1, 3)]
    fast = [(0, 0), (0, 1), (0, 2), (0, 3)]
    (a, b), travel = retime([slow, fast], (2, 1), [0, 3])
    assert travel[0] == 0 and tuple(b[travel[1]]) == (0, 3) and tuple(b[travel[1] - 1]) == (0, 2)


def test_timed_conflicts_see_parking_and_swaps():
    # robot 1 comes through robot 0's last cell after robot 0 has parked there
    assert timed_conflicts([0, 1], [[(0, 0)], [(1, 0), (0, 0), (0, 1)]], (1, 1))
    # a swap at one tick
    assert timed_conflicts([0, 1], [[(0, 0), (0, 1)], [(0, 1), (0, 0)]], (1, 1))
    # the same two cells, at different times: fine
    assert not timed_conflicts([0, 1], [[(0, 0), (1, 0)], [(0, 2), (0, 1), (0, 1), (0, 0)]],
                               (1, 1))


def test_mission_time_and_lower_bound():
    assert mission_time([[(0, 0)] * 10, [(1, 1)] * 30], (1.0, 2.0)) == 15.0
    assert mission_time([[(0, 0)] * 10, []], None) == 10.0
    assert time_lower_bound(300, (1.0, 2.0)) == 100.0


# -- the checker ------------------------------------------------------------------------

def _mixed_plan():
    gm = load_map("random:20x20:0:mega:4")
    starts = random_starts(gm, 3, 4)
    return plan_in_process(gm, starts, RunConfig(speeds=(1.0, 2.0, 0.5))).plan


@pytest.mark.parametrize("bad", [0, -1.0, "fast", None, True])
def test_checker_refuses_bad_speeds(bad):
    plan = _mixed_plan()
    assert check_plan(plan).ok
    plan["robots"][1]["speed"] = bad
    chk = check_plan(plan)
    assert not chk.ok and any("speed" in p for p in chk.problems), chk.problems


def test_checker_refuses_a_wrong_mission_time():
    plan = _mixed_plan()
    plan["metrics"]["mission_time_s"] += 1.0
    chk = check_plan(plan)
    assert not chk.ok and any("mission_time_s" in p for p in chk.problems)


def test_checker_checks_collisions_in_time():
    """Two paths that never meet in steps meet when one robot is twice as
    fast: the checker sees it only with the speeds."""
    grid = ["......", "......"]
    plan = {"format": "astc-plan/1",
            "map": {"name": "t", "rows": 2, "cols": 6, "grid": grid},
            "robots": [
                {"id": 0, "start": [0, 1], "alive": True, "tree": [],
                 "path": [[0, 1], [0, 2], [0, 3], [0, 4], [0, 5], [1, 5]], "speed": 1.0},
                {"id": 1, "start": [0, 0], "alive": True, "tree": [],
                 "path": [[0, 0], [0, 1], [0, 2], [1, 2], [1, 1], [1, 0], [1, 1], [1, 2],
                          [1, 3], [1, 4]],
                 "speed": 1.0}],
            "metrics": {}}
    assert check_plan(plan).ok                      # one step behind: fine at one speed
    plan["robots"][1]["speed"] = 2.0
    chk = check_plan(plan)
    assert not chk.ok and any("both in" in p for p in chk.problems), chk.problems
    plan["robots"][1]["speed"] = 0.5                 # slower behind: fine
    assert check_plan(plan).ok


# -- the run spec and the CLI --------------------------------------------------------------

def _spec(**kw) -> RunSpec:
    return RunSpec(run="r", map_name="m", grid=("....", "...."), starts=((0, 0), (1, 3)),
                   auctioneer="round-robin", max_iter=10, batch=64, **kw)


def test_run_spec_carries_speeds():
    assert decode_spec(encode_spec(_spec(speeds=(1.0, 2.5)))).speeds == (1.0, 2.5)
    assert decode_spec(encode_spec(_spec())).speeds == ()
    for bad in [(1.0,), (1.0, 0.0), (1.0, -2.0)]:
        with pytest.raises(DecodeError, match="speeds"):
            decode_spec(encode_spec(_spec(speeds=bad)))


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args, words", [
    (["--speeds", "1,2,3"], "--speeds: 3 speeds for 4 robots"),
    (["--speeds", "1,2,0,1"], "must be positive: '0'"),
    (["--speeds", "1,-2,1,1"], "must be positive: '-2'"),
    (["--speeds", "1,x,1,1"], "not a number: 'x'"),
    (["--speed", "0"], "must be positive"),
    (["--speed", "inf"], "argument --speed: must be finite: 'inf'"),   # (a trial: it named --speeds)
    (["--speed", "2", "--speeds", "1,1,1,1"], "either --speeds or --speed"),
])
def test_cli_refuses_bad_speeds(args, words):
    p = cli("run", "--map", "office", "--in-process", "--quiet", *args)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], p.stderr


def test_cli_refuses_a_mission_of_speeds_it_cannot_clock(tmp_path):
    """A mixed fleet's mission runs on one clock of ticks (stc.speeds.mission_clock):
    speeds of awkward ratios (1 and 1.01: 45045 ticks per cell) are refused before
    anything starts, in one line; simple ones are run (tests/test_mixed_missions.py)."""
    p = cli("run", "--map", "office", "--execute", "--out", str(tmp_path / "o"),
            "--speeds", "1,1.01,1,1")
    assert p.returncode == 2, p.stderr
    assert "ticks per cell" in p.stderr and "1.01" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_cli_plans_with_speeds(tmp_path):
    out = tmp_path / "o"
    p = cli("run", "--map", "random:20x20:0:mega:1", "--robots", "4", "--seed", "1",
            "--in-process", "--speeds", "1,1,2,2", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "mission time (s)" in p.stdout and "speed-weighted LB (s)" in p.stdout
    plan = json.loads((out / "plan.json").read_text())
    assert [r["speed"] for r in plan["robots"]] == [1.0, 1.0, 2.0, 2.0]
    p = cli("check", str(out / "plan.json"))
    assert p.returncode == 0 and "mission time" in p.stdout, p.stderr
    out2 = tmp_path / "o2"
    p = cli("run", "--map", "random:20x20:0:mega:1", "--robots", "4", "--seed", "1",
            "--in-process", "--speed", "2", "--out", str(out2), "--quiet")
    assert p.returncode == 0, p.stderr
    plan2 = json.loads((out2 / "plan.json").read_text())
    assert plan2["metrics"]["mission_time_s"] == plan2["metrics"]["makespan"] / 2
    bad = copy.deepcopy(plan)
    bad["robots"][0]["speed"] = -1
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    p = cli("check", str(tmp_path / "bad.json"))
    assert p.returncode == 1 and "speed" in p.stderr


# -- over Zenoh ---------------------------------------------------------------------------

@pytest.mark.parametrize("case", ["start", "travel"])
async def test_zenoh_plan_with_speeds_equals_in_process(case):
    from test_swarm import assert_same_plan, zrun

    if case == "start":
        gm = load_map("random:40x40:0.1:mega:2")
        starts = random_starts(gm, 6, 2)
    else:
        gm = load_map("office")
        starts = docked_starts(gm, 6)
    cfg = RunConfig(improve=True, speeds=(1.0, 2.0, 1.0, 2.0, 0.5, 1.5))
    ref = plan_in_process(gm, starts, cfg).plan
    assert ref["config"]["model"] == case
    res = await zrun(gm, starts, cfg)
    assert_same_plan(res.plan, ref)
    assert [r["speed"] for r in res.plan["robots"]] == list(cfg.speeds)
    assert check_plan(res.plan).ok


def test_paces_go_by_the_speeds_ratios_not_their_size():
    """(A new user's trial: 80 and 160 cells/s gave paces 9009 and 4504, and a
    mission refused them as awkward.)"""
    from stc.speeds import mission_paces, paces, ticks_per_second

    for slow in (1.0, 40.0, 80.0, 25.0, 0.5):
        assert paces((slow, 2 * slow)) == (2, 1)
        assert mission_paces((slow, 2 * slow, slow)) == (2, 1, 2)
        assert ticks_per_second((slow, 2 * slow)) == pytest.approx(2 * slow)
    assert paces((3.0, 3.0)) == (1, 1) and ticks_per_second((3.0, 3.0)) == pytest.approx(3.0)


def test_cli_refuses_a_mission_faster_than_its_timeline_can_tell(tmp_path):
    p = cli("run", "--map", "office", "--execute", "--out", str(tmp_path / "o"),
            "--speed", "1e9")
    assert p.returncode == 2, p.stderr
    assert "whole milliseconds" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
