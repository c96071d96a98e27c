"""The improvement phase's book of quotes (issue 17: chains that share no
robot are quoted at once).

A quote is robot r's exact cost after gaining one piece and giving another,
from r's own tree: a pure function of that tree and the two pieces.  r's
tree changes only with r's vertex set, which bumps the view's
``version[r]``, so a quote asked at one version holds for as long as r's
version stays the same.  The phase's holder keeps every quote it asked for
(answered or not) with the version it was asked at, and uses it again
instead of asking again.  That lets it ask ahead: while it waits for one
chain's quotes, it asks for those of the chains the next steps will likely
try, through robots the waiting chain does not touch.  A step that then
tries one of them finds its quotes in (or on their way), so chains that
share no robot are quoted at once, one round trip for all, while the
phase still decides one chain at a time from the same exact quotes: the
plan is the one the phase gives asking as it goes.

Why an answer may be given late: only the phase's holder logs entries while
its book is in use, so a robot that answers at a log position past the
Quote's has seen only entries the holder has.  If one of them changed the
robot's area, the holder's view has a new version for it and the answer is
never used; else the robot's tree is the one the Quote asked about.
"""
from __future__ import annotations

from protocol.messages import QuoteReply

Key = tuple[int, tuple[int, ...], tuple[int, ...]]   # (robot, gains, gives)


class QuoteBook:
    """The quotes asked for: key -> [version asked at, attempt, reply or None]."""

    def __init__(self) -> None:
        self.asked: dict[Key, list] = {}
        self.by_attempt: dict[int, Key] = {}
        self.next_attempt = 0   # never reused: a late reply to a forgotten ask matches nothing
        self.sent = 0           # quotes asked for
        self.reused = 0         # answers a step took from the book
        self.joined = 0         # asks a step waited on instead of asking again
        # Asking ahead is a guess, and the plan does not depend on it: what
        # it searched is kept, so the holder does not search it again while
        # nothing it went through changed.
        self.ahead: dict[int, tuple[list, dict[int, int]]] = {}   # source -> chain, versions
        self.misses: dict = {}   # the searches ahead that found nothing (SearchCache.sharing)

    def clear(self) -> None:
        """Forget everything: at a pause (the replies still on their way
        belong to the old epoch and will be dropped, so a step must not wait
        for them: that would stall again, for good), and at a Reset, a
        Restore or a Release (every tree starts again, or the members
        change; the versions would tell too, since they never repeat, but
        nothing kept from before is of use)."""
        self.asked.clear()
        self.by_attempt.clear()
        self.ahead.clear()
        self.misses.clear()

    def ahead_from(self, source: int, version: list[int], free: list[bool]) -> list | None:
        """The chain asked ahead from ``source`` before, if none of its
        robots changed since and all are free now."""
        got = self.ahead.get(source)
        if got is None:
            return None
        chain, seen = got
        if all(version[r] == v and free[r] for r, v in seen.items()):
            return chain
        return None

    def asked_ahead(self, source: int, chain: list, versions: dict[int, int]) -> None:
        self.ahead[source] = (chain, versions)

    def lookup(self, key: Key, version: int) -> list | None:
        """The ask for ``key`` still valid at ``version``, if any."""
        got = self.asked.get(key)
        if got is not None and got[0] == version:
            return got
        return None

    def ask(self, key: Key, version: int) -> int:
        """Record a new ask; returns its attempt number (for the Quote)."""
        old = self.asked.get(key)
        if old is not None:
            self.by_attempt.pop(old[1], None)
        self.next_attempt += 1
        a = self.next_attempt
        self.asked[key] = [version, a, None]
        self.by_attempt[a] = key
        self.sent += 1
        return a

    def answer(self, q: QuoteReply) -> Key | None:
        """File a reply; returns its key, or None for a copy or a reply to an
        ask forgotten since."""
        key = self.by_attempt.get(q.attempt)
        if key is None or key[0] != q.robot:
            return None
        del self.by_attempt[q.attempt]
        self.asked[key][2] = q
        return key
