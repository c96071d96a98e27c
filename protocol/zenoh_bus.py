"""The Zenoh transport: the same two methods as the in-memory bus.

Zenoh calls its subscriber callbacks on its own threads.  A callback only
copies the payload and hands it to the asyncio loop
(``loop.call_soon_threadsafe``); decoding, the agent and every Zenoh call
happen on the loop.  Each robot has an inbox key, so a message wakes only the
process it is for; ``ALL`` is one key that every process hears.  A broadcast
that an agent can take later (``defer``: a peek at its first bytes) waits in
a queue without waking the loop at all.
"""
from __future__ import annotations

import asyncio
import json
import logging
import os
import threading
import time
from collections import deque
from pathlib import Path

import zenoh

from .codec import DecodeError, Limits, decode_envelope, encode
from .keys import Keys
from .messages import ALL, COORD

log = logging.getLogger(__name__)

MAX_HOPS = 1 << 40   # far above any run's critical path, far below the codec's limit

# A developer's switch (ASTC_TRACE=PREFIX): log every send and receive with a
# system-wide monotonic time, one file per process, to study hop latencies.
TRACE: list | None = [] if os.environ.get("ASTC_TRACE") else None

# An agent's Zenoh runtimes (rx, tx, acc, net, app) all on one worker thread:
# an agent has little to do at a time, and with dozens of them on a few cores
# fewer threads to hand work between means shorter hops (60 agents on 2
# cores, 4 paired runs: round median 1.79 against 1.91 ms with Zenoh's
# defaults).  Not in the coordinator: its router on one thread was faster
# still (1.61 ms) but, with a link cut, stalled every other link until all
# robots were taken for dead (tests/test_netns.py).  Zenoh reads it when a
# process opens its first session; a ZENOH_RUNTIME already set wins.
ONE_THREAD_RUNTIME = ("(rx: (handover: app), acc: (handover: app), tx: (handover: app), "
                      "net: (handover: app), app: (worker_threads: 1))")


def use_one_thread_runtime() -> None:
    os.environ.setdefault("ZENOH_RUNTIME", ONE_THREAD_RUNTIME)


def zenoh_config(*, mode: str, connect: list[str] | None = None, listen: list[str] | None = None,
                 config_file: Path | None = None, lease_ms: int | None = None,
                 connect_timeout_ms: int | None = None) -> zenoh.Config:
    """A Zenoh config with explicit endpoints and no multicast scouting.

    A config file is the base; mode and endpoints given here override it.
    """
    c = zenoh.Config.from_file(str(config_file)) if config_file else zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    # A router otherwise waits 0.5 s for scouting answers before opening.
    c.insert_json5("scouting/delay", "0")
    if not config_file:
        # No message of ours is in shared memory (they are small, and go over
        # TCP), but a session sets it up when it opens: off, 60 agents start
        # about 10 % sooner on 2 cores (benchmarks/latency.py's start-up).
        # A config file decides for itself.
        c.insert_json5("transport/shared_memory/enabled", "false")
    if connect:
        c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen is not None:
        c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if lease_ms is not None:
        c.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    if connect_timeout_ms is not None:
        c.insert_json5("connect/timeout_ms", str(int(connect_timeout_ms)))
    return c


