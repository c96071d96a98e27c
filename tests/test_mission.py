"""Executed missions with failures, in the deterministic simulation
(sim.mission): the executors, simulated robots, mission core and the
hand-over of a dead robot's work, on a fake clock.  The timeline is checked
by execution.check, which trusts only the map, the starts and the rows."""
from __future__ import annotations

import random

import numpy as np
import pytest

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from execution.check import check_timeline
from sim.mission import MissionFaults, simulate_mission
from stc.maps import load_map, random_starts

SPEED = 40.0


def _plan(spec, n=None, seed=0):
    gm = load_map(spec)
    starts = random_starts(gm, n, seed) if n else list(gm.default_starts)
    plan = plan_in_process(gm, starts, RunConfig(improve=True)).plan
    paths = {r["id"]: [tuple(x) for x in r["path"]] for r in plan["robots"] if r["alive"]}
    return gm, starts, paths


@pytest.fixture(scope="module")
def office():
    return _plan("office")


@pytest.fixture(scope="module")
def random_map():
    return _plan("random:40x40:0.1:mega:2", 8, 3)


def _run(case, faults, *, seed=0, strategy="handover", check=None):
    gm, starts, paths = case
    m = simulate_mission(gm.free, starts, paths, faults, speed=SPEED, seed=seed,
                         strategy=strategy, check=check)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures)
    return m, chk


def _mission_time(paths) -> float:
    return max(len(p) - 1 for p in paths.values()) / SPEED


def test_a_mission_without_faults_follows_the_plan(office):
    m, chk = _run(office, MissionFaults())
    assert chk.ok, chk.problems
    assert m.failures == [] and m.replan_latency == []
    assert m.end == pytest.approx(_mission_time(office[2]), abs=2 / SPEED)


@pytest.mark.parametrize("case", ["office", "random_map"])
@pytest.mark.parametrize("seed", range(3))
def test_one_robot_killed_at_a_random_moment_its_cells_are_still_covered(case, seed, request):
    gm, starts, paths = c = request.getfixturevalue(case)
    rng = random.Random(seed)
    victim = rng.choice(sorted(paths))
    t = rng.uniform(0.1, 0.9) * _mission_time(paths)
    m, chk = _run(c, MissionFaults(kills=[(t, victim)]), seed=seed)
    assert chk.ok, chk.problems            # every reachable cell, no collision, steps only
    assert [f.robot for f in m.failures] == [victim]
    assert len(m.replan_latency) == 1


def test_three_robots_killed_one_after_another(random_map):
    gm, starts, paths = random_map
    T = _mission_time(paths)
    kills = [(0.2 * T, 1), (0.45 * T, 4), (0.7 * T, 6)]
    m, chk = _run(random_map, MissionFaults(kills=kills))
    assert chk.ok, chk.problems
    assert sorted(f.robot for f in m.failures) == [1, 4, 6]


def test_without_re_planning_the_dead_robots_cells_are_lost(office):
    """(So the checks above can fail: the check does notice cells left.)"""
    T = _mission_time(office[2])
    m, chk = _run(office, MissionFaults(kills=[(0.3 * T, 1)]), strategy="none")
    assert not chk.ok
    assert any("never entered" in p for p in chk.problems)


def test_a_robot_paused_past_its_lease_is_replaced_and_stays_put(office):
    gm, starts, paths = office
    T = _mission_time(paths)
    m, chk = _run(office, MissionFaults(pauses=[(0.3 * T, 0.3 * T, 2)], lease=0.2 * T))
    assert chk.ok, chk.problems   # (no entry after its failure: it came back halted)
    assert [f.robot for f in m.failures] == [2]


def test_a_stuck_robot_is_found_by_its_executor_and_replaced(office):
    gm, starts, paths = office
    T = _mission_time(paths)
    m, chk = _run(office, MissionFaults(stuck=[(0.4 * T, 3)]))
    assert chk.ok, chk.problems
    assert [(f.robot, f.kind) for f in m.failures] == [(3, "stuck")]


