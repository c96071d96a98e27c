"""Issue 15's ``--return``: every path ends at its robot's start, the way home
timed and counted; without it, plans are as they were."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import grid

from cli import main
from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from stc.checker import check_plan
from stc.entries import CellGraph, choose_entries
from stc.graph import build_graph
from stc.maps import docked_starts, load_map
from stc.timing import Reservations, _walk_to, time_paths, time_round_trips, walk_home

WAREHOUSE = Path(__file__).resolve().parent.parent / "benchmarks" / "maps" / "warehouse.map"


def _docked(spec, n, dock=None):
    gm = load_map(spec)
    return gm, docked_starts(gm, n, dock)


def _paths(plan):
    return [[tuple(x) for x in r["path"]] for r in plan["robots"]]


def _assert_round_trips(plan):
    """Every live path ends at its start; its last ``home`` steps lead there
    from the tour's last cell, and the makespan is the longest whole path."""
    assert plan["config"]["return"] is True
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    assert chk.metrics["coverage_rate"] == 1.0
    for rob in plan["robots"]:
        path = [tuple(x) for x in rob["path"]]
        assert path[0] == path[-1] == tuple(rob["start"])
        assert 0 <= rob["home"] < len(path)
    assert plan["metrics"]["makespan"] == max(len(r["path"]) for r in plan["robots"])


# -- plans ----------------------------------------------------------------------------

@pytest.mark.parametrize("travel", ["auto", "always"])
def test_docked_office_comes_back_and_counts_the_way_home(travel):
    gm, starts = _docked("office", 6)
    plan = plan_in_process(gm, starts, RunConfig(improve=True, travel=travel,
                                                 return_home=True)).plan
    _assert_round_trips(plan)
    assert plan["config"]["model"] == "travel"
    robots = plan["robots"]
    # the robots that walked out to their areas walk back
    assert all(r["home"] > 0 for r in robots if r["travel"] > 0)
    assert sum(r["home"] for r in robots) > 0
    # without the way home the longest path would be shorter: it is counted
    assert plan["metrics"]["makespan"] > max(len(r["path"]) - r["home"] for r in robots)
    # the way home is a walk: moves to neighbours or waits, never a jump
    g = build_graph(gm.free)
    for r in robots:
        tail = [tuple(x) for x in r["path"][len(r["path"]) - 1 - r["home"]:]]
        assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in zip(tail, tail[1:]))
        own = {x for e in r["tree"] for v in e for x in g.unit_cells(g.vertex_by_name(v))}
        assert tail[0] in own      # it leaves from its own area


def test_without_return_the_travel_plans_are_as_before():
    """The travel model's paths without --return hash as they did before
    --return existed (made on main's commit ae376e0, before the merge), and
    say nothing of a way home."""
    want = {"office": (270, "f065fcded1dcfbc4"), "warehouse": (214, "897dad6dc52c56be")}
    for name, (spec, n, dock) in {"office": ("office", 6, None),
                                  "warehouse": (str(WAREHOUSE), 10, (32, 6))}.items():
        gm, starts = _docked(spec, n, dock)
        # (in rounds, as then: the travel model's auction is one at a time by default now)
        plan = plan_in_process(gm, starts, RunConfig(improve=True, travel="always",
                                                     concurrent=True)).plan
        paths = [r["path"] for r in plan["robots"]]
        got = (plan["metrics"]["makespan"],
               hashlib.sha256(json.dumps(paths).encode()).hexdigest()[:16])
        assert got == want[name], name
        assert "return" not in plan["config"] and not any("home" in r for r in plan["robots"])


