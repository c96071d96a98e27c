"""The executor: rate-limited Pose/Progress, go-back-N resends, stuck and
silent robots, splices; and properties over random paths, faults and splices."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from execution.executor import ExecConfig, Executor, SpliceError
from execution.robot import SimulatedRobot
from protocol.messages import Fault, Pose, Progress

LOOP = [(0, 0), (0, 1), (0, 2), (1, 2), (1, 1), (1, 0), (2, 0), (2, 1), (2, 2)]


def tick_until(ex: Executor, until: float, dt: float = 0.01, start: float = 0.0):
    """-> [(now, message)] for every message the executor sent."""
    out = []
    k = 0
    while start + k * dt <= until + 1e-9:
        now = start + k * dt
        out += [(now, m) for _, m in ex.on_tick(now)]
        k += 1
    return out


def of(msgs, typ):
    return [(t, m) for t, m in msgs if isinstance(m, typ)]


def test_progress_and_poses_are_rate_limited_and_carry_every_step():
    cfg = ExecConfig(pose_every=0.2, progress_every=0.15, heartbeat=1.0, resend_after=None)
    path = [(0, c) for c in range(200)]
    ex = Executor(0, path, SimulatedRobot(200.0), 200.0, cfg)
    msgs = tick_until(ex, 3.0)
    prog = of(msgs, Progress)
    poses = of(msgs, Pose)
    for (a, _), (b, _) in zip(prog, prog[1:]):
        assert b - a >= 0.15 - 1e-9
    for (a, _), (b, _) in zip(poses, poses[1:]):
        assert b - a >= 0.2 - 1e-9
    steps = [q for _, m in prog for q in m.reached]
    assert [q[0] for q in steps] == list(range(200))
    assert [(q[1], q[2]) for q in steps] == path
    assert [q[3] for q in steps] == [round(k * 5) for k in range(200)]   # 5 ms a step
    # Moving, a pose as often as allowed; done (from ~1 s on), one per heartbeat.
    moving = [t for t, _ in poses if t < 1.0]
    still = [t for t, _ in poses if t > 1.2]
    assert len(moving) >= 4
    assert 1 <= len(still) <= 2
    assert poses[-1][1].remaining == 0 and poses[-1][1].step == 199


def test_unacknowledged_steps_go_out_again_and_acknowledged_ones_do_not():
    cfg = ExecConfig(progress_every=0.1, resend_after=0.5)
    ex = Executor(3, LOOP, SimulatedRobot(10.0), 10.0, cfg)
    msgs = tick_until(ex, 1.6)
    steps = [q[0] for _, m in of(msgs, Progress) for q in m.reached]
    # Nobody acknowledged: step 0 went out at 0, again at 0.5, 1.0 and 1.5.
    assert steps.count(0) == 4
    assert not ex.finished
    ex.on_ack(8)
    assert ex.finished
    later = tick_until(ex, 4.0, start=1.61)
    assert not of(later, Progress)
    # A partial ack: the rest goes again from there, not from the start.
    ex2 = Executor(3, LOOP, SimulatedRobot(10.0), 10.0, cfg)
    tick_until(ex2, 0.95)
    ex2.on_ack(4)
    again = [q[0] for _, m in of(tick_until(ex2, 2.0, start=0.96), Progress) for q in m.reached]
    assert again and min(again) == 5


def test_a_stuck_robot_is_reported_after_stuck_after_and_again_each_heartbeat():
    cfg = ExecConfig(stuck_after=1.0, heartbeat=0.5)
    rob = SimulatedRobot(10.0)
    ex = Executor(1, [(0, c) for c in range(50)], rob, 10.0, cfg)
    rob.stick(0.32)         # reaches step 3 at 0.3; step 4 was due at 0.4
    faults = of(tick_until(ex, 3.0), Fault)
    assert faults[0][0] == pytest.approx(1.4, abs=0.011)
    assert faults[0][1] == Fault(1, 3, faults[0][1].t_ms, "stuck")
    assert [round(t, 2) for t, _ in faults] == pytest.approx([1.4, 1.9, 2.4, 2.9], abs=0.011)
    assert ex.stuck


def test_a_robot_that_went_quiet_is_silent_and_a_short_pause_is_no_fault():
    cfg = ExecConfig(stuck_after=1.0)
    dead = SimulatedRobot(10.0)
    ex = Executor(0, [(0, c) for c in range(50)], dead, 10.0, cfg)
    dead.kill(0.25)
    faults = of(tick_until(ex, 2.0), Fault)
    assert faults and faults[0][1].kind == "silent" and faults[0][1].step == 2
    paused = SimulatedRobot(10.0)
    ex = Executor(0, [(0, c) for c in range(50)], paused, 10.0, cfg)
    paused.pause(0.25, 0.8)
    assert not of(tick_until(ex, 6.5), Fault)
    assert ex.done


def test_waits_and_a_late_schedule_are_not_stuck_and_a_finished_robot_never_is():
    cfg = ExecConfig(stuck_after=0.5)
    path = [(0, 0)] * 30 + [(0, 1)]           # 3 s of waiting, at 10 steps/s
    ex = Executor(0, path, SimulatedRobot(10.0), 10.0, cfg)
    assert not of(tick_until(ex, 10.0), Fault) and ex.done
    # A splice whose plan has the robot wait 5 s at its cell before going on.
    ex = Executor(0, [(0, 0), (0, 1)], SimulatedRobot(10.0), 10.0, cfg)
    tick_until(ex, 0.5)
    ex.splice(1, [(0, 1), (0, 2)], at=5.0)
    msgs = tick_until(ex, 7.0, start=0.51)
    assert not of(msgs, Fault)
    reached = [q for _, m in of(msgs, Progress) for q in m.reached]
    assert reached[-1][:3] == (2, 0, 2) and reached[-1][3] >= 5100


def test_splices_that_do_not_start_where_the_robot_is_are_refused():
    ex = Executor(0, LOOP, SimulatedRobot(10.0), 10.0)
    tick_until(ex, 0.3)         # at step 3, (1, 2)
    assert ex.step == 3
    with pytest.raises(SpliceError, match="already at step 3"):
        ex.splice(2, [(0, 2), (0, 3)])
    with pytest.raises(SpliceError, match=r"the robot is in \[1, 2\]"):
        ex.splice(3, [(1, 3), (1, 4)])
    with pytest.raises(SpliceError, match=r"will be in \[2, 0\]"):
        ex.splice(6, [(2, 1)])
    with pytest.raises(SpliceError, match="jumps"):
        ex.splice(3, [(1, 2), (3, 3)])
    with pytest.raises(SpliceError, match="empty"):
        ex.splice(3, [])
    with pytest.raises(SpliceError, match="path ends"):
        ex.splice(9, [(2, 2)])
    # from where it is to another next cell: it is on its way to (1, 1)
    # already, and turned now it would be late for the rest of its path
    with pytest.raises(SpliceError, match=r"on its way to \[1, 1\]"):
        ex.splice(3, [(1, 2), (1, 3)])
    assert ex.path == LOOP      # nothing changed
    ex.halt()
    with pytest.raises(SpliceError, match="halted"):
        ex.splice(3, [(1, 2)])


def test_a_splice_now_or_ahead_is_followed():
    ex = Executor(0, LOOP, SimulatedRobot(10.0), 10.0, ExecConfig(resend_after=None))
    msgs = tick_until(ex, 0.3)
    ex.splice(3, [(1, 2), (1, 1), (2, 1)])          # from where it is, on its way
    msgs += tick_until(ex, 0.6, start=0.31)
    ex.splice(5, [(2, 1), (2, 2), (3, 2), (3, 1)])  # ahead of it
    msgs += tick_until(ex, 2.0, start=0.61)
    steps = [q for _, m in of(msgs, Progress) for q in m.reached]
    cells = [(q[1], q[2]) for q in steps]
    assert cells == LOOP[:4] + [(1, 1), (2, 1), (2, 2), (3, 2), (3, 1)]
    assert ex.path == cells and ex.done


def test_a_finished_robot_spliced_on_sets_off_then_and_is_not_taken_for_stuck():
    cfg = ExecConfig(stuck_after=0.5, resend_after=None)
    ex = Executor(0, LOOP[:3], SimulatedRobot(10.0), 10.0, cfg)
    tick_until(ex, 3.0)
    assert ex.done
    ex.splice(2, [(0, 2), (1, 2), (2, 2)])
    msgs = tick_until(ex, 5.0, start=3.01)
    assert not of(msgs, Fault)
    steps = [q for _, m in of(msgs, Progress) for q in m.reached]
    # Step 3 at 3.0 + 0.1: it had the waypoint only at the splice (its clock
    # then read 3.0, the last tick), not at 0.3 + 0.1 as the old schedule had it.
    assert [q[0] for q in steps] == [3, 4] and steps[0][3] == 3100


def test_reports_that_do_not_fit_the_path_are_not_taken():
    ex = Executor(0, LOOP, SimulatedRobot(10.0), 10.0)
    ex.on_reached(1, (5, 5), 0.1)        # a cell that is not step 1's
    ex.on_reached(20, (0, 0), 0.1)       # beyond the path
    assert ex.step == 0 and ex.rejected == 2
    ex.on_reached(2, (0, 2), 0.2)        # skipping a report: step 1 reached too
    assert ex.step == 2
    ex.on_pose(0.25, (4, 4))
    assert ex.off_path == 1


# -- properties ---------------------------------------------------------------

MOVES = [(0, 0), (0, 1), (1, 0), (0, -1), (-1, 0)]


def walk(start, moves, size=6):
    out = [start]
    for dr, dc in moves:
        r, c = out[-1]
        n = (min(size - 1, max(0, r + dr)), min(size - 1, max(0, c + dc)))
        out.append(n)
    return out


moves_st = st.lists(st.sampled_from(MOVES), min_size=1, max_size=40)


@settings(max_examples=80, deadline=None)
@given(moves=moves_st,
       speed=st.sampled_from([2.0, 10.0, 40.0, 200.0]),
       dts=st.lists(st.floats(0.001, 0.2), min_size=5, max_size=80),
       splices=st.lists(st.tuples(st.integers(0, 79), st.integers(0, 5), moves_st), max_size=4),
       windows=st.lists(st.tuples(st.floats(0, 3), st.floats(0.05, 1.5), st.booleans()),
                        max_size=2))
def test_poses_stay_on_the_path_and_splices_keep_the_timeline_continuous(
        moves, speed, dts, splices, windows):
    rob = SimulatedRobot(speed)
    for a, d, reports in windows:
        (rob.stick if reports else rob.pause)(a, d)
    ex = Executor(0, walk((2, 2), moves), rob, speed,
                  ExecConfig(pose_every=0.05, progress_every=0.05, resend_after=None))
    at_tick = {}
    for i, ahead, tail_moves in splices:
        at_tick.setdefault(i, (ahead, tail_moves))
    now, sent, refused = 0.0, [], 0
    for i, dt in enumerate(dts):
        now += dt
        if i in at_tick:
            ahead, tail_moves = at_tick[i]
            step = min(ex.step + ahead, len(ex.path) - 1)
            tail = walk(ex.path[step], tail_moves)
            try:
                ex.splice(step, tail)
            except SpliceError:   # (only one that would turn it on its way)
                assert step == ex.step and ex.path[step + 1] not in (tail[1], ex.path[step])
            try:    # and one that must be refused: from a step already behind
                ex.splice(ex.step - 1, ex.path[ex.step - 1:]) if ex.step else None
            except SpliceError:
                refused += 1
            else:
                assert ex.step == 0
        for _, m in ex.on_tick(now):
            sent.append((now, m, list(ex.path)))
    ex.halt()       # the robot stops; what it reached still goes out
    sent += [(now + 1, m, list(ex.path)) for _, m in ex.on_tick(now + 1)]
    poses = [(m, path) for _, m, path in sent if isinstance(m, Pose)]
    for m, path in poses:
        assert (m.row, m.col) == path[m.step]        # on the path as it was then
        assert m.remaining == len(path) - 1 - m.step
    assert [m.step for m, _ in poses] == sorted(m.step for m, _ in poses)
    steps = [q for _, m, _ in sent if isinstance(m, Progress) for q in m.reached]
    assert [q[0] for q in steps] == list(range(len(steps)))
    cells = [(q[1], q[2]) for q in steps]
    assert cells == ex.path[:len(cells)]             # what was reached never changes
    for a, b in zip(cells, cells[1:]):
        assert abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1
    assert [q[3] for q in steps] == sorted(q[3] for q in steps)
    assert len(steps) == ex.step + 1
