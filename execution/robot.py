"""What a robot driver implements, and the simulated robot.

The executor (``execution.executor``) owns a robot's timed path and talks to
the robot through a ``RobotAdapter``.  To plug a real robot in (a ROS 2 /
Nav2 driver, say), implement the four methods below:

``bind(listener)``
    Called once, before anything else: where the driver reports.  A driver
    calls ``listener.on_pose(t, cell, xy)`` whenever it knows where the robot
    is, and ``listener.on_reached(step, cell, t)`` when the robot has arrived
    at waypoint number ``step``.  ``t`` is *mission time*: seconds since the
    mission started (the executor's ``now``; a driver with its own clock
    subtracts the mission's start, which the agent process hands it when it
    builds the driver).  Report each step once, in order; a driver may skip
    reports (coalesced callbacks), and the executor then takes the skipped
    steps as reached at the same time.  The listener is not thread-safe: a
    driver whose callbacks run on another thread (rclpy executors) must hand
    them to the agent's event loop (``loop.call_soon_threadsafe``).

``follow(first_step, waypoints)``
    Drive along ``waypoints``, where ``waypoints[i]`` is step
    ``first_step + i`` of the path; it replaces whatever the driver held from
    ``first_step`` on (the whole path at the start, a new tail after a
    re-plan).  The executor only calls it with ``first_step`` at or after the
    last step the driver reported, and ``waypoints[0]`` is the cell the robot
    is in or will be in at that step.  Each ``Waypoint`` has its cell, the
    cell's centre in metres when the map has a metric frame (``xy``: the map
    frame, x right, y up), and ``at``: the mission time the plan has the
    robot there.  Consecutive waypoints on the same cell are a *wait*: the
    timed path keeps the robot out of another robot's way there.  A driver
    must not reach a waypoint before its ``at`` (being late is allowed; the
    executor reports how late) - that keeps the fleet's timed paths apart.

``update(now)``
    Called on every executor tick with the mission time.  A simulated robot
    moves here; a real driver may do nothing (it reports from its callbacks)
    or poll its robot.

``halt()``
    Stop where you are and go no further (the mission is over for this robot,
    or the fleet took it for dead).

``SimulatedRobot`` is the default implementation: it moves one cell (or
waits one step) per ``1/speed`` seconds of mission time and can be made to
fail on a schedule: killed, paused or stuck.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Protocol, Sequence

Cell = tuple[int, int]
XY = tuple[float, float]


@dataclass(frozen=True)
class Frame:
    """A grid's metric frame: cell side in metres and the (x, y) of the
    grid's lower-left corner (as ``stc.grid.GridMap``)."""
    resolution_m: float
    origin_m: XY
    rows: int

    @classmethod
    def of(cls, grid) -> Frame | None:
        """The frame of a ``GridMap`` (None when it has none)."""
        if grid.resolution_m is None or grid.origin_m is None:
            return None
        return cls(float(grid.resolution_m), tuple(grid.origin_m), grid.rows)

    def centre(self, cell: Cell) -> XY:
        r, c = cell
        res = self.resolution_m
        return (self.origin_m[0] + (c + 0.5) * res,
                self.origin_m[1] + (self.rows - 1 - r + 0.5) * res)


@dataclass(frozen=True)
class Waypoint:
    step: int
    cell: Cell
    at: float | None = None    # mission time the plan has the robot here
    xy: XY | None = None       # the cell's centre in metres, with a metric frame


class RobotListener(Protocol):
    """Where a driver reports (the executor)."""

    def on_pose(self, t: float, cell: Cell, xy: XY | None = None) -> None: ...

    def on_reached(self, step: int, cell: Cell, t: float) -> None: ...


class RobotAdapter(ABC):
    """A robot driver; see the module's docstring for the contract."""

    @abstractmethod
    def bind(self, listener: RobotListener) -> None: ...

    @abstractmethod
    def follow(self, first_step: int, waypoints: Sequence[Waypoint]) -> None: ...

    def update(self, now: float) -> None:
        """Default: a real robot reports from its own callbacks."""

    @abstractmethod
    def halt(self) -> None: ...


@dataclass(frozen=True)
class _Window:
    start: float
    end: float          # math.inf: for good
    reports: bool       # stuck: still reports its pose; paused: silent


