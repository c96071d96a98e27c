"""Missions of mixed fleets (issue 16, item 3): robots of different speeds
drive their plan on one clock of ticks (stc.speeds.mission_clock), and a dead
robot's work is handed over in ticks, a slow taker paying its pace per cell.
In the deterministic simulation, and the hand-over on its own."""
from __future__ import annotations

import random

import numpy as np
import pytest

from coordinator import handover
from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from execution.check import check_timeline, mission_speeds
from execution.robot import SimulatedRobot
from execution.timeline import Entry
from sim.mission import MissionFaults, simulate_mission
from stc.errors import InputError
from stc.maps import load_map, random_starts
from stc.speeds import mission_clock, mission_paces, tick_path, timed_conflicts

SLOW, FAST = 40.0, 80.0


def test_a_tick_path_holds_each_cell_its_pace():
    assert tick_path([(0, 0), (0, 1), (0, 1)], 2) == [(0, 0)] * 2 + [(0, 1)] * 4
    paths, pace, tps = mission_clock({0: [(0, 0), (0, 1)], 1: [(1, 0)]}, [1.0, 2.0])
    assert pace == {0: 2, 1: 1} and tps == 2.0
    assert paths[0] == [(0, 0), (0, 0), (0, 1), (0, 1)] and paths[1] == [(1, 0)]
    # one speed for all: the paths as they are, at that speed
    same = {0: [(0, 0), (0, 1)]}
    assert mission_clock(same, [3.0]) == (same, None, 3.0)
    with pytest.raises(InputError, match="ticks per cell"):
        mission_paces([1.0, 1.01])
    # (the least the ratios need, not the rounded paces: 1 and 1.7, 17)
    with pytest.raises(InputError, match="need 17 ticks per cell"):
        mission_paces([1.0, 1.7, 1.0])


def _corridor(pace: int):
    """Two rows of 20 cells; robot 0 dies on its first cell of row 0; robot 1,
    of ``pace`` ticks per cell, drives row 1 left to right (tick paths)."""
    free = np.ones((2, 20), dtype=bool)
    plan = {0: [(0, c) for c in range(20)], 1: [(1, c) for c in range(20)]}
    paths = {0: tick_path(plan[0], 1), 1: tick_path(plan[1], pace)}
    return free, paths


def _runs(path):
    """Lengths of the runs of one cell in a path."""
    out, k = [], 0
    for i, x in enumerate(path):
        k += 1
        if i + 1 == len(path) or path[i + 1] != x:
            out.append(k)
            k = 0
    return out


def test_a_slow_taker_holds_every_cell_its_pace_and_its_finish_is_priced_in_ticks():
    free, paths = _corridor(2)
    ho = handover.hand_over(free, paths, 0, {0: 0}, {(0, 0), (1, 0)}, margin=2, pace={0: 1, 1: 2})
    new = handover.timed_paths(ho, free, paths, {0: 0}, {0: 1, 1: 2})[1]
    assert new[:40] == paths[1]                         # its own path first, as it was
    assert {(0, c) for c in range(1, 20)} <= set(new)   # then all the dead one left
    assert min(_runs(new)) >= 2                         # never faster than its pace
    # its own 20 cells, then the 19 left, 2 ticks each
    assert len(new) == 2 * (20 + 19)
    # the hand-over's finish is the new path's, in ticks, but for the one
    # cell it counts twice (the step into a stretch, and the stretch's first
    # cell, as without paces): at pace 2, 2 ticks more; priced in cells (or
    # its walk there) it would be less
    assert ho.finish == len(new) - 1 + 2
    # and the paths meet nowhere, timed as the plan's are (ticks, pace 1 each)
    assert timed_conflicts([0, 1], [paths[0][:1], new], [1, 1]) == []


