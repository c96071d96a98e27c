"""Robot drivers: the simulated robot's timing and faults, and two more
drivers written against the interface alone (a jittery robot that reports
late and skips reports, a replay of a recorded trajectory), executed."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from execution.check import check_timeline
from execution.executor import ExecConfig, Executor
from execution.robot import Frame, RobotAdapter, SimulatedRobot, Waypoint
from stc.grid import GridMap

from test_execution_harness import make_mission, planned

LINE = [(0, c) for c in range(6)]


class Log:
    """A listener that only records."""

    def __init__(self):
        self.reached, self.poses = [], []

    def on_pose(self, t, cell, xy=None):
        self.poses.append((t, cell, xy))

    def on_reached(self, step, cell, t):
        self.reached.append((step, cell, t))


def sim(path, speed, at=None) -> tuple[SimulatedRobot, Log]:
    rob, log = SimulatedRobot(speed), Log()
    rob.bind(log)
    rob.follow(0, [Waypoint(k, c, at(k) if at else None) for k, c in enumerate(path)])
    return rob, log


def run(rob, until, dt=0.01):
    for k in range(int(round(until / dt)) + 1):
        rob.update(k * dt)


def test_one_step_per_one_over_speed_waits_included():
    path = [(0, 0), (0, 1), (0, 1), (0, 1), (0, 2)]
    rob, log = sim(path, 4.0)
    run(rob, 2.0)
    assert [(s, c) for s, c, _ in log.reached] == [(k, path[k]) for k in range(1, 5)]
    assert [t for _, _, t in log.reached] == pytest.approx([0.25, 0.5, 0.75, 1.0])


def test_what_is_reported_does_not_depend_on_how_often_it_is_polled():
    path = LINE + [(1, 5), (1, 4)]
    a, la = sim(path, 3.0)
    b, lb = sim(path, 3.0)
    run(a, 4.0, dt=0.01)
    for t in (0.05, 0.9, 1.7, 4.0):   # a few irregular polls
        b.update(t)
    assert la.reached == lb.reached


def test_never_before_a_waypoints_time():
    rob, log = sim(LINE, 10.0, at=lambda k: 0.5 * k)   # the plan is slower than the robot
    run(rob, 3.0)
    assert [t for _, _, t in log.reached] == pytest.approx([0.5, 1.0, 1.5, 2.0, 2.5])


def test_killed_it_stops_moving_and_reporting():
    rob, log = sim(LINE, 10.0)
    rob.kill(0.25)
    run(rob, 1.0)
    assert [s for s, _, _ in log.reached] == [1, 2]
    assert max(t for t, _, _ in log.poses) < 0.25


def test_paused_it_goes_on_later_by_the_pause_and_is_silent_meanwhile():
    rob, log = sim(LINE, 10.0)
    rob.pause(0.15, 1.0)
    run(rob, 2.0)
    # Step 1 at 0.1; step 2 was half done at 0.15 and ends 1 s later.
    assert [t for _, _, t in log.reached] == pytest.approx([0.1, 1.2, 1.3, 1.4, 1.5])
    assert not [t for t, _, _ in log.poses if 0.15 <= t < 1.15]
    assert [t for t, _, _ in log.poses if t >= 1.15]


def test_stuck_it_reports_the_same_pose_and_does_not_advance():
    rob, log = sim(LINE, 10.0)
    rob.stick(0.35)
    run(rob, 2.0)
    assert [s for s, _, _ in log.reached] == [1, 2, 3]
    late = [c for t, c, _ in log.poses if t > 0.4]
    assert len(late) > 100 and set(late) == {(0, 3)}


def test_stuck_for_a_while_it_goes_on():
    rob, log = sim(LINE, 10.0)
    rob.stick(0.35, 0.5)
    run(rob, 2.0)
    assert [t for _, _, t in log.reached] == pytest.approx([0.1, 0.2, 0.3, 0.9, 1.0])


def test_follow_replaces_the_tail_and_refuses_to_go_back():
    rob, log = sim(LINE, 10.0)
    run(rob, 0.2)            # at step 2, (0, 2)
    with pytest.raises(ValueError):
        rob.follow(1, [Waypoint(1, (0, 1))])
    with pytest.raises(ValueError):
        rob.follow(2, [Waypoint(2, (1, 2))])   # not where it is
    rob.follow(2, [Waypoint(2, (0, 2)), Waypoint(3, (1, 2)), Waypoint(4, (2, 2))])
    for k in range(21, 60):
        rob.update(k * 0.01)
    assert [c for _, c, _ in log.reached] == [(0, 1), (0, 2), (1, 2), (2, 2)]
    # A new next cell: it sets off for it when it gets it (t=0.2), not before.
    assert log.reached[2][2] == pytest.approx(0.3)


def test_with_a_watchdog_a_long_gap_between_updates_stops_it():
    path = [(0, c) for c in range(40)]
    rob, log = sim(path, 10.0)
    rob.watchdog = 0.3
    run(rob, 1.0)                      # steps 1-10, polled every 10 ms
    rob.update(3.0)                    # the process was stopped from 1.0 to 3.0
    for k in range(1, 60):
        rob.update(3.0 + k * 0.01)
    times = [t for _, _, t in log.reached]
    # It moved for 0.3 s after the last update (steps at 1.1, 1.2, 1.3), stood
    # still until 3.0 and went on: step 14 at 3.1.
    assert times[:13] == pytest.approx([0.1 * k for k in range(1, 14)])
    assert times[13] == pytest.approx(3.1)
    # Without a watchdog it would have been at step 30 by 3.0.
    free_run, log2 = sim(path, 10.0)
    run(free_run, 1.0)
    free_run.update(3.0)
    assert log2.reached[-1][0] == 30


def test_halted_it_goes_no_further():
    rob, log = sim(LINE, 10.0)
    run(rob, 0.2)
    rob.halt()
    for k in range(21, 100):
        rob.update(k * 0.01)
    assert [s for s, _, _ in log.reached] == [1, 2]


def test_bad_speeds_and_fault_windows_are_refused():
    with pytest.raises(ValueError):
        SimulatedRobot(0)
    with pytest.raises(ValueError):
        SimulatedRobot(float("nan"))
    with pytest.raises(ValueError):
        SimulatedRobot(1.0).pause(1.0, 0.0)
    with pytest.raises(ValueError):
        SimulatedRobot(1.0, watchdog=0.0)


def test_the_metric_frame_puts_cell_centres_in_the_map_frame():
    gm = GridMap("m", np.ones((4, 6), dtype=bool), resolution_m=0.5, origin_m=(-1.0, 2.0))
    f = Frame.of(gm)
    for r, c in ((0, 0), (3, 5), (2, 1)):
        assert f.centre((r, c)) == pytest.approx(gm.cell_to_metres(r, c))
    assert Frame.of(GridMap("m", np.ones((2, 2), dtype=bool))) is None
    # The executor hands the driver the centres with the cells.
    rec = []

    class Keep(SimulatedRobot):
        def follow(self, first, wps):
            rec.extend(wps)
            super().follow(first, wps)

    Executor(0, [(3, 0), (3, 1)], Keep(1.0), 1.0, frame=f)
    assert [w.xy for w in rec] == [pytest.approx(gm.cell_to_metres(3, 0)),
                                   pytest.approx(gm.cell_to_metres(3, 1))]
    assert [w.at for w in rec] == [0.0, 1.0]


@settings(max_examples=60, deadline=None)
@given(speed=st.sampled_from([1.0, 2.5, 40.0, 200.0]),
       n=st.integers(2, 40),
       windows=st.lists(st.tuples(st.floats(0, 5), st.floats(0.01, 2), st.booleans()),
                        max_size=3),
       polls=st.lists(st.floats(0.001, 0.3), min_size=1, max_size=60))
def test_it_never_moves_faster_than_its_speed_nor_moves_in_a_window(speed, n, windows, polls):
    path = [(0, k) for k in range(n)]
    rob, log = sim(path, speed)
    for start, length, reports in windows:
        (rob.stick if reports else rob.pause)(start, length)
    now = 0.0
    for dt in polls:
        now += dt
        rob.update(now)
    times = [0.0] + [t for _, _, t in log.reached]
    assert [s for s, _, _ in log.reached] == list(range(1, len(times)))
    for a, b in zip(times, times[1:]):
        assert b - a >= 1 / speed - 1e-9
    for s, _, t in log.reached:
        assert not any(a < t < a + d for a, d, _ in windows), (s, t)
    # Each pose is where the robot was then: the cell of its last step by then.
    cells = [path[0]] + [c for _, c, _ in log.reached]
    for tp, c, _ in log.poses:
        assert tp <= now
        assert not any(a <= tp < a + d and not reports for a, d, reports in windows)
        assert c == cells[max(k for k, t in enumerate(times) if t <= tp)]


# -- drivers written against the interface alone ---------------------------------

class JitteryRobot(RobotAdapter):
    """Reaches each waypoint up to ``jitter`` s late (seeded), and reports only
    every ``every``-th step (as a driver whose callbacks coalesce)."""

    def __init__(self, speed: float, jitter: float, every: int, seed: int):
        self.speed, self.jitter, self.every = speed, jitter, every
        self.rng = random.Random(seed)
        self.wps: list[Waypoint] = []
        self.step, self.t, self.stopped = 0, 0.0, False
        self._next = None

    def bind(self, listener):
        self.listener = listener

    def follow(self, first_step, waypoints):
        self.wps[first_step:] = list(waypoints)
        self._next = None

    def update(self, now):
        reported = self.step
        while not self.stopped and self.step + 1 < len(self.wps):
            if self._next is None:
                at = self.wps[self.step + 1].at or 0.0
                self._next = max(self.t + 1 / self.speed, at) + self.rng.random() * self.jitter
            if self._next > now:
                break
            self.step, self.t, self._next = self.step + 1, self._next, None
            if self.step % self.every == 0 or self.step == len(self.wps) - 1:
                self.listener.on_reached(self.step, self.wps[self.step].cell, self.t)
                reported = self.step
        if reported == self.step:
            self.listener.on_pose(now, self.wps[self.step].cell)

    def halt(self):
        self.stopped = True


class ReplayRobot(RobotAdapter):
    """Replays a recorded trajectory: (t, step) pairs."""

    def __init__(self, track: list[tuple[float, int]]):
        self.track = list(track)
        self.wps: list[Waypoint] = []

    def bind(self, listener):
        self.listener = listener

    def follow(self, first_step, waypoints):
        self.wps[first_step:] = list(waypoints)

    def update(self, now):
        while self.track and self.track[0][0] <= now:
            t, step = self.track.pop(0)
            self.listener.on_reached(step, self.wps[step].cell, t)
            self.listener.on_pose(t, self.wps[step].cell)

    def halt(self):
        self.track.clear()


def test_a_jittery_robot_that_skips_reports_still_gives_a_complete_timeline():
    free, paths = planned("random:16x16:0.1:mega:4", 1, 2)
    speed = 40.0
    m = make_mission(paths, free, {0: speed},
                     robot_factory=lambda r, v: JitteryRobot(v, jitter=0.01, every=3, seed=r))
    m.run(until=60.0)
    p = paths[0]
    assert m.tracker.covered_fraction == 1.0
    assert check_timeline(m.rows, free, {0: p[0]}).ok
    steps = [q for _, _, msg in m.sent if hasattr(msg, "reached") for q in msg.reached]
    assert [q[0] for q in steps] == list(range(len(p)))      # every step, skipped or not
    # Late: the mission ends after the punctual robot's, by the jitter.
    assert m.rows[-1].t > (len(p) - 1) / speed
    # Skipped steps share the time of the report that covered them.
    times = [q[3] for q in steps]
    assert len(set(times)) < len(times)


def test_a_replayed_trajectory_comes_out_as_recorded():
    path = LINE
    track = [(0.5, 1), (0.7, 2), (2.0, 3), (2.1, 4), (2.2, 5)]
    ex = Executor(0, path, ReplayRobot(track), 10.0, ExecConfig(progress_every=0.0,
                                                                resend_after=None))
    got = []
    for k in range(300):
        got += [m for _, m in ex.on_tick(k * 0.01) if hasattr(m, "reached")]
    steps = [q for m in got for q in m.reached]
    assert [(q[0], q[3]) for q in steps] == [(0, 0)] + [(s, round(t * 1000)) for t, s in track]
    assert ex.done and math.isclose(ex.t_step, 2.2)
