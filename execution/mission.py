"""The coordinator's view of the mission, as a sans-I/O state machine.

From the agents' ``Pose``/``Progress``/``Fault`` messages and the failures
the coordinator sees itself (a liveliness token gone, a process exit, a
lease), it keeps: the cells covered so far (every free cell any robot
entered), the robots alive, each robot's place on its path and what is
left of it (for the ETA), the failures, and the timeline's new rows.

Progress steps are taken in step order per robot (a later step that comes
early waits for the ones before it; a copy is dropped), and acknowledged
with ``ProgressAck`` at most every ``ack_every`` s.  A robot taken for
lost keeps what it covered; nothing it reports after that counts (not even
steps from before its failure still in flight: the re-planning takes it to
be where the timeline has it then), so a robot that comes back after being
declared dead changes nothing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from protocol.messages import Fault, Pose, Progress, ProgressAck
from stc.metrics import reachable_cells

from .speeds import check_speed
from .timeline import Entry, Failure

Cell = tuple[int, int]
Out = list[tuple[int, object]]


@dataclass
class RobotState:
    speed: float
    cell: Cell
    step: int = 0               # the last step taken in (in order)
    t_step: float = 0.0         # ... and when the robot reached it
    last_step: int | None = None   # the path's last step (from the latest Pose or the plan)
    t_heard: float = 0.0        # mission time of its latest Pose
    alive: bool = True
    failed_at: float | None = None
    acked: int = -1             # the last step acknowledged to it
    acked_at: float = -1e18
    dups: int = 0               # copies since the last ack (it did not get the ack)

    @property
    def remaining(self) -> int | None:
        return None if self.last_step is None else max(0, self.last_step - self.step)


def curve_of(first_times: Sequence[float], reachable: int) -> list[tuple[float, float]]:
    """The coverage curve from each covered cell's first-entry time (sorted)."""
    n = max(1, reachable)
    return [(float(t), (k + 1) / n) for k, t in enumerate(first_times)]


