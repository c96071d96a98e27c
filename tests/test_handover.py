"""coordinator.handover: the pieces of a dead robot's walk and who takes them."""
import itertools

import numpy as np
import pytest

from coordinator import handover


def _corridor_case():
    """Two rows of 20 free cells; robot 0 dies on its first cell of row 0,
    robot 1 walks row 1 left to right: it ends beside the *end* of the dead
    robot's walk, 19 cells from its start."""
    free = np.ones((2, 20), dtype=bool)
    paths = {0: [(0, c) for c in range(20)], 1: [(1, c) for c in range(20)]}
    covered = {(0, 0), (1, 0)}
    return free, paths, covered


def test_a_piece_is_walked_the_way_that_ends_sooner():
    free, paths, covered = _corridor_case()
    ho = handover.hand_over(free, paths, 0, {0: 0}, covered, margin=2)
    # in at the walk's last cell, beside its own end, and back along the
    # row: 19 steps of its own, 1 over, 18 back (walked forwards, from the
    # far end's first cell, it would be 19 + 19 + 18 = 56)
    assert ho.finish <= 19 + 1 + 18 + 1
    new = handover.timed_paths(ho, free, paths, {0: 0})
    got = new[1]
    assert got[:20] == paths[1]                        # its own path first
    assert {(0, c) for c in range(1, 20)} <= set(got)  # then all the dead one left
    assert len(got) - 1 <= ho.finish
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in zip(got, got[1:]))


def test_the_takeover_baseline_walks_the_dead_path_as_it_was():
    # (Hazon and Kaminka's takeover: the remaining path itself, not reversed)
    free, paths, covered = _corridor_case()
    ho = handover.hand_over(free, paths, 0, {0: 0}, covered, margin=2, whole=True)
    assert ho.pieces[1] == [[(0, c) for c in range(1, 20)]]


def test_a_survivor_too_close_to_a_dead_robot_to_be_turned_still_takes_its_work():
    """The last survivor's path runs through the dead robot's cell within the
    margin (it cannot be told in time: it bumps into it), then on: it takes
    the dead robot's work from there (found by fuzzing 3 kills: before, a
    late survivor took nothing, and the work was left undone)."""
    free = np.ones((2, 10), dtype=bool)
    dead_path = [(0, c) for c in range(5, 10)]
    late = [(0, 4), (0, 5), (1, 5), (1, 4), (1, 3)]
    paths = {0: dead_path, 1: late}
    ho = handover.hand_over(free, paths, 0, {0: 0}, {(0, 5), (0, 4)}, margin=2)
    assert ho is not None and ho.starts[1] >= 2
    assert {x for w in ho.pieces[1] for x in w} == {(0, c) for c in range(6, 10)}
    new = handover.timed_paths(ho, free, paths, {0: 0})[1]
    assert new[:3] == late[:3]                            # as it was, within the margin
    assert {(0, c) for c in range(6, 10)} <= set(new[3:])
    assert (0, 5) not in new[3:]                          # and never again where it lies
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in zip(new, new[1:]))


def test_a_survivors_own_cells_cut_off_from_it_by_a_dead_robot_go_to_one_beside_them():
    """Two rooms and a one-cell door, where robot 0 dies.  Robot 1's path
    was to go through the door and cover the right room: it cannot now, and
    robot 2, in the right room, takes those cells (found by fuzzing: 81
    cells of the office were left so, though reachable)."""
    free = np.ones((3, 11), dtype=bool)
    free[:, 5] = False
    free[1, 5] = True                                           # the door
    right = [(r, c) for r in range(3) for c in range(6, 11)]
    tour = [(1, 6), (0, 6), (0, 7), (0, 8), (1, 8), (1, 7), (2, 7), (2, 6)]
    paths = {0: [(1, 5), (1, 6)],                                # dies in the door
             1: [(1, c) for c in range(5)] + [(1, 5)] + tour,
             2: [(2, 10), (1, 10), (0, 10), (0, 9), (1, 9), (2, 9), (2, 8)]}
    covered = {(r, c) for r in range(3) for c in range(5)} | {(1, 5), (2, 10)}
    ho = handover.hand_over(free, paths, 0, {0: 0}, covered, margin=2)
    assert ho is not None
    taken = {x for w in ho.pieces.get(2, []) for x in w}
    assert set(tour) <= taken                                    # robot 1's far cells
    assert not {x for w in ho.pieces.get(1, []) for x in w} & set(tour)
    new = handover.timed_paths(ho, free, paths, {0: 0})
    assert set(right) <= set(new[2]) | set(paths[2][:1])
    assert (1, 5) not in new[1][1:] and (1, 5) not in new[2]     # nobody into the door
    for p in new.values():
        assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in zip(p, p[1:]))