def test_a_slow_dead_robot_s_walk_is_handed_over_as_cells_not_ticks():
    # robot 0 of pace 2 dies: its remaining tick path repeats each cell; the
    # taker (pace 1) walks each cell once and is priced so
    free = np.ones((2, 20), dtype=bool)
    paths = {0: tick_path([(0, c) for c in range(20)], 2), 1: [(1, c) for c in range(20)]}
    ho = handover.hand_over(free, paths, 0, {0: 0}, {(0, 0), (1, 0)}, margin=2,
                            pace={0: 2, 1: 1})
    assert [len(p) for p in ho.pieces[1]] == [19]
    new = handover.timed_paths(ho, free, paths, {0: 0}, {0: 2, 1: 1})[1]
    assert ho.finish == len(new) - 1 + 1


def test_a_slow_robot_moves_only_into_a_cell_free_for_its_whole_pace():
    from stc.entries import CellGraph
    from stc.timing import Reservations

    res = Reservations()
    res.add(7, [(0, 2)] * 3 + [(0, 1), (0, 0)])    # robot 7 comes into (0, 1) at step 3
    assert handover._clear(res, 1, (0, 1), 1)        # (a fast robot: in and gone by then)
    assert not handover._clear(res, 1, (0, 1), 2)    # a slow one would still be there
    cg = CellGraph(np.ones((2, 3), dtype=bool))
    way = handover._walk_seq(cg, res, (1, 1), 1, [(0, 1)], 0, q=2)
    held = [1 + k + 1 for k, x in enumerate(way) if x == (0, 1)]
    assert held and all(not res.busy(t, (0, 1)) for t in held)


def test_a_slow_taker_leaves_its_path_only_once_it_has_held_its_cell_its_pace():
    # the one cell left, (0, 11), lies beside the slow robot's path mid-way:
    # leaving from the first of its 2 ticks in (1, 11) would be cheapest, and
    # would leave that cell after 1 tick
    free = np.ones((2, 20), dtype=bool)
    paths = {0: [(0, 10), (0, 11)], 1: tick_path([(1, c) for c in range(20)], 2)}
    ho = handover.hand_over(free, paths, 0, {0: 0}, {(0, 10), (1, 0)}, margin=2,
                            pace={0: 1, 1: 2})
    new = handover.timed_paths(ho, free, paths, {0: 0}, {0: 1, 1: 2})[1]
    assert (0, 11) in new and new[-1] == (1, 19)
    assert min(_runs(new)) >= 2


def test_with_one_pace_the_hand_over_is_the_one_without_paces():
    free, paths = _corridor(1)
    a = handover.hand_over(free, paths, 0, {0: 0}, {(0, 0), (1, 0)}, margin=2)
    b = handover.hand_over(free, paths, 0, {0: 0}, {(0, 0), (1, 0)}, margin=2, pace={0: 1, 1: 1})
    assert (a.pieces, a.starts, a.finish) == (b.pieces, b.starts, b.finish)


@pytest.fixture(scope="module")
def fleet():
    """random 40x40, 8 robots: even ones at 40 cells/s, odd ones at 80."""
    gm = load_map("random:40x40:0.1:mega:2")
    starts = random_starts(gm, 8, 3)
    speeds = [SLOW if i % 2 == 0 else FAST for i in range(8)]
    plan = plan_in_process(gm, starts, RunConfig(improve=True, speeds=tuple(speeds))).plan
    paths = {r["id"]: [tuple(x) for x in r["path"]] for r in plan["robots"] if r["alive"]}
    return gm, starts, paths, speeds, plan["metrics"]["mission_time_s"]


def _run(fleet, faults, seed=0, strategy="handover"):
    gm, starts, paths, speeds, _ = fleet
    m = simulate_mission(gm.free, starts, paths, faults, speeds=speeds, seed=seed,
                         strategy=strategy)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures,
                         tolerance=0.002, grace=0.5, speeds=dict(enumerate(speeds)))
    return m, chk


