"""The coordinator's logic as a sans-I/O state machine (like the agents).

It starts the run once every robot has said hello (or the wait is over:
robots that never came are left out), keeps the award log from the batches
it hears, collects the reports, and drives membership changes: when a robot
dies (its liveliness token goes, its process exits, or it stops answering) or
the run stalls (a message was lost), it starts a new epoch:

  1. ``Pause(e)`` to all: every agent stops and answers ``Paused`` with how far
     its log goes and its latest entries (asked again until it answers; a
     robot that never answers is taken for dead);
  2. ``Resume(e, members, entries)``: the log entries the slowest survivor
     lacks, then a Release entry for each robot that left.  The agents replay
     them and the lowest member restarts the phase the log is in, so the dead
     robots' vertices are auctioned again.

Messages of an older epoch are dropped by the agents, so a robot that was
paused past its lease and comes back cannot change anything; it is told to
leave.  Inputs: ``on_message``, ``on_alive``, ``on_exit``, ``tick`` (with the
caller's clock); each returns the messages to send.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from protocol.messages import (ALL, Batch, Begin, Done, Entry, Exit, Hello, Pause, Paused, Release,
                               Report, Resume, Round)

Out = list[tuple[int, object]]


@dataclass
class CoreConfig:
    ready_timeout: float = 30.0     # wait this long for hellos, then start without the missing
    stall_timeout: float = 5.0      # no sign of progress this long: pause and resume
    pause_retry: float = 0.5        # ask non-answering robots again this often
    pause_tries: int = 8            # ... this many times, then take them for dead
    give_up: float = 120.0          # no progress at all this long: fail (and say who)


@dataclass
class CoordinatorCore:
    """One planning of the run's robots.  A run may plan again (another
    model, ``Replan``): a new core then starts at a later ``epoch`` (what is
    older is dropped), with the robots ``dead`` in earlier ones left out."""
    n: int
    cfg: CoreConfig = field(default_factory=CoreConfig)
    first_epoch: int = 0
    gone: frozenset = frozenset()

    def __post_init__(self):
        self.epoch = self.first_epoch
        self.phase = "hello"            # hello | running | pausing | finished | failed
        self.hello: dict[int, int] = {}  # robot -> pid
        self.members: list[int] = []
        self.dead: set[int] = set(self.gone)
        self.log: dict[int, Entry] = {}
        self.reports: dict[int, Report] = {}
        self.done_k: int | None = None
        self.started_at: float | None = None
        self.last_progress = 0.0
        self.failure: str | None = None
        self.pauses = 0
        self.recoveries: list[tuple[int, str]] = []   # (epoch, why)
        self._paused: dict[int, Paused] = {}
        self._pause_sent = 0.0
        self._pause_tries = 0
        self._why = ""

    # -- the run's life -----------------------------------------------------
    def start(self, now: float) -> None:
        self.started_at = now
        self.last_progress = now

    @property
    def auctions(self) -> int:
        return max(self.log, default=0)

    @property
    def finished(self) -> bool:
        return self.phase in ("finished", "failed")

    def _begin(self, now: float) -> Out:
        self.members = sorted(r for r in self.hello if r not in self.dead)
        for r in range(self.n):
            if r not in self.members:
                self.dead.add(r)
        if not self.members:
            return self._fail("no robot said hello")
        self.phase = "running"
        self.last_progress = now
        return [(ALL, Begin(tuple(self.members)))]

    def _fail(self, why: str) -> Out:
        self.phase = "failed"
        self.failure = why
        return [(ALL, Exit(why))]

    def _progress(self, now: float) -> None:
        self.last_progress = now

    # -- inputs -------------------------------------------------------------
    def on_message(self, sender: int, msg: object, epoch: int, now: float) -> Out:
        if isinstance(msg, Hello):
            if epoch < self.epoch:
                return []   # a hello to an earlier planning
            if msg.robot in self.dead or (self.phase != "hello" and msg.robot not in self.members):
                return [(msg.robot, Exit("you are not in this run (any more)"))]
            self.hello.setdefault(msg.robot, msg.pid)
            if self.phase == "hello" and len(self.hello.keys() | self.dead) >= self.n:
                return self._begin(now)
            return []
        if self.finished:
            return []
        # Log entries count only from a member, in the current epoch: a robot
        # declared dead (or one from before the last change) may hold entries
        # it decided alone, and they must never reach a survivor.  (What a
        # member sent in an older epoch comes again in its Paused tail.)
        current = epoch == self.epoch and sender in self.members
        if isinstance(msg, Batch):
            if current:
                self._learn(msg.awards, now)
        elif isinstance(msg, Round):
            if current:
                self._learn(msg.tail, now)
                self._progress(now)   # (a round that keeps no award is progress too)
        elif isinstance(msg, Done):
            if current:
                self._learn(msg.tail, now)
                self.done_k = max(self.done_k or 0, msg.k)
                self._progress(now)
        elif isinstance(msg, Report):
            if current and msg.robot in self.members:
                self.reports[msg.robot] = msg
                self._progress(now)
                if all(r in self.reports for r in self.members) and self.phase == "running":
                    self.phase = "finished"   # (the caller tells the agents to leave, or
                                              # to plan again: a Replan)
        elif isinstance(msg, Paused):
            if msg.epoch != self.epoch or msg.robot not in self.members:
                return []
            self._learn(msg.tail, None)
            if self.phase == "pausing":
                self._paused[msg.robot] = msg
                return self._maybe_resume(now)
            if self.phase == "running":
                # it missed the Resume: send it again
                return [(msg.robot, self._resume_msg(msg.applied))]
        return []

    def on_alive(self, robot: int, up: bool, now: float) -> Out:
        """A robot's liveliness token appeared or disappeared."""
        if up or robot in self.dead or self.finished:
            return []
        if self.phase == "hello":
            return []  # a robot that never came is left out at the start
        return self._lost({robot}, f"robot {robot} lost", now)

    def on_exit(self, robot: int, code: int, now: float) -> Out:
        """A local agent process exited."""
        if robot in self.dead or self.finished or (robot in self.reports and code == 0):
            return []
        if self.phase == "hello":
            self.dead.add(robot)
            if len(self.hello.keys() | self.dead) >= self.n:
                return self._begin(now)
            return []
        return self._lost({robot}, f"robot {robot} exited", now)

    def tick(self, now: float) -> Out:
        if self.finished or self.started_at is None:
            return []
        if self.phase == "hello":
            if now - self.started_at > self.cfg.ready_timeout:
                return self._begin(now)
            return []
        if now - self.last_progress > self.cfg.give_up:
            return self._fail(f"no progress for {self.cfg.give_up:.0f} s: {self._who_is_missing()}")
        if self.phase == "pausing":
            if now - self._pause_sent >= self.cfg.pause_retry:
                if self._pause_tries >= self.cfg.pause_tries:
                    silent = {r for r in self.members if r not in self._paused}
                    return self._lost(silent, f"robots {sorted(silent)} did not answer", now)
                self._pause_sent = now
                self._pause_tries += 1
                return [(r, Pause(self.epoch, self._since())) for r in self.members
                        if r not in self._paused]
            return []
        if now - self.last_progress > self.cfg.stall_timeout:
            return self._pause(f"no progress after entry {self.auctions}", now)
        return []

    # -- membership changes ---------------------------------------------------
    def _lost(self, robots: set[int], why: str, now: float) -> Out:
        robots = {r for r in robots if r in self.members}
        if not robots:
            return []
        self.dead |= robots
        self.members = [r for r in self.members if r not in robots]
        for r in robots:
            self.reports.pop(r, None)
        if not self.members:
            return self._fail(f"{why}: no robot left")
        return self._pause(why, now)

    def _pause(self, why: str, now: float) -> Out:
        self.epoch += 1
        self.pauses += 1
        self.phase = "pausing"
        self._why = why
        self._paused = {}
        self._pause_sent = now
        self._pause_tries = 0
        self.reports = {}
        self.done_k = None
        self.recoveries.append((self.epoch, why))
        self._progress(now)
        return [(ALL, Pause(self.epoch, self._since()))]

    def _since(self) -> int:
        """The end of the log the coordinator holds without a gap."""
        k = 0
        while k + 1 in self.log:
            k += 1
        return k

    def _maybe_resume(self, now: float) -> Out:
        if any(r not in self._paused for r in self.members):
            return []
        base = min(self._paused[r].applied for r in self.members)
        top = max(self._paused[r].applied for r in self.members)
        if any(k not in self.log for k in range(base + 1, top + 1)):
            # nobody holds the missing entries: start again from what all have
            top = base
            while top + 1 in self.log:
                top += 1
        # drop entries beyond what survivors hold (decided by a dead robot alone)
        for k in [k for k in self.log if k > top]:
            del self.log[k]
        k = top
        released = set()
        for a in self.log.values():
            if type(a) is Release:
                released.add(a.robot)
        for r in sorted(self.dead - released):
            k += 1
            self.log[k] = Release(k, r)
        self.phase = "running"
        self._progress(now)
        return [(ALL, self._resume_msg(base))]

    def _resume_msg(self, base: int) -> Resume:
        entries = tuple(self.log[k] for k in sorted(self.log) if k > base)
        return Resume(self.epoch, tuple(self.members), entries)

    def _learn(self, awards, now: float | None) -> None:
        fresh = False
        for a in awards:
            if a.k not in self.log:
                self.log[a.k] = a
                fresh = True
        if fresh and now is not None:
            self._progress(now)

    def _who_is_missing(self) -> str:
        if self.phase == "pausing":
            silent = sorted(r for r in self.members if r not in self._paused)
            return f"robots {silent} never answered the pause"
        missing = sorted(r for r in self.members if r not in self.reports)
        if self.done_k is not None:
            return f"robots {missing} never reported"
        return f"stuck after entry {self.auctions} ({self._why or 'no fault seen'})"
