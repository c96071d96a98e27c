"""A fake-clock harness for the execution tests: executors, the mission
tracker and a (possibly lossy, duplicating, reordering) channel between them,
every message through the real codec.  Its own tests execute real plans end
to end and check the timelines.  The other test_execution_* files import it."""
from __future__ import annotations

import heapq
import random
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from execution.check import check_timeline
from execution.executor import ExecConfig, Executor
from execution.mission import MissionTracker
from execution.robot import RobotAdapter, SimulatedRobot
from protocol.codec import Limits, decode, encode
from protocol.messages import COORD
from stc.maps import load_map, random_starts

Cell = tuple[int, int]
LIMITS = Limits(256, 1)


@dataclass
class Channel:
    """Messages one way; with an rng, each may be lost, doubled or delayed."""
    rng: random.Random | None = None
    loss: float = 0.0
    dup: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    sent: int = 0
    _q: list = field(default_factory=list)
    _seq: int = 0

    def send(self, now: float, sender: int, dest: int, msg: object) -> None:
        self.sent += 1
        wire = encode(msg, sender)
        copies = 1
        if self.rng is not None:
            if self.rng.random() < self.loss:
                return
            if self.rng.random() < self.dup:
                copies = 2
        for _ in range(copies):
            extra = self.rng.random() * self.jitter if self.rng is not None else 0.0
            self._seq += 1
            heapq.heappush(self._q, (now + self.delay + extra, self._seq, dest, wire))

    def due(self, now: float) -> list[tuple[int, int, object]]:
        out = []
        while self._q and self._q[0][0] <= now:
            _, _, dest, wire = heapq.heappop(self._q)
            sender, _, msg = decode(wire, LIMITS)
            out.append((sender, dest, msg))
        return out


class Recorder(RobotAdapter):
    """Wraps a driver and records what it reports: the truth to compare with."""

    def __init__(self, inner: RobotAdapter):
        self.inner = inner
        self.reached: list[tuple[int, Cell, float]] = []
        self.poses: list[tuple[float, Cell]] = []
        self.follows: list[tuple[int, list]] = []

    def bind(self, listener):
        self.listener = listener
        self.inner.bind(self)

    def follow(self, first_step, waypoints):
        self.follows.append((first_step, list(waypoints)))
        self.inner.follow(first_step, waypoints)

    def update(self, now):
        self.inner.update(now)

    def halt(self):
        self.inner.halt()

    def on_pose(self, t, cell, xy=None):
        self.poses.append((t, tuple(cell)))
        self.listener.on_pose(t, cell, xy)

    def on_reached(self, step, cell, t):
        self.reached.append((step, tuple(cell), t))
        self.listener.on_reached(step, cell, t)


@dataclass
class Mission:
    executors: dict[int, Executor]
    tracker: MissionTracker
    up: Channel = field(default_factory=Channel)
    down: Channel = field(default_factory=Channel)
    rows: list = field(default_factory=list)
    sent: list = field(default_factory=list)     # (now, robot, message) as the executors sent them
    gone: set[int] = field(default_factory=set)  # agents no longer ticked (their process died)
    now: float = 0.0
    ticks: int = 0

    def step(self, now: float) -> None:
        self.now = now
        for r, ex in self.executors.items():
            if r in self.gone:
                continue
            for dest, msg in ex.on_tick(now):
                assert dest == COORD
                self.sent.append((now, r, msg))
                self.up.send(now, r, dest, msg)
        for sender, _, msg in self.up.due(now):
            self.tracker.on_message(sender, msg)
        for dest, msg in self.tracker.acks(now):
            self.down.send(now, COORD, dest, msg)
        for _, dest, msg in self.down.due(now):
            if dest not in self.gone:
                self.executors[dest].on_ack(msg.step)
        self.rows.extend(self.tracker.take_rows())

    def run(self, until: float, dt: float = 0.01,
            events: list[tuple[float, Callable[[], None]]] = (), stop_when_done: bool = True,
            stop: Callable[[], bool] | None = None) -> float:
        """Tick every ``dt`` s of mission time, on from where the last run
        stopped, until every live robot is done (and its steps are in),
        ``stop()`` holds, or ``until``; ``events`` run at their times."""
        todo = deque(sorted(events, key=lambda e: e[0]))
        k = 0 if not self.ticks else round(self.now / dt) + 1
        while True:
            now = k * dt
            self.ticks += 1
            while todo and todo[0][0] <= now:
                todo.popleft()[1]()
            self.step(now)
            if stop is not None and stop():
                return now
            if stop_when_done and not todo and self.tracker.finished and all(
                    ex.finished for r, ex in self.executors.items()
                    if r not in self.gone and r in self.tracker.alive):
                return now
            if now >= until:
                return now
            k += 1


