"""msgpack encoding of the messages, and a decoder that never raises into an agent.

On the wire a message is one msgpack array::

    [version, type code, sender, epoch, body]

where ``body`` is the message's NamedTuple as an array (nested awards too), so
nothing is converted field by field on the way out.  In an authenticated run
16 bytes follow it: HMAC-SHA256 of the array under the run's key, so only
holders of the key can speak.  ``decode`` checks the MAC, the version, the
size, the type code, the body's shape, every id's range and that a message
speaks for its own sender, and raises ``DecodeError`` for anything else;
transports count those and drop them.
"""
from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass

import msgpack

from .messages import (COORD, PROTOCOL_VERSION, RELEASE, Announce, Award, Batch, Begin, Bid, Done,
                       Exit, Grow, Hello, Improve, Measure, Measured, Pause, Paused, Quote,
                       QuoteReply, Report, Resume, Turn)

CODES = {Award: 1, Begin: 2, Turn: 3, Announce: 4, Bid: 5, Batch: 6, Done: 7, Report: 8,
         Hello: 9, Exit: 10, Improve: 11, Quote: 12, QuoteReply: 13, Grow: 14,
         Measure: 15, Measured: 16, Pause: 17, Paused: 18, Resume: 19}
TYPES = {v: k for k, v in CODES.items()}

MAX_MESSAGE = 1 << 18   # bytes: a turn carries at most one batch of awards
MAX_REPORT = 1 << 24    # a report carries a whole path


class DecodeError(ValueError):
    """A message that is not ours: malformed, wrong version, too big, out of range."""


MAC_BYTES = 16


@dataclass(frozen=True)
class Limits:
    robots: int
    vertices: int
    key: bytes | None = None    # the run's message key, when the run is authenticated


def mac(key: bytes, data: bytes) -> bytes:
    return hmac.new(key, data, hashlib.sha256).digest()[:MAC_BYTES]


def encode(msg: object, sender: int, epoch: int = 0, key: bytes | None = None) -> bytes:
    raw = msgpack.packb((PROTOCOL_VERSION, CODES[type(msg)], sender, epoch, msg))
    return raw + mac(key, raw) if key else raw


# Who may send what: the robot a message speaks for must be its sender.
_SPEAKER = {"Bid": "bidder", "Hello": "robot", "Report": "robot", "Paused": "robot",
            "QuoteReply": "robot", "Measured": "robot", "Announce": "auctioneer",
            "Quote": "initiator", "Measure": "holder"}
_FROM_COORD = ("Begin", "Exit", "Pause", "Resume")


def decode(raw: bytes, limits: Limits) -> tuple[int, int, object]:
    """-> (sender, epoch, message)."""
    if limits.key is not None:
        if len(raw) <= MAC_BYTES:
            raise DecodeError("unauthenticated message")
        raw, tag = raw[:-MAC_BYTES], raw[-MAC_BYTES:]
        if not hmac.compare_digest(tag, mac(limits.key, raw)):
            raise DecodeError("bad message authentication code")
    sender, epoch, msg = _decode(raw, limits)
    name = type(msg).__name__
    field = _SPEAKER.get(name)
    if field is not None and getattr(msg, field) != sender:
        raise DecodeError(f"{name} for robot {getattr(msg, field)} sent by {sender}")
    if name in _FROM_COORD and sender != COORD:
        raise DecodeError(f"{name} not from the coordinator")
    return sender, epoch, msg


def _decode(raw: bytes, limits: Limits) -> tuple[int, int, object]:
    if len(raw) > MAX_REPORT:
        raise DecodeError(f"oversize message ({len(raw)} bytes)")
    # Only a report may be big: tell from the envelope's first bytes (a
    # 5-array, a small version, a small type code) before unpacking it all.
    if len(raw) > MAX_MESSAGE and not (len(raw) > 2 and raw[0] == 0x95
                                       and raw[2] == CODES[Report]):
        raise DecodeError(f"oversize message ({len(raw)} bytes)")
    try:
        obj = msgpack.unpackb(raw, use_list=True, raw=False, strict_map_key=True)
    except Exception as e:  # msgpack raises several types; all mean garbage
        raise DecodeError(f"malformed msgpack: {type(e).__name__}") from None
    if not isinstance(obj, list) or len(obj) != 5:
        raise DecodeError("not a message envelope")
    version, code, sender, epoch, body = obj
    if version != PROTOCOL_VERSION:
        raise DecodeError(f"unknown protocol version {version!r}")
    typ = TYPES.get(code) if type(code) is int else None
    if typ is None:
        raise DecodeError(f"unknown message type {code!r}")
    if typ is not Report and len(raw) > MAX_MESSAGE:
        raise DecodeError(f"oversize {typ.__name__} ({len(raw)} bytes)")
    if type(sender) is not int or not COORD <= sender < limits.robots:
        raise DecodeError(f"bad sender {sender!r}")
    if type(epoch) is not int or epoch < 0:
        raise DecodeError(f"bad epoch {epoch!r}")
    if not isinstance(body, list):
        raise DecodeError("message body is not an array")
    return sender, epoch, _BUILD[typ](body, limits)


