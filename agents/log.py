"""The agent's part in the award log: learning entries in order, applying
them to its tree and its view, and the tails and batches it sends.

Awards reach the others lazily: the turn and each announcement carry the
awards since the last batch, and every ``batch`` auctions the auctioneer
sends one batch to all.  Entries that arrive past a gap wait in ``early``;
a message that arrives before the entries it depends on waits in ``held``.
"""
from __future__ import annotations

from bisect import bisect_right

from protocol.messages import ALL, Award, Batch, Entry, Release, Reset


class LogKeeper:
    """Mixin of ``Agent``: owns ``applied``, ``early``, ``lagging``, ``lazy``
    and ``held``."""

    def _init_log(self) -> None:
        self.applied = 0                   # entries this agent has processed
        self.early: dict[int, Entry] = {}  # entries received past a gap
        self.lagging: list[Award] = []     # applied to my tree, not yet to my view
        self.lazy = False                  # while answering an announcement
        self.held: list[object] = []       # messages waiting for earlier entries

    def _learn(self, awards, out) -> None:
        applied = self.applied
        early = self.early
        me = self.me
        view = self.view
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
                    self._take(awards[k - first])
                self.applied = applied = last
                awards = ()
        # The common case: entries in order, right after what I have.  An
        # award that is not about my tree only moves my view (``_take``,
        # inline: every process applies every award, issue 17).
        lazy = self.lazy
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
                    self.lagging.append(a)
                else:
                    if self.lagging:
                        self._flush()
                    view.apply(a)
                self.applied = k
            else:
                self._take(a)
            applied = k
        while applied + 1 in early:
            a = early.pop(applied + 1)
            self._take(a)
            applied = a.k
        if self.held:
            ready = [m for m in self.held if m.k <= applied]
            self.held = [m for m in self.held if m.k > applied]
            for m in ready:
                # (an earlier one may have moved the log on: then m is stale)
                if m.k == self.applied:
                    self._act(m, out)

    def _take(self, a: Entry) -> None:
        """The next entry in my log."""
        if type(a) is not Award or a.winner == self.me or a.loser == self.me:
            self._flush()
            self._apply(a)
        elif self.lazy:
            self.lagging.append(a)  # not about my tree: the view can wait
            self.applied = a.k
        else:
            self._flush()
            self.view.apply(a)      # (a no-op when a shared view has it already)
            self.applied = a.k

    def _flush(self) -> None:
        """Bring the view up to my log position.  Awards that do not touch my
        tree wait in ``lagging``: a bidder answers from its tree alone, and
        catches its view up afterwards (``idle``) or before it next reads it."""
        if self.lagging:
            view = self.view
            for a in self.lagging:
                view.apply(a)
            self.lagging = []

    def idle(self) -> None:
        """Nothing else to do right now: catch the view up."""
        self._flush()

    def _apply(self, a: Entry) -> None:
        """An entry that concerns my own tree: an award I won or lost, or one
        that changes the phase or the membership."""
        self.view.apply(a)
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
        self._flush()
        return Batch(tuple(self.view.log[k - self.cfg.batch:k]))

    def _tail(self) -> tuple[Entry, ...]:
        self._flush()
        b = self.cfg.batch
        return tuple(self.view.log[(self.applied // b) * b:self.applied])