def test_lost_doubled_and_late_messages_change_no_coverage(random_map):
    T = _mission_time(random_map[2])
    faults = MissionFaults(kills=[(0.5 * T, 2)], loss=0.1, dup=0.1, delay=0.02)
    m, chk = _run(random_map, faults, seed=5)
    assert chk.ok, chk.problems


def test_a_seed_replays_exactly(random_map):
    T = _mission_time(random_map[2])
    faults = MissionFaults(kills=[(0.4 * T, 3)], loss=0.05, delay=0.01)
    a, _ = _run(random_map, faults, seed=11)
    b, _ = _run(random_map, faults, seed=11)
    assert a.rows == b.rows and a.end == b.end


def test_the_invariants_hold_after_every_tick(random_map):
    """No cell holds two robots at any tick, and a dead robot enters nothing."""
    seen = []

    def check(core, rows, t):
        where = {}
        for e in rows:
            where[e.robot] = (e.row, e.col)
        cells = [c for r, c in where.items()]
        assert len(cells) == len(set(cells)), (t, where)
        for f in core.tracker.failures:
            assert all(e.t <= f.t for e in rows if e.robot == f.robot)
        seen.append(t)

    T = _mission_time(random_map[2])
    m, chk = _run(random_map, MissionFaults(kills=[(0.3 * T, 0), (0.6 * T, 5)]), check=check)
    assert chk.ok, chk.problems
    assert len(seen) > 10


def test_the_hand_over_beats_one_survivor_taking_everything(office):
    """The baseline (takeover: the survivor that can start soonest walks the
    dead robot's whole remaining path after its own) ends later."""
    T = _mission_time(office[2])
    ends = {}
    for strategy in ("handover", "takeover"):
        m, chk = _run(office, MissionFaults(kills=[(0.3 * T, 1)]), strategy=strategy)
        assert chk.ok, chk.problems
        ends[strategy] = m.end
    assert ends["handover"] < ends["takeover"]


@pytest.mark.parametrize("kills,detect,latency", [
    # a survivor given a piece parked at its end where another still had to
    # come through (it must step aside)
    ([(0.3473, 7), (0.3744, 2), (0.4998, 5)], 0.0997, 0.1017),
    # a survivor's own path, planned when the dead robot was to move on, ran
    # into the cell where that one stopped (it must be re-routed before it)
    ([(0.4301, 2), (0.5711, 1), (0.6467, 0)], 0.0753, 0.1769),
], ids=["step-aside-to-park", "re-route-round-the-dead"])
def test_three_kills_at_80_cells_per_s_keep_every_robot_apart(random_map, kills, detect, latency):
    """Found by fuzzing the 3-kill mission (CI saw the first over Zenoh): the
    kills at these fractions of the longest path, 80 cells/s."""
    gm, starts, paths = random_map
    speed = 80.0
    T = max(len(p) for p in paths.values()) / speed
    faults = MissionFaults(kills=[(f * T, r) for f, r in kills], detect=detect)
    m = simulate_mission(gm.free, starts, paths, faults, speed=speed, replan_latency=latency)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures,
                         tolerance=0.002)
    assert chk.ok, chk.problems
    assert chk.metrics["covered"] + chk.metrics["cut_off"] == chk.metrics["reachable"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(12))
def test_three_kills_at_random_moments_fuzzed(random_map, seed):
    """Three robots killed at random moments, at 80 cells/s, with random
    detection and re-plan latencies (the fuzzing that found the two cases
    above): every cell covered, no two live robots ever meet, and a robot
    meets a dead one only by bumping into it before any re-plan could
    reach it (the margin after the failure was seen, plus the latency)."""
    gm, starts, paths = random_map
    rng = random.Random(1000 + seed)
    speed = 80.0
    L = max(len(p) for p in paths.values())
    victims = rng.sample(sorted(paths), 3)
    ts = sorted(rng.uniform(0.05, 0.9) * L / speed for _ in victims)
    latency = rng.uniform(0.01, 0.2)
    faults = MissionFaults(kills=list(zip(ts, victims)), detect=rng.uniform(0.005, 0.1))
    m = simulate_mission(gm.free, starts, paths, faults, speed=speed, seed=seed,
                         replan_latency=latency)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures,
                         tolerance=0.002, grace=0.25 + latency)
    assert chk.ok, chk.problems
    assert not m.refused
    assert chk.metrics["covered"] + chk.metrics["cut_off"] == chk.metrics["reachable"]
    _stopped_where_blocked(m)