def test_cells_cut_off_from_all_but_a_survivor_that_bumps_past_the_dead_robot_go_to_it():
    """Robot 0 dies in the door; robot 1, a step behind it, cannot be turned
    in time and goes through (it bumps into it): it is then the one robot on
    the far side, and takes robot 2's cells there, which robot 2 cannot
    reach any more (fuzzed: 224 office cells were left so)."""
    free = np.ones((3, 11), dtype=bool)
    free[:, 5] = False
    free[1, 5] = True                                           # the door
    tour = [(0, 6), (0, 7), (0, 8), (1, 8), (2, 8), (2, 7), (2, 6)]
    paths = {0: [(1, 5), (1, 6)],                                # dies in the door
             1: [(1, 4), (1, 5), (1, 6), (1, 7)],                # within the margin of it
             2: [(2, c) for c in range(5)] + [(1, 4), (1, 5), (1, 6)] + tour}
    covered = {(r, c) for r in range(3) for c in range(5)} | {(1, 5)}
    ho = handover.hand_over(free, paths, 0, {0: 0}, covered, margin=2)
    assert ho is not None
    assert set(tour) <= {x for w in ho.pieces.get(1, []) for x in w}
    new = handover.timed_paths(ho, free, paths, {0: 0})
    assert set(tour) <= set(new[1])
    assert (1, 5) not in new[2][1:]                              # nobody else into the door


def _office_failures():
    """The docked office's plan (6 robots), and one robot lost at a quarter,
    half and three quarters of it: (paths, now, dead, covered) each."""
    from coordinator.plan import RunConfig
    from coordinator.planner import plan_in_process
    from stc.maps import load_map
    from stc.maps.starts import docked_starts

    gm = load_map("office")
    plan = plan_in_process(gm, docked_starts(gm, 6), RunConfig(improve=True)).plan
    paths = {r["id"]: [tuple(x) for x in r["path"]] for r in plan["robots"] if r["alive"]}
    T = max(len(p) - 1 for p in paths.values())
    out = []
    for frac in (0.25, 0.5, 0.75):
        for v in (0, 3, 5):
            now = int(frac * T)
            out.append((paths, now, {v: now}, {x for p in paths.values() for x in p[:now + 1]}))
    return gm, out


def test_shifted_boundaries_between_the_last_finisher_and_its_neighbour_are_never_later(
        monkeypatch):
    """On the office's failures: the hand-over with its last finisher's
    boundaries shifted (``shift_boundaries``) is never later than without,
    sooner on some, and the timed paths still walk every piece."""
    gm, failures = _office_failures()
    sooner = 0
    for paths, now, dead, covered in failures:
        got = []
        for shift in (False, True):
            monkeypatch.setattr(handover, "SHIFT", shift)
            got.append(handover.hand_over(gm.free, paths, now, dead, covered))
        sooner += got[1].finish < got[0].finish
        new = handover.timed_paths(got[1], gm.free, paths, dead)
        walked = {x for r, p in paths.items() if r not in dead for x in new.get(r, p)}
        assert {x for ps in got[1].pieces.values() for w in ps for x in w} <= walked
    assert sooner > 0


def test_shares_by_subsets_of_takers_find_what_the_greedy_misses(monkeypatch):
    """On the docked office (6 robots), one robot lost at a quarter, half and
    three quarters of the plan: the shares by subsets of takers
    (``assign_sets``) are never later than the greedy's alone, sooner on
    some, and every cell the dead robot left is in a piece."""
    gm, failures = _office_failures()
    greedy = tuple(s for s in handover.SHARES if not s[1])
    monkeypatch.setattr(handover, "SHIFT", False)   # (the shares alone)
    sooner = 0
    for paths, now, dead, covered in failures:
        got = []
        for shares in (greedy, handover.SHARES):
            monkeypatch.setattr(handover, "SHARES", shares)
            got.append(handover.hand_over(gm.free, paths, now, dead, covered))
        sooner += got[1].finish < got[0].finish
        left = {x for w in handover.orphaned_walks(
            paths, now, dead, covered, handover.dead_obstacles(paths, dead)) for x in w}
        for ho in got:   # (all the dead robot's work, in pieces)
            assert left <= {x for ps in ho.pieces.values() for w in ps for x in w}
    assert sooner > 0


