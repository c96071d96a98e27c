"""The agent's part in membership changes (fault tolerance): the run's
start, epochs, and pause/resume.

A robot that dies, or a run that stalls, starts a new epoch at the
coordinator: ``Pause(e)`` stops every agent, which answers how far its log
goes; ``Resume(e, members, entries)`` brings every survivor to the same log
(with a Release of each dead robot) and the lowest member restarts the stage
the log is in.  Messages of an older epoch are dropped; those of a newer one
wait for its Resume.
"""
from __future__ import annotations

from protocol.messages import COORD, Begin, Pause, Paused, Resume, Turn

PAUSE_REPEAT_S = 0.5  # a paused agent repeats its Paused this often


class MembershipRole:
    """Mixin of ``Agent``: owns ``epoch``, ``pause_since``, ``paused_at``,
    ``future`` and ``acted``."""

    def _init_membership(self) -> None:
        self.epoch = 0
        self.paused_at: float | None = None          # when the last Paused went out
        self.pause_since = 0                          # the coordinator has the log up to here
        self.future: list[tuple[object, int]] = []   # from a later epoch, or before my Begin
        self.acted: set = set()                      # turns already taken (duplicates)

    def tick(self, now: float):
        """Time passes: while paused, say so again now and then (a Paused or
        the Resume may have been lost)."""
        out = []
        if self.paused and (self.paused_at is None or now - self.paused_at >= PAUSE_REPEAT_S):
            self.paused_at = now
            out.append((COORD, self._paused_msg()))
        return out

    def _on_begin(self, msg: Begin, out) -> None:
        if self.started:
            return   # (a copy, or a Resume came first)
        self.members = sorted(msg.robots)
        if self.me not in self.members:
            self._to("drop")
            return
        self._to("begin")
        for r in range(len(self.alive)):
            if r not in self.members:   # never joined: its start is free
                self.alive[r] = False
                self.view.release(r)
        if self.cfg.concurrent:
            if self.me == self._leader():
                self._start_round(0, out)
        elif self._first_holder() == self.me:
            self._take_turn(0, 0, out)
        self._replay_future(out)

    def _paused_msg(self) -> Paused:
        lo = min(self.pause_since, self.applied)
        return Paused(self.epoch, self.me, self.applied, tuple(self.view.log[lo:self.applied]))

    def _on_pause(self, msg: Pause, now: float, out) -> None:
        """Stop where I am: drop the auction, chain or tally in progress (the
        coordinator restarts from the log, in a new epoch)."""
        if msg.epoch < self.epoch or (msg.epoch == self.epoch and not self.paused):
            return  # an old pause, or one I am already past
        self._to("pause")
        self.epoch = msg.epoch
        self.pause_since = msg.since
        self.auction = None
        self.round = None
        self.my_round = None
        self._stop_improving()
        self.held = []
        # entries past a gap may be ones the coordinator drops (decided by a
        # robot that died before anyone else had them): the Resume brings
        # everything from the slowest survivor on, so none is needed
        self.early = {}
        self.spec = None
        self.future = [(m, e) for m, e in self.future if e >= self.epoch]
        self.paused_at = now
        out.append((COORD, self._paused_msg()))

    def _on_resume(self, msg: Resume, out) -> None:
        if msg.epoch < self.epoch or (msg.epoch == self.epoch and not self.paused):
            return  # old, or a copy of one I have acted on
        self.epoch = msg.epoch
        self.members = sorted(msg.members)
        if self.me not in self.members:
            self._to("drop")  # declared dead while I was away: stay out
            return
        # (a Resume starts the run too, if my Begin never came: the robots
        # that never joined are released by the Release entries it carries)
        self._to("resume")
        self.report = None
        self._learn(msg.entries, out, lazy=True)
        if self.me == self.members[0]:
            self._restart(self.applied, out)
        self._replay_future(out)

    def _restart(self, k: int, out) -> None:
        """As the lowest member after a Resume: restart the stage the log is in."""
        if self.restored and self.view.snapshot is None and self._next_grower() is None:
            # the paper's plan was chosen, and its chains were measured: that
            # is final (after the first Restore its chains still run, and a
            # second Restore may come: review of issue 17's changes)
            self._done(k, out)
        elif self.regrown:          # (after a death: grow into its area first)
            self._grow_turn(k, out)
        elif self.cfg.concurrent:
            self.round_tail = k     # (everyone's log is at k)
            self._start_round(k, out)
        else:
            holder = self._resume_holder()
            if holder == self.me:
                self._take_turn(k, 0, out)
            else:
                out.append((holder, Turn(k, 0, self._tail())))

    def _replay_future(self, out) -> None:
        later, self.future = self.future, []
        for m, e in later:
            out.extend(self.handle(m, e))

    def _released(self, r: int) -> None:
        """A Release in my log: robot r has left, its vertices are free."""
        self._forget_growth()
        self.alive[r] = False
        if r in self.members:
            self.members.remove(r)
        if r == self.me:
            self._to("drop")
        self.psu.vals.clear()   # P_su sums are recomputed from the view
