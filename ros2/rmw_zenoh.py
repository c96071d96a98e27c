"""A plan on the ROS 2 graph, spoken as rmw_zenoh (ROS 2 Jazzy, Zenoh 1.x) speaks it.

Written from rmw_zenoh's docs/design.md ("Topic and Service name mapping to
Zenoh key expressions", "Graph Cache", "Publishers", "Quality of Service"),
so that a node with RMW_IMPLEMENTATION=rmw_zenoh_cpp on the same Zenoh
router receives /robot_<i>/plan with no bridge:

- data key ``<domain>/<topic without leading slash>/<DDS type name>/RIHS01_<hash>``;
- payload: the message in CDR with its encapsulation header;
- attachment: sequence number (int64), source timestamp (int64 ns since the
  epoch), source GID (16 bytes with its length), in Zenoh's serialization
  format, which is what zenoh-ext's serializer writes for rmw_zenoh;
- liveliness tokens ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/...``
  for the node (NN) and each publisher (MP), with the publisher's QoS in
  rmw_zenoh's compact form, so `ros2 node list` / `ros2 topic list` see them;
  an entity's GID is XXH3-128 of its token, as rmw_zenoh computes it, so the
  GID in each attachment is the one a ROS tool derives from the token;
- transient local: on Jazzy's Zenoh 1.x rmw_zenoh a TRANSIENT_LOCAL
  publisher is a zenoh-ext AdvancedPublisher with a cache of `depth` samples,
  publisher detection (a late-joiner subscriber finds it through liveliness
  and queries the cache) and, when RELIABLE, sample-miss detection with a
  sporadic heartbeat; a TRANSIENT_LOCAL subscription is the matching
  AdvancedSubscriber.  eclipse-zenoh's Python API offers the same
  AdvancedPublisher in ``zenoh.ext``, so the plans are published with it.

Every call here is a blocking Zenoh call: from asyncio code, run
``publish``/``close`` in a thread (``asyncio.to_thread``).
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass
from functools import cache

import zenoh
import zenoh.ext as zext

from .messages import (
    GRID,
    MAP_TOPIC,
    PATH,
    occupancy_grid,
    plan_paths,
    plan_topic,
    serialize,
    typestore,
)

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER = "NN", "MP"

# rmw's QoS enum values (rmw/types.h).
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2

# A sporadic heartbeat lets a RELIABLE + TRANSIENT_LOCAL subscriber notice a
# lost last sample and fetch it from the cache (rmw_zenoh uses 500 ms).
HEARTBEAT_S = 0.5


@dataclass(frozen=True)
class Qos:
    """The QoS a token announces; the defaults are rmw_zenoh's own, which a
    token leaves out.  Deadline, lifespan and liveliness stay at rmw_zenoh's
    defaults (infinite, automatic), which this module never changes."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42

    def keyexpr(self) -> str:
        """rmw_zenoh's compact form: `rel:dur:hist,depth:dl_s,dl_ns:ls_s,ls_ns:lv,lv_s,lv_ns`,
        each field empty when it equals the default."""
        d = Qos()

        def diff(v, dv) -> str:
            return "" if v == dv else str(v)

        return (f"{diff(self.reliability, d.reliability)}:{diff(self.durability, d.durability)}:"
                f"{diff(self.history, d.history)},{diff(self.depth, d.depth)}:,:,:,,")


# map_server offers /map this way; the plans alike: a late node still gets them.
LATCHED = Qos(durability=TRANSIENT_LOCAL, depth=1)

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def dds_type_name(typename: str) -> str:
    """`nav_msgs/msg/Path` -> `nav_msgs::msg::dds_::Path_` (the name in CDR / DDS)."""
    pkg, kind, name = typename.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


@cache
def type_hash(typename: str) -> str:
    """The Jazzy type's RIHS01 hash (REP-2016, as rosidl generates it), e.g. `RIHS01_1957a5bb...`."""
    return typestore().hash_rihs01(typename)


def topic_key(domain: int, topic: str, typename: str) -> str:
    return f"{int(domain)}/{topic.strip('/')}/{dds_type_name(typename)}/{type_hash(typename)}"


def mangle(name: str) -> str:
    """A name as one key chunk: every `/` becomes `%` (so `/` alone is `%`)."""
    return name.replace("/", "%")


def node_token(domain: int, zid: str, node_id: int, node_name: str, *,
               namespace: str = "/", enclave: str = "/") -> str:
    return (f"{ADMIN_SPACE}/{int(domain)}/{zid}/{node_id}/{node_id}/{NODE}/"
            f"{mangle(enclave)}/{mangle(namespace)}/{mangle(node_name)}")


def publisher_token(domain: int, zid: str, node_id: int, entity_id: int, node_name: str,
                    topic: str, typename: str, qos: Qos, *, namespace: str = "/",
                    enclave: str = "/") -> str:
    return (f"{ADMIN_SPACE}/{int(domain)}/{zid}/{node_id}/{entity_id}/{PUBLISHER}/"
            f"{mangle(enclave)}/{mangle(namespace)}/{mangle(node_name)}/{mangle(topic)}/"
            f"{dds_type_name(typename)}/{type_hash(typename)}/{qos.keyexpr()}")