class ZenohBus:
    """One process's attachment to the bus (a robot or the coordinator)."""

    def __init__(self, session: zenoh.Session, keys: Keys, limits: Limits,
                 loop: asyncio.AbstractEventLoop):
        self.session = session
        self.keys = keys
        self.limits = limits
        self.loop = loop
        self.sent = 0
        self.rejected = 0
        self.seen = 0   # the longest chain of messages that reached me (see codec)
        self.reasons: dict[str, int] = {}
        self._pubs: dict[int, zenoh.Publisher] = {}
        self._subs: list = []
        self._endpoint: int | None = None
        self._deliver = None
        self.closed = False
        # Broadcasts that may wait (an agent's, issue 17): when
        # ``defer(raw)`` says so, a message to all does not wake the loop; it
        # is taken before the next message that does, or at the process's
        # tick (``drain``).  Each batch of the one-at-a-time auction went to
        # every process at once: 99 woke together, and the turn waited behind
        # them (NewYork1: a turn sent just after a batch took 33 ms, others
        # 0.6 ms).  Taking a message later, or ahead of one queued before it,
        # is a delay and a reordering, which the agents' plan does not depend
        # on.  (A robot's own inbox always wakes it.)
        self.defer = None
        # ... and a message to this process alone that may wait for another
        # (``defer_own``): the round's leader takes its auctioneers' results
        # only when the last has come, one wake-up a round, not one each.
        self.defer_own = None
        self._deferred: deque[bytes] = deque()
        self._lock = threading.Lock()
        # a message to this process that is taken on Zenoh's thread (``tap``
        # says so), not by the loop: a re-auction's bids, which the
        # coordinator waits for while its loop computes a hand-over
        # (coordinator.reauction)
        self.tap = None

    # -- receiving ----------------------------------------------------------
    def attach(self, endpoint: int, deliver) -> None:
        self._endpoint = endpoint
        self._deliver = deliver
        own = self.keys.coord if endpoint == COORD else self.keys.inbox(endpoint)
        self._subs.append(self.session.declare_subscriber(own, self._callback))
        self._subs.append(self.session.declare_subscriber(self.keys.all, self._callback_all))

    def _callback_all(self, sample: zenoh.Sample) -> None:
        # Zenoh's thread: copy, and put aside or hand over, nothing else.
        raw = sample.payload.to_bytes()
        if TRACE is not None:
            TRACE.append((time.monotonic(), "cb", len(raw)))
        self._put_aside_or_hand_over(self.defer, raw)

    def _callback(self, sample: zenoh.Sample) -> None:
        # Zenoh's thread: copy, and put aside or hand over, nothing else.
        raw = sample.payload.to_bytes()
        if TRACE is not None:
            TRACE.append((time.monotonic(), "cb", len(raw)))
        tap = self.tap
        if tap is not None and tap(raw):
            return
        self._put_aside_or_hand_over(self.defer_own, raw)

    def _put_aside_or_hand_over(self, defer, raw: bytes) -> None:
        # (One lock round the choice and its queueing: were there several
        # callback threads, a message put aside must be queued before one
        # that another thread then hands over, whose drain would miss it.)
        if defer is None:
            self._hand_over(raw)
            return
        with self._lock:
            if defer(raw):
                self._deferred.append(raw)
                return
            self._hand_over(raw)

    def _hand_over(self, raw: bytes) -> None:
        try:
            self.loop.call_soon_threadsafe(self._on_raw, raw)
        except RuntimeError:
            pass  # the loop is closed: we are shutting down

    @property
    def deferred(self) -> int:
        """How many messages wait."""
        return len(self._deferred)

    def drain(self) -> None:
        """Take the messages that waited (on the loop)."""
        d = self._deferred
        while d:
            self._receive(d.popleft())

    def _on_raw(self, raw: bytes) -> None:
        if self._deferred:
            self.drain()   # (what waited goes first)
        self._receive(raw)

    def _receive(self, raw: bytes) -> None:
        if self.closed:
            return  # queued on the loop before close(): nobody to answer any more
        try:
            sender, epoch, hops, msg = decode_envelope(raw, self.limits)
            if TRACE is not None:
                TRACE.append((time.monotonic(), "recv", type(msg).__name__, getattr(msg, "k", -1), sender))
        except DecodeError as e:
            self.reject(str(e))
            return
        if sender == self._endpoint:
            return  # our own broadcast
        if hops > self.seen:
            self.seen = min(hops, MAX_HOPS)   # (a forged count must not stop my sends)
        self._hand(sender, msg, epoch)

    def _hand(self, sender: int, msg: object, epoch: int) -> None:
        if self.closed:
            return
        try:
            self._deliver(sender, msg, epoch)
        except Exception:  # an agent bug must not kill the process silently
            log.exception("error handling %s from %s", type(msg).__name__, sender)
            self.reject("handler error")

    def reject(self, reason: str) -> None:
        self.rejected += 1
        key = reason if reason in self.reasons or len(self.reasons) < 16 else "other"
        self.reasons[key] = self.reasons.get(key, 0) + 1

    # -- sending ------------------------------------------------------------
    def _publisher(self, dest: int) -> zenoh.Publisher:
        pub = self._pubs.get(dest)
        if pub is None:
            key = (self.keys.all if dest == ALL else self.keys.coord if dest == COORD
                   else self.keys.inbox(dest))
            pub = self.session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK, express=True)
            self._pubs[dest] = pub
        return pub

    def send(self, src: int, dest: int, msg: object, epoch: int = 0) -> None:
        if self.closed:
            return
        if dest == self._endpoint:
            # to myself (an agent's next step): after what is queued, no wire
            self.loop.call_soon(self._hand, src, msg, epoch)
            return
        if TRACE is not None:
            TRACE.append((time.monotonic(), "send", type(msg).__name__, getattr(msg, "k", -1), dest))
        self._publisher(dest).put(encode(msg, src, epoch, self.limits.key, self.seen + 1))
        self.sent += 1

    def close(self) -> None:
        self.closed = True
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self._subs.clear()
        for p in self._pubs.values():
            try:
                p.undeclare()
            except Exception:
                pass
        self._pubs.clear()
