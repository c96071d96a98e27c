"""msgpack encoding of the messages, and a decoder that never raises into an agent.

On the wire a message is one msgpack array::

    [version, type code, sender, epoch, hops, body]

where ``body`` is the message's NamedTuple as an array (nested log entries
too), so nothing is converted field by field on the way out.  In an
authenticated run 16 bytes follow it: HMAC-SHA256 of the array under the
run's key, so only holders of the key can speak.  ``decode`` checks the MAC,
the version, the size, the type code, the body's shape, every id's range and
that a message speaks for its own sender, and raises ``DecodeError`` for
anything else; transports count those and drop them.  ``hops`` is the length
of the longest chain of messages, each sent after the one before arrived,
that ends with this one: the transports keep it, to measure the critical path.

Every table here comes from ``protocol.messages.REGISTRY``: a message's code,
and one check per field kind.
"""
from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass

import msgpack

from .messages import (COORD, PROTOCOL_VERSION, REGISTRY, SPECIAL_ENTRIES, Award, HandoverBid,
                       Release, Report)

CODES = {typ: spec.code for typ, spec in REGISTRY.items()}
TYPES = {code: typ for typ, code in CODES.items()}
BIG_CODES = {CODES[Report], CODES[HandoverBid]}   # (messages that may be up to MAX_REPORT)

MAX_MESSAGE = 1 << 18   # bytes: a turn carries at most one batch of awards
MAX_REPORT = 1 << 24    # a report carries a whole path, a hand-over bid a table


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


def encode(msg: object, sender: int, epoch: int = 0, key: bytes | None = None,
           hops: int = 0) -> bytes:
    raw = msgpack.packb((PROTOCOL_VERSION, CODES[type(msg)], sender, epoch, hops, msg))
    return raw + mac(key, raw) if key else raw


def peek_type(raw: bytes) -> type | None:
    """The message type an encoded envelope names, from its first bytes (a
    6-array, a 1-byte version, a 1-byte type code), with nothing decoded;
    None if they do not read so.  Only a hint: the message is checked when
    it is decoded."""
    if len(raw) > 2 and raw[0] == 0x96 and raw[1] == PROTOCOL_VERSION:
        return TYPES.get(raw[2])
    return None


def _peek_body(raw: bytes, arity: int, upto: int) -> list | None:
    """The first ``upto`` fields of an envelope's body of ``arity`` fields,
    the rest left undecoded (None if they do not read so)."""
    try:
        u = msgpack.Unpacker(raw=False)
        u.feed(raw)
        if u.read_array_header() != 6:
            return None
        for _ in range(5):
            u.skip()
        if u.read_array_header() != arity:
            return None
        return [u.unpack() for _ in range(upto)]
    except Exception:
        return None


def peek_auctioneers(raw: bytes) -> list | None:
    """A Round's auctioneers, read from its envelope without decoding its
    tail (None if that fails).  A hint too, as ``peek_type``."""
    got = _peek_body(raw, 4, 3)
    return got[2] if got is not None and type(got[2]) is list else None


def peek_result(raw: bytes) -> tuple[int, int, int] | None:
    """A Result's (k, r, auctioneer), its award left undecoded (None if that
    fails).  A hint too, as ``peek_type``."""
    got = _peek_body(raw, 4, 3)
    if got is None or not all(type(x) is int for x in got):
        return None
    return got[0], got[1], got[2]


def decode(raw: bytes, limits: Limits) -> tuple[int, int, object]:
    """-> (sender, epoch, message)."""
    sender, epoch, _, msg = decode_envelope(raw, limits)
    return sender, epoch, msg


def decode_envelope(raw: bytes, limits: Limits) -> tuple[int, int, int, object]:
    """-> (sender, epoch, hops, message)."""
    if limits.key is not None:
        if len(raw) <= MAC_BYTES:
            raise DecodeError("unauthenticated message")
        raw, tag = raw[:-MAC_BYTES], raw[-MAC_BYTES:]
        if not hmac.compare_digest(tag, mac(limits.key, raw)):
            raise DecodeError("bad message authentication code")
    sender, epoch, hops, msg = _decode(raw, limits)
    spec = REGISTRY[type(msg)]
    if spec.speaker is not None and getattr(msg, spec.speaker) != sender:
        raise DecodeError(f"{type(msg).__name__} for robot {getattr(msg, spec.speaker)} "
                          f"sent by {sender}")
    if spec.from_coord and sender != COORD:
        raise DecodeError(f"{type(msg).__name__} not from the coordinator")
    return sender, epoch, hops, msg