def make_mission(paths: dict[int, list[Cell]], free: np.ndarray, speeds: dict[int, float],
                 cfg: ExecConfig = ExecConfig(), robot_factory=None, **channels) -> Mission:
    n = max(paths) + 1
    robots = {}
    executors = {}
    for r, p in paths.items():
        drv = robot_factory(r, speeds[r]) if robot_factory else SimulatedRobot(speeds[r])
        robots[r] = drv
        executors[r] = Executor(r, p, drv, speeds[r], cfg)
    starts = [paths[r][0] if r in paths else (0, 0) for r in range(n)]
    sp = [speeds.get(r, 1.0) for r in range(n)]
    full = [paths.get(r, [(0, 0)]) for r in range(n)]
    tracker = MissionTracker(free, starts, sp, full, robots=sorted(paths))
    m = Mission(executors, tracker, **channels)
    m.drivers = robots
    return m


def planned(map_spec: str, robots: int, seed: int) -> tuple[np.ndarray, dict[int, list[Cell]]]:
    gm = load_map(map_spec)
    starts = random_starts(gm, robots, seed)
    plan = plan_in_process(gm, starts, RunConfig(improve=True)).plan
    paths = {r["id"]: [tuple(x) for x in r["path"]] for r in plan["robots"]}
    return gm.free, paths


# -- the harness at work: real plans, executed --------------------------------

def test_a_planned_mission_executes_to_a_timeline_that_passes_the_check():
    free, paths = planned("office", 4, 3)
    speeds = {r: 50.0 for r in paths}
    m = make_mission(paths, free, speeds)
    end = m.run(until=60.0)
    assert m.tracker.covered_fraction == 1.0
    res = check_timeline(m.rows, free, {r: p[0] for r, p in paths.items()})
    assert res.ok, res.problems
    # The mission takes as long as the longest path at 50 cells/s (and a tick or two).
    longest = max(len(p) - 1 for p in paths.values()) / 50.0
    assert longest <= end <= longest + 0.3
    # Every cell the plan enters, the timeline enters, in the plan's order.
    for r, p in paths.items():
        mine = [(e.row, e.col) for e in m.rows if e.robot == r]
        plan_entries = [c for k, c in enumerate(p) if k == 0 or c != p[k - 1]]
        assert mine == plan_entries


def test_mixed_speeds_finish_when_their_paths_say():
    free, paths = planned("random:16x16:0.1:mega:2", 3, 1)
    speeds = {0: 40.0, 1: 80.0, 2: 120.0}
    m = make_mission(paths, free, speeds)
    m.run(until=60.0)
    for r, p in paths.items():
        last = [e for e in m.rows if e.robot == r][-1]
        # The last entry: one step per 1/speed, except for waits at the end.
        end_step = max(k for k, c in enumerate(p) if k == 0 or c != p[k - 1])
        assert abs(last.t - end_step / speeds[r]) < 0.002
    assert check_timeline(m.rows, free, {r: p[0] for r, p in paths.items()}).ok


