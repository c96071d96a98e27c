"""The agent's mission driver (agents/mission.py), sans-I/O: it drives its
robot from an Execute, follows splices, and refuses one that comes too late,
stopping its robot and telling the coordinator (whose plan for it no longer
holds); a freeze past the lease halts it, and so does a link that stays
silent for half the lease."""
from __future__ import annotations

from agents.mission import MissionDriver
from protocol.messages import COORD, Execute, Fault, ProgressAck, Splice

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


def test_unacknowledged_for_half_the_lease_it_halts_and_says_why():
    """A lost link: the steps go out and nothing comes back.  At half the
    1 s lease the robot halts where it is (the coordinator gives its work
    away after a whole lease) and a "link" Fault goes out, in case the link
    is back; while acks come, it drives on."""
    d = _driving()
    _at_step(d, 3)                       # acknowledged so far
    out = []
    t = 100.3
    while d.running:
        t += 0.02
        out += d.tick(t)
        assert t < 101.0, "still driving 0.7 s after the last ack"
    assert d.link_lost
    # halted half a lease after the first step left unacknowledged (step 4,
    # due at mission time 0.4 s: wall 100.4), not before, and not much later
    assert 100.4 + 0.5 <= t <= 100.4 + 0.5 + 0.05
    faults = [m for dest, m in out if isinstance(m, Fault)]
    assert [(f.kind, f.step) for f in faults] == [("link", d.executor.step)]
    step = d.executor.step
    d.tick(t + 1.0)
    assert d.executor.step == step       # it goes no further
