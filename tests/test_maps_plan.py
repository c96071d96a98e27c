"""Whole-map planning: every built-in map and the smaller public benchmarks
plan completely and validly with both auctioneer policies; unreachable free
areas are reported as pockets, not required and not an error."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import BENCHMARKS
from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from stc.checker import check_plan
from stc.grid import GridMap
from stc.maps import builtin_names, load_map, load_starts_file

POLICIES = ("round-robin", "min-cost")
METRIC_KEYS = ("makespan", "lower_bound", "coverage_rate", "repeated_coverage", "bias_ratio")

# The paper's Table 2: (robots, lower bound) of each environment's first row;
# LB x robots is the environment's number of reachable free cells.
TABLE2 = {
    "free": (2, 200.0), "free-40": (6, 266.7), "outdoor": (4, 184.5), "outdoor-40": (6, 212.7),
    "bar-maze": (3, 248.0), "office": (4, 317.8), "living-room": (2, 151.5),
    "circular-maze": (2, 329.0),
}

needs_benchmarks = pytest.mark.skipif(not BENCHMARKS.is_dir(),
                                      reason=f"benchmark maps not found at {BENCHMARKS}")


def flood(free: np.ndarray, starts) -> np.ndarray:
    """Free cells 4-connected to a start, computed here by another method than
    stc.metrics' queue walk: the mask of the free starts, grown by one cell up,
    down, left and right and cut back to the free cells, until it stops growing."""
    seed = np.zeros(free.shape, dtype=bool)
    for s in starts:
        seed[s] = True
    reach = seed & free
    while True:
        grown = reach.copy()
        grown[1:, :] |= reach[:-1, :]
        grown[:-1, :] |= reach[1:, :]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= free
        if np.array_equal(grown, reach):
            return reach
        reach = grown


def assert_complete_and_valid(gm: GridMap, starts, res) -> np.ndarray:
    plan = res.plan
    chk = check_plan(plan)
    assert chk.ok, chk.problems[:5]
    for key in METRIC_KEYS:
        assert abs(chk.metrics[key] - plan["metrics"][key]) <= 1e-6, key
    reach = flood(gm.free, starts)
    covered = np.zeros_like(gm.free)
    for rob in plan["robots"]:
        for r, c in rob["path"]:
            assert gm.free[r, c]
            covered[r, c] = True
    assert (covered == reach).all()
    assert plan["metrics"]["coverage_rate"] == 1.0
    assert plan["metrics"]["lower_bound"] == pytest.approx(reach.sum() / len(starts), abs=1e-6)
    assert plan["metrics"]["makespan"] >= math.ceil(reach.sum() / len(starts))
    # unreachable free cells are reported as pockets, and only those
    assert sum(res.pockets) == int(gm.free.sum()) - int(reach.sum())
    assert all(p > 0 for p in res.pockets)
    assert res.pockets == sorted(res.pockets, reverse=True)
    return reach


def test_builtin_names_match_the_paper_environments():
    assert sorted(builtin_names()) == sorted(TABLE2)


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("name", builtin_names())
def test_builtin_map_plans_completely(name, policy):
    gm = load_map(name)
    starts = list(gm.default_starts)
    robots, lb = TABLE2[name]
    assert gm.default_robots == robots == len(starts)
    res = plan_in_process(gm, starts, RunConfig(auctioneer=policy))
    reach = assert_complete_and_valid(gm, starts, res)
    # Table 2's lower bound (4 significant digits) x robots = reachable free cells
    assert abs(reach.sum() / robots - lb) < 0.05 + 1e-9, (name, reach.sum())
    assert res.plan["config"]["auctioneer"] == policy


@needs_benchmarks
@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("name,size,free_cells,robots", [
    ("floor_large", (60, 60), 3040, 18),
    ("terrain_large", (64, 64), 2956, 20),
])
def test_benchmark_map_plans_completely(name, size, free_cells, robots, policy):
    gm = load_map(str(BENCHMARKS / f"{name}.map"))
    starts = load_starts_file(BENCHMARKS / f"{name}.starts")
    # the figures of the benchmarks' README
    assert (gm.rows, gm.cols) == size
    assert int(gm.free.sum()) == free_cells
    assert len(starts) == robots
    res = plan_in_process(gm, starts, RunConfig(auctioneer=policy))
    assert_complete_and_valid(gm, starts, res)


def _wall_off(free: np.ndarray, r0: int, c0: int, h: int, w: int) -> np.ndarray:
    """Block a one-cell ring around the h x w box at (r0, c0); returns the box mask."""
    free[r0 - 1, c0 - 1:c0 + w + 1] = False
    free[r0 + h, c0 - 1:c0 + w + 1] = False
    free[r0 - 1:r0 + h + 1, c0 - 1] = False
    free[r0 - 1:r0 + h + 1, c0 + w] = False
    box = np.zeros_like(free)
    box[r0:r0 + h, c0:c0 + w] = True
    return box


@needs_benchmarks
@pytest.mark.parametrize("policy", POLICIES)
def test_walled_off_pockets_are_reported_not_required(policy):
    gm = load_map(str(BENCHMARKS / "terrain_large.map"))
    free = gm.free.copy()
    # two pockets of different sizes, at odd offsets (partial mega cells around them)
    box_a = _wall_off(free, 9, 9, 7, 5)
    box_b = _wall_off(free, 41, 30, 3, 4)
    inside = box_a | box_b
    starts = [s for s in load_starts_file(BENCHMARKS / "terrain_large.starts")
              if free[s] and not inside[s]]
    assert len(starts) >= 10
    walled = GridMap(name="terrain_walled", free=free)
    res = plan_in_process(walled, starts, RunConfig(auctioneer=policy))
    reach = assert_complete_and_valid(walled, starts, res)
    assert not (reach & inside).any()
    # each box's free cells form one pocket, or several if the terrain splits it
    pocket_cells = int((free & inside).sum()) + int((free & ~inside & ~reach).sum())
    assert sum(res.pockets) == pocket_cells
    assert len(res.pockets) >= 2
    assert int((free & inside).sum()) > 0
    assert not any(inside[r, c] for rob in res.plan["robots"] for r, c in rob["path"])
