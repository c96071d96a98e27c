"""The plans live on the ROS 2 graph as rmw_zenoh puts them (ros2/rmw_zenoh.py).

A Zenoh router in this process (explicit loopback endpoint, no multicast),
a client session that publishes, and client sessions that listen the way a
ROS 2 node on rmw_zenoh would.  What they check comes from rmw_zenoh's
docs/design.md, written out here independently of the code under test: the
key and token formats, the attachment's byte layout, the published Jazzy
type hashes; payloads are decoded by mcap-ros2-support's CDR decoder, not by
rosbags, which serializes them.  Everything waits on events set from Zenoh's
callbacks, with generous timeouts, never on sleeps.
"""
from __future__ import annotations

import copy
import struct
import threading
import time

import pytest
import xxhash
import zenoh
import zenoh.ext as zext
from mcap_ros2._dynamic import generate_dynamic
from ros2_reference import CELL_M, DDS_NAMES, INDOOR, JAZZY_RIHS01

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from coordinator.swarm import free_port
from outputs.waypoints import waypoints
from protocol.zenoh_bus import zenoh_config
from ros2.messages import typestore
from ros2.rmw_zenoh import PlanPublisher
from stc.maps import load_map, random_starts

pytestmark = pytest.mark.skipif(not INDOOR.exists(), reason="shared benchmarks not found")

TIMEOUT = 30.0
PATH, GRID = "nav_msgs/msg/Path", "nav_msgs/msg/OccupancyGrid"
TRANSIENT_LOCAL = "1"  # rmw's RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL


def key_for(domain: int, topic: str, typename: str) -> str:
    # design.md: <domain_id>/<fully_qualified_name>/<type_name>/<type_hash>
    return f"{domain}/{topic[1:]}/{DDS_NAMES[typename]}/{JAZZY_RIHS01[typename]}"


def decoder(typename: str):
    """mcap-ros2-support's decoder for the Jazzy definition of the type."""
    text, _ = typestore().generate_msgdef(typename, ros_version=2)
    return generate_dynamic(typename, text)[typename]


def parse_attachment(raw: bytes) -> tuple[int, int, bytes]:
    # design.md, Publishers: int64 LE sequence number, int64 LE timestamp (ns
    # since the epoch), 1 byte GID length (16), 16 bytes GID.
    assert len(raw) == 8 + 8 + 1 + 16
    seq, stamp, n = struct.unpack_from("<qqB", raw)
    assert n == 16
    return seq, stamp, raw[17:]


def gid_of(token: str) -> bytes:
    # rmw_zenoh: XXH3-128 of the token's key expression, low 64 bits then high 64 bits (LE)
    d = xxhash.xxh3_128(token.encode()).digest()  # canonical: high half then low, big-endian
    return d[8:][::-1] + d[:8][::-1]


class Collector:
    """Samples gathered on Zenoh's threads; an event fires when `done` says so."""

    def __init__(self, done):
        self.lock = threading.Lock()
        self.items: list = []
        self.done = done
        self.event = threading.Event()

    def add(self, item) -> None:
        with self.lock:
            self.items.append(item)
            if self.done(self.items):
                self.event.set()

    def wait(self) -> list:
        assert self.event.wait(TIMEOUT), f"timed out; got {len(self.items)} items"
        with self.lock:
            return list(self.items)


def on_sample(col: Collector):
    def cb(s: zenoh.Sample) -> None:  # Zenoh's thread: copy and hand over
        col.add((str(s.key_expr), s.payload.to_bytes(),
                 s.attachment.to_bytes() if s.attachment is not None else None))
    return cb


def on_token(col: Collector):
    def cb(s: zenoh.Sample) -> None:
        col.add((s.kind, str(s.key_expr)))
    return cb


@pytest.fixture(scope="module")
def plan():
    gm = load_map(str(INDOOR), cell_size=CELL_M)
    return plan_in_process(gm, random_starts(gm, 4, 2), RunConfig()).plan