def _stopped_where_blocked(m, grace: float = 0.5) -> None:
    """Each lost robot really stopped in its last reported cell or in one its
    failure blocks (may_be_in), and no other robot entered the cell it really
    stopped in after it was seen lost (``grace`` later: one on its way then
    could not be told)."""
    for f in m.failures:
        last = [(e.row, e.col) for e in m.rows if e.robot == f.robot][-1]
        real = m.stopped[f.robot]
        assert real in {last, *f.may_be_in}, (f, last, real)
        into = [e for e in m.rows if e.robot != f.robot and (e.row, e.col) == real
                and e.t > f.t + grace]
        assert not into, f"robot {into[0].robot} drove into lost robot {f.robot}: {into[0]}"


@pytest.mark.parametrize("detect", [0.05, 0.4])
def test_a_robot_lost_unheard_blocks_where_it_may_have_driven(random_map, detect):
    """Killed robots are seen only ``detect`` s later (at 40 cells/s, up to
    16 cells driven unheard, as over a link that went quiet): the hand-over
    blocks every cell of its path it may have reached by then (the failure's
    may_be_in), the robot really stopped in one of them or where it was last
    heard of, and no survivor enters them after (the checker's rule)."""
    gm, starts, paths = random_map
    T = _mission_time(paths)
    m, chk = _run(random_map, MissionFaults(kills=[(0.3 * T, 2), (0.6 * T, 5)], detect=detect))
    assert chk.ok, chk.problems
    assert chk.metrics["covered"] + chk.metrics["cut_off"] == chk.metrics["reachable"]
    _stopped_where_blocked(m)
    assert all(f.may_be_in for f in m.failures)       # (it drove on unheard: some cells)
    if detect > 0.3:
        # it reported last at most a report's interval before the kill; by
        # the time it is seen its schedule had it detect x speed cells on
        assert all(len(f.may_be_in) >= int(detect * SPEED) - 4 for f in m.failures)


def _two_kills(paths, seed, close=False):
    """Two robots killed at random moments of a mission at 80 cells/s
    (``close``: the second within 0.15 s of the first)."""
    L = max(len(p) for p in paths.values())
    rng = random.Random(seed)
    victims = rng.sample(sorted(paths), 2)
    if not close:
        return [(rng.uniform(0.1, 0.6) * L / 80.0, v) for v in victims]
    t0 = rng.uniform(0.1, 0.6) * L / 80.0
    return [(t0, victims[0]), (t0 + rng.uniform(0.02, 0.15), victims[1])]


def _late_splices(case, kills, seed):
    """A mission at 80 cells/s whose re-plans (0.45 s) are slower than the
    splices' margin (0.25 s), its timeline checked."""
    gm, starts, paths = case
    m = simulate_mission(gm.free, starts, paths, MissionFaults(kills=kills), speed=80.0,
                         seed=seed, replan_latency=0.45)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures,
                         tolerance=0.002, grace=0.25 + 0.45)
    assert chk.ok, (seed, chk.problems)
    return m


def test_a_robot_that_refuses_a_late_splice_is_blocked_where_it_stopped(random_map):
    """Re-plans slower than the splices' margin (0.45 s against 0.25 s at 80
    cells/s): some splices come too late and are refused.  The robot halts on
    the path it was driving (not the one it refused), sends its last steps
    and a Fault; the hand-over blocks where it really stopped, and nobody
    drives into it (review: the obstacle was put on the refused path)."""
    refusals = 0
    for seed in range(4):
        m = _late_splices(random_map, _two_kills(random_map[2], seed), seed)
        _stopped_where_blocked(m, grace=0.25 + 0.45)
        refusals += len(m.refused)
    assert refusals > 0   # (or this proves nothing)


