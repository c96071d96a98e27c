"""The mission's membership (issue 16: "the survivors agree on the new
membership"): every hand-over starts a numbered membership, sent to every
robot before the splices, which carry its number; members acknowledge it
until all have, a robot left out of it halts for good, and a splice older
than the last one an agent took is stale."""
from __future__ import annotations

import numpy as np
import pytest

from coordinator.mission import MEMBERS_EVERY, MissionCore
from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from execution.check import check_timeline
from execution.executor import Executor
from execution.robot import SimulatedRobot
from protocol.codec import Limits, decode, encode
from protocol.messages import COORD, Members, MembersAck, Splice
from sim.mission import MissionFaults, simulate_mission
from stc.maps import load_map, random_starts


def _core():
    free = np.ones((3, 8), dtype=bool)
    paths = {r: [(r, c) for c in range(8)] for r in range(3)}
    return MissionCore(free, [(0, 0), (1, 0), (2, 0)], paths, speed=10.0)


def test_a_hand_over_sends_the_new_membership_first_and_its_splices_carry_its_number():
    core = _core()
    core.on_failure(1, "token gone", 0.1)
    out = core.replan(0.1)
    members = [(d, m) for d, m in out if isinstance(m, Members)]
    splices = [m for _, m in out if isinstance(m, Splice)]
    assert sorted(d for d, _ in members) == [0, 1, 2]         # the dead robot learns it too
    assert {m for _, m in members} == {Members(1, (0, 2))}
    assert out[:len(members)] == members                       # before any splice
    assert splices and all(s.epoch == 1 for s in splices)
    assert core.epoch == 1 and core.memberships[-1].agreed_at is None


def test_a_membership_is_sent_again_until_every_member_acknowledges_it():
    core = _core()
    core.on_failure(1, "token gone", 0.1)
    core.replan(0.1)
    assert [m for _, m in core.tick(0.1 + MEMBERS_EVERY / 2) if isinstance(m, Members)] == []
    again = [d for d, m in core.tick(0.11 + MEMBERS_EVERY) if isinstance(m, Members)]
    assert again == [0, 2]
    core.on_message(0, MembersAck(0, 1), 0.4)
    core.on_message(1, MembersAck(1, 1), 0.4)     # (not a member: no say)
    core.on_message(2, MembersAck(2, 0), 0.4)     # (an old number)
    assert core.memberships[-1].agreed_at is None
    again = [d for d, m in core.tick(0.37 + MEMBERS_EVERY) if isinstance(m, Members)]
    assert again == [2]
    core.on_message(2, MembersAck(2, 1), 0.7)
    assert core.memberships[-1].agreed_at == 0.7
    assert [m for _, m in core.tick(2.0) if isinstance(m, Members)] == []


def _executor():
    path = [(0, c) for c in range(10)]
    return Executor(0, path, SimulatedRobot(10.0), 10.0)


def test_a_member_acknowledges_and_a_robot_left_out_halts_for_good():
    ex = _executor()
    assert ex.on_members(1, (0, 2)) == [(COORD, MembersAck(0, 1))]
    assert ex.on_members(1, (0, 2)) == [(COORD, MembersAck(0, 1))]   # (again: an ack may be lost)
    assert not ex.halted
    assert ex.on_members(2, (2,)) == [] and ex.halted and ex.left_out
    assert ex.on_members(3, (0, 2)) == [] and ex.halted                # (for good)


def test_a_splice_older_than_the_last_one_taken_is_stale_and_a_membership_alone_is_not():
    ex = _executor()
    # a newer membership says nothing of the splices on their way: a hand-over
    # splices only the robots it changes (found: its resends overtook an older
    # hand-over's splices, which were dropped, and cells went uncovered)
    ex.on_members(2, (0,))
    assert ex.splice(3, [(0, 3), (1, 3), (1, 4), (0, 4)], None, 1) is True
    assert ex.splice(5, [(1, 4), (1, 5)], None, 2) is True
    before = list(ex.path)
    assert ex.splice(4, [(1, 3), (0, 3)], None, 1) is False   # planned before the last one taken
    assert ex.path == before


def test_the_membership_messages_cross_the_wire():
    lim = Limits(robots=4, vertices=16)
    for msg in (Members(3, (0, 2, 3)), MembersAck(2, 3), Splice(1, 4, ((0, 4), (1, 4)), 400, 2)):
        got = decode(encode(msg, COORD if not isinstance(msg, MembersAck) else 2), lim)
        assert got[-1] == msg


@pytest.fixture(scope="module")
def case():
    gm = load_map("random:40x40:0.1:mega:2")
    starts = random_starts(gm, 8, 3)
    plan = plan_in_process(gm, starts, RunConfig(improve=True)).plan
    paths = {r["id"]: [tuple(x) for x in r["path"]] for r in plan["robots"] if r["alive"]}
    return gm, starts, paths


@pytest.mark.parametrize("seed", range(3))
def test_the_survivors_agree_on_each_membership_over_a_lossy_wire(case, seed):
    """Three kills and a pause past the lease, 10 % of messages lost (each
    way), doubled and late: every membership is agreed by all its members
    still alive, or followed by the next; every survivor ends in the last;
    the robot that came back from its pause is out and stays halted."""
    gm, starts, paths = case
    T = max(len(p) for p in paths.values()) / 40.0
    faults = MissionFaults(kills=[(0.2 * T, 1), (0.5 * T, 4), (0.7 * T, 6)],
                           pauses=[(0.3 * T, 0.3 * T, 2)], lease=0.1 * T,
                           loss=0.1, dup=0.1, delay=0.02)
    m = simulate_mission(gm.free, starts, paths, faults, speed=40.0, seed=seed)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures,
                         tolerance=0.002, grace=0.5)
    assert chk.ok, chk.problems
    ms = m.core.memberships
    assert [x.epoch for x in ms] == list(range(1, len(ms) + 1)) and len(ms) >= 3
    # each membership agreed, or superseded before all had acknowledged it
    # (a member lost first); the last one agreed by every survivor
    assert ms[-1].agreed_at is not None
    assert all(set(x.acked) >= set(x.alive) - set(m.core.dead) for x in ms if x.agreed_at)
    assert set(ms[-1].alive) == set(paths) - {1, 2, 4, 6}


def test_a_hand_over_that_cannot_be_timed_makes_no_membership(monkeypatch):
    """Every try refused, the last resort too (the first try, leaving the
    cells no timed way reaches): the core raises (the swarm keeps the
    survivors' paths) and records no membership, whose Members would never
    go out; the takeover strategy tries once, not five times the same
    (review), then its last resort."""
    from coordinator import handover

    calls = []

    def refuse(ho, *a, **k):
        calls.append(ho)
        raise RuntimeError("injected: no way")

    monkeypatch.setattr(handover, "timed_paths", refuse)
    for strategy, tries in (("handover", 5 + 1), ("takeover", 1 + 1)):
        calls.clear()
        core = _core()
        core.strategy = strategy
        core.on_failure(1, "token gone", 0.1)
        with pytest.raises(RuntimeError):
            core.replan(0.1)
        assert len(calls) == tries and core.memberships == []