def test_a_lossy_reordering_channel_still_gives_the_whole_timeline():
    free, paths = planned("office", 4, 5)
    speeds = {r: 40.0 for r in paths}
    rng = random.Random(11)
    m = make_mission(paths, free, speeds,
                     up=Channel(rng, loss=0.2, dup=0.2, delay=0.01, jitter=0.05),
                     down=Channel(rng, loss=0.2, dup=0.1, delay=0.01, jitter=0.05))
    m.run(until=120.0)
    assert m.tracker.finished and all(ex.finished for ex in m.executors.values())
    res = check_timeline(m.rows, free, {r: p[0] for r, p in paths.items()})
    assert res.ok, res.problems
    # Lost messages were made up for: steps went out more than once.
    steps_sent = sum(len(msg.reached) for _, _, msg in m.sent if hasattr(msg, "reached"))
    assert steps_sent > sum(len(p) for p in paths.values())


def test_the_same_seed_gives_the_same_mission():
    free, paths = planned("random:16x16:0.1:mega:3", 3, 2)

    def once():
        rng = random.Random(5)
        m = make_mission(paths, free, {0: 30.0, 1: 60.0, 2: 45.0},
                         up=Channel(rng, loss=0.1, dup=0.1, delay=0.01, jitter=0.03),
                         down=Channel(rng, loss=0.1, delay=0.01, jitter=0.03))
        m.run(until=2.0, stop_when_done=False)
        m.drivers[1].pause(m.now, 1.5)
        m.run(until=60.0)
        return m.rows, [(t, r, msg) for t, r, msg in m.sent]

    assert once() == once()


def nearest_tour(free: np.ndarray, start: Cell, todo: set[Cell], avoid: set[Cell]) -> list[Cell]:
    """A simple tail for a survivor: again and again, the shortest way to the
    nearest cell still to do (breadth-first, around ``avoid``)."""
    rows, cols = free.shape
    tour, todo = [start], set(todo) - {start}
    while todo:
        prev = {tour[-1]: None}
        q = deque([tour[-1]])
        goal = None
        while q and goal is None:
            a = q.popleft()
            for b in ((a[0] - 1, a[1]), (a[0], a[1] + 1), (a[0] + 1, a[1]), (a[0], a[1] - 1)):
                if 0 <= b[0] < rows and 0 <= b[1] < cols and free[b] and b not in avoid \
                        and b not in prev:
                    prev[b] = a
                    if b in todo:
                        goal = b
                        break
                    q.append(b)
        if goal is None:
            break                   # the rest is out of reach
        way = []
        while goal != tour[-1]:
            way.append(goal)
            goal = prev[goal]
        tour += way[::-1]
        todo -= set(way)
    return tour


def test_a_survivor_spliced_onto_a_dead_robots_cells_completes_the_coverage():
    # Takeover (the baseline), built from the pieces: the failure is
    # seen (a Fault), the survivor's path is spliced at its end with a tour of
    # the cells nobody covered, around the dead robot where it stands.
    free, paths = planned("office", 2, 4)
    speeds = {0: 50.0, 1: 50.0}
    m = make_mission(paths, free, speeds, cfg=ExecConfig(stuck_after=0.3))
    m.run(until=1.0, stop_when_done=False)
    m.drivers[1].kill(m.now)
    m.run(until=30.0, stop=lambda: bool(m.tracker.failures))
    tr, ex = m.tracker, m.executors[0]
    assert [f.robot for f in tr.failures] == [1]
    dead_at = tr.robots[1].cell
    todo = set(map(tuple, np.argwhere(tr.reach & ~tr.covered).tolist())) - set(ex.path[ex.step:])
    tail = nearest_tour(free, ex.path[-1], todo, avoid={dead_at})
    ex.splice(len(ex.path) - 1, tail)
    m.run(until=120.0)
    assert tr.finished and tr.covered_fraction == 1.0
    res = check_timeline(m.rows, free, {r: p[0] for r, p in paths.items()}, tr.failures)
    assert res.ok, res.problems