class SimulatedRobot(RobotAdapter):
    """Moves one step per ``1/speed`` s of mission time (``speed`` in cells/s),
    never before a waypoint's ``at``.

    Faults, scheduled in mission time (the simulation's seed decides them;
    nothing random here):
      - ``kill(at)``: stops moving and reporting for good;
      - ``pause(at, duration)``: neither moves nor reports for ``duration``,
        then goes on where it was (later by the pause);
      - ``stick(at, duration=inf)``: stops moving but keeps reporting its pose.

    Events are generated at the times they happen, so what is reported does
    not depend on how often ``update`` is called: a step reached at ``t``
    is reported by the first update with ``now >= t``.

    ``cell_speed`` (cells/s, optional): how fast the robot itself goes, when
    its waypoints come on a finer clock than its cells (a mixed fleet's tick
    paths: a slow robot's waypoints repeat each cell for its pace): it
    enters a new cell 1/cell_speed of motion at least after it entered the
    one before, even when it runs late and its repeated waypoints are due
    at once (else a late slow robot would catch up at the clock's rate).

    ``watchdog`` (s, optional): like a robot base that stops when its
    controller goes quiet, it moves for at most this long after the last
    update; a longer gap (the agent's process stopped: SIGSTOP) is a pause
    from then until the next update.  Without it a frozen process would
    find, on waking, its robot far along the path.
    """

    def __init__(self, speed: float, watchdog: float | None = None,
                 cell_speed: float | None = None):
        if not speed > 0:
            raise ValueError(f"speed must be positive, not {speed!r}")
        if cell_speed is not None and not cell_speed > 0:
            raise ValueError(f"cell_speed must be positive, not {cell_speed!r}")
        self.cell_time = 1.0 / cell_speed if cell_speed else 0.0
        if watchdog is not None and not watchdog > 0:
            raise ValueError(f"watchdog must be positive, not {watchdog!r}")
        self.speed = speed
        self.watchdog = watchdog
        self.listener: RobotListener | None = None
        self.waypoints: list[Waypoint] = []
        self.step = 0
        self.t_step = 0.0       # when it reached ``step``
        self.killed_at = math.inf
        self.halted = False
        self._windows: list[_Window] = []
        self._next: float | None = None   # when it reaches step + 1 (cached)
        self._now = 0.0           # the latest update's time
        self._go_from = 0.0       # when it set off towards step + 1
        self._cell_from = 0.0     # when it entered its cell (or set off from it)

    # -- the adapter --------------------------------------------------------
    def bind(self, listener: RobotListener) -> None:
        self.listener = listener

    def follow(self, first_step: int, waypoints: Sequence[Waypoint]) -> None:
        if not waypoints:
            raise ValueError("no waypoints")
        if first_step < self.step or first_step > len(self.waypoints):
            raise ValueError(f"cannot follow from step {first_step}: the robot is at "
                             f"step {self.step} of {len(self.waypoints)}")
        if self.waypoints and first_step == self.step and \
                waypoints[0].cell != self.waypoints[self.step].cell:
            raise ValueError(f"waypoint {first_step} is {waypoints[0].cell}, "
                             f"the robot is in {self.waypoints[self.step].cell}")
        nxt = self.step + 1
        before = self.waypoints[nxt].cell if nxt < len(self.waypoints) else None
        self.waypoints[first_step:] = list(waypoints)
        after = self.waypoints[nxt].cell if nxt < len(self.waypoints) else None
        if after is not None and after != before:
            # A new next cell: it sets off for it only now.
            self._go_from = max(self._go_from, self._now)
            self._cell_from = max(self._cell_from, self._now)
        self._next = None

    def update(self, now: float) -> None:
        if self.watchdog is not None and now - self._now > self.watchdog:
            self._add(_Window(self._now + self.watchdog, now, reports=False))
        self._now = max(self._now, now)
        if self.listener is None or not self.waypoints:
            return
        while not self.halted and self.step + 1 < len(self.waypoints):
            t = self._next_time()
            if t > now or t >= self.killed_at:
                break
            if self.waypoints[self.step + 1].cell != self.waypoints[self.step].cell:
                self._cell_from = t
            self.step += 1
            self.t_step = self._go_from = t
            self._next = None
            self.listener.on_reached(self.step, self.waypoints[self.step].cell, t)
        if self._reporting(now):
            wp = self.waypoints[self.step]
            self.listener.on_pose(now, wp.cell, wp.xy)

    def halt(self) -> None:
        self.halted = True

    # -- faults -------------------------------------------------------------
    def kill(self, at: float) -> None:
        self.killed_at = min(self.killed_at, at)

    def pause(self, at: float, duration: float) -> None:
        self._add(_Window(at, at + duration, reports=False))

    def stick(self, at: float, duration: float = math.inf) -> None:
        self._add(_Window(at, at + duration, reports=True))

    def _add(self, w: _Window) -> None:
        if not w.end > w.start:
            raise ValueError("a fault window must have a positive duration")
        self._windows.append(w)
        self._windows.sort(key=lambda x: x.start)
        self._next = None

    # -- motion -------------------------------------------------------------
    @property
    def cell(self) -> Cell | None:
        return self.waypoints[self.step].cell if self.waypoints else None

    def _reporting(self, now: float) -> bool:
        if now >= self.killed_at:
            return False
        return not any(w.start <= now < w.end and not w.reports for w in self._windows)

    def _next_time(self) -> float:
        """When the robot reaches step + 1: 1/speed of motion after it set off
        (when it reached ``step``, or got a new next waypoint; time inside
        fault windows does not count; a wait in its cell takes none), not
        before the waypoint's ``at``, and not inside a window."""
        if self._next is None:
            at = self.waypoints[self.step + 1].at
            if at is not None and \
                    self.waypoints[self.step + 1].cell == self.waypoints[self.step].cell:
                # a timed wait takes no motion: a robot that got its waits
                # late (a splice) is back on its schedule once they are due
                t = self._out_of_windows(self._go_from)
            else:
                t = self._after_motion(self._go_from, 1.0 / self.speed)
                if self.cell_time:   # (into a new cell: its own speed at most)
                    t = max(t, self._after_motion(self._cell_from, self.cell_time))
            if at is not None and at > t:
                t = self._out_of_windows(at)
            # Rounded to a nanosecond: sums of 1/speed would drift past the
            # times they stand for (0.1 + 0.1 + 0.1 > 0.3).
            self._next = round(t, 9)
        return self._next

    def _after_motion(self, t0: float, need: float) -> float:
        cur, left = t0, need
        for w in self._windows:
            if w.end <= cur:
                continue
            if w.start >= cur + left:
                break
            left -= max(0.0, w.start - cur)
            cur = max(cur, w.end)
        return cur + left

    def _out_of_windows(self, t: float) -> float:
        moved = True
        while moved:
            moved = False
            for w in self._windows:
                if w.start <= t < w.end:
                    t, moved = w.end, True
        return t
