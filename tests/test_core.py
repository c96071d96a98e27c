"""The coordinator's sans-I/O core driven alone: membership epochs and the log."""
from __future__ import annotations

from coordinator.core import CoordinatorCore, CoreConfig
from protocol.messages import (ALL, Award, Batch, Begin, Done, Hello, Pause, Paused, Release,
                               Report, Resume)


def _awards(first: int, last: int, winner: int) -> tuple[Award, ...]:
    return tuple(Award(k, 100 + k, winner, 4 * k, -1, 0) for k in range(first, last + 1))


def _started(n: int = 3) -> CoordinatorCore:
    core = CoordinatorCore(n, CoreConfig(stall_timeout=1.0, pause_retry=0.25))
    core.start(0.0)
    out = []
    for r in range(n):
        out += core.on_message(r, Hello(r, 1000 + r), 0, 0.0)
    assert out == [(ALL, Begin(tuple(range(n))))]
    return core


def _resume(out) -> Resume:
    (dest, msg), = out
    assert dest == ALL and isinstance(msg, Resume), out
    return msg


def _pause_and_resume(core: CoordinatorCore, applied: dict[int, int], log, now: float) -> Resume:
    """Every member answers the pause in progress with how far its log goes."""
    out = []
    for r, k in applied.items():
        out += core.on_message(r, Paused(core.epoch, r, k, tuple(log[:k])), core.epoch, now)
    return _resume(out)


def test_a_robot_declared_dead_cannot_plant_log_entries():
    """Robot 2 is released in epoch 1, comes back and answers with entries it
    decided alone: none of them may reach a survivor in a later Resume."""
    core = _started()
    log = list(_awards(1, 3, 0))
    core.on_message(0, Batch(tuple(log)), 0, 0.1)
    out = core.on_alive(2, False, 0.2)
    assert out == [(ALL, Pause(1, 3))]
    res1 = _pause_and_resume(core, {0: 3, 1: 3}, log, 0.3)
    assert res1.members == (0, 1)
    assert res1.entries == (Release(4, 2),)
    log.append(res1.entries[0])
    # robot 2 wakes up: a Paused of the current epoch, a Batch and a Done with
    # entries 5 and 6 that give it vertices
    forged = _awards(5, 6, 2)
    assert core.on_message(2, Paused(1, 2, 6, (*log, *forged)), 1, 0.4) == []
    core.on_message(2, Batch(forged), 1, 0.4)
    core.on_message(2, Done(6, forged), 1, 0.4)
    core.on_message(2, Report(2, 9, (), (), ()), 1, 0.4)
    assert 5 not in core.log and 6 not in core.log
    assert core.done_k is None and 2 not in core.reports
    # the survivors stall before entry 5: the next Resume hands them nothing of robot 2's
    out = core.tick(2.0)
    assert out == [(ALL, Pause(2, 4))]
    res2 = _pause_and_resume(core, {0: 4, 1: 4}, log, 2.1)
    assert res2.members == (0, 1)
    assert all(type(a) is not Award or a.winner != 2 for a in res2.entries), res2.entries
    assert core.auctions == 4


def test_entries_from_an_older_epoch_are_not_learnt_from_a_batch():
    """A batch a member sent before the membership change arrives late: its
    entries come again in that member's Paused tail, so the batch is ignored."""
    core = _started()
    core.on_alive(2, False, 0.1)
    late = _awards(1, 2, 0)
    core.on_message(0, Batch(late), 0, 0.2)
    assert core.log == {}
    res = _pause_and_resume(core, {0: 2, 1: 0}, list(late), 0.3)
    assert [a.k for a in res.entries] == [1, 2, 3]
    assert res.entries[2] == Release(3, 2)


def test_members_entries_of_the_current_epoch_are_learnt():
    core = _started()
    core.on_message(1, Batch(_awards(1, 64, 1)), 0, 0.1)
    assert core.auctions == 64
    core.on_message(1, Done(66, _awards(65, 66, 1)), 0, 0.2)
    assert core.auctions == 66 and core.done_k == 66