def test_a_robot_that_finds_no_timed_way_is_timed_first_then_a_cell_is_left_only_if_asked(
        monkeypatch):
    """A dead end (0, 0), whose only way in is (0, 1).  Robot 1 leaves its
    path first and parks in (0, 1); robot 2, timed after it, must enter the
    dead end: no way.  Timed first, it goes in and out before robot 1
    parks (found by fuzzing: one cell left so).  Where a robot that keeps
    its path parks in the way (it is not timed again), the cell is left,
    and only when asked (``skipped``)."""
    free = np.array([[True, True, True, True],
                     [False, True, True, True]])
    paths = {0: [(1, 3)],                                 # dead
             1: [(1, 2), (1, 1), (0, 1)],                  # parks in the way in
             2: [(0, 3), (0, 2), (0, 3)]}
    ho = handover.Handover({1: [], 2: [[(0, 1), (0, 0)]]}, {1: 0, 2: 0}, {(1, 3): 0}, 0)
    with monkeypatch.context() as mp:
        mp.setattr(handover, "REORDERS", 0)               # (in the order they leave)
        with pytest.raises(handover.NoWay):
            handover.timed_paths(ho, free, paths, {0: 0})
    new = handover.timed_paths(ho, free, paths, {0: 0})
    assert (0, 0) in new[2] and (0, 1) in new[1]
    for p in new.values():
        assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in zip(p, p[1:]))
    assert all(new[1][k] != new[2][k] for k in range(min(len(new[1]), len(new[2]))))
    # robot 1 keeps its path (it is not a mover): it parks in (0, 1) at step 2
    ho = handover.Handover({2: [[(1, 2), (1, 1), (0, 1), (0, 0)]]}, {2: 2}, {(1, 3): 0}, 0)
    paths[2] = [(0, 3), (0, 2), (1, 2)]
    with pytest.raises(handover.NoWay):
        handover.timed_paths(ho, free, paths, {0: 0})
    skipped = []
    new = handover.timed_paths(ho, free, paths, {0: 0}, skipped=skipped)
    assert skipped == [(0, 0)] and (0, 0) not in new[2]


def test_without_reversal_every_piece_is_walked_the_dead_robots_way():
    """The ladder's rungs without reversed stretches (``reverse=False``: a
    taker at the end of a reversed stretch may park in a door another must
    pass) walk every piece as the dead robot would have, with the other
    shares too (review: the shares from the walks' ends walked them back)."""
    gm, failures = _office_failures()
    reversed_seen = 0
    for paths, now, dead, covered in failures:
        walks = handover.orphaned_walks(paths, now, dead, covered,
                                        handover.dead_obstacles(paths, dead))
        for rev in (False, True):
            ho = handover.hand_over(gm.free, paths, now, dead, covered, relays=0, reverse=rev)
            for ps in ho.pieces.values():
                for p in ps:
                    forward = any(w[k:k + len(p)] == p for w in walks
                                  for k in range(len(w) - len(p) + 1))
                    if not rev:
                        assert forward, p
                    reversed_seen += rev and len(p) > 1 and not forward
    assert reversed_seen > 0   # (with reversal some are: the check can tell)


def test_a_slow_robot_leaves_a_cell_only_once_it_has_held_it_its_pace():
    """A robot of pace 2 (a tick path: each cell held 2 ticks) sent off at
    the first tick of a cell's run: it holds the cell its second tick before
    it moves on (before, it left a tick early; the slow robot then ran a
    tick late for the rest of its path, into a robot planned to follow it a
    tick behind: fuzzed, a fleet at 20, 40 and 80 cells/s)."""
    free = np.ones((2, 4), dtype=bool)
    slow = [(0, 0), (0, 0), (0, 1), (0, 1), (0, 2), (0, 2)]
    paths = {0: [(1, 3)], 1: slow}
    ho = handover.Handover({1: [[(1, 1)]]}, {1: 2}, {(1, 3): 0}, 0)
    new = handover.timed_paths(ho, free, paths, {0: 0}, pace={1: 2})[1]
    assert new[:4] == slow[:4]                       # (0, 1) held its 2 ticks
    runs = [len(list(g)) for _, g in itertools.groupby(new)]
    assert all(n >= 2 for n in runs), new            # every cell its pace at least
    assert (1, 1) in new
