"""The coordinator's mission tracking: coverage, robots alive, ETA, failures,
acks, robots that come back after being declared dead; the timeline files
and their flushing on a fake wall clock; the live display."""
from __future__ import annotations

import io
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rich.console import Console

from execution.check import check_timeline
from execution.executor import ExecConfig
from execution.live import LiveView, mission_view
from execution.mission import MissionTracker
from execution.robot import SimulatedRobot
from execution.timeline import (Entry, Failure, FailuresWriter, TimelineError, TimelineWriter,
                                read_failures, read_timeline)
from protocol.messages import Fault, Pose, Progress, ProgressAck

from test_execution_harness import Channel, Recorder, make_mission, planned

FREE = np.ones((3, 4), dtype=bool)
ROW0 = [(0, c) for c in range(4)]
ROW2 = [(2, c) for c in range(4)]


def tracker(**kw) -> MissionTracker:
    return MissionTracker(FREE, [(0, 0), (2, 0)], [2.0, 1.0], [ROW0, ROW2], **kw)


def prog(r, *steps):
    return Progress(r, tuple(steps))


def test_starts_are_rows_at_zero_and_steps_become_entries_in_step_order():
    tr = tracker()
    assert tr.take_rows() == [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 2, 0)]
    tr.on_message(0, prog(0, (2, 0, 2, 1000)))          # early: step 1 is missing
    assert tr.take_rows() == [] and tr.covered_count == 2
    tr.on_message(0, prog(0, (0, 0, 0, 0), (1, 0, 1, 500)))
    assert tr.take_rows() == [Entry(0.5, 0, 0, 1), Entry(1.0, 0, 0, 2)]
    tr.on_message(0, prog(0, (1, 0, 1, 500), (2, 0, 2, 1000)))   # copies change nothing
    assert tr.take_rows() == [] and tr.covered_count == 4
    assert tr.covered_fraction == pytest.approx(4 / 12)


def test_a_wait_is_no_entry_and_a_jump_is_not_taken():
    tr = MissionTracker(FREE, [(0, 0)], [1.0])
    tr.take_rows()
    tr.on_message(0, prog(0, (1, 0, 0, 1000), (2, 0, 1, 2000)))
    assert tr.take_rows() == [Entry(2.0, 0, 0, 1)]
    tr.on_message(0, prog(0, (3, 2, 3, 3000)))           # not a neighbour
    tr.on_message(0, prog(0, (3, 9, 9, 3000)))           # off the map
    assert tr.take_rows() == [] and tr.rejected == 2


def test_eta_is_each_robots_last_step_plus_what_is_left_over_its_speed():
    tr = tracker()
    # From the plan: 3 steps at 2 cells/s and 3 steps at 1 cell/s.
    assert tr.eta(0.0) == pytest.approx(3.0)
    tr.on_message(1, prog(1, (1, 2, 1, 1000)))
    tr.on_message(1, Pose(1, 1, 2, 1, 1000, 5))           # a splice made its path longer
    assert tr.eta(1.0) == pytest.approx(1.0 + 5 / 1.0)
    # The ETA is never in the past while steps remain (a robot running late).
    assert tr.eta(10.0) == pytest.approx(10.0)
    assert not tr.finished


def test_a_failed_robot_keeps_its_cells_drops_out_of_the_eta_and_what_it_says_later_is_ignored():
    tr = tracker()
    tr.on_message(1, prog(1, (1, 2, 1, 1000)))
    assert tr.on_failure(1.5, 1, "killed")
    assert not tr.on_failure(2.0, 1, "lease")            # one failure per robot
    assert tr.failures == [Failure(1.5, 1, "killed")]
    assert tr.alive == [0]
    assert tr.eta(1.5) == pytest.approx(1.5)               # robot 0 has 3 steps at 2/s left: 1.5
    tr.take_rows()
    # Nothing counts once it is lost, not even a step from before its failure
    # still in flight: the re-planning took it to be in its last cell then.
    tr.on_message(1, prog(1, (2, 2, 2, 1400), (3, 2, 3, 2500)))
    tr.on_message(1, Pose(1, 3, 2, 3, 2500, 0))
    assert tr.take_rows() == []
    assert not tr.covered[2, 2] and not tr.covered[2, 3] and tr.covered[2, 1]
    assert [d for d, _ in tr.acks(5.0)] == [0]             # none to the lost robot


def test_a_fault_message_is_a_failure_at_its_time():
    tr = tracker()
    tr.on_message(0, Fault(0, 0, 4200, "stuck"))
    assert tr.failures == [Failure(4.2, 0, "stuck")] and tr.alive == [1]
    tr.on_message(1, Fault(0, 0, 4200, "stuck"))           # not robot 1's to say
    assert tr.rejected == 1 and len(tr.failures) == 1


def test_a_robot_lost_before_the_mission_starts_is_lost_at_zero(tmp_path):
    """Its token went between planning and mission time 0 (trial: failures.csv
    had -0.496, which its own reader refused): the failure is at t=0."""
    tr = tracker()
    assert tr.on_failure(-0.496, 1, "token gone")
    assert tr.failures == [Failure(0.0, 1, "token gone")]
    fw = FailuresWriter(tmp_path / "failures.csv")
    fw.write(tr.failures, 0.0)
    fw.close()
    assert read_failures(tmp_path / "failures.csv") == [Failure(0.0, 1, "token gone")]