def _int(x, lo: int, hi: int, what: str) -> int:
    if type(x) is not int or not lo <= x < hi:
        raise DecodeError(f"bad {what} {x!r}")
    return x


BIG = 1 << 62


def _award(x, L: Limits) -> Award:
    return _awards([x], L)[0]


def _awards(x, L: Limits) -> tuple[Award, ...]:
    # The hot path of decoding (a turn carries up to one batch of awards):
    # checks inlined, one tuple built per award.
    if not isinstance(x, list):
        raise DecodeError("bad award list")
    V, R = L.vertices, L.robots
    out = []
    for a in x:
        if type(a) is not list or len(a) != 8:
            raise DecodeError("bad award")
        k, v, w, wc, lo, lc, more, by = a
        if not (type(k) is int and type(v) is int and type(w) is int and type(wc) is int
                and type(lo) is int and type(lc) is int and k >= 1 and 0 <= v < V
                and RELEASE <= w < R and -1 <= lo < R and 0 <= wc < BIG and 0 <= lc < BIG
                and type(more) is list and type(by) is int and -1 <= by < R):
            raise DecodeError(f"bad award {a!r}"[:80])
        if more:
            if len(more) > V or not all(type(u) is int and 0 <= u < V for u in more):
                raise DecodeError("bad award vertex list")
            more = tuple(more)
        else:
            more = ()
        out.append(Award(k, v, w, wc, lo, lc, more, by))
    return tuple(out)


def _shape(body: list, n: int, name: str) -> list:
    if len(body) != n:
        raise DecodeError(f"bad {name}: {len(body)} fields, expected {n}")
    return body


def _begin(b, L):
    (robots,) = _shape(b, 1, "begin")
    if not isinstance(robots, list):
        raise DecodeError("bad member list")
    return Begin(tuple(_int(r, 0, L.robots, "robot") for r in robots))


def _turn(b, L):
    k, passes, tail = _shape(b, 3, "turn")
    return Turn(_int(k, 0, BIG, "auction number"), _int(passes, 0, L.robots + 1, "passes"),
                _awards(tail, L))


def _announce(b, L):
    k, auctioneer, vertex, tail = _shape(b, 4, "announce")
    return Announce(_int(k, 0, BIG, "auction number"), _int(auctioneer, 0, L.robots, "robot"),
                    _int(vertex, 0, L.vertices, "vertex"), _awards(tail, L))


def _bid(b, L):
    k, bidder, vertex, inf, cost, if_lose = _shape(b, 6, "bid")
    if type(inf) is not bool:
        raise DecodeError("bad infinite flag")
    return Bid(_int(k, 0, BIG, "auction number"), _int(bidder, 0, L.robots, "robot"),
               _int(vertex, 0, L.vertices, "vertex"), inf, _int(cost, 0, BIG, "cost"),
               _int(if_lose, -1, BIG, "cost"))


def _batch(b, L):
    (awards,) = _shape(b, 1, "batch")
    return Batch(_awards(awards, L))


def _done(b, L):
    k, tail = _shape(b, 2, "done")
    return Done(_int(k, 0, BIG, "auction number"), _awards(tail, L))


def _pairs(x, hi: int, what: str) -> tuple[tuple[int, int], ...]:
    if not isinstance(x, list):
        raise DecodeError(f"bad {what} list")
    out = []
    for p in x:
        if not isinstance(p, list) or len(p) != 2:
            raise DecodeError(f"bad {what}")
        out.append((_int(p[0], 0, hi, what), _int(p[1], 0, hi, what)))
    return tuple(out)