class MissionTracker:
    def __init__(self, free: np.ndarray, starts: Sequence[Cell], speeds: Sequence[float],
                 paths: Sequence[Sequence[Cell]] | None = None,
                 robots: Sequence[int] | None = None, ack_every: float = 0.2):
        """``starts``/``speeds``/``paths`` are indexed by robot id; ``robots``:
        the ones that execute (default: all; robots lost while planning are
        left out).  ``paths`` (optional) gives the ETA before the first Pose."""
        if len(speeds) != len(starts):
            raise ValueError(f"{len(starts)} starts but {len(speeds)} speeds")
        self.free = np.asarray(free, dtype=bool)
        ids = list(range(len(starts))) if robots is None else sorted(set(robots))
        self.robots: dict[int, RobotState] = {}
        for r in ids:
            s = (int(starts[r][0]), int(starts[r][1]))
            self.robots[r] = RobotState(check_speed(speeds[r]), s)
            if paths is not None:
                self.robots[r].last_step = len(paths[r]) - 1
        self.reach = reachable_cells(self.free, [st.cell for st in self.robots.values()])
        self.reachable = int(self.reach.sum())
        self.covered = np.zeros_like(self.free)
        self.covered_by = np.full(self.free.shape, -1, dtype=int)   # the first robot in
        self.first_t = np.full(self.free.shape, np.inf)            # ... and when
        self.failures: list[Failure] = []
        self.ack_every = ack_every
        self.rejected = 0            # messages that did not fit (off the map, a jump, ...)
        self._early: dict[int, dict[int, tuple[int, int, int, int]]] = {r: {} for r in ids}
        self._rows: list[Entry] = []
        for r, st in self.robots.items():
            self._enter(r, st.cell, 0.0)

    # -- what the display and the end of the run ask --------------------------
    @property
    def covered_count(self) -> int:
        return int(self.covered.sum())

    @property
    def covered_fraction(self) -> float:
        """Covered reachable free cells over all of them."""
        if not self.reachable:
            return 1.0
        return int((self.covered & self.reach).sum()) / self.reachable

    @property
    def alive(self) -> list[int]:
        return [r for r, st in self.robots.items() if st.alive]

    @property
    def finished(self) -> bool:
        """Every live robot is at the end of its path (as far as we know)."""
        return all(st.remaining == 0 for st in self.robots.values() if st.alive)

    def eta(self, now: float) -> float | None:
        """Mission time at which the last live robot ends its path: each one's
        last step time plus its remaining steps over its speed (never before
        ``now`` while steps remain; None before every live robot's path
        length is known)."""
        end = 0.0
        for st in self.robots.values():
            if not st.alive:
                continue
            if st.remaining is None:
                return None
            if st.remaining:
                end = max(end, now, st.t_step + st.remaining / st.speed)
            else:
                end = max(end, st.t_step)
        return end

    def take_rows(self) -> list[Entry]:
        """The timeline rows learnt since the last call (the starts first)."""
        rows, self._rows = self._rows, []
        return rows

    # -- inputs ---------------------------------------------------------------
    def on_message(self, sender: int, msg: object) -> None:
        st = self.robots.get(getattr(msg, "robot", -1))
        if st is None or sender != msg.robot:
            self.rejected += 1
            return
        if isinstance(msg, Progress):
            self._on_progress(msg.robot, st, msg.reached)
        elif isinstance(msg, Pose):
            if st.alive and msg.step >= st.step:
                st.last_step = msg.step + msg.remaining
                st.t_heard = max(st.t_heard, msg.t_ms / 1000)
        elif isinstance(msg, Fault):
            self.on_failure(msg.t_ms / 1000, msg.robot, msg.kind)

    def on_failure(self, t: float, robot: int, kind: str,
                   may_be_in: tuple[Cell, ...] = ()) -> bool:
        """Robot ``robot`` is lost since mission time ``t``; False if it was
        already.  ``may_be_in``: the cells past its last reported one where it
        may stand (``Failure.may_be_in``)."""
        st = self.robots.get(robot)
        if st is None or not st.alive:
            return False
        # (a robot lost before mission time 0, between planning and the
        # start, is lost at 0: the timeline has no earlier time)
        t = max(0.0, t)
        st.alive = False
        st.failed_at = t
        self.failures.append(Failure(t, robot, kind, tuple(may_be_in)))
        return True

    def acks(self, now: float) -> Out:
        """ProgressAcks due: to each live robot whose steps moved on (or that
        sent copies: it missed an ack), at most every ``ack_every`` s."""
        out: Out = []
        for r, st in self.robots.items():
            if not st.alive or now - st.acked_at < self.ack_every:
                continue
            if st.step > st.acked or st.dups:
                st.acked, st.acked_at, st.dups = st.step, now, 0
                out.append((r, ProgressAck(r, st.step)))
        return out

    # -- steps ----------------------------------------------------------------
    def _on_progress(self, r: int, st: RobotState, reached) -> None:
        early = self._early[r]
        for q in reached:
            step, t_ms = q[0], q[3]
            if step <= st.step:     # a copy (step 0, the start, is known from the outset)
                st.dups += 1
                continue
            if not st.alive:
                # taken for lost: what it reports now, even of steps from
                # before, comes too late (its cell is an obstacle in the
                # re-planning, as the timeline has it when it was lost)
                continue
            early[step] = q
        while st.step + 1 in early:
            step, row, col, t_ms = early.pop(st.step + 1)
            t = max(t_ms / 1000, st.t_step)
            cell = (row, col)
            if not self._possible(st.cell, cell):
                self.rejected += 1
                early.clear()       # a broken report: wait for a copy
                return
            st.step, st.t_step = step, t
            if cell != st.cell:
                st.cell = cell
                self._enter(r, cell, t)

    def _possible(self, a: Cell, b: Cell) -> bool:
        rows, cols = self.free.shape
        return 0 <= b[0] < rows and 0 <= b[1] < cols and self.free[b] \
            and abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1

    def _enter(self, r: int, cell: Cell, t: float) -> None:
        self._rows.append(Entry(t, r, cell[0], cell[1]))
        self.covered[cell] = True
        # Robots' steps arrive in any order across robots: keep the earliest.
        if t < self.first_t[cell]:
            self.first_t[cell] = t
            self.covered_by[cell] = r

    def coverage_curve(self) -> list[tuple[float, float]]:
        """(t, covered fraction of the reachable cells) at each newly covered cell."""
        return curve_of(np.sort(self.first_t[self.covered & self.reach]), self.reachable)
