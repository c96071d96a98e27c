"""The transport interface, and the in-memory transport.

A bus connects endpoints (robot ids, and ``COORD`` for the coordinator).
``send(src, dest, msg, epoch)`` takes a message to one robot, to ``ALL``
(every other endpoint) or to ``COORD``, stamped with the sender's membership
epoch; ``attach(endpoint, deliver)`` registers the function that gets
``(sender, msg, epoch)`` for that endpoint.  ``connect_agent`` wires a
sans-I/O agent to any bus.  The Zenoh bus (``zenoh_bus``) has the same two
methods.
"""
from __future__ import annotations

import math
from collections import deque
from typing import Callable, Protocol

from .codec import Limits, decode_envelope, encode
from .messages import ALL, COORD

Deliver = Callable[[int, object, int], None]


class Bus(Protocol):
    def attach(self, endpoint: int, deliver: Deliver) -> None: ...

    def send(self, src: int, dest: int, msg: object, epoch: int = 0) -> None: ...


def connect_agent(bus: Bus, agent) -> None:
    """Feed the agent whatever reaches its endpoint; send what it answers."""
    me = agent.me

    def deliver(sender: int, msg: object, epoch: int = 0) -> None:
        for dest, out in agent.handle(msg, epoch):
            bus.send(me, dest, out, agent.epoch)

    bus.attach(me, deliver)


class InMemoryBus:
    """Every endpoint in one process, messages in one FIFO (deterministic).

    With ``shuffle`` (a ``random.Random``) it delivers any pending message
    instead of the oldest; with ``wire`` (codec limits) each message is
    encoded and decoded on the way, exactly as on the Zenoh bus.
    """

    def __init__(self, *, shuffle=None, wire: Limits | None = None):
        self.endpoints: dict[int, Deliver] = {}
        self.queue: deque = deque()
        self.shuffle = shuffle
        self.wire = wire
        self.sent = 0
        self.delivered = 0
        # per endpoint, the longest chain of messages that reached it, each
        # sent after the one before arrived (a step to oneself is no hop)
        self.seen: dict[int, int] = {}

    def attach(self, endpoint: int, deliver: Deliver) -> None:
        self.endpoints[endpoint] = deliver
        self.seen.setdefault(endpoint, 0)

    @property
    def critical_path(self) -> int:
        return max(self.seen.values(), default=0)

    def send(self, src: int, dest: int, msg: object, epoch: int = 0) -> None:
        hops = self.seen.get(src, 0) + (dest != src)
        if self.wire is not None:
            _, epoch, hops, msg = decode_envelope(
                encode(msg, src, epoch, self.wire.key, hops), self.wire)
        self.sent += dest != src   # (to oneself: no message on a wire)
        self.queue.append((src, dest, msg, epoch, hops))

    def _next(self):
        q = self.queue
        if self.shuffle is None or len(q) == 1:
            return q.popleft()
        i = self.shuffle.randrange(len(q))
        q.rotate(-i)
        item = q.popleft()
        q.rotate(i)
        return item

    def run(self, max_deliveries: int | None = None) -> None:
        """Deliver until nothing is pending."""
        q = self.queue
        eps = self.endpoints
        seen = self.seen
        while q:
            src, dest, msg, epoch, hops = self._next()
            if dest == ALL:
                targets = [e for e in eps if e != src]
            else:
                targets = [dest] if dest in eps else []
            for e in targets:
                self.delivered += 1
                if hops > seen[e]:
                    seen[e] = min(hops, 1 << 40)
                eps[e](src, msg, epoch)
            if max_deliveries is not None and self.delivered > max_deliveries:
                raise RuntimeError("in-memory run did not terminate")


__all__ = ["Bus", "InMemoryBus", "connect_agent", "ALL", "COORD"]


class FaultyBus:
    """Wraps any bus and, seeded, drops, duplicates and delays what is sent
    (delays reorder messages).  ``later(delay, fn)`` schedules a delayed
    send (``loop.call_later`` on asyncio); without it nothing is delayed.

    Agent processes wrap their Zenoh bus in one when ``ASTC_FAULTS`` is set,
    e.g. ``loss=0.05,dup=0.1,jitter=0.003,seed=7`` (fault-injection tests), or
    ``delay=0.005`` (a fixed one-way delay on every message sent, to measure
    what latency costs).
    """

    KEYS = {"loss": float, "dup": float, "jitter": float, "delay": float, "seed": int}

    def __init__(self, bus, *, loss: float = 0.0, dup: float = 0.0, jitter: float = 0.0,
                 delay: float = 0.0, seed: int = 0, later=None):
        import random

        self.bus = bus
        self.loss, self.dup, self.jitter, self.delay = loss, dup, jitter, delay
        self.rng = random.Random(seed)
        self.later = later
        self.dropped = self.doubled = 0

    @classmethod
    def parse(cls, spec: str) -> dict:
        """``ASTC_FAULTS``'s value -> keyword arguments; ValueError (one line,
        naming the item) for an unknown key or a bad value."""
        kw = {}
        for item in spec.split(","):
            item = item.strip()
            if not item:
                continue
            name, eq, value = item.partition("=")
            name = name.strip()
            conv = cls.KEYS.get(name)
            if conv is None:
                raise ValueError(f"ASTC_FAULTS: unknown item {item!r} "
                                 f"(known: {', '.join(f'{k}=' for k in cls.KEYS)})")
            if not eq:
                raise ValueError(f"ASTC_FAULTS: {name!r} needs a value ({name}=...)")
            if name in kw:
                raise ValueError(f"ASTC_FAULTS: {name!r} given twice")
            try:
                v = conv(value)
            except ValueError:
                raise ValueError(f"ASTC_FAULTS: bad value in {item!r}") from None
            if not math.isfinite(v) or v < 0 or (name in ("loss", "dup") and v > 1):
                raise ValueError(f"ASTC_FAULTS: out of range: {item!r}")
            kw[name] = v
        return kw

    @classmethod
    def from_spec(cls, bus, spec: str, salt: int = 0, later=None) -> "FaultyBus":
        kw = cls.parse(spec)
        kw["seed"] = kw.get("seed", 0) * 7919 + salt
        return cls(bus, later=later, **kw)

    def attach(self, endpoint: int, deliver: Deliver) -> None:
        self.bus.attach(endpoint, deliver)

    def __getattr__(self, name):  # counters, close(), ... of the wrapped bus
        return getattr(self.bus, name)

    def send(self, src: int, dest: int, msg: object, epoch: int = 0) -> None:
        if dest == src:
            self.bus.send(src, dest, msg, epoch)   # never on a wire: nothing to fault
            return
        rng = self.rng
        if self.loss and rng.random() < self.loss:
            self.dropped += 1
            return
        copies = 2 if self.dup and rng.random() < self.dup else 1
        self.doubled += copies - 1
        for _ in range(copies):
            delay = self.delay + (rng.random() * self.jitter if self.jitter else 0.0)
            if delay and self.later is not None:
                self.later(delay, lambda: self.bus.send(src, dest, msg, epoch))
            else:
                self.bus.send(src, dest, msg, epoch)
