"""The agent's part in an executed mission (issue 16): it drives its robot
along the timed path the coordinator sends (``Execute``), reports poses and
progress (the executor's rate limits), takes acknowledgements and the new
paths of a re-planning (``Splice``), acknowledges the mission's membership
after a loss (``Members``: it halts for good if it is not in it), and stops
its robot for good when the run is over for it.  Sans-I/O: the caller gives the wall clock, which the
mission clock follows from the moment the Execute said.

A robot adapter (``execution.robot.RobotAdapter``) does the driving: a
simulated robot by default; a real robot's driver in its place.

If its steps go unacknowledged for half the lease, at least 2 s but within
the lease (the link is lost), the robot halts where it is
(``ExecConfig.link_timeout``).

If the agent's process was frozen longer than ``lease`` (SIGSTOP), the
others have taken it for lost and given its work away: on waking it halts
its robot at once, before anything else, so that it cannot walk into cells
the survivors now cover, and waits to be told to leave.
"""
from __future__ import annotations

import dataclasses

from execution.executor import ExecConfig, Executor, SpliceError
from execution.robot import Frame, RobotAdapter, SimulatedRobot
from protocol.messages import COORD, Execute, HandoverCall, Members, ProgressAck, Splice

from .handover_bids import StretchBidder


LINK_FLOOR_S = 2.0


class MissionDriver:
    def __init__(self, robot: int, speed: float, *, frame: Frame | None = None,
                 lease: float | None = None, adapter: RobotAdapter | None = None,
                 cfg: ExecConfig | None = None, free=None):
        """``free``: the map (its free cells), for the bids of a hand-over's
        re-auction (agents.handover_bids; without it the agent does not bid)."""
        self.robot = robot
        self.bidder = StretchBidder(robot, free) if free is not None else None
        self.speed = speed
        self.frame = frame
        self.lease = lease
        self.adapter = adapter
        self.cfg = cfg or ExecConfig()
        if lease is not None and self.cfg.link_timeout is None:
            # Unheard for half a lease, and at least LINK_FLOOR_S, but always
            # within the lease: halt.  The coordinator takes a robot for lost
            # after a whole lease and blocks the cells its timed path had it
            # reach by then (coordinator.mission): it must have halted in
            # them.  The floor keeps a healthy link from tripping it (acks
            # come at most every 0.2 s, and none while the coordinator
            # computes a hand-over: up to ~0.8 s at 60 robots here), short of
            # a lease under LINK_FLOOR_S / 0.9.  A lost Progress is sent
            # again well within it.
            timeout = min(max(lease / 2, LINK_FLOOR_S), 0.9 * lease)
            resend = self.cfg.resend_after
            self.cfg = dataclasses.replace(
                self.cfg, link_timeout=timeout,
                resend_after=None if resend is None else min(resend, timeout / 3))
        self.executor: Executor | None = None
        self.t0: float | None = None       # wall clock of mission time 0
        self.last_tick: float | None = None
        self.frozen = False                # woke from a freeze longer than the lease
        self.refused = 0                   # splices the executor refused

    @property
    def link_lost(self) -> bool:
        """The robot halted: its steps went unacknowledged too long."""
        return self.executor is not None and self.executor.link_lost

    @property
    def running(self) -> bool:
        return self.executor is not None and not self.executor.halted

    def on_message(self, msg: object, wall: float) -> list:
        if isinstance(msg, Execute) and msg.robot == self.robot and self.executor is None:
            # the robot's watchdog (half a second of silence stops it) is a
            # simulated robot's stand-in for a base that stops when its
            # controller goes quiet
            robot = self.adapter or SimulatedRobot(self.speed, watchdog=0.5)
            self.executor = Executor(self.robot, msg.path, robot, self.speed, self.cfg,
                                     self.frame)
            self.t0 = wall + msg.delay_ms / 1000
            self.last_tick = wall
        elif self.executor is not None and not self.frozen:
            if isinstance(msg, HandoverCall):
                # (a robot that halted for good, or is past its path, bids
                # all the same: the call says where it is to leave its path)
                bid = self.bidder.on_call(msg) if self.bidder is not None and \
                    not self.executor.left_out else None
                return [(COORD, bid)] if bid is not None else []
            if isinstance(msg, ProgressAck) and msg.robot == self.robot:
                self.executor.on_ack(msg.step)
            elif isinstance(msg, Members):
                return self.executor.on_members(msg.epoch, msg.alive)
            elif isinstance(msg, Splice) and msg.robot == self.robot and \
                    not self.executor.halted:
                # (a halted robot, left out or cut off, follows nothing: it
                # does not refuse, which would hand its work over again)
                try:
                    self.executor.splice(msg.step, msg.path, msg.at_ms / 1000, msg.epoch)
                except SpliceError:
                    # too late to follow: the coordinator's plan for this robot
                    # and what it drives now differ, so it must not go on; it
                    # says so and stops (its work is handed over like a loss)
                    self.refused += 1
                    t = max(0.0, wall - (self.t0 or wall))
                    return self.executor.last_word(t, "refused")
        return []

    def tick(self, wall: float) -> list:
        ex = self.executor
        if ex is None or self.t0 is None:
            return []
        if self.lease is not None and self.last_tick is not None and \
                wall - self.last_tick > self.lease and not self.frozen:
            self.frozen = True      # taken for lost meanwhile: stop where it is
            ex.halt()
        self.last_tick = wall
        now = wall - self.t0
        if now < 0:
            return []
        return ex.on_tick(now)

    def halt(self) -> None:
        if self.executor is not None and not self.executor.halted:
            self.executor.halt()