# -- the review's findings (hand-overs) ----------------------------------------------

def _sim80(case, kills, detect, latency):
    gm, starts, paths = case
    speed = 80.0
    T = max(len(p) for p in paths.values()) / speed
    m = simulate_mission(gm.free, starts, paths,
                         MissionFaults(kills=[(f * T, r) for f, r in kills], detect=detect),
                         speed=speed, replan_latency=latency)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures,
                         tolerance=0.002, grace=0.25 + latency)
    return m, chk


def test_more_pieces_than_survivors_are_chained(office):
    """Office, 2 of 4 robots killed: the dead robots' walks fall into 4
    pieces for 2 survivors; each survivor takes several, one after another
    (one each, at most, left 256 cells uncovered)."""
    m, chk = _sim80(office, [(0.0935, 0), (0.4053, 2)], 0.1003, 0.0279)
    assert chk.ok, chk.problems
    assert chk.metrics["covered"] + chk.metrics["cut_off"] == chk.metrics["reachable"]
    assert not m.refused


@pytest.fixture(scope="module")
def short_paths():
    return _plan("random:30x30:0.15:mega:5", 14, 1)


def test_a_robot_at_the_end_of_its_path_is_given_work_a_margin_ahead(short_paths):
    """14 robots with 52-56 steps each: robots that have finished, or will
    within the margin, get detours that start a margin ahead (they wait in
    their last cell till then), and a late splice's waits cost no time: no
    robot runs behind the schedule the others were planned against."""
    m, chk = _sim80(short_paths, [(0.1264, 13), (0.7124, 1), (0.8019, 0)], 0.0837, 0.0685)
    assert chk.ok, chk.problems
    assert not m.refused


def test_a_robot_rerouted_round_a_dead_robot_in_a_door_skips_what_it_cut_off():
    """3x7, a 1-cell door at (1,3): robot 0 dies in it; robot 1, which was
    to go through it into the east room, is re-routed and stays west (the
    east room's cells it did not cover are cut off), without an error."""
    from coordinator.handover import hand_over, timed_paths

    free = np.ones((3, 7), bool)
    free[0, 3] = free[2, 3] = False
    west = [(0, 0), (1, 0), (2, 0), (2, 1), (1, 1), (0, 1), (0, 2), (1, 2), (2, 2)]
    b = west + [(1, 2), (1, 3), (1, 4), (0, 4), (0, 5), (0, 6), (1, 6), (2, 6), (2, 5),
                (2, 4), (1, 4), (1, 5)]
    paths = {0: [(1, 5), (1, 4), (1, 3)], 1: b}
    ho = hand_over(free, paths, 3, {0: 2}, covered={(1, 5), (1, 4), (1, 3)} | set(b[:4]),
                   margin=2)
    assert ho is not None and ho.pieces == {1: []}
    new = timed_paths(ho, free, paths, {0: 2})
    assert (1, 3) not in new[1] and all(c <= 2 for _, c in new[1])
    assert new[1][:ho.starts[1] + 1] == b[:ho.starts[1] + 1]


@pytest.mark.slow
@pytest.mark.parametrize("spec,n,sseed", [("office", 0, 0), ("random:30x30:0.15:mega:5", 14, 1)],
                         ids=["office-4", "30x30-14"])
@pytest.mark.parametrize("seed", range(6))
def test_three_kills_fuzzed_on_few_robots_and_short_paths(spec, n, sseed, seed):
    """The review's fuzzing: three kills on office (one survivor left) and on
    a map whose paths are short (robots finish early)."""
    case = _plan(spec, n or None, sseed)
    rng = random.Random(seed)
    kills = sorted((round(rng.uniform(0.05, 0.95), 4), r) for r in rng.sample(sorted(case[2]), 3))
    m, chk = _sim80(case, kills, round(rng.uniform(0.01, 0.12), 4), round(rng.uniform(0.01, 0.2), 4))
    assert chk.ok, chk.problems
    assert not m.refused