def test_acks_follow_the_steps_at_most_every_ack_every_and_again_after_copies():
    tr = tracker(ack_every=0.2)
    # The starts are known: acknowledged at once (the executors need not send them).
    assert tr.acks(0.0) == [(0, ProgressAck(0, 0)), (1, ProgressAck(1, 0))]
    tr.on_message(0, prog(0, (0, 0, 0, 0), (1, 0, 1, 500)))
    assert tr.acks(0.1) == []                              # too soon
    assert tr.acks(0.2) == [(0, ProgressAck(0, 1))]
    tr.on_message(0, prog(0, (2, 0, 2, 1000)))
    assert tr.acks(0.3) == []                              # too soon
    assert tr.acks(0.4) == [(0, ProgressAck(0, 2))]
    tr.on_message(0, prog(0, (2, 0, 2, 1000)))             # a copy: it missed the ack
    assert tr.acks(0.7) == [(0, ProgressAck(0, 2))]
    assert tr.acks(1.0) == []


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10 ** 6), loss=st.sampled_from([0.0, 0.1, 0.3]),
       dup=st.sampled_from([0.0, 0.3]), jitter=st.sampled_from([0.0, 0.02, 0.2]),
       speed=st.sampled_from([20.0, 100.0]))
def test_whatever_the_channel_does_the_timeline_is_what_the_robots_did(seed, loss, dup, jitter,
                                                                       speed):
    free = np.ones((6, 6), dtype=bool)
    paths = {0: [(0, c) for c in range(6)] + [(1, c) for c in reversed(range(6))] * 1,
             1: [(5, c) for c in range(6)] + [(4, 5), (4, 5), (4, 4), (3, 4), (3, 3)]}
    rng = random.Random(seed)
    rec = {}

    def factory(r, v):
        rec[r] = Recorder(SimulatedRobot(v))
        return rec[r]

    m = make_mission(paths, free, {0: speed, 1: speed / 2}, robot_factory=factory,
                     cfg=ExecConfig(resend_after=0.3),
                     up=Channel(rng, loss=loss, dup=dup, delay=0.005, jitter=jitter),
                     down=Channel(rng, loss=loss, dup=dup, delay=0.005, jitter=jitter))
    m.run(until=30.0)
    assert m.tracker.finished
    for r in paths:
        truth = [(round(t, 3), c) for _, c, t in rec[r].reached]
        truth = [(0.0, paths[r][0])] + [x for k, x in enumerate(truth)
                                         if x[1] != ([paths[r][0]] + [c for _, c in truth])[k]]
        got = [(e.t, (e.row, e.col)) for e in m.rows if e.robot == r]
        assert got == truth


def test_a_killed_robots_cells_stay_covered_and_the_rest_is_lost_without_a_re_plan():
    free, paths = planned("office", 3, 2)
    m = make_mission(paths, free, {r: 40.0 for r in paths}, cfg=ExecConfig(stuck_after=0.5))
    m.run(until=2.0, stop_when_done=False)
    m.drivers[1].kill(2.0)
    m.run(until=60.0)
    tr = m.tracker
    assert tr.alive == [0, 2] and tr.failures[0].robot == 1 and tr.failures[0].kind == "silent"
    assert 2.5 <= tr.failures[0].t <= 2.6
    res = check_timeline(m.rows, free, {r: p[0] for r, p in paths.items()}, tr.failures)
    # The only problem: the dead robot's remaining cells (no re-planning here).
    assert len(res.problems) == 1 and "never entered" in res.problems[0]
    lost = set(map(tuple, np.argwhere(tr.reach & ~tr.covered).tolist()))
    assert lost and lost <= set(paths[1])
    assert all(e.t <= 2.0 for e in m.rows if e.robot == 1)


# -- the files ----------------------------------------------------------------

def test_the_timeline_is_flushed_at_least_every_second_of_wall_time(tmp_path):
    path = tmp_path / "timeline.csv"
    w = TimelineWriter(path, flush_every=1.0)
    w.write([Entry(0.0, 0, 1, 2)], wall=100.0)
    assert path.read_text().splitlines() == ["t,robot,row,col", "0.000,0,1,2"]
    w.write([Entry(0.25, 0, 1, 3)], wall=100.4)
    assert len(path.read_text().splitlines()) == 2        # buffered: flushed < 1 s ago
    w.tick(100.9)
    assert len(path.read_text().splitlines()) == 2
    w.tick(101.0)
    assert path.read_text().splitlines()[-1] == "0.250,0,1,3"
    w.close()
    assert read_timeline(path) == [Entry(0.0, 0, 1, 2), Entry(0.25, 0, 1, 3)]


