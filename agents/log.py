"""The agent's part in the award log: learning entries in order, applying
them to its tree and its view, and the tails and batches it sends.

Awards reach the others lazily: the turn and each announcement carry the
awards since the last batch, and every ``batch`` auctions the auctioneer
sends one batch to all.  Entries that arrive past a gap wait in ``early``;
a message that arrives before the entries it depends on waits in ``held``.

An agent applies them lazily too (issue 17: with 100 agent processes, every
process applying every award to its view was most of their work).  An
entry that came in a message and does not touch my tree goes to
``lagging``; my view takes it, in order, when it is next read (the agent's
``view`` property), which may be never: in the improvement phase one robot
holds the turn, and the others only follow their own trees.  My own tree
takes each award about it at once.  Entries I log myself (as auctioneer,
leader or the phase's holder) go to my view at once.
"""
from __future__ import annotations

from bisect import bisect_right

from protocol.messages import ALL, Award, Batch, Entry, Quote, Release, Reset


class LogKeeper:
    """Mixin of ``Agent``: owns ``applied``, ``early``, ``lagging`` and
    ``held``; the view itself is ``_view`` (read it as ``view``)."""

    def _init_log(self) -> None:
        self.applied = 0                   # entries this agent has processed
        self.early: dict[int, Entry] = {}  # entries received past a gap
        self.lagging: list[Entry] = []     # in my log (and my tree), not yet in my view
        self.held: list[object] = []       # messages waiting for earlier entries

    def _learn(self, awards, out, lazy: bool = False) -> None:
        """Entries of the log, in order from where mine is.  ``lazy``: they
        came in a message, and those not about my tree may wait for the
        view's next reading (``lagging``)."""
        applied = self.applied
        early = self.early
        me = self.me
        view = self._view
        log = view.log
        if awards:
            # Tails and batches are runs of consecutive entries: skip what I
            # have without looking at it.
            i0 = applied + 1 - awards[0].k
            if (i0 > 0 and awards[-1].k - awards[0].k == len(awards) - 1
                    and (i0 >= len(awards) or awards[i0 - 1].k == applied)):
                awards = awards[i0:]
            # Sharing a view that has them all already (in one process):
            # only the awards that concern my tree (and the log's special
            # entries) need me; for the others only my log position moves.
            if (awards and not early and awards[0].k == applied + 1
                    and awards[-1].k <= len(log)
                    and awards[-1].k - awards[0].k == len(awards) - 1):
                first, last = awards[0].k, awards[-1].k
                mine, special = view.touching[me], view.specials
                i, j = bisect_right(mine, applied), bisect_right(special, applied)
                for k in sorted(mine[i:bisect_right(mine, last, i)]
                                + special[j:bisect_right(special, last, j)]):
                    self._take(awards[k - first], lazy)
                self.applied = applied = last
                awards = ()
        # The common case: entries in order, right after what I have.  An
        # award that is not about my tree only moves my view (``_take``,
        # inline: every process sees every award, issue 17).
        lagging = self.lagging
        for i, a in enumerate(awards):
            k = a.k
            if k <= applied:
                continue
            if k != applied + 1:
                for b in awards[i:]:
                    if b.k > applied:
                        early.setdefault(b.k, b)
                break
            if type(a) is Award and a.winner != me and a.loser != me:
                if lazy:
                    lagging.append(a)
                else:
                    if lagging:
                        self._flush()
                    view.apply(a)
                self.applied = k
            else:
                self._take(a, lazy)
            applied = k
        while applied + 1 in early:
            a = early.pop(applied + 1)
            self._take(a, lazy)
            applied = a.k
        if self.held:
            ready = [m for m in self.held if m.k <= applied]
            self.held = [m for m in self.held if m.k > applied]
            for m in ready:
                # (an earlier one may have moved the log on: then m is stale,
                # but for a quote, agents.quotes)
                if m.k == self.applied or type(m) is Quote:
                    self._act(m, out)

    def _take(self, a: Entry, lazy: bool = False) -> None:
        """The next entry in my log."""
        if type(a) is not Award or a.winner == self.me or a.loser == self.me:
            self._apply(a)
        elif lazy:
            self.lagging.append(a)  # not about my tree: the view can wait
            self.applied = a.k
        else:
            self._flush()
            self._view.apply(a)     # (a no-op when a shared view has it already)
            self.applied = a.k

    def _flush(self) -> None:
        """Bring the view up to my log position (the ``view`` property does,
        before every reading)."""
        lagging = self.lagging
        if lagging:
            view = self._view
            for a in lagging:
                view.apply(a)
            lagging.clear()   # (in place: _learn holds it)

    def idle(self) -> None:
        """Nothing else to do right now: catch the view up."""
        self._flush()

    def _apply(self, a: Entry) -> None:
        """An entry that concerns my own tree: an award I won or lost, or one
        that changes the phase or the membership.  My tree takes it now, my
        view in its turn (neither a tree nor what the entries start reads the
        view: whatever later does catches it up)."""
        if self.lagging:
            self.lagging.append(a)
        else:
            self._view.apply(a)
        if type(a) is not Award:
            self._on_entry(a)
            return
        me = self.me
        tree = self.tree
        if a.winner == me and a.vertex not in tree:
            if a.more:
                tree.add_many((a.vertex, *a.more))
            else:
                cost, d = tree.attach_option(a.vertex)
                tree.add(a.vertex, d)
        elif a.loser == me and a.winner != me:
            spec = self.spec
            rem = spec[2] if spec and spec[0] == a.k and spec[1] == a.vertex else None
            # (a transfer's removal is planned again: the same as quoted,
            # plan_removal being a function of the tree and the piece)
            tree.apply_removal(rem or tree.plan_removal(a.vertex, a.more))
        self.spec = None
        self.applied = a.k
        said = a.winner_cost if a.winner == me else a.loser_cost
        if tree.cost != said:
            raise AssertionError(f"robot {me}: cost {tree.cost} but award {a.k} says {said}")

    def _on_entry(self, a: Entry) -> None:
        """A Reset, Restore or Release in my log (the view has it already)."""
        if type(a) is Release:
            self._released(a.robot)
        elif type(a) is Reset:
            self._reset()
        else:
            self._restore()
        self.spec = None
        self.applied = a.k

    def _log_entry(self, entry: Entry, out) -> int:
        """Append a Reset or Restore of my own making (as the phase's holder)."""
        self._learn((entry,), out)
        if entry.k % self.cfg.batch == 0:
            out.append((ALL, self._batch(entry.k)))
        return entry.k

    def _batch(self, k: int) -> Batch:
        """The batch of entries that ends with entry k."""
        return Batch(tuple(self.view.log[k - self.cfg.batch:k]))

    def _tail(self) -> tuple[Entry, ...]:
        b = self.cfg.batch
        return tuple(self.view.log[(self.applied // b) * b:self.applied])