def _decode(raw: bytes, limits: Limits) -> tuple[int, int, int, object]:
    if len(raw) > MAX_REPORT:
        raise DecodeError(f"oversize message ({len(raw)} bytes)")
    # Only a report or a bid may be big: tell from the envelope's first
    # bytes (a 6-array, a small version, a small type code) before
    # unpacking it all.
    if len(raw) > MAX_MESSAGE and not (len(raw) > 2 and raw[0] == 0x96
                                       and raw[2] in BIG_CODES):
        raise DecodeError(f"oversize message ({len(raw)} bytes)")
    try:
        obj = msgpack.unpackb(raw, use_list=True, raw=False, strict_map_key=True)
    except Exception as e:  # msgpack raises several types; all mean garbage
        raise DecodeError(f"malformed msgpack: {type(e).__name__}") from None
    if not isinstance(obj, list) or len(obj) != 6:
        raise DecodeError("not a message envelope")
    version, code, sender, epoch, hops, body = obj
    if version != PROTOCOL_VERSION:
        raise DecodeError(f"unknown protocol version {version!r}")
    typ = TYPES.get(code) if type(code) is int else None
    if typ is None:
        raise DecodeError(f"unknown message type {code!r}")
    if CODES[typ] not in BIG_CODES and len(raw) > MAX_MESSAGE:
        raise DecodeError(f"oversize {typ.__name__} ({len(raw)} bytes)")
    if type(sender) is not int or not (sender == COORD or 0 <= sender < limits.robots):
        raise DecodeError(f"bad sender {sender!r}")
    if type(epoch) is not int or epoch < 0:
        raise DecodeError(f"bad epoch {epoch!r}")
    if type(hops) is not int or not 0 <= hops < BIG:
        raise DecodeError(f"bad hop count {hops!r}")
    if not isinstance(body, list):
        raise DecodeError("message body is not an array")
    kinds = REGISTRY[typ].kinds
    if len(body) != len(kinds):
        raise DecodeError(f"bad {typ.__name__}: {len(body)} fields, expected {len(kinds)}")
    return sender, epoch, hops, typ(*[FIELD_KINDS[kind](x, limits, name)
                                      for kind, x, name in zip(kinds, body, typ._fields)])


BIG = 1 << 62


def _int(x, lo: int, hi: int, what: str) -> int:
    if type(x) is not int or not lo <= x < hi:
        raise DecodeError(f"bad {what} {x!r}")
    return x


def _entries(x, L: Limits, what: str = "entries") -> tuple:
    # The hot path of decoding (a turn carries up to one batch of awards):
    # checks inlined, one tuple built per entry.
    if not isinstance(x, list):
        raise DecodeError("bad log entry list")
    V, R = L.vertices, L.robots
    out = []
    for a in x:
        if type(a) is not list:
            raise DecodeError("bad log entry")
        if len(a) == 3:   # an entry that is not an award: (k, robot, tag)
            k, r, tag = a
            cls = SPECIAL_ENTRIES.get(tag) if type(tag) is int else None
            if cls is None or type(k) is not int or k < 1 or type(r) is not int \
                    or not (0 <= r < R if cls is Release else r == -1):
                raise DecodeError(f"bad log entry {a!r}"[:80])
            out.append(cls(k, r))
            continue
        if len(a) != 8:
            raise DecodeError("bad award")
        k, v, w, wc, lo, lc, more, by = a
        if not (type(k) is int and type(v) is int and type(w) is int and type(wc) is int
                and type(lo) is int and type(lc) is int and k >= 1 and 0 <= v < V
                and 0 <= w < R and -1 <= lo < R and 0 <= wc < BIG and 0 <= lc < BIG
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


def _pairs(x, hi: int, what: str) -> tuple[tuple[int, int], ...]:
    if not isinstance(x, list):
        raise DecodeError(f"bad {what} list")
    out = []
    for p in x:
        if not isinstance(p, list) or len(p) != 2:
            raise DecodeError(f"bad {what}")
        out.append((_int(p[0], 0, hi, what), _int(p[1], 0, hi, what)))
    return tuple(out)


def _ids(x, hi: int, what: str) -> tuple[int, ...]:
    if not isinstance(x, list) or len(x) > hi:
        raise DecodeError(f"bad {what} list")
    return tuple(_int(v, 0, hi, what) for v in x)


def _table(x, L, name):
    # (int16s, little-endian: a hand-over bid's travel costs; its shape is
    # the call's, which the receiver checks)
    if type(x) is not bytes or len(x) % 2:
        raise DecodeError(f"bad {name}")
    return x


MAX_REACHED = 4096   # steps in one Progress


def _reached(x, L, name):
    # (step, row, col, t_ms) quadruples: a Progress carries the steps reached.
    if not isinstance(x, list) or len(x) > MAX_REACHED:
        raise DecodeError(f"bad {name} list")
    out = []
    for q in x:
        if type(q) is not list or len(q) != 4 or not all(type(v) is int and 0 <= v < BIG
                                                         for v in q):
            raise DecodeError(f"bad {name} entry {q!r}"[:80])
        out.append(tuple(q))
    return tuple(out)


def _bool(x, L, name):
    if type(x) is not bool:
        raise DecodeError(f"bad {name} flag")
    return x


def _reason(x, L, name):
    if not isinstance(x, str) or len(x) > 200:
        raise DecodeError(f"bad {name}")
    return x


# One check per field kind (the kinds named in protocol.messages).
FIELD_KINDS = {
    "count": lambda x, L, name: _int(x, 0, BIG, name),          # k, epochs, pids, lengths
    "robot": lambda x, L, name: _int(x, 0, L.robots, name),
    "passes": lambda x, L, name: _int(x, 0, L.robots + 1, name),
    "vertex": lambda x, L, name: _int(x, 0, L.vertices, name),
    "cost": lambda x, L, name: _int(x, 0, BIG, name),
    "cost?": lambda x, L, name: _int(x, -1, BIG, name),          # -1: none
    "bool": _bool,
    "reason": _reason,
    "robots": lambda x, L, name: _ids(x, L.robots, "robot"),
    "vertices": lambda x, L, name: _ids(x, L.vertices, "vertex"),
    "edges": lambda x, L, name: _pairs(x, L.vertices, "edge"),
    "cells": lambda x, L, name: _pairs(x, BIG, "cell"),
    "table": _table,
    "entries": _entries,
    "reached": _reached,
}
assert all(k in FIELD_KINDS for s in REGISTRY.values() for k in s.kinds)
