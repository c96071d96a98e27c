"""The agent's mission driver (agents/mission.py), sans-I/O: it drives its
robot from an Execute, follows splices, and refuses one that comes too late,
stopping its robot and telling the coordinator (whose plan for it no longer
holds); a freeze past the lease halts it, and so does a link that stays
silent for half the lease."""
from __future__ import annotations

import pytest

from agents.mission import MissionDriver
from protocol.messages import COORD, Execute, Fault, Members, Progress, ProgressAck, Splice

ROW = tuple((0, c) for c in range(8))


def _driving(speed=10.0):
    d = MissionDriver(0, speed, lease=1.0)
    d.on_message(Execute(0, 0, ROW), 100.0)       # mission time 0 at wall 100
    return d


def _at_step(d: MissionDriver, k: int) -> None:
    """Drive to step k, the coordinator acknowledging each step as it comes."""
    for j in range(1, k + 1):
        d.tick(100.0 + j * 0.1 + 0.001)
        d.on_message(ProgressAck(0, d.executor.step), 100.0 + j * 0.1 + 0.002)
    assert d.executor.step == k


def test_a_timely_splice_is_followed():
    d = _driving()
    _at_step(d, 3)
    out = d.on_message(Splice(0, 5, ((0, 5), (1, 5)), 500), 100.35)
    assert out == [] and d.running and d.refused == 0
    assert d.executor.path[5:] == [(0, 5), (1, 5)]


def test_a_late_splice_stops_the_robot_and_is_reported():
    d = _driving()
    _at_step(d, 6)
    out = d.on_message(Splice(0, 4, ((0, 4), (1, 4)), 400), 100.62)
    assert d.refused == 1 and not d.running
    assert len(out) == 1
    dest, msg = out[0]
    assert dest == COORD and isinstance(msg, Fault)
    assert (msg.robot, msg.step, msg.kind) == (0, 6, "refused")
    assert abs(msg.t_ms - 620) <= 1
    before = d.executor.step
    d.tick(101.5)
    assert d.executor.step == before       # halted: it goes no further


def test_woken_after_a_freeze_past_the_lease_it_halts_at_once():
    d = _driving()
    d.tick(100.1)
    d.tick(102.0)          # 1.9 s since the last tick: past the 1 s lease
    assert d.frozen and not d.running


def _unheard_until_halted(d: MissionDriver, t: float, limit: float) -> tuple[float, list]:
    out = []
    while d.running:
        t += 0.02
        out += d.tick(t)
        assert t < limit, f"still driving at {t:.2f}"
    return t, out


@pytest.mark.parametrize("lease, timeout", [(1.0, 0.9), (3.0, 2.0), (10.0, 5.0)])
def test_unacknowledged_long_enough_it_halts_and_says_why(lease, timeout):
    """A lost link: the steps go out and nothing comes back.  After half the
    lease, at least 2 s (LINK_FLOOR_S: the acks' cadence and a coordinator
    busy with a hand-over must not trip it) but within the lease (the
    coordinator blocks the cells the robot may have reached by then), the
    robot halts where it is and a "link" Fault goes out, after every step
    not acknowledged (in case the link is back)."""
    row = tuple((0, c) for c in range(40))
    d = MissionDriver(0, 2.0, lease=lease)        # 2 cells/s
    assert d.cfg.link_timeout == timeout
    d.on_message(Execute(0, 0, row), 100.0)
    d.tick(100.51)
    d.on_message(ProgressAck(0, d.executor.step), 100.52)   # step 1 acknowledged
    t, out = _unheard_until_halted(d, 100.52, 100.52 + timeout + 1.0)
    assert d.link_lost
    # halted its timeout after the first step left unacknowledged (step 2,
    # due at mission time 1.0 s: wall 101.0), not before, and not much later
    assert 101.0 + timeout <= t <= 101.0 + timeout + 0.05
    step = d.executor.step
    assert 1 < step < len(row) - 1
    faults = [m for dest, m in out if isinstance(m, Fault)]
    assert [(f.kind, f.step) for f in faults] == [("link", step)]
    # the steps the coordinator has not acknowledged went out again just before it
    last = out[-2][1]
    assert isinstance(last, Progress) and [x[0] for x in last.reached] == list(range(2, step + 1))
    d.tick(t + 1.0)
    assert d.executor.step == step       # it goes no further


def test_a_robot_at_its_end_never_halts():
    d = MissionDriver(0, 10.0, lease=10.0)
    d.on_message(Execute(0, 0, ROW), 100.0)
    t = 100.0
    while not d.executor.done:       # nothing is ever acknowledged
        t += 0.02
        d.tick(t)
    for _ in range(500):             # 10 s at its end, unheard
        t += 0.02
        assert not any(isinstance(m, Fault) for _, m in d.tick(t))
    assert not d.link_lost


def test_a_halted_robot_takes_no_splice_and_refuses_none():
    """A robot halted for good (left out of the membership, or its link lost)
    follows no splice, and does not answer one with a "refused" Fault, which
    would hand its work over again (review)."""
    d = MissionDriver(0, 10.0)
    d.on_message(Execute(0, 0, tuple((0, c) for c in range(10))), 100.0)
    d.tick(100.3)
    assert d.on_message(Members(1, (1, 2)), 100.3) == []      # left out: halts
    assert not d.running
    before = list(d.executor.path)
    out = d.on_message(Splice(0, 6, ((0, 6), (1, 6)), 600, 1), 100.35)
    assert not any(isinstance(m, Fault) for _, m in out)
    assert d.executor.path == before