@pytest.fixture
def net():
    """A router, and a factory of client sessions on it; everything closed at the end."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = zenoh.open(zenoh_config(mode="router", listen=[endpoint]))
    sessions: list = []

    def client():
        s = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        sessions.append(s)
        return s
    try:
        yield client
    finally:
        for s in reversed(sessions):
            s.close()
        router.close()


def wait_for_route(session, key: str) -> None:
    """Block until `session` knows a subscriber for `key` (a put before that is lost)."""
    matched = threading.Event()
    probe = session.declare_publisher(key)
    listener = probe.declare_matching_listener(lambda st: st.matching and matched.set())
    try:
        assert matched.wait(TIMEOUT) or probe.matching_status.matching
    finally:
        listener.undeclare()
        probe.undeclare()


def alive_tokens(session, pattern: str) -> set[str]:
    """The liveliness tokens alive now, as a liveliness get sees them."""
    return {str(r.ok.key_expr) for r in session.liveliness().get(pattern, timeout=TIMEOUT)
            if r.ok is not None}


def expected_keys(plan, domain=0) -> dict[str, tuple[str, int]]:
    """data key -> (topic, robot or -1 for the map)."""
    out = {key_for(domain, "/map", GRID): ("/map", -1)}
    for r in plan["robots"]:
        if r["alive"] and r["path"]:
            out[key_for(domain, f"/robot_{r['id']}/plan", PATH)] = (f"/robot_{r['id']}/plan", r["id"])
    return out


def check_token(token: str, domain: int, zid: str, topic: str | None, typename: str | None) -> None:
    """design.md, Graph Cache: the chunks of a node (NN) or publisher (MP) token."""
    parts = token.split("/")
    assert parts[:3] == ["@ros2_lv", str(domain), zid]
    assert parts[3].isdigit() and parts[4].isdigit()
    assert parts[6:9] == ["%", "%", "astc_swarm"]  # enclave, namespace (both "/"), node
    if topic is None:
        assert len(parts) == 9 and parts[5] == "NN" and parts[3] == parts[4]
        return
    assert len(parts) == 13 and parts[5] == "MP"
    assert parts[9] == topic.replace("/", "%")
    assert parts[10:12] == [DDS_NAMES[typename], JAZZY_RIHS01[typename]]
    # qos: reliability:durability:history,depth:deadline:lifespan:liveliness
    # (an empty field is rmw_zenoh's default: reliable, volatile, keep last, 42)
    qos = parts[12].split(":")
    assert len(qos) == 6
    assert qos[0] in ("", "1") and qos[1] == TRANSIENT_LOCAL
    hist, depth = qos[2].split(",")
    assert hist in ("", "1") and depth == "1"


def check_plan_sample(plan, key, payload, topic, rid) -> None:
    assert payload[:4] == b"\x00\x01\x00\x00"  # CDR little-endian encapsulation header
    if rid < 0:
        grid = decoder(GRID)(payload)
        m = plan["map"]
        assert (grid.info.width, grid.info.height) == (m["cols"], m["rows"])
        assert list(grid.data) == [0 if m["grid"][m["rows"] - 1 - j][i] == "." else 100
                                   for j in range(m["rows"]) for i in range(m["cols"])]
        return
    path = decoder(PATH)(payload)
    assert path.header.frame_id == "map"
    got = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
    assert got == waypoints(plan)[rid]  # the points of paths.csv


def test_every_robot_plan_reaches_a_ros2_subscriber(plan, net):
    pub_s, sub_s = net(), net()
    want = expected_keys(plan)
    assert len(want) == 5
    data = Collector(lambda items: {k for k, _, _ in items} >= set(want))
    # node + one publisher per topic, all put
    tokens = Collector(lambda items: sum(k == zenoh.SampleKind.PUT for k, _ in items) >= 1 + len(want))
    subs = [sub_s.declare_subscriber("0/**", on_sample(data)),
            sub_s.liveliness().declare_subscriber("@ros2_lv/**", on_token(tokens), history=True)]
    wait_for_route(pub_s, next(iter(want)))
    publisher = PlanPublisher(pub_s, 0)
    try:
        t0 = time.time_ns()
        keys = publisher.publish(plan)
        assert {keys[topic] for topic, _ in want.values()} == set(want)

        got = data.wait()
        by_key = {}
        for key, payload, att in got:
            assert key in want, key
            by_key.setdefault(key, []).append((payload, att))
        puts = [k for kind, k in tokens.wait() if kind == zenoh.SampleKind.PUT]
        zid = str(pub_s.info.zid())
        node = [t for t in puts if t.split("/")[5] == "NN"]
        assert len(node) == 1
        check_token(node[0], 0, zid, None, None)
        pub_tokens = {}
        for t in puts:
            if t.split("/")[5] == "MP":
                pub_tokens[t.split("/")[9].replace("%", "/")] = t
        assert set(pub_tokens) == {topic for topic, _ in want.values()}
        ids = [t.split("/")[4] for t in puts]
        assert len(set(ids)) == len(ids)  # entity ids are unique in the node's context

        for key, (topic, rid) in want.items():
            ((payload, att),) = by_key[key]
            check_plan_sample(plan, key, payload, topic, rid)
            typename = GRID if rid < 0 else PATH
            check_token(pub_tokens[topic], 0, zid, topic, typename)
            seq, stamp, gid = parse_attachment(att)
            assert seq == 1  # rmw_zenoh numbers a publisher's samples from 1
            assert abs(stamp - t0) < 3600 * 10**9  # nanoseconds since the epoch
            assert gid == gid_of(pub_tokens[topic])  # the GID a ROS tool derives from the token

        # ros2 topic list's view on a node started now: a liveliness get from a
        # new session (a session holding a liveliness subscriber with history
        # was seen to get no replies at times, Zenoh 1.10.2)
        assert alive_tokens(net(), "@ros2_lv/0/**") == set(puts)

        # closing withdraws every token (and `ros2 topic list` forgets them)
        gone = Collector(lambda items: sum(k == zenoh.SampleKind.DELETE for k, _ in items)
                         >= len(puts))
        subs.append(sub_s.liveliness().declare_subscriber("@ros2_lv/**", on_token(gone)))
        publisher.close()
        deleted = {k for kind, k in gone.wait() if kind == zenoh.SampleKind.DELETE}
        assert deleted == set(puts)
    finally:
        publisher.close()
        for s in subs:
            s.undeclare()


def late_subscriber(session, key: str, col: Collector):
    """A TRANSIENT_LOCAL RELIABLE subscription as rmw_zenoh declares it on Jazzy."""
    return zext.declare_advanced_subscriber(
        session, key, on_sample(col),
        history=zext.HistoryConfig(detect_late_publishers=True, max_samples=1),
        recovery=zext.RecoveryConfig(heartbeat=True), subscriber_detection=True)


def test_a_late_subscriber_still_gets_the_plans(plan, net):
    pub_s = net()
    publisher = PlanPublisher(pub_s, 0)
    subs = []
    try:
        publisher.publish(plan)  # nobody listens yet
        want = expected_keys(plan)
        late_s = net()  # a node started after the plans went out
        col = Collector(lambda items: {k for k, _, _ in items} >= set(want))
        subs += [late_subscriber(late_s, key, col) for key in want]
        got = col.wait()
        assert {k for k, _, _ in got} == set(want)
        for key, payload, att in got:
            topic, rid = want[key]
            check_plan_sample(plan, key, payload, topic, rid)
            assert parse_attachment(att)[0] == 1  # the sample put before anyone listened

        # a re-plan: robot 1 has dropped out, robot 0's path is new
        again = copy.deepcopy(plan)
        again["robots"][1].update(alive=False, path=[])
        again["robots"][0]["path"] = again["robots"][0]["path"][:5]
        keys_now = expected_keys(again)
        assert set(keys_now) == set(want) - {key_for(0, "/robot_1/plan", PATH)}
        withdrawn = Collector(lambda items: any(k == zenoh.SampleKind.DELETE for k, _ in items))
        subs.append(late_s.liveliness().declare_subscriber("@ros2_lv/0/**", on_token(withdrawn)))
        publisher.publish(again)
        (dropped,) = [t for kind, t in withdrawn.wait() if kind == zenoh.SampleKind.DELETE]
        assert dropped.split("/")[9] == "%robot_1%plan"
        assert set(publisher.topics) == {topic for topic, _ in keys_now.values()}

        later_s = net()
        col2 = Collector(lambda items: {k for k, _, _ in items} >= set(keys_now))
        subs += [late_subscriber(later_s, key, col2) for key in keys_now]
        for key, payload, att in col2.wait():
            assert key in keys_now  # never robot 1's stale plan
            topic, rid = keys_now[key]
            check_plan_sample(again, key, payload, topic, rid)
            assert parse_attachment(att)[0] == 2
    finally:
        for s in subs:
            s.undeclare()
        publisher.close()


def test_domain_and_bad_arguments(plan, net):
    pub_s, sub_s = net(), net()
    want = expected_keys(plan, domain=7)
    col = Collector(lambda items: {k for k, _, _ in items} >= set(want))
    sub = sub_s.declare_subscriber("7/**", on_sample(col))
    other = Collector(lambda items: True)
    sub0 = sub_s.declare_subscriber("0/**", on_sample(other))
    wait_for_route(pub_s, next(iter(want)))
    try:
        with PlanPublisher(pub_s, 7, node_name="fleet_planner") as publisher:
            publisher.publish(plan)
            assert {k for k, _, _ in col.wait()} == set(want)
            tokens = alive_tokens(net(), "@ros2_lv/7/**")
            assert len(tokens) == 1 + len(want)
            assert all(t.split("/")[1] == "7" and t.split("/")[8] == "fleet_planner" for t in tokens)
        assert publisher.closed
        with pytest.raises(RuntimeError):
            publisher.publish(plan)
    finally:
        sub.undeclare()
        sub0.undeclare()
    assert other.items == []  # domain 0 heard nothing (checked after domain 7 had it all)
    for bad in (-1, 1.5, "0", True):
        with pytest.raises(ValueError):
            PlanPublisher(pub_s, bad)
    with pytest.raises(ValueError):
        PlanPublisher(pub_s, 0, node_name="no/slashes")


def test_astc_swarm_run_ros2_puts_every_plan_on_the_graph(tmp_path):
    """`astc-swarm run --connect ... --ros2` (issue 18): a router here, a
    subscriber on `0/**` and on `@ros2_lv/**`, the CLI as its own process: every
    robot's Path on its key with Jazzy's hash, decodable, the publishers'
    tokens; a subscriber that comes later still gets the plans; Ctrl-C stops it."""
    import json
    import signal
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = zenoh.open(zenoh_config(mode="router", listen=[endpoint]))
    sessions = []
    proc = None
    try:
        sub_s = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        sessions.append(sub_s)
        n = 6
        # 1 map + n plans; the node's token and one per publisher
        data = Collector(lambda items: len({k for k, _, _ in items}) >= 1 + n)
        tokens = Collector(lambda items: sum(k == zenoh.SampleKind.PUT and "/MP/" in t
                                             for k, t in items) >= 1 + n)
        subs = [sub_s.declare_subscriber("0/**", on_sample(data)),
                sub_s.liveliness().declare_subscriber("@ros2_lv/**", on_token(tokens),
                                                      history=True)]
        out = tmp_path / "out"
        err = open(tmp_path / "stderr", "wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "cli", "run", "--map", str(INDOOR), "--cell-size", str(CELL_M),
             "--robots", str(n), "--seed", "3", "--connect", endpoint, "--ros2", "--quiet",
             "--out", str(out)], cwd=root, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=err)
        err.close()
        got = data.wait()
        toks = tokens.wait()
        assert proc.poll() is None, (tmp_path / "stderr").read_text()
        plan = json.loads((out / "plan.json").read_text())
        want = expected_keys(plan)
        assert len(want) == 1 + n
        by_key = {}
        for key, payload, attachment in got:
            by_key.setdefault(key, (payload, attachment))
        assert set(by_key) == set(want)
        for key, (topic, rid) in want.items():
            payload, attachment = by_key[key]
            check_plan_sample(plan, key, payload, topic, rid)
            assert parse_attachment(attachment)[0] == 1   # the first sample of its publisher
        mp = [t for k, t in toks if k == zenoh.SampleKind.PUT and "/MP/" in t]
        zid = mp[0].split("/")[2]
        topics = {t.split("/")[9].replace("%", "/") for t in mp}
        assert topics == {topic for topic, _ in want.values()}
        for t in mp:
            typename = PATH if "Path_" in t else GRID
            check_token(t, 0, zid, t.split("/")[9].replace("%", "/"), typename)
        # a node that starts later still gets the plans (transient local)
        late_s = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        sessions.append(late_s)
        key0 = next(k for k, (_, rid) in want.items() if rid == 0)
        late = Collector(lambda items: len(items) >= 1)
        subs.append(late_subscriber(late_s, key0, late))
        (k_late, payload_late, _), = late.wait()[:1]
        check_plan_sample(plan, k_late, payload_late, "/robot_0/plan", 0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0, (tmp_path / "stderr").read_text()
        assert (out / "rosbag2" / "metadata.yaml").is_file()
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        for s in reversed(sessions):
            s.close()
        router.close()


def test_astc_swarm_run_without_ros2_puts_nothing_on_the_ros2_keys(tmp_path):
    """Without --ros2 a run on the same router publishes no ROS 2 topic and no
    ROS 2 token (issue 18: nothing changes for runs without it); the run's
    own traffic is seen, so the subscriber was listening."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = zenoh.open(zenoh_config(mode="router", listen=[endpoint]))
    sessions = []
    try:
        sub_s = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        sessions.append(sub_s)
        ros = Collector(lambda items: False)
        toks = Collector(lambda items: False)
        own = Collector(lambda items: len(items) >= 1)
        subs = [sub_s.declare_subscriber("0/**", on_sample(ros)),
                sub_s.liveliness().declare_subscriber("@ros2_lv/**", on_token(toks),
                                                      history=True),
                sub_s.declare_subscriber("astc/**", on_sample(own))]
        out = tmp_path / "out"
        rc = subprocess.run(
            [sys.executable, "-m", "cli", "run", "--map", "office", "--connect", endpoint,
             "--quiet", "--out", str(out)], cwd=root, stdin=subprocess.DEVNULL,
            capture_output=True, timeout=180)
        assert rc.returncode == 0, rc.stderr.decode()[-2000:]
        assert own.wait(), "the run's own messages were not seen"
        assert ros.items == [] and toks.items == []
        assert (out / "rosbag2" / "metadata.yaml").is_file()   # the bag is still written
        del subs
    finally:
        for s in reversed(sessions):
            s.close()
        router.close()