def _report(b, L):
    robot, cost, edges, vertices, path, sent, rejected, k = _shape(b, 8, "report")
    if not isinstance(vertices, list):
        raise DecodeError("bad vertex list")
    return Report(_int(robot, 0, L.robots, "robot"), _int(cost, 0, BIG, "cost"),
                  _pairs(edges, L.vertices, "edge"),
                  tuple(_int(v, 0, L.vertices, "vertex") for v in vertices),
                  _pairs(path, BIG, "cell"), _int(sent, 0, BIG, "count"),
                  _int(rejected, 0, BIG, "count"), _int(k, 0, BIG, "auction number"))


def _pause(b, L):
    epoch, since = _shape(b, 2, "pause")
    return Pause(_int(epoch, 0, BIG, "epoch"), _int(since, 0, BIG, "auction number"))


def _paused(b, L):
    epoch, robot, applied, tail = _shape(b, 4, "paused")
    return Paused(_int(epoch, 0, BIG, "epoch"), _int(robot, 0, L.robots, "robot"),
                  _int(applied, 0, BIG, "auction number"), _awards(tail, L))


def _resume(b, L):
    epoch, members, entries = _shape(b, 3, "resume")
    if not isinstance(members, list):
        raise DecodeError("bad member list")
    return Resume(_int(epoch, 0, BIG, "epoch"),
                  tuple(_int(r, 0, L.robots, "robot") for r in members), _awards(entries, L))


def _hello(b, L):
    robot, pid = _shape(b, 2, "hello")
    return Hello(_int(robot, 0, L.robots, "robot"), _int(pid, 0, BIG, "pid"))


def _exit(b, L):
    (reason,) = _shape(b, 1, "exit")
    if not isinstance(reason, str) or len(reason) > 200:
        raise DecodeError("bad exit reason")
    return Exit(reason)


def _measure(b, L):
    k, holder, tail = _shape(b, 3, "measure")
    return Measure(_int(k, 0, BIG, "auction number"), _int(holder, 0, L.robots, "robot"),
                   _awards(tail, L))


def _measured(b, L):
    k, robot, now, before = _shape(b, 4, "measured")
    return Measured(_int(k, 0, BIG, "auction number"), _int(robot, 0, L.robots, "robot"),
                    _int(now, 0, BIG, "length"), _int(before, 0, BIG, "length"))


def _grow(b, L):
    k, tail = _shape(b, 2, "grow")
    return Grow(_int(k, 0, BIG, "auction number"), _awards(tail, L))


def _improve(b, L):
    k, tail = _shape(b, 2, "improve")
    return Improve(_int(k, 0, BIG, "auction number"), _awards(tail, L))


def _quote(b, L):
    k, initiator, attempt, gains, gives, tail = _shape(b, 6, "quote")
    return Quote(_int(k, 0, BIG, "auction number"), _int(initiator, 0, L.robots, "robot"),
                 _int(attempt, 0, BIG, "attempt"), _vertices(gains, L), _vertices(gives, L),
                 _awards(tail, L))


def _vertices(x, L: Limits) -> tuple[int, ...]:
    if not isinstance(x, list) or len(x) > L.vertices:
        raise DecodeError("bad vertex list")
    return tuple(_int(v, 0, L.vertices, "vertex") for v in x)


def _quote_reply(b, L):
    k, robot, attempt, ok, cost_gain, cost_final = _shape(b, 6, "quote reply")
    if type(ok) is not bool:
        raise DecodeError("bad ok flag")
    return QuoteReply(_int(k, 0, BIG, "auction number"), _int(robot, 0, L.robots, "robot"),
                      _int(attempt, 0, BIG, "attempt"), ok, _int(cost_gain, -1, BIG, "cost"),
                      _int(cost_final, -1, BIG, "cost"))


_BUILD = {Pause: _pause, Paused: _paused, Resume: _resume, Measure: _measure, Measured: _measured, Grow: _grow, Improve: _improve, Quote: _quote, QuoteReply: _quote_reply, Hello: _hello, Exit: _exit, Award: _award, Begin: _begin, Turn: _turn, Announce: _announce, Bid: _bid,
          Batch: _batch, Done: _done, Report: _report}