def test_the_start_model_walks_its_lead_ins_back():
    """Two robots in one mega cell (the paper's model): one walks out to its
    area first (a lead-in through the other's cells), and with --return walks
    it back; the others only take their closed tour's last step home."""
    gm = load_map("office")
    s0 = gm.default_starts[0]
    twin = next((s0[0] + dr, s0[1] + dc) for dr in (0, 1, -1) for dc in (0, 1, -1)
                if (dr or dc) and (s0[0] + dr) // 2 == s0[0] // 2
                and (s0[1] + dc) // 2 == s0[1] // 2 and gm.free[s0[0] + dr, s0[1] + dc])
    starts = list(gm.default_starts) + [twin]
    plain = plan_in_process(gm, starts, RunConfig(improve=True, travel="never")).plan
    back = plan_in_process(gm, starts, RunConfig(improve=True, travel="never",
                                                 return_home=True)).plan
    _assert_round_trips(back)
    assert back["config"]["model"] == "start"
    for a, b, rob in zip(_paths(plain), _paths(back), back["robots"]):
        assert b[:len(a)] == a                 # the same path, then the way home
        assert rob["home"] == len(b) - len(a)
    homes = [r["home"] for r in back["robots"]]
    # robot 0 keeps the shared vertex: the twin walks out (its lead-in) and
    # back; the others only take their closed tour's last step
    assert homes[:4] == [1, 1, 1, 1] and homes[4] >= 2
    assert back["robots"][4]["path"][-2:] == [list(x) for x in plain["robots"][4]["path"][1::-1]]


def test_return_with_the_paper_mode_keeps_the_papers_plan_and_adds_the_way_home():
    gm = load_map("bar-maze")
    starts = list(gm.default_starts)
    paper = plan_in_process(gm, starts, RunConfig()).plan
    back = plan_in_process(gm, starts, RunConfig(return_home=True)).plan
    _assert_round_trips(back)
    for a, b in zip(_paths(paper), _paths(back)):
        assert b[:len(a)] == a and len(b) - len(a) <= 1   # the closed tour's last move
    assert back["metrics"]["makespan"] == paper["metrics"]["makespan"] + 1


# -- timing ---------------------------------------------------------------------------

ROOMS = """
........#........
........#........
........#........
.................
........#........
........#........
........#........
"""


def test_round_trips_on_two_rooms_keep_clear_and_end_at_the_starts():
    """Three robots docked in the left room cover the right one (each a
    column band) and come back through the one-cell door."""
    free = grid(ROOMS)
    starts = [(2, 1), (3, 2), (4, 1)]
    bands = [(9, 11), (11, 14), (14, 17)]
    tours = []
    for c0, c1 in bands:      # a boustrophedon over the band, closed by the way back
        cells = [(r, c) for c in range(c0, c1) for r in (range(7) if (c - c0) % 2 == 0
                                                            else range(6, -1, -1))]
        tours.append(cells + cells[-2:0:-1])
    paths, pre, post = time_round_trips(free, starts, tours)
    for s, p, k, b, t in zip(starts, paths, pre, post, tours):
        assert p[0] == p[-1] == s
        assert set(p[k:len(p) - b]) == set(t)          # the tour covers its band...
        assert set(p[k:len(p) - b]) <= set(t)          # ...and stays in it
    # no two robots in one cell at one step, none swaps, none enters a parked one
    T = max(len(p) for p in paths)
    for t in range(T):
        at = [p[min(t, len(p) - 1)] for p in paths]
        assert len(set(at)) == len(at), t
    for t in range(1, T):
        moves = {(p[min(t - 1, len(p) - 1)], p[min(t, len(p) - 1)]) for p in paths}
        assert not any((b, a) in moves for a, b in moves if a != b)
    # one way only (no --return): the same tours, shorter paths
    one, _ = time_paths(free, starts, tours)
    assert max(len(p) for p in one) < T


def test_the_walk_home_waits_until_the_goal_is_clear():
    """Another robot passes the goal late: the walk arrives after it."""
    free = np.ones((1, 6), dtype=bool)
    cg = CellGraph(free)
    res = Reservations()
    res.add(1, [(0, 5)] * 10 + [(0, 4), (0, 3), (0, 2)] + [(0, 3), (0, 4), (0, 5)])
    h = np.abs(np.arange(6) - 2)
    got = _walk_to(cg, res, (0, 0), 0, (0, 2), h, set(), 10_000, 50)
    assert got is not None and got[0] == (0, 0) and got[-1] == (0, 2)
    assert len(got) - 1 > 12                  # after robot 1 was at (0, 2) (step 12)
    for t, x in enumerate(got):
        assert not res.busy(t, x)


def test_walk_home_refuses_a_start_that_is_parked_on_for_good():
    free = np.ones((1, 3), dtype=bool)
    # robot 1 ends (and parks) on robot 0's start, and robot 0 cannot pass it
    with pytest.raises(Exception, match="no way back"):
        walk_home(free, [(0, 0), (0, 2)], [[(0, 0), (0, 1), (0, 2)], [(0, 2), (0, 1), (0, 0)]])


@pytest.mark.parametrize("spec,n,dock", [("office", 6, None), (str(WAREHOUSE), 10, (32, 6))])
def test_entries_with_the_way_home_pay_every_walk_twice(spec, n, dock):
    from stc.entries import vertex_weights

    gm, starts = _docked(spec, n, dock)
    g = build_graph(gm.free)
    w = vertex_weights(g)
    for home in (False, True):
        e = choose_entries(g, gm.free, starts, home=home)
        assert e.home is home
        label = np.asarray(e.label)
        part_w = [int(w[label == j].sum()) for j in range(e.parts)]
        got = [(t, part_w[j]) for t, j in zip(e.travel, e.part) if j >= 0]
        # the offset is the walk, twice with the way home; the estimate is
        # the largest offset + part weight, the one-way figure with one walk
        assert e.estimate == max(t + pw for t, pw in got)
        if home:
            assert all(t % 2 == 0 for t in e.travel) and any(e.travel)
            assert e.one_way == max(t // 2 + pw for t, pw in got) <= e.estimate
        else:
            assert e.one_way == e.estimate


# -- the checker and the command line -------------------------------------------------

def _tiny(p1, ret=True, home0=3):
    """2x4 free map: robot 0 walks from the left mega cell to the right one,
    covers it and walks back (``home0`` steps); robot 1 covers the left one
    along ``p1``."""
    p0 = [[0, 0], [0, 1], [0, 2], [0, 3], [1, 3], [1, 2], [0, 2], [0, 1], [0, 0]]
    plan = {"format": "astc-plan/1",
            "map": {"name": "tiny", "rows": 2, "cols": 4, "grid": ["....", "...."]},
            "robots": [{"id": 0, "start": [0, 0], "alive": True, "tree": [], "path": p0,
                        "travel": 2, "entry": [0, 1], "tour_start": [0, 1]},
                       {"id": 1, "start": [1, 0], "alive": True, "tree": [], "path": p1}],
            "metrics": {}, "config": {"return": True} if ret else {}}
    if home0 is not None:
        plan["robots"][0]["home"] = home0
    return plan


HOME1 = [[1, 0], [1, 1], [0, 1], [0, 0], [1, 0]]      # robot 1 ends at its start
AWAY1 = [[1, 0], [1, 1], [0, 1], [0, 0], [1, 0], [1, 1]]


def test_checker_wants_every_path_home_when_the_plan_returns():
    assert check_plan(_tiny(HOME1)).ok, check_plan(_tiny(HOME1)).problems
    assert check_plan(_tiny(HOME1, ret=False)).ok
    away = check_plan(_tiny(AWAY1)).problems
    assert away == ["robot 1: the plan returns, but its path ends at [1, 1], not at its start "
                    "[1, 0]"]
    assert check_plan(_tiny(AWAY1, ret=False)).ok          # no return asked: fine
    # without ``home`` the way back through robot 1's cells leaves robot 0's own cells
    assert any("robot 0: after its travel it leaves its own cells, e.g. at [0, 1]" in x
               for x in check_plan(_tiny(HOME1, home0=None)).problems)
    assert any("home 9 is not a step" in x for x in check_plan(_tiny(HOME1, home0=9)).problems)


def test_cli_return_writes_a_plan_that_comes_back(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["run", "--map", "office", "--robots", "4", "--seed", "2", "--in-process",
               "--return", "--out", str(out), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    plan = json.loads((out / "plan.json").read_text())
    _assert_round_trips(plan)
    assert main(["check", str(out / "plan.json"), "--quiet"]) == 0
    rc = main(["run", "--map", "office", "--robots", "4", "--seed", "2", "--in-process",
               "--out", str(tmp_path / "p"), "--quiet"])
    plain = json.loads((tmp_path / "p" / "plan.json").read_text())
    assert rc == 0 and "return" not in plain["config"]
    assert plan["metrics"]["makespan"] > plain["metrics"]["makespan"] or any(
        tuple(r["path"][-1]) != tuple(r["start"]) for r in plain["robots"])


@pytest.mark.parametrize("extra,words", [
    (["--speeds", "1,2,1,1", "--in-process"], "--return: the walks home are timed at one speed"),
    (["--execute"], "--return: not with --execute yet"),   # (refused before any process starts)
])
def test_cli_refuses_return_where_it_is_not_built(tmp_path, capsys, extra, words):
    """--return with mixed speeds or with a mission: one line, exit 2, nothing written."""
    out = tmp_path / "o"
    rc = main(["run", "--map", "office", "--robots", "4", "--return",
               "--out", str(out), "--quiet", *extra])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_return_with_one_speed_for_all_comes_back(capsys):
    """--speed V (every robot alike) works with --return: the paths are the
    same steps, the mission time is the makespan over V."""
    gm, starts = _docked("office", 4)
    plan = plan_in_process(gm, starts, RunConfig(improve=True, return_home=True,
                                                 speeds=(2.0,) * 4)).plan
    _assert_round_trips(plan)
    assert plan["metrics"]["mission_time_s"] == pytest.approx(plan["metrics"]["makespan"] / 2,
                                                              rel=0.01)


def test_a_boxed_in_dock_is_refused_once_the_walks_home_used_their_budget(monkeypatch):
    # (a new user's trial: 20 robots, up to four to a mega cell, --travel
    # always --return: the walks home were searched for more than 10 minutes)
    from stc import timing
    from stc.errors import InputError
    from stc.maps import load_map

    gm = load_map("random:64x64:0.31:mega:3")
    starts = [(0, 0), (1, 0), (0, 1), (1, 1), (0, 2), (1, 2), (0, 3), (2, 2), (1, 3), (3, 2),
              (2, 3), (3, 3), (2, 4), (3, 4)]
    spent = []
    real = timing._walk_to_from

    def counted(*a, **k):
        left = a[-1] if len(a) > 10 else k.get("left")
        before = left[0] if left is not None else None
        out = real(*a, **k)
        if left is not None:
            spent.append(before - left[0])
        return out

    monkeypatch.setattr(timing, "HOME_STATES_PER_TIMING", 100_000)
    monkeypatch.setattr(timing, "_walk_to_from", counted)
    with pytest.raises(InputError, match="finds no way to its area and back"):
        plan_in_process(gm, starts, RunConfig(improve=True, travel="always", return_home=True))
    # (a search stops within one expansion, 5 states, of what was left)
    assert spent and sum(spent) <= 100_000 + 5 * len(spent)