def test_a_mixed_fleet_drives_at_its_speeds(fleet):
    m, chk = _run(fleet, MissionFaults())
    assert chk.ok, chk.problems         # (a robot faster than its speed fails it)
    assert m.end == pytest.approx(fleet[4], abs=2 / FAST)
    # the fast robots really go at 80: a new cell 1/80 s after the one before
    gaps = {}
    for r in range(8):
        ts = [e.t for e in m.rows if e.robot == r]
        gaps[r] = min(b - a for a, b in zip(ts, ts[1:]))
    assert all(gaps[r] == pytest.approx(1 / FAST, abs=0.002) for r in (1, 3, 5, 7))
    assert all(gaps[r] == pytest.approx(1 / SLOW, abs=0.002) for r in (0, 2, 4, 6))


@pytest.mark.parametrize("seed", range(3))
def test_a_robot_of_a_mixed_fleet_killed_at_a_random_moment(fleet, seed):
    gm, starts, paths, speeds, T = fleet
    rng = random.Random(seed)
    victim = rng.choice(sorted(paths))
    m, chk = _run(fleet, MissionFaults(kills=[(rng.uniform(0.1, 0.9) * T, victim)]), seed)
    assert chk.ok, chk.problems
    assert chk.metrics["covered"] + chk.metrics["cut_off"] == chk.metrics["reachable"]
    assert [f.robot for f in m.failures] == [victim] and len(m.replan_latency) == 1


def test_three_kills_a_pause_and_lossy_messages_in_a_mixed_fleet_replay_exactly(fleet):
    T = fleet[4]
    faults = MissionFaults(kills=[(0.2 * T, 1), (0.45 * T, 4), (0.7 * T, 7)],
                           pauses=[(0.3 * T, 0.4 * T, 2)], lease=0.1 * T, loss=0.05, delay=0.01)
    a, chk = _run(fleet, faults, seed=7)
    assert chk.ok, chk.problems
    assert sorted(f.robot for f in a.failures) == [1, 2, 4, 7]
    b, _ = _run(fleet, faults, seed=7)
    assert a.rows == b.rows and a.end == b.end


def test_the_hand_over_beats_the_takeover_in_a_mixed_fleet(fleet):
    ends = {}
    for strategy in ("handover", "takeover"):
        m, chk = _run(fleet, MissionFaults(kills=[(0.3 * fleet[4], 2)]), strategy=strategy)
        assert chk.ok, chk.problems
        ends[strategy] = m.end
    assert ends["handover"] < ends["takeover"]


def test_the_check_fails_a_robot_faster_than_its_speed():
    free = np.ones((1, 3), dtype=bool)
    rows = [Entry(0.0, 0, 0, 0), Entry(0.025, 0, 0, 1), Entry(0.04, 0, 0, 2)]
    assert check_timeline(rows, free, {0: (0, 0)}, tolerance=0.002, speeds={0: 40.0}).ok is False
    assert check_timeline(rows, free, {0: (0, 0)}, tolerance=0.002, speeds={0: 80.0}).ok
    assert check_timeline(rows, free, {0: (0, 0)}, tolerance=0.002).ok   # (no speeds: not checked)


def test_the_files_check_takes_the_speeds_the_mission_ran_at():
    robots = [{"id": 0, "speed": 1.0}, {"id": 1, "speed": 2.0}]
    assert mission_speeds(robots, {"speed": 80.0}) == {0: 80.0, 1: 80.0}
    assert mission_speeds(robots, {"speed": None, "ticks_per_s": 2.0}) == {0: 1.0, 1: 2.0}
    # a plan alone does not say how fast a timeline from elsewhere was driven
    assert mission_speeds(robots, None) is None