def test_the_survivor_finishing_last_hands_the_end_of_its_piece_on(random_map):
    """The relay after the bisection (coordinator.handover._relay): on the
    same failures, the planned finish is never later with it and earlier on
    some, also by pieces given to survivors that take pieces already; the
    same cells are handed over, and the tails of the givers' own
    paths (cut there: its new path ends where it keeps its own); the timed
    paths stay apart."""
    from coordinator import handover

    gm, starts, paths = random_map
    L = max(len(p) for p in paths.values())
    better = cuts = more = 0
    for victim in sorted(paths):
        for frac in (0.25, 0.5):
            now = int(frac * L)
            covered = {x for p in paths.values() for x in p[:now + 1]}
            dead = {victim: now}
            # (greedily from the walks' starts only: with the other ways, the
            # two may keep different shares, and the relays' gain is not seen alone)
            got = {k: handover.hand_over(gm.free, paths, now, dead, covered, relays=k,
                                         variants=False)
                   for k in (0, 12)}
            if got[0] is None:
                assert got[12] is None
                continue
            assert got[12].finish <= got[0].finish
            better += got[12].finish < got[0].finish
            # a taker of the bisection's pieces may take a giver's end too, as
            # one more piece after its last
            more += any(ps and len(got[12].pieces[r]) > len(ps) for r, ps in got[0].pieces.items())
            cells = {k: {x for ps in ho.pieces.values() for w in ps for x in w}
                     for k, ho in got.items()}
            assert cells[12] == cells[0] | {x for w in got[12].relayed for x in w}
            new = handover.timed_paths(got[12], gm.free, paths, dead)
            cuts += bool(got[12].cut)
            for g, c in got[12].cut.items():
                if not got[12].pieces[g]:   # it takes nothing: its own path, to its cut
                    assert new[g][:c + 1] == paths[g][:c + 1] and len(new[g]) < len(paths[g])
            # every tail walked by the ones it went to (a survivor that takes
            # a tail as its last piece may hand the end of it on in turn)
            walked = set().union(*map(set, new.values()))
            for w in got[12].relayed:
                assert set(w) <= walked, w
            held: dict = {}
            for r, p in new.items():
                for t, x in enumerate(p):
                    assert held.setdefault((t, x), r) == r, (victim, frac, r, t, x)
            for r, p in paths.items():
                if r not in new:
                    for t, x in enumerate(p if r != victim else p[:now + 1]):
                        assert held.setdefault((t, x), r) == r, (victim, frac, r, t, x)
    assert better > 0 and cuts > 0 and more > 0


def test_a_robot_refusing_a_splice_another_hand_over_replaced_is_placed_where_it_stopped(
        random_map):
    """Two kills close together, re-plans slower than the margin: a robot is
    spliced by the second hand-over before its refusal of the first comes in.
    The core must take it to have driven the path it really drove (the
    newest earlier one that has it where it stopped), not the one before its
    last splice: else its obstacle is put in the wrong cell (review: 27 of
    61 such refusals were, and survivors could drive into it)."""
    refusals = 0
    for seed in range(8):
        m = _late_splices(random_map, _two_kills(random_map[2], seed, close=True), seed)
        for _, r in m.refused:
            refusals += 1
            p = m.core.paths[r]
            assert p[min(m.core.dead[r], len(p) - 1)] == m.stopped[r], (seed, r)
    assert refusals > 4


def test_a_tail_handed_on_is_handed_over_once_when_its_taker_dies():
    """A relayed tail is both on its dead taker's path and in the core's
    list of tails: it comes back as one walk, not two (review)."""
    from coordinator.handover import orphaned_walks

    tail = [(0, c) for c in range(5, 9)]
    taker = [(1, 0), (1, 1), (0, 4), *tail, (0, 9), (1, 9)]   # its detour through the tail
    paths = {0: [(2, c) for c in range(10)], 1: taker}
    walks = orphaned_walks(paths, 1, {1: 1}, {(1, 0), (1, 1)}, {}, relayed=[tail])
    assert len(walks) == 1 and set(tail) <= set(walks[0])
    # the tail alone (its taker refused it: not on the path it drove) comes back too
    walks = orphaned_walks({0: paths[0], 1: [(1, 0), (1, 1)]}, 1, {1: 1}, {(1, 0), (1, 1)}, {},
                           relayed=[tail])
    assert walks == [tail]