def entity_gid(token: str) -> bytes:
    """The entity's 16-byte GID: XXH3-128 of its token, low 64 bits first, each little-endian."""
    import xxhash

    h = xxhash.xxh3_128_intdigest(token.encode())
    return (h & (2**64 - 1)).to_bytes(8, "little") + (h >> 64).to_bytes(8, "little")


def attachment(seq: int, stamp_ns: int, gid: bytes) -> bytes:
    """int64 sequence number, int64 timestamp, then the GID as a sized byte sequence."""
    return zext.z_serialize((zext.Int64(seq), zext.Int64(stamp_ns), bytes(gid))).to_bytes()


@dataclass
class _Topic:
    key: str
    token: str
    gid: bytes
    liveliness: object
    publisher: object
    seq: int = 0


class PlanPublisher:
    """One ROS 2 node (default `astc_swarm`) on an open Zenoh session that
    publishes a plan's /map and /robot_<i>/plan, reliable and transient local.

    ``publish(plan)`` may be called again with a new plan (a re-plan): its
    topics get the new messages and topics the new plan no longer has are
    withdrawn, so that a late subscriber never receives a stale path.
    ``close()`` withdraws everything (tokens and caches); the session stays
    the caller's.
    """

    def __init__(self, session: zenoh.Session, domain: int = 0, *,
                 node_name: str = "astc_swarm", node_id: int = 0):
        if isinstance(domain, bool) or not isinstance(domain, int) or domain < 0:
            raise ValueError(f"ROS domain id must be an integer >= 0, got {domain!r}")
        if not _NAME.match(node_name):
            raise ValueError(f"bad ROS node name {node_name!r}")
        self.session = session
        self.domain = domain
        self.node_name = node_name
        self.node_id = int(node_id)
        self.zid = str(session.info.zid())
        self._next_id = self.node_id + 1
        self._topics: dict[str, _Topic] = {}
        self.node_token = node_token(domain, self.zid, self.node_id, node_name)
        self._node_lv = session.liveliness().declare_token(self.node_token)
        self.closed = False

    # -- what goes on the wire ---------------------------------------------
    def _topic(self, topic: str, typename: str, qos: Qos) -> _Topic:
        t = self._topics.get(topic)
        if t is not None:
            return t
        key = topic_key(self.domain, topic, typename)
        token = publisher_token(self.domain, self.zid, self.node_id, self._next_id,
                                self.node_name, topic, typename, qos)
        self._next_id += 1
        lv = self.session.liveliness().declare_token(token)
        # CongestionControl.BLOCK, not rmw_zenoh's DROP for KEEP_LAST: a plan
        # is sent once, and a burst of a hundred of them must not be dropped.
        pub = zext.declare_advanced_publisher(
            self.session, key,
            cache=zext.CacheConfig(max_samples=qos.depth),
            publisher_detection=True,
            sample_miss_detection=(zext.MissDetectionConfig(sporadic_heartbeat=HEARTBEAT_S)
                                   if qos.reliability == RELIABLE else None),
            reliability=(zenoh.Reliability.RELIABLE if qos.reliability == RELIABLE
                         else zenoh.Reliability.BEST_EFFORT),
            congestion_control=zenoh.CongestionControl.BLOCK)
        t = self._topics[topic] = _Topic(key, token, entity_gid(token), lv, pub)
        return t

    def _put(self, t: _Topic, payload: bytes) -> None:
        t.seq += 1  # rmw_zenoh's first sample is number 1
        t.publisher.put(payload, attachment=attachment(t.seq, time.time_ns(), t.gid))

    def publish(self, plan: dict) -> dict[str, str]:
        """Publish the plan (format astc-plan/1); returns topic -> data key."""
        if self.closed:
            raise RuntimeError("PlanPublisher is closed")
        msgs = [(MAP_TOPIC, GRID, serialize(occupancy_grid(plan), GRID))]
        msgs += [(plan_topic(rid), PATH, serialize(path, PATH))
                 for rid, path in sorted(plan_paths(plan).items())]
        for gone in set(self._topics) - {topic for topic, _, _ in msgs}:
            self._withdraw(gone)
        for topic, typename, payload in msgs:
            self._put(self._topic(topic, typename, LATCHED), payload)
        return {topic: self._topics[topic].key for topic, _, _ in msgs}

    @property
    def topics(self) -> dict[str, tuple[str, str]]:
        """topic -> (data key, liveliness token) of what is published now."""
        return {name: (t.key, t.token) for name, t in self._topics.items()}

    # -- withdrawing ---------------------------------------------------------
    def _withdraw(self, topic: str) -> None:
        t = self._topics.pop(topic)
        for ent in (t.publisher, t.liveliness):
            try:
                ent.undeclare()
            except zenoh.ZError:
                pass  # the session is already closed: it took them with it

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for topic in list(self._topics):
            self._withdraw(topic)
        try:
            self._node_lv.undeclare()
        except zenoh.ZError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