def test_relays_in_a_mixed_fleet_are_priced_in_ticks_and_keep_every_pace(fleet):
    """The relay (the survivor finishing last hands the end of its work on)
    in ticks: never a later finish than without it, earlier on some
    failures; every new path holds each cell its robot's pace, and no two
    paths meet."""
    gm, starts, paths, speeds, _ = fleet
    tp, pace, _ = mission_clock(paths, speeds)
    L = max(len(p) for p in tp.values())
    better = 0
    for victim in sorted(tp):
        for frac in (0.25, 0.5):
            now = int(frac * L)
            covered = {x for p in tp.values() for x in p[:now + 1]}
            got = {k: handover.hand_over(gm.free, tp, now, {victim: now}, covered, margin=4,
                                         relays=k, pace=pace) for k in (0, 12)}
            if got[0] is None:
                continue
            assert got[12].finish <= got[0].finish
            better += got[12].finish < got[0].finish
            new = handover.timed_paths(got[12], gm.free, tp, {victim: now}, pace)
            for r, p in new.items():
                assert min(_runs(p[got[12].starts[r] + 1:])) >= pace[r], (victim, frac, r)
            ids = sorted(tp)
            every = [new.get(r, tp[r] if r != victim else tp[r][:now + 1]) for r in ids]
            assert timed_conflicts(ids, every, [1] * len(ids)) == [], (victim, frac)
    assert better > 0


def test_a_slow_robot_that_falls_behind_does_not_catch_up_faster_than_its_speed(fleet):
    """Paused under its lease (no failure), a slow robot runs late: its
    repeated waypoints (its pace) come due at once, yet it enters each cell
    1/speed after the one before (review: it caught up at the clock's rate,
    a cell a tick)."""
    m, chk = _run(fleet, MissionFaults(pauses=[(0.9, 0.15, 0)], lease=1.5))
    assert m.failures == []
    assert chk.ok, chk.problems


def test_the_simulated_robot_keeps_its_own_speed_on_a_finer_clock():
    from execution.robot import Waypoint

    class Log:
        def __init__(self):
            self.got = []

        def on_reached(self, step, cell, t):
            self.got.append((t, cell))

        def on_pose(self, *a):
            pass

    cells = [(0, c) for c in range(4) for _ in range(2)]       # pace 2 on a 2-tick/s clock
    for cell_speed, gap in ((None, 0.5), (1.0, 1.0)):
        bot, log = SimulatedRobot(2.0, cell_speed=cell_speed), Log()
        bot.bind(log)
        bot.follow(0, [Waypoint(k, x, k / 2.0, None) for k, x in enumerate(cells)])
        bot.pause(0.2, 2.0)                                      # late: every waypoint due
        for k in range(1, 200):
            bot.update(k * 0.05)
        enters = [t for (t, x), (_, y) in zip(log.got, [(0.0, cells[0])] + log.got) if x != y]
        assert min(b - a for a, b in zip(enters, enters[1:])) == pytest.approx(gap)


def test_the_speed_check_allows_for_whole_milliseconds():
    free = np.ones((1, 3), dtype=bool)
    rows = [Entry(0.0, 0, 0, 0), Entry(2.3, 0, 0, 1), Entry(2.35, 0, 0, 2)]   # (0.0499999...)
    assert check_timeline(rows, free, {0: (0, 0)}, speeds={0: 20.0}).ok


def test_the_bisection_keeps_its_best_plan_never_later_than_the_takeover(fleet):
    """The bisection's plan may have each stretch where the takeover has it,
    so it never plans a later finish (review: it kept its last plan, which a
    stretch's way back could end past the limit tried: later than the
    takeover on a mixed fleet)."""
    gm, starts, paths, speeds, _ = fleet
    for pace_on in (False, True):
        tp, pace, _ = mission_clock(paths, speeds) if pace_on else (paths, None, 0)
        L = max(len(p) for p in tp.values())
        for victim in sorted(tp):
            for frac in (0.25, 0.5, 0.75):
                now = int(frac * L)
                covered = {x for p in tp.values() for x in p[:now + 1]}
                kw = dict(margin=20, pace=pace, relays=0)
                ours = handover.hand_over(gm.free, tp, now, {victim: now}, covered, **kw)
                take = handover.hand_over(gm.free, tp, now, {victim: now}, covered, whole=True,
                                          **kw)
                if ours is not None and take is not None and take.pieces:
                    assert ours.finish <= take.finish, (pace_on, victim, frac)