def test_a_relay_whose_paths_cannot_be_timed_falls_back_to_the_hand_over_without(
        random_map, monkeypatch):
    """Should a relay's timed paths fail (a giver parked in a door its taker
    must pass), the core hands over without relays: every cell is still
    covered.  (The failure is injected: timed_paths refuses any hand-over
    with a relayed tail.)"""
    from coordinator import handover

    real = handover.timed_paths
    refused = []

    def no_relays(ho, *a, **k):
        if ho.cut:
            refused.append(ho.cut)
            raise RuntimeError("injected: no way")
        return real(ho, *a, **k)

    monkeypatch.setattr(handover, "timed_paths", no_relays)
    T = _mission_time(random_map[2])
    for victim in sorted(random_map[2]):
        m, chk = _run(random_map, MissionFaults(kills=[(0.4 * T, victim)]))
        assert chk.ok, (victim, chk.problems)   # (every reachable cell entered, no collision)
        if refused:
            break
    assert refused


def test_a_way_to_a_cell_taken_for_good_before_the_robot_can_get_there_is_not_searched(monkeypatch):
    # A hand-over's timed search for a cell that a robot parks in (finishes
    # in) before anyone else could reach it cannot succeed: it ran to its
    # last state (400,000, seconds each) for every such cell of a piece, and
    # a mission over Zenoh stalled for minutes (tests/test_execution_zenoh's
    # three kills).  Now the search stops at the parking step.
    import coordinator.handover as H
    from stc.entries import CellGraph
    from stc.timing import Reservations

    free = np.ones((3, 30), dtype=bool)
    cg = CellGraph(free)
    res = Reservations()
    res.add(7, [(0, 28), (0, 29)])          # robot 7 parks in (0, 29) at step 1
    calls = {"n": 0}
    real = H.moves

    def counting(*a):
        calls["n"] += 1
        return real(*a)

    monkeypatch.setattr(H, "moves", counting)
    assert H._reach(cg, res, (0, 0), 0, (0, 29), deadline=res.parked[(0, 29)][0]) is None
    assert calls["n"] <= 1, calls
    # ... and the hand-over's walk through a piece skips the cell at once
    # (the robot parked there covers it)
    calls["n"] = 0
    assert H._walk_seq(cg, res, (0, 0), 0, [(0, 29)], 3) == []
    assert calls["n"] <= 1, calls
    # the same search where the cell is free in time still finds its way
    res2 = Reservations()
    res2.add(7, [(2, 28), (2, 29), (1, 29), (0, 29)])   # parks there at step 3, from far off
    way = H._reach(cg, res2, (0, 27), 0, (0, 29), deadline=res2.parked[(0, 29)][0])
    assert way is not None and way[-1] == (0, 29) and len(way) - 1 < 3


def test_a_robot_lost_before_a_splice_reached_it_is_an_obstacle_where_it_drove():
    """The core takes a splice's path as the robot's the moment it sends it;
    a robot that dies before the splice arrives drove the path before.  Its
    obstacle is where it was last heard on that path (found by a 3-kill
    mission with re-plans slower than the margin: the obstacle was put on the
    spliced path, a cell away, and a survivor drove into the dead robot)."""
    from coordinator.handover import dead_obstacles
    from coordinator.mission import MissionCore
    from protocol.messages import Progress

    free = np.ones((3, 8), dtype=bool)
    old = [(0, c) for c in range(8)]
    core = MissionCore(free, [(0, 0), (2, 0)], {0: old, 1: [(2, c) for c in range(8)]},
                       speed=10.0)
    spliced = old[:3] + [(1, 2), (1, 3), (0, 3)] + old[4:]
    core._splice({0: spliced}, {0: 2})        # sent; lost with the robot
    core.on_message(0, Progress(0, tuple((k, 0, k, 100 * k) for k in range(1, 6))), 0.55)
    core.on_failure(0, "token gone", 0.6)
    assert core.paths[0] == old
    assert (0, 5) in dead_obstacles(core.paths, core.dead)
    assert (0, 3) not in core.blocked and (0, 3) not in dead_obstacles(core.paths, core.dead)


