"""The agent's mission driver (agents/mission.py), sans-I/O: it drives its
robot from an Execute, follows splices, and refuses one that comes too late,
stopping its robot and telling the coordinator (whose plan for it no longer
holds); a freeze past the lease halts it."""
from __future__ import annotations

from agents.mission import MissionDriver
from protocol.messages import COORD, Execute, Fault, Splice

ROW = tuple((0, c) for c in range(8))


def _driving(speed=10.0):
    d = MissionDriver(0, speed, lease=1.0)
    d.on_message(Execute(0, 0, ROW), 100.0)       # mission time 0 at wall 100
    return d


def _at_step(d: MissionDriver, k: int) -> None:
    for j in range(1, k + 1):
        d.tick(100.0 + j * 0.1 + 0.001)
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
