"""The plan checker (``stc.checker.check_plan``): it passes real plans and
catches each kind of broken plan with a message that says what is wrong.

The broken plans are mutated copies of a real plan (living-room, default
starts) or small hand-made plans whose every step is known.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from stc.checker import check_plan
from stc.graph import build_graph
from stc.grid import GridMap
from stc.maps import load_map
from helpers import reach_cells

TOL = 1e-6
METRIC_KEYS = ("makespan", "lower_bound", "coverage_rate", "repeated_coverage", "bias_ratio")


# -- helpers ---------------------------------------------------------------

def free_of(plan: dict) -> np.ndarray:
    return np.array([[ch == "." for ch in row] for row in plan["map"]["grid"]], dtype=bool)


def own_metrics(plan: dict) -> dict[str, float]:
    """The section 4 metrics from the paths, written out independently."""
    alive = [r for r in plan["robots"] if r["alive"]]
    paths = [[tuple(x) for x in r["path"]] for r in alive]
    reach = reach_cells(free_of(plan), [r["start"] for r in alive])
    lengths = [len(p) for p in paths]
    makespan = max(lengths)
    covered = {x for p in paths for x in p}
    total = sum(lengths)
    est = max(r["estimated_cost"] for r in alive)
    return {
        "makespan": makespan,
        "lower_bound": len(reach) / len(alive),
        "coverage_rate": len(covered & reach) / len(reach),
        "repeated_coverage": (total - len(covered)) / total,
        "bias_ratio": (est - makespan) / makespan,
    }


def has(problems: list[str], *words: str) -> bool:
    return any(all(w in p for w in words) for p in problems)


def tree_vertices(g, rob: dict) -> set[int]:
    return {g.vertex_by_name(n) for e in rob["tree"] for n in e}


@pytest.fixture(scope="module")
def base() -> dict:
    gm = load_map("living-room")
    res = plan_in_process(gm, list(gm.default_starts), RunConfig())
    return res.plan


@pytest.fixture
def plan(base) -> dict:
    return copy.deepcopy(base)


@pytest.fixture(scope="module")
def graph(base):
    return build_graph(free_of(base))


# -- valid plans -------------------------------------------------------------

def test_real_plan_passes(plan):
    res = check_plan(plan)
    assert res.ok, res.problems
    assert res.problems == []


def test_checker_metrics_equal_plan_metrics(plan):
    res = check_plan(plan)
    for key in METRIC_KEYS:
        assert abs(res.metrics[key] - plan["metrics"][key]) <= TOL, key


def test_checker_metrics_equal_independent_metrics(plan):
    res = check_plan(plan)
    mine = own_metrics(plan)
    for key in METRIC_KEYS:
        assert abs(res.metrics[key] - mine[key]) <= TOL, (key, res.metrics[key], mine[key])
    # living-room has 303 free cells, all reachable from the default starts
    assert int(free_of(plan).sum()) == 303
    assert abs(res.metrics["lower_bound"] - 303 / 2) <= TOL
    assert res.metrics["coverage_rate"] == 1.0


# -- path defects ------------------------------------------------------------

def test_jump_is_caught(plan):
    path = plan["robots"][0]["path"]
    k = len(path) // 2
    a, b = path[k - 1], path[k + 1]
    del path[k]
    res = check_plan(plan)
    assert not res.ok
    assert has(res.problems, "robot 0", "jump", f"from {a} to {b}", f"step {k}"), res.problems


def _excursion(plan: dict, rid: int, target_ok) -> tuple[int, list[int]]:
    """Insert a step out to a neighbour cell chosen by target_ok and back; returns (step, cell)."""
    path = plan["robots"][rid]["path"]
    rows, cols = plan["map"]["rows"], plan["map"]["cols"]
    for t in range(len(path)):
        r, c = path[t]
        for y in ([r - 1, c], [r, c + 1], [r + 1, c], [r, c - 1]):
            if target_ok(y, rows, cols):
                path[t + 1:t + 1] = [y, [r, c]]
                return t + 1, y
    raise AssertionError("no suitable neighbour on the path")


def _onto_obstacle(plan: dict):
    free = free_of(plan)

    def blocked(y, rows, cols):
        return 0 <= y[0] < rows and 0 <= y[1] < cols and not free[y[0], y[1]]

    return blocked


def _off_the_map(plan: dict):
    def off(y, rows, cols):
        return not (0 <= y[0] < rows and 0 <= y[1] < cols)

    return off


@pytest.mark.parametrize("rid, target, word", [
    pytest.param(0, _onto_obstacle, "obstacle", id="obstacle"),
    pytest.param(1, _off_the_map, "off the map", id="off-the-map"),
])
def test_step_onto_obstacle_or_off_the_map_is_caught(plan, rid, target, word):
    t, cell = _excursion(plan, rid, target(plan))
    res = check_plan(plan)
    assert not res.ok
    assert has(res.problems, f"robot {rid}", f"step {t}", f"{cell}", word), res.problems
    # the detour is made of 4-neighbour moves: it must not be reported as a jump
    assert not has(res.problems, "jump"), res.problems


def test_obstacle_in_the_grid_under_a_path_is_caught(plan):
    path = plan["robots"][1]["path"]
    t = len(path) // 3
    r, c = path[t]
    row = plan["map"]["grid"][r]
    plan["map"]["grid"][r] = row[:c] + "#" + row[c + 1:]
    res = check_plan(plan)
    assert has(res.problems, "robot 1", f"step {t}", f"{[r, c]}", "obstacle"), res.problems


def test_missed_cells_are_caught(plan):
    rob = plan["robots"][0]
    k = 5
    dropped = {tuple(x) for x in rob["path"][-k:]}
    rob["path"] = rob["path"][:-k]
    still = {tuple(x) for r in plan["robots"] for x in r["path"]}
    missed = dropped - still
    assert missed, "test set-up: the dropped cells are all visited elsewhere"
    plan["metrics"] = {}  # only the coverage is at issue here
    res = check_plan(plan)
    assert not res.ok
    assert has(res.problems, f"{len(missed)} reachable free cells not covered"), res.problems
    assert not has(res.problems, "jump"), res.problems
    assert res.metrics["coverage_rate"] == pytest.approx(1 - len(missed) / 303, abs=TOL)


def test_path_not_starting_at_start_is_caught(plan):
    rob = plan["robots"][0]
    path = rob["path"]
    # the tour is closed, so a rotation is still a continuous path over the same cells
    assert abs(path[-1][0] - path[0][0]) + abs(path[-1][1] - path[0][1]) == 1
    rob["path"] = path[1:] + path[:1]
    res = check_plan(plan)
    assert has(res.problems, "robot 0", f"path starts at {path[1]}",
               f"not at its start {rob['start']}"), res.problems
    assert not has(res.problems, "jump"), res.problems
    assert not has(res.problems, "not covered"), res.problems


def test_alive_robot_without_path_is_caught(plan):
    plan["robots"][1]["path"] = []
    res = check_plan(plan)
    assert has(res.problems, "robot 1", "alive but has no path"), res.problems


def test_dead_robot_with_path_is_caught(plan):
    plan["robots"][1]["alive"] = False
    res = check_plan(plan)
    assert not res.ok
    assert has(res.problems, "robot 1", "dead but has a path"), res.problems
    assert has(res.problems, "robot 1", "dead but owns a tree"), res.problems


def test_dead_robot_done_right_leaves_its_area_to_the_others(plan):
    # A properly dead robot (no path, no tree) does not make its cells reachable
    # by itself; here the other robot's area is connected to it, so they are missed.
    rob = plan["robots"][1]
    own = {tuple(x) for x in rob["path"]} - {tuple(x) for x in plan["robots"][0]["path"]}
    rob.update(alive=False, path=[], tree=[])
    plan["metrics"] = {}
    res = check_plan(plan)
    assert has(res.problems, f"{len(own)} reachable free cells not covered"), res.problems
    assert not has(res.problems, "robot 1"), res.problems
    assert res.metrics["lower_bound"] == pytest.approx(303.0, abs=TOL)


def test_wrong_format_is_caught(plan):
    plan["format"] = "astc-plan/0"
    res = check_plan(plan)
    assert not res.ok
    assert has(res.problems, "format", "astc-plan/1"), res.problems


def test_grid_of_wrong_size_is_caught(plan):
    plan["map"]["rows"] += 1
    res = check_plan(plan)
    assert has(res.problems, "bad map"), res.problems


# -- metric defects ----------------------------------------------------------

def test_makespan_plus_one_is_caught(plan):
    true = plan["metrics"]["makespan"]
    plan["metrics"]["makespan"] = true + 1
    res = check_plan(plan)
    assert res.problems == [f"metric makespan is {true + 1} in the plan but {true} from the paths"]


@pytest.mark.parametrize("key", ["lower_bound", "coverage_rate", "repeated_coverage", "bias_ratio"])
def test_wrong_float_metric_is_caught(plan, key):
    plan["metrics"][key] += 1e-3
    res = check_plan(plan)
    assert len(res.problems) == 1 and has(res.problems, f"metric {key}"), res.problems


@pytest.mark.parametrize("key", METRIC_KEYS[1:])
def test_metric_rounding_within_tolerance_passes(plan, key):
    plan["metrics"][key] += 1e-8
    assert check_plan(plan).ok


# -- tree defects ------------------------------------------------------------

def _degrees(g, rob) -> dict[int, int]:
    deg: dict[int, int] = {}
    for a, b in rob["tree"]:
        for n in (a, b):
            v = g.vertex_by_name(n)
            deg[v] = deg.get(v, 0) + 1
    return deg


def test_overlapping_trees_are_caught(plan, graph):
    g = graph
    r0, r1 = plan["robots"]
    mine, theirs = tree_vertices(g, r0), tree_vertices(g, r1)
    assert not mine & theirs
    edge = next(((a, int(b)) for a in sorted(mine) for b in g.nbr[a] if int(b) in theirs), None)
    assert edge is not None, "test set-up: the two trees do not touch"
    a, b = edge
    r0["tree"].append([g.name(a), g.name(b)])  # still a connected tree, but b is robot 1's
    res = check_plan(plan)
    assert res.problems == [f"robots 0 and 1 both hold vertex {g.name(b)}"], res.problems


def test_disconnected_tree_is_caught(plan, graph):
    g = graph
    rob = plan["robots"][0]
    deg = _degrees(g, rob)
    k = next(i for i, (a, b) in enumerate(rob["tree"])
             if deg[g.vertex_by_name(a)] > 1 and deg[g.vertex_by_name(b)] > 1)
    del rob["tree"][k]
    res = check_plan(plan)
    assert has(res.problems, "robot 0", "tree is not connected"), res.problems
    assert has(res.problems, "robot 0", "not a tree"), res.problems


def test_non_edge_in_tree_is_caught(plan, graph):
    g = graph
    rob = plan["robots"][0]
    deg = _degrees(g, rob)
    verts = tree_vertices(g, rob)
    # re-hang a leaf on a vertex of the same tree it is not adjacent to
    k, leaf, other = next(
        (i, leaf, x)
        for i, (a, b) in enumerate(rob["tree"])
        for leaf, other_end in ((g.vertex_by_name(a), g.vertex_by_name(b)),
                                (g.vertex_by_name(b), g.vertex_by_name(a)))
        if deg[leaf] == 1
        for x in sorted(verts)
        if x not in (leaf, other_end) and x not in {int(u) for u in g.nbr[leaf]})
    rob["tree"][k] = [g.name(other), g.name(leaf)]
    res = check_plan(plan)
    assert res.problems == [f"robot 0: tree edge {g.name(other)}-{g.name(leaf)} is not an STC edge"], \
        res.problems


def test_cycle_in_tree_is_caught(plan, graph):
    g = graph
    rob = plan["robots"][0]
    verts = tree_vertices(g, rob)
    present = {frozenset((g.vertex_by_name(a), g.vertex_by_name(b))) for a, b in rob["tree"]}
    a, b = next((a, int(b)) for a in sorted(verts) for b in g.nbr[a]
                if int(b) in verts and frozenset((a, int(b))) not in present)
    rob["tree"].append([g.name(a), g.name(b)])
    res = check_plan(plan)
    assert len(res.problems) == 1 and has(res.problems, "robot 0", "not a tree"), res.problems


def test_unknown_tree_vertex_is_caught(plan):
    plan["robots"][1]["tree"].append([[0, 0], [99, 99]])
    res = check_plan(plan)
    assert has(res.problems, "robot 1", "bad tree vertex"), res.problems


# -- hand-made two-robot plans (2x4 grid, all free) ---------------------------

def hand_plan(path0, path1, est=(4.0, 4.0)) -> dict:
    """A 2x4 all-free map, two robots, no trees; metrics worked out here."""
    paths = [path0, path1]
    lengths = [len(p) for p in paths]
    covered = len({tuple(x) for p in paths for x in p})
    makespan = max(lengths)
    return {
        "format": "astc-plan/1",
        "map": {"name": "hand", "rows": 2, "cols": 4, "grid": ["....", "...."],
                "resolution_m": None, "origin_m": None},
        "robots": [{"id": i, "start": list(p[0]), "alive": True, "tree": [],
                    "estimated_cost": est[i], "path": [list(x) for x in p]}
                   for i, p in enumerate(paths)],
        "metrics": {"makespan": makespan, "lower_bound": 8 / 2, "coverage_rate": covered / 8,
                    "repeated_coverage": (sum(lengths) - covered) / sum(lengths),
                    "bias_ratio": (max(est) - makespan) / makespan},
        "config": {"auctioneer": "round-robin", "max_iter": 3, "seed": None,
                   "transport": "in-process"},
    }


def test_hand_made_valid_plan_passes():
    plan = hand_plan([(0, 0), (0, 1), (1, 1), (1, 0)], [(0, 2), (0, 3), (1, 3), (1, 2)])
    res = check_plan(plan)
    assert res.ok, res.problems
    assert res.metrics["makespan"] == 4
    assert res.metrics["repeated_coverage"] == 0.0
    assert res.metrics["coverage_rate"] == 1.0


def test_hand_made_same_edge_in_two_trees_is_caught():
    plan = hand_plan([(0, 0), (0, 1), (1, 1), (1, 0)], [(0, 2), (0, 3), (1, 3), (1, 2)])
    # 2x4: two mega cells [0,0] and [0,1] joined by one STC edge
    plan["robots"][0]["tree"] = [[[0, 0], [0, 1]]]
    plan["robots"][1]["tree"] = [[[0, 1], [0, 0]]]
    res = check_plan(plan)
    assert has(res.problems, "robots 0 and 1 both hold vertex"), res.problems


def test_two_robots_in_one_cell_at_one_step():
    plan = hand_plan([(0, 0), (0, 1), (1, 1), (1, 0)],
                     [(0, 2), (0, 1), (0, 2), (0, 3), (1, 3), (1, 2)])
    res = check_plan(plan)
    assert res.problems == ["robots 0 and 1 are both in [0, 1] at step 1"], res.problems


def test_swap_is_caught():
    plan = hand_plan([(0, 1), (0, 2), (0, 3), (1, 3), (1, 2)],
                     [(0, 2), (0, 1), (0, 0), (1, 0), (1, 1)])
    res = check_plan(plan)
    assert res.problems == ["robots 0 and 1 swap [0, 1] and [0, 2] at step 1"], res.problems


def test_entering_a_parked_robot_is_caught():
    plan = hand_plan([(0, 0), (1, 0)],
                     [(0, 1), (0, 2), (0, 3), (1, 3), (1, 2), (1, 1), (1, 0)])
    res = check_plan(plan)
    assert res.problems == ["robot 1 enters [1, 0] at step 6, where robot 0 is parked since step 1"], \
        res.problems


# -- unreachable pockets --------------------------------------------------------

WALLED = """\
..........
..........
..........
..........
##########
..........
..........
....#.....
..........
..........
"""


@pytest.fixture(scope="module")
def walled():
    free = np.array([[ch == "." for ch in row] for row in WALLED.split()], dtype=bool)
    gm = GridMap(name="walled", free=free)
    res = plan_in_process(gm, [(0, 0), (3, 9)], RunConfig())
    return free, res


def test_unreachable_pocket_is_not_required(walled):
    free, res = walled
    top = 40  # rows 0-3, all free
    pocket = int(free[5:].sum())
    assert pocket == 49
    assert res.pockets == [pocket]
    chk = check_plan(res.plan)
    assert chk.ok, chk.problems
    assert chk.metrics["coverage_rate"] == 1.0
    assert chk.metrics["lower_bound"] == pytest.approx(top / 2)
    assert all(r < 4 for rob in res.plan["robots"] for r, _ in rob["path"])


def test_opened_pocket_becomes_required(walled):
    free, res = walled
    plan = copy.deepcopy(res.plan)
    # open a door in the wall: the pocket and the door are now reachable and missed
    row = plan["map"]["grid"][4]
    plan["map"]["grid"][4] = row[:5] + "." + row[6:]
    plan["metrics"] = {}
    chk = check_plan(plan)
    assert has(chk.problems, f"{49 + 1} reachable free cells not covered"), chk.problems
