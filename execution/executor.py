"""One robot's execution as a sans-I/O state machine (in its agent process).

The executor holds the robot's timed path (a list of cells; the index is the
step, one step per ``1/speed`` s, a repeated cell a wait) and its driver
(``execution.robot.RobotAdapter``), and turns what the driver reports into
rate-limited messages for the coordinator:

  - ``Progress``: the steps reached, each with its cell and mission time,
    sent again from the last acknowledged step when no ``ProgressAck`` came
    for ``resend_after`` s (go-back-N: a lost message loses no step);
  - ``Pose``: where the robot is and how much of its path is left, at most
    every ``pose_every`` s and only on a new step (or as a heartbeat every
    ``heartbeat`` s while the driver reports);
  - ``Fault``: when the robot has not reached its next step for
    ``stuck_after`` s past when it was due ("stuck" if the driver still
    reports poses, "silent" if not); again every ``heartbeat`` s while it
    lasts, as a Fault may be lost.  "link": no step was acknowledged for
    ``link_timeout`` s, so the robot halted (the Fault goes out in case the
    link is back).

``splice(step, tail)`` replaces the path from ``step`` on (a re-plan hands
it a new tail); it refuses a tail that does not start where the robot is,
or will be, at that step, and ignores one planned for an older membership
than the last splice it took (stale: that later hand-over was planned from
it, and came first).  ``on_members`` takes
the mission's membership (``Members``): a member acknowledges it, a robot
left out of it halts for good.

Inputs: ``on_tick(now)`` (polls the driver, returns the messages to send),
``on_pose``/``on_reached`` (the driver's reports; the executor is its
listener), ``on_ack``, ``splice``, ``halt``.  Time is mission time in
seconds, always passed in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from protocol.messages import COORD, Fault, MembersAck, Pose, Progress

from .robot import XY, Cell, Frame, RobotAdapter, Waypoint

Out = list[tuple[int, object]]


@dataclass(frozen=True)
class ExecConfig:
    pose_every: float = 0.1        # s between Pose messages, at least
    progress_every: float = 0.1    # s between Progress messages, at least
    heartbeat: float = 1.0         # a Pose this often while the driver reports, moving or not
    stuck_after: float = 5.0       # next step this late: a Fault
    resend_after: float | None = 1.0   # unacknowledged steps sent again after this (None: never)
    max_batch: int = 256           # steps in one Progress, at most
    # Steps reached go unacknowledged this long (s): the link to the
    # coordinator is taken for lost, and the robot halts where it is rather
    # than drive on unheard into cells the others may be given (None: never).
    # The agent sets half its lease, at least 2 s, within the lease
    # (agents.mission): the coordinator takes it for lost after a whole one.
    link_timeout: float | None = None


class SpliceError(ValueError):
    """A splice the executor refuses; the message says why."""


def ms(t: float) -> int:
    return max(0, round(t * 1000))


def _adjacent_or_same(a: Cell, b: Cell) -> bool:
    return abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1


class Executor:
    def __init__(self, robot: int, path: Sequence[Cell], adapter: RobotAdapter, speed: float,
                 cfg: ExecConfig = ExecConfig(), frame: Frame | None = None):
        if not path:
            raise ValueError("an empty path")
        if not speed > 0:
            raise ValueError(f"speed must be positive, not {speed!r}")
        self.robot = robot
        self.path: list[Cell] = [tuple(c) for c in path]
        _check_steps(self.path)
        self.adapter = adapter
        self.speed = speed
        self.cfg = cfg
        self.frame = frame
        self.step = 0                 # the last step the robot reached
        self.t_step = 0.0             # ... and when
        self.halted = False
        self.stuck = False            # a Fault was sent and the robot has not moved since
        self.rejected = 0             # reports that did not fit the path (kept for diagnostics)
        self.off_path = 0             # poses in a cell that is neither this step's nor the next's
        # The schedule: step k is due at base_t + (k - base_step)/speed, from
        # the last splice that gave a time (the plan's own timing at first).
        self._base: tuple[int, float] = (0, 0.0)
        # Steps reached and not yet acknowledged: (step, row, col, t_ms).
        self._unacked: list[tuple[int, int, int, int]] = [(0, *self.path[0], 0)]
        self._sent = 0                # how many of _unacked went out since the last rewind
        self.acked = -1               # every step up to this one is in at the coordinator
        self._ack_wait: float | None = None   # since when sent steps wait for an ack
        self._last_progress = -math.inf
        self._last_pose_msg = -math.inf
        self._pose_msg_step = -1
        self._pose_t: float | None = None     # the driver's latest pose
        self._pose_seen_since_msg = False
        self._watch_from: float | None = 0.0  # the stuck watch runs from here (None: next tick)
        self._fault_sent = -math.inf
        self.link_lost = False            # halted: the coordinator went unheard (link_timeout)
        self._heard = 0.0                 # the last ack, or since when steps wait for one
        self._acked_seen = self.acked
        # the mission's membership (issue 16): its number, and who is in it
        self.epoch = 0
        self.splice_epoch = 0             # the membership of the last splice taken
        self.left_out = False             # a membership without it came: halted for good
        adapter.bind(self)
        adapter.follow(0, self.waypoints(0))

    # -- the path -----------------------------------------------------------
    @property
    def done(self) -> bool:
        """The robot reached the end of its path."""
        return self.step == len(self.path) - 1

    @property
    def remaining(self) -> int:
        return len(self.path) - 1 - self.step

    @property
    def finished(self) -> bool:
        """Done, and every step is acknowledged (without acks: sent)."""
        return self.done and not self._unacked

    def due(self, step: int) -> float:
        """The mission time the schedule has the robot at ``step``."""
        s0, t0 = self._base
        return t0 + (step - s0) / self.speed

    def waypoints(self, first: int) -> list[Waypoint]:
        f = self.frame
        return [Waypoint(k, self.path[k], self.due(k), f.centre(self.path[k]) if f else None)
                for k in range(first, len(self.path))]

    def splice(self, step: int, tail: Sequence[Cell], at: float | None = None,
               epoch: int = 0) -> bool:
        """Replace the path from ``step`` on with ``tail`` (``tail[0]`` is the
        cell at ``step``, which must be the robot's current step or a later
        one; at its current step, the next cell may change only if the robot
        waits there: else it is on its way).  ``at``: the mission time the new plan has the robot at
        ``step`` (default: the current schedule's).  ``epoch``: the
        membership it was planned for; one older than the last splice taken
        is ignored (returns False: that later splice was planned from this
        one's path; a newer Members alone says nothing of it, as a hand-over
        splices only the robots it changes).  Raises SpliceError."""
        tail = [tuple(c) for c in tail]
        if epoch < self.splice_epoch:
            return False
        if self.halted:
            raise SpliceError("the executor is halted")
        if not tail:
            raise SpliceError("an empty tail")
        if step < self.step:
            raise SpliceError(f"splice at step {step}: the robot is already at step {self.step}")
        if step >= len(self.path):
            raise SpliceError(f"splice at step {step}: the path ends at step {len(self.path) - 1}")
        if tail[0] != self.path[step]:
            where = "is" if step == self.step else "will be"
            raise SpliceError(f"splice at step {step} starts in {list(tail[0])}, the robot "
                              f"{where} in {list(self.path[step])}")
        try:
            _check_steps(tail)
        except ValueError as e:
            raise SpliceError(str(e)) from None
        if step == self.step and len(tail) > 1 and step + 1 < len(self.path) and \
                self.path[step + 1] not in (tail[1], self.path[step]):
            # (it has set off for its next cell: turned now, it would run
            # late for the rest of its path, into a robot planned to follow
            # it a step behind; found by fuzzing re-plans slower than the margin)
            raise SpliceError(f"splice at step {step}: the robot is on its way to "
                              f"{list(self.path[step + 1])}")
        if at is not None:
            self._base = (step, at)
        else:
            self._base = (step, self.due(step))
        self.path[step:] = tail
        self._watch_from = None          # the robot may only now have its next waypoint
        self.adapter.follow(step, self.waypoints(step))
        self.splice_epoch = epoch
        self.epoch = max(self.epoch, epoch)   # (its Members may come after it)
        return True

    def on_members(self, epoch: int, alive: Sequence[int]) -> Out:
        """The mission's membership number ``epoch``: a member acknowledges
        it (every copy: an ack may be lost); a robot left out of it halts for
        good (it was taken for lost, and its work handed over)."""
        if epoch < self.epoch or self.left_out:
            return []
        self.epoch = epoch
        if self.robot not in alive:
            self.left_out = True
            self.halt()
            return []
        return [(COORD, MembersAck(self.robot, epoch))]

    def halt(self) -> None:
        """Stop the robot; steps already reached still go out."""
        self.halted = True
        self.adapter.halt()

    # -- the driver's reports (RobotListener) --------------------------------
    def on_pose(self, t: float, cell: Cell, xy: XY | None = None) -> None:
        cell = tuple(cell)
        self._pose_t = t if self._pose_t is None else max(self._pose_t, t)
        self._pose_seen_since_msg = True
        nxt = self.path[self.step + 1] if not self.done else None
        if cell != self.path[self.step] and cell != nxt:
            self.off_path += 1

    def on_reached(self, step: int, cell: Cell, t: float) -> None:
        cell = tuple(cell)
        if step <= self.step:
            return                  # a report again
        if step >= len(self.path) or cell != self.path[step]:
            self.rejected += 1
            return
        t = max(t, self.t_step)
        # Skipped reports: the steps between were reached by now too.
        for k in range(self.step + 1, step + 1):
            self._unacked.append((k, *self.path[k], ms(t)))
        self.step, self.t_step = step, t
        self.stuck = False

    def on_ack(self, step: int) -> None:
        if step <= self.acked:
            return
        self.acked = step
        drop = 0
        while drop < len(self._unacked) and self._unacked[drop][0] <= step:
            drop += 1
        del self._unacked[:drop]
        self._sent = max(0, self._sent - drop)

    # -- the clock ----------------------------------------------------------
    def on_tick(self, now: float) -> Out:
        if not self.halted:
            self.adapter.update(now)
        out: Out = []
        if not self.halted:
            self._detect_stuck(now, out)
        if not self.halted and self.cfg.link_timeout is not None:
            self._watch_link(now, out)
        self._progress(now, out)
        if not self.halted:
            self._pose(now, out)
        return out

    def _detect_stuck(self, now: float, out: Out) -> None:
        if self._watch_from is None:
            self._watch_from = now
        if self.done:
            return
        # Due: one step's time after the last step (or after the splice that
        # gave it its next waypoint), and not before the schedule has it.
        due = max(max(self.t_step, self._watch_from) + 1.0 / self.speed, self.due(self.step + 1))
        if now - due < self.cfg.stuck_after:
            return
        # Said once, and again every heartbeat while it lasts (a Fault may be lost).
        if self.stuck and now - self._fault_sent < self.cfg.heartbeat:
            return
        self.stuck = True
        self._fault_sent = now
        quiet = self._pose_t is None or now - self._pose_t >= self.cfg.stuck_after
        out.append((COORD, Fault(self.robot, self.step, ms(now), "silent" if quiet else "stuck")))

    def _watch_link(self, now: float, out: Out) -> None:
        """Steps waiting for an ack since ``link_timeout`` s: halt."""
        if self.done:
            return                  # (at its end it moves no more: nothing to halt)
        if self.acked != self._acked_seen or not self._unacked:
            self._acked_seen = self.acked
            self._heard = now       # heard from, or nothing waits for an answer
            return
        if now - self._heard < self.cfg.link_timeout:
            return
        self.link_lost = True
        out += self.last_word(now, "link")

    def last_word(self, now: float, kind: str) -> Out:
        """Halt the robot for good: every step not acknowledged goes out
        again, then a Fault (the coordinator then knows where it stopped, if
        the link lets it)."""
        self.halt()
        out: Out = []
        self._sent, self._last_progress = 0, -math.inf
        self._progress(now, out)
        out.append((COORD, Fault(self.robot, self.step, ms(now), kind)))
        return out

    def _progress(self, now: float, out: Out) -> None:
        cfg = self.cfg
        if cfg.resend_after is not None:
            if self._sent == 0:
                self._ack_wait = None
            elif self._ack_wait is None:
                self._ack_wait = now
            elif now - self._ack_wait >= cfg.resend_after:
                self._sent = 0          # go back to the first unacknowledged step
        if self._sent >= len(self._unacked) or now - self._last_progress < cfg.progress_every:
            return
        batch = tuple(self._unacked[self._sent:self._sent + cfg.max_batch])
        if self._sent == 0:
            self._ack_wait = now
        self._sent += len(batch)
        self._last_progress = now
        out.append((COORD, Progress(self.robot, batch)))
        if cfg.resend_after is None:    # nobody acknowledges: keep nothing
            del self._unacked[:self._sent]
            self._sent = 0

    def _pose(self, now: float, out: Out) -> None:
        if self._pose_t is None or not self._pose_seen_since_msg:
            return                      # the driver said nothing new
        since = now - self._last_pose_msg
        moved = self.step != self._pose_msg_step
        if since < self.cfg.pose_every or (not moved and since < self.cfg.heartbeat):
            return
        r, c = self.path[self.step]
        t = max(self._pose_t, self.t_step)
        out.append((COORD, Pose(self.robot, self.step, r, c, ms(t), self.remaining)))
        self._last_pose_msg = now
        self._pose_msg_step = self.step
        self._pose_seen_since_msg = False


def _check_steps(path: Sequence[Cell]) -> None:
    for k in range(1, len(path)):
        if not _adjacent_or_same(path[k - 1], path[k]):
            raise ValueError(f"step {k} jumps from {list(path[k - 1])} to {list(path[k])}")