def test_a_hand_over_whose_paths_cannot_be_timed_falls_back_down_to_the_takeover(
        random_map, monkeypatch):
    """Should the timed search find no way (a taker parked in a door another
    must pass; a slow robot met in a dead end), the core tries the hand-over
    without relays, then with every stretch walked the dead robot's way, at
    last the takeover's; every cell is still covered (review: a mixed fleet
    had no fallback, and the whole hand-over was dropped).  (The failures are
    injected: the first four tries are refused.)"""
    calls, m, chk = _kill_with_timing_refused(
        random_map, monkeypatch, lambda calls, k: len(calls) <= 4)
    assert chk.ok, chk.problems
    assert len(calls) == 5
    assert sum(1 for ps in calls[-1][0].pieces.values() if ps) == 1   # (the takeover's one taker)


def _kill_with_timing_refused(case, monkeypatch, refused):
    """Robot 3 killed at 40 % of the mission, with ``timed_paths`` refusing
    the calls that ``refused(calls so far, its keywords)`` says; returns
    the calls ((hand-over, its ``skipped``) each), the mission and its check."""
    from coordinator import handover

    real = handover.timed_paths
    calls = []

    def timed(ho, *a, **k):
        calls.append((ho, k.get("skipped")))
        if refused(calls, k):
            raise RuntimeError("injected: no way")
        return real(ho, *a, **k)

    monkeypatch.setattr(handover, "timed_paths", timed)
    T = _mission_time(case[2])
    m, chk = _run(case, MissionFaults(kills=[(0.4 * T, 3)]))
    return calls, m, chk


def test_a_cell_no_timed_way_reaches_is_left_and_reported_only_as_the_last_resort(
        random_map, monkeypatch):
    """When no try of the ladder can be timed, the core no longer drops the
    whole hand-over (before, an error: every cell of the dead robot lost,
    found by fuzzing a mixed office fleet, where a robot parked for good in
    the way into a dead end): it splices the first try, less the cells no
    timed way reaches (``unreached``).  (Injected: every try is refused
    unless it may leave cells.)"""
    calls, m, chk = _kill_with_timing_refused(
        random_map, monkeypatch, lambda calls, k: k.get("skipped") is None)
    assert chk.ok, chk.problems
    assert len(calls) == 6 and calls[-1][0] is calls[0][0]      # the first try, at last
    assert calls[-1][1] == [] and m.core.unreached == []         # (here every cell is reached)


def test_a_dead_end_shut_by_a_robot_parked_in_its_way_is_skipped_when_asked():
    import coordinator.handover as H
    from stc.entries import CellGraph
    from stc.timing import Reservations

    free = np.array([[True, True, False], [False, True, True]])
    cg = CellGraph(free)
    res = Reservations()
    res.add(7, [(1, 1), (0, 1)])          # robot 7 parks at (0, 1) from step 1: (0, 0) is shut
    with pytest.raises(RuntimeError):
        H._walk_seq(cg, res, (1, 2), 0, [(0, 0)], 3)
    skipped = []
    assert H._walk_seq(cg, res, (1, 2), 0, [(0, 0)], 3, skipped=skipped) == []
    assert skipped == [(0, 0)]