def test_failures_round_trip(tmp_path):
    got = [Failure(1.5, 3, "killed", ((4, 5), (4, 6))), Failure(2.25, 0, "stuck")]
    with FailuresWriter(tmp_path / "failures.csv") as w:
        w.write(got, wall=0.0)
    assert (tmp_path / "failures.csv").read_text().splitlines()[:2] == [
        "t,robot,kind,may_be_in", "1.500,3,killed,4 5;4 6"]
    assert read_failures(tmp_path / "failures.csv") == got
    # an older run's file (three columns) reads too; a bad cell is one line
    (tmp_path / "old.csv").write_text("t,robot,kind\n1.500,3,killed\n")
    assert read_failures(tmp_path / "old.csv") == [Failure(1.5, 3, "killed")]
    (tmp_path / "bad.csv").write_text("t,robot,kind,may_be_in\n1.5,3,killed,4\n")
    with pytest.raises(TimelineError, match=r"bad.csv:2: bad cell '4'"):
        read_failures(tmp_path / "bad.csv")


@pytest.mark.parametrize("text,where", [
    ("", ":1:"),
    ("t,robot,row\n", ":1:"),
    ("t,robot,row,col\n0,0,1\n", ":2:"),
    ("t,robot,row,col\n0,0,1,2\nx,0,1,2\n", ":3:"),
    ("t,robot,row,col\n-1,0,1,2\n", ":2:"),
    ("t,robot,row,col\nnan,0,1,2\n", ":2:"),
    ("t,robot,row,col\n0,-2,1,2\n", ":2:"),
    ("t,robot,row,col\n0,0,1.5,2\n", ":2:"),
])
def test_a_bad_timeline_is_one_line_naming_file_and_line(tmp_path, text, where):
    p = tmp_path / "timeline.csv"
    p.write_text(text)
    with pytest.raises(TimelineError) as e:
        read_timeline(p)
    assert where in str(e.value) and "\n" not in str(e.value) and str(p) in str(e.value)


# -- the display -----------------------------------------------------------------

def render(renderable) -> str:
    c = Console(file=io.StringIO(), width=120, record=True, color_system=None)
    c.print(renderable)
    return c.export_text()


def test_the_display_shows_coverage_robots_alive_eta_and_failures_and_no_markup_from_names():
    tr = tracker()
    tr.on_message(0, prog(0, (1, 0, 1, 500), (2, 0, 2, 1000)))
    tr.on_failure(1.2, 1, "[red]stuck[/red]")
    text = render(mission_view(tr, 1.0, name="[bold]office[/bold] $x$"))
    assert "[bold]office[/bold] $x$" in text
    assert "[red]stuck[/red]" in text
    # Covered: both starts and robot 0's two steps.
    assert f"{100 * 4 / 12:.1f} % covered (4/12 cells)" in text
    assert "robots alive" in text and "1/2" in text
    # Robot 0: 1 step at 2 cells/s from t=1.0 (robot 1 is lost).
    assert "0:00.5 left (mission t = 0:01.5)" in text
    assert "failures: 1" in text


def test_clock_format():
    from execution.live import _clock

    assert [_clock(x) for x in (None, 0, 0.04, 59.96, 61.25, 3599.9, 3600, 7322.4)] == [
        "--:--", "0:00.0", "0:00.0", "1:00.0", "1:01.2", "59:59.9", "1:00:00", "2:02:02"]


def test_the_live_view_draws_on_its_console_and_not_when_disabled():
    buf = io.StringIO()
    c = Console(file=buf, width=100, force_terminal=True, color_system=None)
    v = LiveView(True, "m", console=c)
    v.update(tracker(), 0.0)
    v.close()
    assert "covered" in buf.getvalue()
    off = LiveView(False, "m")
    off.update(tracker(), 0.0)
    off.close()
    assert off.live is None


def test_without_a_terminal_the_live_view_prints_a_line_now_and_then_and_at_each_failure():
    """In a log or a pipe: plain lines, every ``every`` s of mission time, at
    a failure at once, and the last state at the end; nothing on the console."""
    screen, log = io.StringIO(), io.StringIO()
    c = Console(file=screen, width=100, force_terminal=False, color_system=None)
    v = LiveView(True, "m", console=c, every=1.0, lines=log)
    tr = tracker()
    for k in range(5):                       # 0.0 .. 0.8 s: one line, the first
        v.update(tr, 0.2 * k)
    assert len(log.getvalue().splitlines()) == 1
    tr.on_message(0, prog(0, (1, 0, 1, 500), (2, 0, 2, 1000)))
    v.update(tr, 1.0)                        # a second later: a line
    tr.on_failure(1.2, 1, "stuck")
    v.update(tr, 1.2)                        # a failure: at once
    v.update(tr, 1.3)
    v.close()                                # the last state
    lines = log.getvalue().splitlines()
    assert len(lines) == 4, lines
    assert lines[0].startswith("mission m: t = 0:00.0, ")
    assert f"{100 * 4 / 12:.1f} % covered (4/12 cells)" in lines[1]
    assert "robots alive 1/2" in lines[2] and "last: robot 1 stuck at t = 1.2 s" in lines[2]
    assert lines[3].startswith("mission m: t = 0:01.3")
    assert screen.getvalue() == ""