def test_the_other_ways_to_share_the_walks_out_are_never_later_and_sometimes_sooner(
        random_map):
    """The bisection's greedy cuts a walk into stretches from its start; from
    its end it cuts elsewhere, and by subsets of takers it finds shares the
    greedy misses.  The hand-over keeps the soonest."""
    from coordinator import handover

    gm, starts, paths = random_map
    L = max(len(p) for p in paths.values())
    sooner = 0
    for victim in sorted(paths):
        for frac in (0.25, 0.5, 0.75):
            now = int(frac * L)
            covered = {x for p in paths.values() for x in p[:now + 1]}
            got = [handover.hand_over(gm.free, paths, now, {victim: now}, covered, variants=b)
                   for b in (False, True)]
            if got[0] is None:
                continue
            assert got[1].finish <= got[0].finish
            sooner += got[1].finish < got[0].finish
            new = handover.timed_paths(got[1], gm.free, paths, {victim: now})
            cells = {x for ps in got[1].pieces.values() for w in ps for x in w}
            assert cells <= {x for r, p in new.items() for x in p}
    assert sooner > 0


def test_a_robot_lost_unheard_with_a_splice_on_its_way_is_blocked_on_both_paths():
    """A splice sent to robot 0 leaves its old path at step 4; it dies at
    step 3 unheard, where both paths have it, and may have driven on along
    either (the splice may not have reached it): the cells of both, as far
    as its schedule had it go, are blocked (found by fuzzing: it drove on
    along the old one, out of the cells blocked, and a survivor drove in)."""
    from coordinator.mission import MissionCore
    from protocol.messages import Progress

    free = np.ones((3, 10), dtype=bool)
    old = [(0, c) for c in range(10)]
    core = MissionCore(free, [(0, 0), (2, 0)], {0: old, 1: [(2, c) for c in range(10)]},
                       speed=10.0)
    spliced = old[:5] + [(1, 4), (1, 5), (1, 6), (1, 7)]
    core._splice({0: spliced}, {0: 4})
    core.on_message(0, Progress(0, tuple((k, 0, k, 100 * k) for k in range(1, 4))), 0.35)
    core.on_failure(0, "token gone", 0.65)      # its schedule: step 6 by then (7: on its way)
    [f] = core.tracker.failures
    assert {(0, 4), (0, 5), (0, 6), (0, 7)} <= set(f.may_be_in)          # the old path
    assert {(1, 4), (1, 5), (1, 6)} <= set(f.may_be_in)                  # the spliced one
    assert (0, 8) not in f.may_be_in and (1, 7) not in f.may_be_in       # not past its schedule


def test_a_survivor_told_only_in_a_lost_robots_first_cell_steps_back_out_of_it():
    """Robot 0 dies unheard in row 1; it may stand in (1, 5)..(1, 8).  Robot
    1 comes up from row 2 and enters (1, 5) at step 6, the first step a
    splice can reach (the margin, 2 steps, after step 4): it cannot be kept
    out of it, but it steps back into (2, 5) at once and is re-routed from
    there, through none of the other cells.  Before, it drove on through
    them all (fuzzed: into the lost robot, which stood two cells on)."""
    from coordinator.mission import MissionCore
    from protocol.messages import Progress, Splice

    free = np.ones((3, 12), dtype=bool)
    path0 = [(1, c) for c in range(3, 12)]
    path1 = [(2, c) for c in range(6)] + [(1, c) for c in range(5, 12)]
    core = MissionCore(free, [(1, 3), (2, 0)], {0: path0, 1: path1}, speed=10.0, margin_s=0.2)
    core.start()
    core.on_message(0, Progress(0, ((1, 1, 4, 100), (2, 1, 5, 200))), 0.25)
    core.on_message(1, Progress(1, tuple((k, 2, k, 100 * k) for k in range(1, 5))), 0.42)
    core.on_failure(0, "token gone", 0.45)
    blocked = {(1, 5), *core.tracker.failures[0].may_be_in}
    assert {(1, 6), (1, 7), (1, 8)} <= blocked
    out = core.replan(0.45)
    [sp] = [m for _, m in out if isinstance(m, Splice) and m.robot == 1]
    new = core.paths[1]
    assert sp.step == 6 and new[:7] == path1[:7]      # into (1, 5): told too late for that
    assert new[7] == (2, 5)                           # and straight back out
    assert not blocked & set(new[8:])                 # then round the rest
    assert {(1, c) for c in range(9, 12)} <= set(new) # its own cells past them still covered
