"""The swarm over Zenoh, with real processes on loopback (no mocks).

Every test here starts real agent processes (forked by ``agents.launcher`` or
started by hand with ``astc-swarm agent``) around a real Zenoh hub on
127.0.0.1, and compares what comes back with the in-process planner.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from coordinator.swarm import SwarmOptions, free_port, plan_over_zenoh
from protocol.codec import MAX_MESSAGE, encode, peek_result
from protocol.keys import Keys
from protocol.messages import COORD, PROTOCOL_VERSION, Begin, Done, Exit, Hello
from protocol.zenoh_bus import zenoh_config
from stc.checker import check_plan
from stc.maps import load_map, random_starts
from helpers import pid_alive

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
RUN_TIMEOUT = 90.0   # no single run here should come near this: it guards against hangs


# --------------------------------------------------------------------------- helpers

def setup(spec: str, n: int | None = None, seed: int = 0):
    gm = load_map(spec)
    starts = list(gm.default_starts) if n is None else random_starts(gm, n, seed)
    return gm, starts


async def zrun(gm, starts, cfg: RunConfig | None = None, opts: SwarmOptions | None = None):
    return await asyncio.wait_for(
        plan_over_zenoh(gm, starts, cfg or RunConfig(), opts or SwarmOptions()), RUN_TIMEOUT)


async def cancel(task: asyncio.Future) -> None:
    """Cancel a run that is still going, and wait until it has stopped."""
    if not task.done():
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


def assert_same_plan(zplan: dict, iplan: dict) -> None:
    """The Zenoh plan equals the in-process one: trees, paths, costs, metrics
    (but for the message count, the critical path and the run time) and config (but the
    transport)."""
    assert zplan["map"] == iplan["map"]
    zr, ir = zplan["robots"], iplan["robots"]
    assert len(zr) == len(ir)
    for a, b in zip(zr, ir):  # robot by robot first, for a readable failure
        assert a["id"] == b["id"]
        assert a["start"] == b["start"], a["id"]
        assert a["alive"] == b["alive"], a["id"]
        assert a["estimated_cost"] == b["estimated_cost"], a["id"]
        assert a["tree"] == b["tree"], f"robot {a['id']}: trees differ"
        assert a["path"] == b["path"], f"robot {a['id']}: paths differ"
    assert zr == ir
    skip = {"messages", "runtime_s", "critical_path_hops"}  # (those depend on the transport)
    assert {k: v for k, v in zplan["metrics"].items() if k not in skip} == \
        {k: v for k, v in iplan["metrics"].items() if k not in skip}
    assert {k: v for k, v in zplan["config"].items() if k != "transport"} == \
        {k: v for k, v in iplan["config"].items() if k != "transport"}
    assert zplan["config"]["transport"] == "zenoh"


def wait_pids_gone(pids, timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    left = [p for p in pids if pid_alive(p)]
    while left and time.monotonic() < deadline:
        time.sleep(0.05)
        left = [p for p in left if pid_alive(p)]
    return left


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def wait_group_gone(pgid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while group_alive(pgid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def proc_table() -> list[dict]:
    """Every process: pid, ppid, pgrp, session, state, name, cmdline (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                stat = f.read()
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        rest = stat[stat.rindex(")") + 2:].split()
        out.append({"pid": int(d), "state": rest[0], "ppid": int(rest[1]), "pgrp": int(rest[2]),
                    "session": int(rest[3]), "cmd": cmd,
                    "name": stat[stat.index("(") + 1:stat.rindex(")")]})
    return out


def is_launcher(p: dict) -> bool:
    """The launcher names itself (agents.launcher.set_name); a forked one has
    its coordinator's command line."""
    return p["name"] == "astc-launcher"


def describe_group(pgid: int) -> str:
    return "; ".join(f"{p['pid']} {p['state']} {p['cmd'][:60]}" for p in proc_table()
                     if p["pgrp"] == pgid) or "(none)"


def fork_order(pids: list[int]) -> list[int]:
    """Pids of processes forked one after the other, in fork order (pids are
    handed out cyclically: undo a wrap of pid_max in the middle)."""
    pid_max = int(Path("/proc/sys/kernel/pid_max").read_text())
    s = sorted(pids)
    if s and s[-1] - s[0] > pid_max // 2:
        s = sorted(pids, key=lambda p: p + pid_max if p < pid_max // 2 else p)
    return s


async def forked_agents(task: asyncio.Future, n: int, timeout: float = 30) -> list[int]:
    """The live agents forked by this process's launcher, in fork order, once
    there are n of them; fails if they are not all up within timeout seconds
    or the run (task) ends first."""
    agents: list[int] = []
    deadline = time.monotonic() + timeout
    while len(agents) < n:
        assert time.monotonic() < deadline and not task.done(), "no agents appeared"
        await asyncio.sleep(0.02)
        table = proc_table()
        launchers = [p["pid"] for p in table if p["ppid"] == os.getpid() and is_launcher(p)]
        if launchers:
            agents = fork_order([p["pid"] for p in table
                                 if p["ppid"] == launchers[0] and p["state"] != "Z"])
    return agents


def launcher_agents(sid: int) -> tuple[int | None, list[int]]:
    """The launcher of a CLI session, and its live children (the agents)."""
    table = proc_table()
    launchers = [p for p in table if p["session"] == sid and is_launcher(p)
                 and p["state"] != "Z"]
    if not launchers:
        return None, []
    lp = launchers[0]["pid"]
    kids = [p["pid"] for p in table if p["ppid"] == lp and p["state"] != "Z"]
    return lp, fork_order(kids)


def start_cli(args: list[str], err_path: Path) -> subprocess.Popen:
    err = open(err_path, "wb")
    try:
        return subprocess.Popen([PY, "-m", "cli", *args], cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL,
                                start_new_session=True)
    finally:
        err.close()


def wait_agents(proc: subprocess.Popen, n: int, timeout: float = 30.0) -> tuple[int, list[int]]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"the CLI exited early ({proc.returncode})"
        lp, kids = launcher_agents(proc.pid)
        if lp is not None and len(kids) >= n:
            return lp, kids
        time.sleep(0.02)
    pytest.fail(f"{n} agent processes did not appear within {timeout} s")


def kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except ProcessLookupError:
        pass


async def start_hand_agent(endpoint: str, run: str, robot: int, err_path: Path):
    err = open(err_path, "wb")
    try:
        return await asyncio.create_subprocess_exec(
            PY, "-m", "cli", "agent", "--connect", endpoint, "--run", run,
            "--robot", str(robot), cwd=ROOT, stdin=asyncio.subprocess.DEVNULL,
            stdout=asyncio.subprocess.DEVNULL, stderr=err)
    finally:
        err.close()


async def reap(procs, timeout: float) -> dict[int, int | None]:
    """Wait for the subprocesses; kill what is left after ``timeout``.
    -> {index: return code, or None when it had to be killed}."""
    codes: dict[int, int | None] = {}
    deadline = time.monotonic() + timeout
    for i, p in enumerate(procs):
        try:
            codes[i] = await asyncio.wait_for(p.wait(), max(0.01, deadline - time.monotonic()))
        except asyncio.TimeoutError:
            codes[i] = None
    for p in procs:
        if p.returncode is None:
            try:
                p.kill()
            except ProcessLookupError:
                pass
            await p.wait()
    return codes


def open_client(endpoint: str, timeout: float = 10.0) -> zenoh.Session:
    """A client session to a hub that may not be listening yet."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.02)


# ------------------------------------------------- 1. 2, 8 and 20 agents, several maps

RUNS = [
    ("living-room", None, 0),                 # its 2 default robots
    ("office", 8, 3),
    ("random:40x40:0.1:mega:1", 20, 0),
    ("random:30x30:0.12:unit:4", 6, 1),       # obstacles of single unit cells
]


@pytest.mark.parametrize("spec,n,seed", RUNS, ids=[f"{s}-{n or 'default'}" for s, n, _ in RUNS])
async def test_swarm_runs_and_plan_is_valid(spec, n, seed):
    gm, starts = setup(spec, n, seed)
    res = await zrun(gm, starts)
    plan = res.plan
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    assert plan["metrics"]["coverage_rate"] == 1
    assert plan["config"]["transport"] == "zenoh"
    assert plan["metrics"]["messages"] > 0
    assert plan["metrics"]["auctions"] > 0
    assert len(plan["robots"]) == len(starts) and all(r["alive"] for r in plan["robots"])
    # real processes: one per robot, none of them this one
    pids = res.stats["pids"]
    assert sorted(pids) == list(range(len(starts)))
    assert len(set(pids.values())) == len(starts) and os.getpid() not in pids.values()
    assert res.stats["rejected"] == 0


# ------------------------------------------------------------ 2. equal to in-process

EQ_MAPS = [
    ("living-room", None, 0),
    ("office", None, 0),
    ("circular-maze", 5, 2),
    ("random:40x40:0.2:mega:3", 10, 4),
    ("random:24x24:0.15:unit:2", 4, 7),
]


@pytest.mark.parametrize("auctioneer", ["round-robin", "min-cost"])
@pytest.mark.parametrize("spec,n,seed", EQ_MAPS, ids=[f"{s}-{n or 'default'}" for s, n, _ in EQ_MAPS])
async def test_zenoh_plan_equals_in_process(spec, n, seed, auctioneer):
    gm, starts = setup(spec, n, seed)
    cfg = RunConfig(auctioneer=auctioneer, seed=seed)
    ref = plan_in_process(gm, starts, cfg).plan
    res = await zrun(gm, starts, cfg)
    assert res.plan["config"]["auctioneer"] == auctioneer
    assert_same_plan(res.plan, ref)


@pytest.mark.parametrize("auctioneer", ["round-robin", "min-cost"])
@pytest.mark.parametrize("spec,n,seed", [("office", 8, 3), ("random:40x40:0.2:mega:3", 12, 4),
                                         ("random:30x30:0.15:unit:2", 6, 7)])
async def test_zenoh_improved_plan_equals_in_process(spec, n, seed, auctioneer):
    """The improvement phase (regrowth, chains, moves, the final measurement)
    runs on the same protocol: same plan on both transports."""
    gm, starts = setup(spec, n, seed)
    # (plan_over_zenoh plans the start model only, until the travel model is
    # ported to the swarm: compare that one)
    cfg = RunConfig(auctioneer=auctioneer, seed=seed, improve=True)
    ref = plan_in_process(gm, starts, cfg).plan
    assert ref["config"]["algorithm"] == "a-stc+improve"
    res = await zrun(gm, starts, cfg)
    assert_same_plan(res.plan, ref)


@pytest.mark.parametrize("auctioneer", ["round-robin", "min-cost"])
@pytest.mark.parametrize("spec,n,seed,improve", [("office", 8, 3, True),
                                                 ("random:40x40:0.2:mega:3", 12, 4, False),
                                                 ("random:30x30:0.15:unit:2", 6, 7, True)])
async def test_zenoh_concurrent_plan_equals_in_process(spec, n, seed, improve, auctioneer):
    """Auctions in rounds (agents.rounds): the same plan on both transports,
    whatever the order the results reach the leader in."""
    gm, starts = setup(spec, n, seed)
    cfg = RunConfig(auctioneer=auctioneer, seed=seed, improve=improve, concurrent=True)
    ref = plan_in_process(gm, starts, cfg).plan
    res = await zrun(gm, starts, cfg)
    assert res.plan["config"]["auctions"] == "concurrent"
    assert_same_plan(res.plan, ref)
    assert 0 < res.plan["metrics"]["critical_path_hops"]


@pytest.mark.parametrize("concurrent", [False, True])
async def test_zenoh_travel_plan_equals_in_process(concurrent):
    """A docked fleet (issue 15): the coordinator asks for the travel model,
    then for the paper's model too (one session: a Replan), and keeps the
    better, as in one process."""
    from stc.maps.starts import docked_starts

    gm = load_map("office")
    starts = docked_starts(gm, 6)
    cfg = RunConfig(improve=True, concurrent=concurrent)
    ref = plan_in_process(gm, starts, cfg)
    assert ref.plan["config"]["model"] == "travel"
    res = await zrun(gm, starts, cfg)
    assert_same_plan(res.plan, ref.plan)
    assert res.stats["start_model_makespan"] == ref.stats["start_model_makespan"]
    assert set(res.stats["phases"]) >= {"travel_auction_s", "start_auction_s"}
    chk = check_plan(res.plan)
    assert chk.ok and chk.metrics["coverage_rate"] == 1.0, chk.problems


async def test_zenoh_travel_model_in_rounds_equals_in_process():
    """The built-in office's 4 robots: the start model, the travel model one
    auction at a time, then in rounds (a third planning, by the same
    processes: a Replan names it), whose plan is kept, as in one process."""
    gm, starts = setup("office")
    cfg = RunConfig(improve=True)
    ref = plan_in_process(gm, starts, cfg)
    assert (ref.plan["config"]["model"], ref.plan["config"]["auctions"]) == ("travel", "concurrent")
    res = await zrun(gm, starts, cfg)
    assert_same_plan(res.plan, ref.plan)
    assert set(res.stats["phases"]) >= {"start_auction_s", "travel_auction_s",
                                        "travel-rounds_auction_s"}
    assert res.stats["travel_model_makespan"] == ref.stats["travel_model_makespan"]


async def test_each_planning_reports_its_own_messages_and_critical_path():
    """The start model first, then the travel model, which is kept (office,
    6 robots, seed 0): plan.json counts the kept planning's messages and
    critical path over Zenoh, as in one process, not both plannings' (the
    processes and their counters carry on from one to the next)."""
    gm, starts = setup("office", 6, 0)
    cfg = RunConfig(improve=True, seed=0)
    ref = plan_in_process(gm, starts, cfg)
    assert ref.plan["config"]["model"] == "travel" and "start_model_makespan" in ref.stats
    res = await zrun(gm, starts, cfg)
    assert_same_plan(res.plan, ref.plan)
    zm, im = res.plan["metrics"], ref.plan["metrics"]
    # (over Zenoh the counts depend a little on timing; both plannings
    # together came to about twice the kept one's: 1420 hops against 695.
    # Zenoh's messages also count the hellos and the hints of the
    # one-at-a-time auction, which the in-memory bus does not send: 1247
    # for the travel model alone, against 837 sent in one process.)
    assert 0.6 < zm["critical_path_hops"] / im["critical_path_hops"] < 1.4, (zm, im)
    assert 0.8 < zm["messages"] / ref.stats["sent"] < 1.9, (zm, ref.stats)


async def test_zenoh_return_plan_equals_in_process():
    """--return over Zenoh: the agents get the roots and offsets priced with
    the way home, and the plan comes back to the dock, as in one process."""
    from stc.maps.starts import docked_starts

    gm = load_map("office")
    starts = docked_starts(gm, 6)
    cfg = RunConfig(improve=True, return_home=True)
    ref = plan_in_process(gm, starts, cfg)
    res = await zrun(gm, starts, cfg)
    assert_same_plan(res.plan, ref.plan)
    assert res.plan["config"]["return"] is True and res.plan["config"]["model"] == "travel"
    assert all(r["path"][-1] == r["start"] for r in res.plan["robots"])
    chk = check_plan(res.plan)
    assert chk.ok and chk.metrics["coverage_rate"] == 1.0, chk.problems


async def test_zenoh_equals_in_process_with_small_max_iter():
    """A run cut short by maxIter ends the same way on both transports."""
    gm, starts = setup("office", 6, 5)
    cfg = RunConfig(max_iter=40)
    ref = plan_in_process(gm, starts, cfg).plan
    res = await zrun(gm, starts, cfg)
    assert res.plan["config"]["max_iter"] == 40
    assert_same_plan(res.plan, ref)


# ----------------------------------------------------- 3. two concurrent runs, one host

async def test_two_concurrent_runs_with_their_own_hubs():
    a = setup("living-room")
    b = setup("random:40x40:0.2:mega:5", 8, 1)
    cfg_a, cfg_b = RunConfig(), RunConfig(auctioneer="min-cost")
    res = await asyncio.wait_for(asyncio.gather(
        plan_over_zenoh(*a, cfg_a, SwarmOptions()), plan_over_zenoh(*b, cfg_b, SwarmOptions()),
        return_exceptions=True), RUN_TIMEOUT)
    for r in res:
        if isinstance(r, BaseException):
            raise r
    ra, rb = res
    assert ra.stats["run"] != rb.stats["run"]
    assert_same_plan(ra.plan, plan_in_process(*a, cfg_a).plan)
    assert_same_plan(rb.plan, plan_in_process(*b, cfg_b).plan)
    assert ra.stats["rejected"] == 0 and rb.stats["rejected"] == 0


async def test_two_concurrent_runs_share_one_external_router():
    # The same map and the same number of robots in both runs, so a message of
    # one run that leaked into the other would decode and corrupt it.
    gm = load_map("office")
    sa, sb = random_starts(gm, 6, 11), random_starts(gm, 6, 12)
    assert sa != sb
    cfg_a, cfg_b = RunConfig(), RunConfig(auctioneer="min-cost")
    ref_a = plan_in_process(gm, sa, cfg_a).plan
    ref_b = plan_in_process(gm, sb, cfg_b).plan
    assert ref_a["robots"] != ref_b["robots"]
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = await asyncio.to_thread(
        zenoh.open, zenoh_config(mode="router", listen=[endpoint]))
    try:
        oa = SwarmOptions(connect=[endpoint], run_id="shared-router-a")
        ob = SwarmOptions(connect=[endpoint], run_id="shared-router-b")
        res = await asyncio.wait_for(asyncio.gather(
            plan_over_zenoh(gm, sa, cfg_a, oa), plan_over_zenoh(gm, sb, cfg_b, ob),
            return_exceptions=True), RUN_TIMEOUT)
    finally:
        await asyncio.to_thread(router.close)
    for r in res:
        if isinstance(r, BaseException):
            raise r
    ra, rb = res
    assert (ra.stats["run"], rb.stats["run"]) == ("shared-router-a", "shared-router-b")
    assert_same_plan(ra.plan, ref_a)
    assert_same_plan(rb.plan, ref_b)
    assert ra.stats["rejected"] == 0 and rb.stats["rejected"] == 0


# ------------------------------------------------------------ 4. a garbage publisher

def junk_payloads(n_robots: int) -> tuple[list[bytes], list[bytes]]:
    """-> (small junk, oversize junk).  Nothing here is a valid message."""
    V = PROTOCOL_VERSION
    pk = msgpack.packb
    small = [
        b"", b"\x00", os.urandom(7), os.urandom(64), os.urandom(500),
        b"\xdd\xff\xff\xff\xff",                       # array32 header, no elements
        pk([V, 6, 0, 0, 0, [[]]])[:-1],                   # truncated
        # valid msgpack, wrong shape
        pk(None), pk(42), pk("hello"), pk({"v": V, "type": 6}), pk([1, 2, 3]),
        pk([V, 6, 0, 0, 0]), pk([V, 6, 0, 0, 0, [[]], 0]), pk([V, 6, 0, 0, 0, "body"]),
        pk([V, 6, 0, 0, 0, [[[1, 2, 3, 4]]]]),            # a log entry of 4 fields
        pk([V, 6, 0, 0, 0, [[[1, 2, 9]]]]),               # a special entry of an unknown kind
        pk([V, 9, 0, 0, 0, [0]]),                         # a hello without its pid
        pk([V, 5, 0, 0, 0, [1, 0, 0, "yes", 1, -1]]),     # a bid with a string flag
        pk([V, 6, n_robots + 5, 0, 0, [[]]]),             # a sender that is not in the run
        pk([V, 6, 0, -1, 0, [[]]]),                       # a negative epoch
        pk([V, 6, 0, 0, -1, [[]]]),                       # a negative hop count
        pk([V, 6, 0, 0, 0, [[[10 ** 6, 10 ** 9, 0, 1, -1, 0]]]]),  # a vertex out of range
        pk([V, 7, 0, 0, 0, [1, [[1, 0, n_robots + 3, 1, -1, 0]]]]),  # a winner out of range
        pk([V, 9, 0, 0, 0, [n_robots + 1, 1234]]),        # a hello of a robot not in the run
        pk(msgpack.ExtType(5, b"xyz")),
        # wrong protocol versions
        pk([V + 1, 6, 0, 0, 0, [[]]]), pk([0, 10, COORD, 0, 0, ["bye"]]), pk([str(V), 6, 0, 0, 0, [[]]]),
        pk([V + 1, 10, COORD, 0, 0, ["go away"]]),
        # well-formed looking, unknown type codes
        pk([V, 99, 0, 0, 0, []]), pk([V, 0, 0, 0, 0, []]), pk([V, 10 ** 6, COORD, 0, 0, ["x"]]),
        pk([V, "6", 0, 0, 0, [[]]]), pk([V, 6.0, 0, 0, 0, [[]]]), pk([V, True, 0, 0, 0, [1, 0, 0, 1, -1, 0]]),
    ]
    # > 1 MiB: a batch of well-formed awards, far too big for a batch; random bytes
    big_batch = pk([V, 6, 0, 0, 0, [[[10 ** 9 + k, 0, 0, 1, -1, 0] for k in range(110_000)]]])
    assert len(big_batch) > (1 << 20) and len(big_batch) > MAX_MESSAGE
    big_exit = pk([V, 10, COORD, 0, 0, ["x" * ((1 << 20) + 100)]])
    oversize = [big_batch, big_exit, os.urandom((1 << 20) + 4096)]
    return small, oversize


class JunkPublisher:
    """Publishes junk on some keys from its own client session until stopped."""

    def __init__(self, endpoint: str, keys: list[str], small: list[bytes], oversize: list[bytes]):
        self.endpoint, self.keys, self.small, self.oversize = endpoint, keys, small, oversize
        self.rounds = 0
        self.puts = 0
        self.big_puts = 0

    def _round(self, session: zenoh.Session) -> None:
        for key in self.keys:
            for p in self.small:
                session.put(key, p)
                self.puts += 1
            if self.rounds % 8 == 0:
                for p in self.oversize:
                    session.put(key, p)
                    self.puts += 1
                    self.big_puts += 1
        self.rounds += 1

    async def run(self, until: asyncio.Future) -> None:
        session = await asyncio.to_thread(open_client, self.endpoint)
        try:
            while not until.done():
                await asyncio.to_thread(self._round, session)
                await asyncio.sleep(0.02)
        finally:
            await asyncio.to_thread(session.close)


async def run_with_publisher(gm, starts, cfg, run_id: str, target_run: str,
                             extra: list[bytes] = ()) -> tuple:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    n = len(starts)
    tk = Keys(target_run)
    keys = [tk.all, tk.coord] + [tk.inbox(i) for i in range(n)]
    small, oversize = junk_payloads(n)
    pub = JunkPublisher(endpoint, keys, small + list(extra), oversize)
    task = asyncio.ensure_future(zrun(gm, starts, cfg, SwarmOptions(listen=[endpoint], run_id=run_id)))
    try:
        await asyncio.wait_for(pub.run(task), RUN_TIMEOUT)
        res = await task
    finally:
        await cancel(task)
    return res, pub


async def test_garbage_on_the_runs_keys_changes_nothing():
    gm, starts = setup("office", 8, 2)
    cfg = RunConfig()
    ref = plan_in_process(gm, starts, cfg).plan
    res, pub = await run_with_publisher(gm, starts, cfg, "garbage-run", "garbage-run")
    # the publisher really was at work while the swarm ran
    assert pub.rounds >= 3 and pub.big_puts > 0, (pub.rounds, pub.puts)
    chk = check_plan(res.plan)
    assert chk.ok, chk.problems
    assert_same_plan(res.plan, ref)
    assert res.stats["rejected"] > 0


async def test_messages_on_another_runs_keys_do_not_reach_this_run():
    # Junk and *valid* messages (an exit, a begin, a done, a hello) on the keys
    # of another run: if any of it leaked in, the run would end early, differ,
    # or count rejections.
    gm, starts = setup("office", 8, 2)
    n = len(starts)
    cfg = RunConfig()
    ref = plan_in_process(gm, starts, cfg).plan
    valid = [encode(Exit("an intruder says leave"), COORD), encode(Begin(tuple(range(n))), COORD),
             encode(Done(1, ()), 0), encode(Hello(0, 1), 0)]
    res, pub = await run_with_publisher(gm, starts, cfg, "quiet-run", "quiet-run-other",
                                        extra=valid)
    assert pub.rounds >= 3, pub.rounds
    assert_same_plan(res.plan, ref)
    assert res.stats["rejected"] == 0


# ------------------------------------------------------------ 5. no process left behind

async def test_no_agent_process_left_after_success():
    gm, starts = setup("office", 6, 4)
    res = await zrun(gm, starts)
    assert check_plan(res.plan).ok
    pids = list(res.stats["pids"].values())
    assert len(pids) == len(starts)
    left = await asyncio.to_thread(wait_pids_gone, pids, 2.0)
    assert left == [], f"agent processes still alive after the run: {left}"
    # and no launcher of ours either
    mine = [p for p in proc_table() if p["ppid"] == os.getpid() and is_launcher(p)]
    assert mine == [], mine


class HelloWatcher:
    """Tells when ``n`` robots have said hello to a run's coordinator, from a
    subscription on the hub's own session to the coordinator's key."""

    def __init__(self, session: zenoh.Session, run: str, n: int):
        import threading

        from protocol.codec import CODES

        self.n = n
        self.robots: set[int] = set()
        self.all = threading.Event()
        self._code = CODES[Hello]
        self.sub = session.declare_subscriber(Keys(run).coord, self._cb)

    def _cb(self, sample) -> None:
        raw = sample.payload.to_bytes()
        for body in (raw, raw[:-16]):   # (16 bytes of MAC follow in a run with a key)
            try:
                obj = msgpack.unpackb(body)
            except Exception:
                continue
            if isinstance(obj, list) and len(obj) == 6 and obj[1] == self._code:
                self.robots.add(obj[2])
                if len(self.robots) >= self.n:
                    self.all.set()
            return

    def close(self) -> None:
        self.sub.undeclare()


class AuctionWatcher:
    """A client session on a CLI run's hub that tells when the auction is on:
    it has seen the coordinator's Begin or an auctioneer's Batch on the run's
    ``all`` key (every agent has then fetched its config and said hello)."""

    def __init__(self, endpoint: str, run: str):
        import threading

        from protocol.codec import CODES
        from protocol.messages import Batch

        self.on = threading.Event()
        self._codes = {CODES[Begin], CODES[Batch]}
        self.session = open_client(endpoint, 30.0)
        self.sub = self.session.declare_subscriber(Keys(run).all, self._cb)

    def _cb(self, sample) -> None:
        # The run is authenticated (16 bytes of MAC follow the envelope): the
        # watcher has no key and only looks at the envelope's type code.
        raw = sample.payload.to_bytes()
        try:
            obj = msgpack.unpackb(raw[:-16])
        except Exception:
            return
        if isinstance(obj, list) and len(obj) == 6 and obj[1] in self._codes:
            self.on.set()

    def close(self) -> None:
        self.session.close()


CLI_MAP = ["--map", "random:60x60:0.1:mega:2", "--robots", "20", "--quiet"]


def start_cli_run(tmp_path: Path, run: str, extra: list[str] = ()):
    """`astc-swarm run` in its own session, 20 agents, caught mid-auction.
    -> (process, its stderr file, the agents' pids in robot order)."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    err = tmp_path / "stderr"
    proc = start_cli(["run", *CLI_MAP, "--paper", "--run-id", run, "--listen", endpoint, *extra],
                     err)
    watcher = None
    try:
        watcher = AuctionWatcher(endpoint, run)
        _, agents = wait_agents(proc, 20)
        assert watcher.on.wait(30), f"no auction traffic seen; stderr: {err.read_text()[-500:]}"
        time.sleep(0.3)  # well inside the auction (it lasts ~2 s here)
        assert proc.poll() is None, f"the run ended too soon ({proc.returncode})"
        # the agents of the forks, in robot order
        assert len(agents) == 20
        return proc, err, agents
    except BaseException:
        kill_group(proc.pid)
        proc.wait()
        raise
    finally:
        if watcher is not None:
            watcher.close()


KILL_ROBOT = 7


@pytest.mark.parametrize("how", ["fork", "exec"])
def test_the_launcher_and_its_agents_are_named(tmp_path, monkeypatch, how):
    """The CLI forks its launcher (it has one thread then); ASTC_LAUNCHER=exec
    starts a new Python instead.  Either way each robot's process is named
    for it, and the launcher too."""
    if how == "exec":
        monkeypatch.setenv("ASTC_LAUNCHER", "exec")
    proc, err, agents = start_cli_run(tmp_path, f"names-{how}")
    try:
        table = {p["pid"]: p for p in proc_table()}
        assert [table[a]["name"] for a in agents] == [f"astc-agent-{r}" for r in range(20)]
        launcher = table[table[agents[0]]["ppid"]]
        assert launcher["name"] == "astc-launcher"
        assert launcher["ppid"] == proc.pid
        assert ("agents.launcher" in launcher["cmd"]) == (how == "exec"), launcher["cmd"]
        # it holds none of the coordinator's files (its loop's, its hub's
        # sockets), which every agent forked from it would hold open too
        fds = sorted(int(fd) for fd in os.listdir(f"/proc/{launcher['pid']}/fd"))
        assert fds == [0, 1, 2], {fd: os.readlink(f"/proc/{launcher['pid']}/fd/{fd}")
                                  for fd in fds if fd > 2}
    finally:
        kill_group(proc.pid)
        proc.wait()


def test_an_unknown_launcher_mode_is_one_line_and_exit_2(tmp_path):
    p = subprocess.run([PY, "-m", "cli", "run", "--map", "office", "--quiet", "--out",
                        str(tmp_path / "o")], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "ASTC_LAUNCHER": "bogus"}, timeout=60)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines() == [
        "astc-swarm: error: ASTC_LAUNCHER='bogus': expected one of fork, exec"], p.stderr
    assert not (tmp_path / "o" / "plan.json").exists()


FORKABLE = "import sys; sys.path.insert(0, '.'); import coordinator.swarm as s; "


@pytest.mark.parametrize("code, env, want", [
    ("print(s._forkable())", {}, "True"),
    ("print(s._forkable())", {"ASTC_LAUNCHER": "exec"}, "False"),
    # a Zenoh runtime's threads would be gone in the fork
    ("import zenoh; from protocol.zenoh_bus import zenoh_config; "
     "z = zenoh.open(zenoh_config(mode='peer', listen=[])); print(s._forkable()); z.close()",
     {}, "False"),
    # so would another Python thread (and any lock it holds)
    ("import threading; e = threading.Event(); threading.Thread(target=e.wait).start(); "
     "print(s._forkable()); e.set()", {}, "False"),
])
def test_the_launcher_is_forked_only_where_that_is_safe(code, env, want):
    out = subprocess.run([PY, "-c", FORKABLE + code], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, **env}, timeout=60)
    assert out.stdout.split() == [want], out.stderr[-500:]


def test_killed_agent_is_dropped_and_the_run_completes(tmp_path):
    """SIGKILL of one agent mid-auction: the survivors re-auction its area and
    the plan covers everything, with the dead robot marked; nothing is left."""
    out = tmp_path / "out"
    proc, err, agents = start_cli_run(tmp_path, "kill-agent", ["--out", str(out)])
    pgid = proc.pid
    try:
        victim = agents[KILL_ROBOT]
        os.kill(victim, signal.SIGKILL)
        try:
            rc = proc.wait(timeout=90)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the run did not end within 90 s of an agent's death; "
                        f"stderr: {err.read_text()[-2000:]}")
        text = err.read_text()
        assert rc == 0, f"exit {rc}: {text}"
        assert "Traceback" not in text, text
        plan = json.loads((out / "plan.json").read_text())
        chk = check_plan(plan)
        assert chk.ok, chk.problems
        assert chk.metrics["coverage_rate"] == 1.0
        robots = plan["robots"]
        assert robots[KILL_ROBOT]["alive"] is False and robots[KILL_ROBOT]["path"] == []
        assert all(r["alive"] for r in robots if r["id"] != KILL_ROBOT)
        assert wait_group_gone(pgid, 10.0), f"left behind: {describe_group(pgid)}"
        assert not pid_alive(victim)
    finally:
        kill_group(pgid)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sigint_stops_everything(tmp_path):
    proc, err, agents = start_cli_run(tmp_path, "ctrl-c")
    pgid = proc.pid
    try:
        os.killpg(pgid, signal.SIGINT)  # what Ctrl-C in a terminal does
        try:
            rc = proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the CLI did not exit within 15 s of SIGINT; "
                        f"stderr: {err.read_text()[-2000:]}; group: {describe_group(pgid)}")
        text = err.read_text()
        assert rc == 130, f"exit code {rc} after SIGINT; stderr:\n{text}"
        lines = [ln for ln in text.splitlines() if ln.strip()]
        assert lines == ["astc-swarm: interrupted"], text
        assert wait_group_gone(pgid, 10.0), f"left behind: {describe_group(pgid)}"
        assert wait_pids_gone(agents, 1.0) == []
    finally:
        kill_group(pgid)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


_SLOW_BUILD = r"""
import os, signal, sys, threading
import coordinator.swarm as swarm
from cli.commands import main

real = swarm.build_plan

def slow(*args, **kw):
    os.kill(os.getpid(), signal.SIGINT)   # Ctrl-C, while the plan is being built
    threading.Event().wait(60)            # (a build that takes a minute)
    print("built", flush=True)
    return real(*args, **kw)

swarm.build_plan = slow
sys.exit(main(["run", "--map", "office", "--quiet", "--out", sys.argv[1]]))
"""


def test_ctrl_c_while_the_plan_is_built_is_not_held_up(tmp_path):
    """Building the plan from the reports can take a minute (--return's
    timed walks home); Ctrl-C then interrupts the run at once instead of
    waiting for it.  (A new user's trial: it ran on the coordinator's loop,
    whose signal handler had to wait for it.)"""
    root = Path(__file__).resolve().parent.parent
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_BUILD, str(tmp_path / "out")],
                            cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=180)
        assert proc.returncode == 130, (proc.returncode, err[-2000:])
        assert "built" not in out, "the interrupt waited for the plan to be built"
        assert [ln for ln in err.splitlines() if ln.strip()] == ["astc-swarm: interrupted"]
        assert not (tmp_path / "out" / "plan.json").exists()
        assert wait_group_gone(proc.pid, 10.0), f"left behind: {describe_group(proc.pid)}"
    finally:
        kill_group(proc.pid)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sigkilled_coordinator_leaves_no_process(tmp_path):
    """kill -9 of the coordinator alone (it is also the embedded hub), mid-
    auction: its launcher sees its stdin close and stops the agents."""
    proc, err, agents = start_cli_run(tmp_path, "kill-coord")
    pgid = proc.pid
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert wait_group_gone(pgid, 10.0), f"left behind: {describe_group(pgid)}"
        assert wait_pids_gone(agents, 0.5) == []
    finally:
        kill_group(pgid)


def test_sigkilled_coordinator_and_a_crashing_agent_leave_no_process(tmp_path):
    proc, err, agents = start_cli_run(tmp_path, "kill-coord-crash")
    pgid = proc.pid
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        time.sleep(0.2)
        try:
            os.kill(agents[0], signal.SIGKILL)  # one agent crashes while the launcher cleans up
        except ProcessLookupError:
            pass  # the launcher was quicker (a fast machine): nothing left to crash
        gone = wait_group_gone(pgid, 10.0)
        left = describe_group(pgid)
        text = err.read_text()
        assert gone, f"left behind 10 s later: {left}\nstderr: {text[-600:]}"
        assert "Traceback" not in text, text
    finally:
        kill_group(pgid)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
async def test_waiting_agent_obeys_signals(sig, tmp_path):
    import threading

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = "no-coordinator"
    router = await asyncio.to_thread(zenoh.open, zenoh_config(mode="router", listen=[endpoint]))
    up = threading.Event()
    procs = []
    try:
        live = router.liveliness().declare_subscriber(
            Keys(run).alive_any,
            lambda s: up.set() if s.kind == zenoh.SampleKind.PUT else None, history=True)
        procs.append(await start_hand_agent(endpoint, run, 0, tmp_path / "agent.err"))
        # its token is up: it has opened its session and now asks for the config
        assert await asyncio.to_thread(up.wait, 30), "the agent never came up"
        await asyncio.sleep(0.3)
        assert procs[0].returncode is None
        procs[0].send_signal(sig)
        codes = await reap(procs, 5.0)
        live.undeclare()
    finally:
        await reap(procs, 0.0)
        await asyncio.to_thread(router.close)
    assert codes[0] is not None, f"the agent still waits 5 s after {sig.name}"


async def test_agent_paused_past_its_lease_is_dropped_and_ignored():
    """An agent frozen mid-auction (SIGSTOP) with a short Zenoh lease is taken
    for dead once its token goes; the others finish without it; when it is
    let go (SIGCONT) it cannot change anything; no process is left."""
    gm, starts = setup("random:60x60:0.1:mega:2", 20, 0)
    victim_robot = 5
    task = asyncio.ensure_future(plan_over_zenoh(gm, starts, RunConfig(), SwarmOptions(
        lease_ms=1000, ready_timeout=15)))
    agents: list[int] = []
    try:
        agents = await forked_agents(task, len(starts))
        await asyncio.sleep(1.0)
        assert not task.done(), "the run ended before an agent could be stopped"
        os.kill(agents[victim_robot], signal.SIGSTOP)
        t_stop = time.monotonic()
        await asyncio.sleep(2.5)               # past the 1 s lease
        os.kill(agents[victim_robot], signal.SIGCONT)  # back, with stale state
        res = await asyncio.wait_for(task, 90)
        elapsed = time.monotonic() - t_stop
    finally:
        await cancel(task)
        for pid in agents:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
    print(f"plan {elapsed:.1f} s after SIGSTOP; dead {res.stats['dead']}; "
          f"recoveries {res.stats['recoveries']}")
    assert res.stats["dead"] == [victim_robot]
    chk = check_plan(res.plan)
    assert chk.ok, chk.problems
    assert res.plan["robots"][victim_robot]["alive"] is False
    left = await asyncio.to_thread(wait_pids_gone, agents, 2.0)
    assert left == [], f"agent processes left behind: {left}"


@contextlib.asynccontextmanager
async def hub_and_bus(run: str):
    """A router, one client session on it, and that session's bus (robot 0 of 2)."""
    from protocol.codec import Limits
    from protocol.zenoh_bus import ZenohBus

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    hub = await asyncio.to_thread(zenoh.open, zenoh_config(mode="router", listen=[endpoint]))
    session = None
    try:
        session = await asyncio.to_thread(open_client, endpoint)
        yield hub, session, ZenohBus(session, Keys(run), Limits(2, 100), asyncio.get_running_loop())
    finally:
        if session is not None:
            await asyncio.to_thread(session.close)
        await asyncio.to_thread(hub.close)


async def test_bus_drops_messages_queued_before_close(caplog):
    import threading

    async with hub_and_bus("closed-bus") as (hub, session, bus):
        keys = bus.keys
        seen: list[object] = []

        def deliver(sender, msg, epoch=0):  # like an agent: every message gets an answer
            seen.append(msg)
            bus.send(0, COORD, Hello(0, 1))

        bus.attach(0, deliver)
        arrived = threading.Event()
        probe = session.declare_subscriber(keys.inbox(0), lambda s: arrived.set())
        raw = encode(Begin((0, 1)), COORD)
        deadline = time.monotonic() + 10
        while not seen:  # the routes are up once a message got through
            assert time.monotonic() < deadline, "no message ever reached the bus"
            hub.put(keys.inbox(0), raw)
            await asyncio.sleep(0.05)
        assert bus.rejected == 0
        # Now a message arrives while the loop is busy, and the process closes
        # its bus and session before the loop gets to the queued message.
        arrived.clear()
        hub.put(keys.inbox(0), raw)
        assert arrived.wait(5)
        time.sleep(0.3)  # blocking on purpose: the bus's callback has queued its handle
        probe.undeclare()
        bus.close()
        session.close()
        caplog.clear()
        await asyncio.sleep(0.1)  # the loop runs what was queued
        errors = [r for r in caplog.records if r.levelname in ("ERROR", "CRITICAL")]
        assert errors == [], [r.getMessage() for r in errors]
        assert bus.rejected == 0, bus.reasons


async def _until(got: asyncio.Event, cond, what: str, poke=None) -> None:
    """Wait (on events, polled every 50 ms) until cond() holds, at most 10 s;
    ``poke()`` (a coroutine function) is awaited before each wait."""
    deadline = time.monotonic() + 10
    while not cond():
        assert time.monotonic() < deadline, what
        got.clear()
        if poke is not None:
            await poke()
        try:
            await asyncio.wait_for(got.wait(), 0.05)
        except asyncio.TimeoutError:
            pass


async def _listening(hub, bus):
    """Attach ``bus`` as robot 0 with a deliver that records what comes, and
    wait until a message from ``hub`` got through (the routes are up; a late
    copy of that Begin may still come).  -> (seen, until(cond, what),
    put(key, raw))."""
    seen: list[object] = []
    got = asyncio.Event()

    def deliver(sender, msg, epoch=0):
        seen.append(msg)
        got.set()

    bus.attach(0, deliver)

    async def until(cond, what):
        await _until(got, cond, what)

    async def put(key, raw):
        await asyncio.to_thread(hub.put, key, raw)

    begin = encode(Begin((0, 1)), COORD)
    await _until(got, lambda: seen, "no message ever reached the bus",
                 lambda: put(bus.keys.inbox(0), begin))
    return seen, until, put


async def test_a_batch_may_wait_for_the_next_message_or_the_tick():
    # Issue 17: an agent's bus lets a Batch wait (no wake-up of its loop)
    # while ``defer()`` says so; the next message that does wake it, or
    # ``drain()`` (the process's tick), takes it first.
    from protocol.messages import Award, Batch

    async with hub_and_bus("deferred-batches") as (hub, session, bus):
        keys = bus.keys
        may_wait = {"now": True}
        bus.defer = lambda raw: may_wait["now"]
        seen, until, put = await _listening(hub, bus)

        def batches():   # (late copies of the Begins above may still come: not counted)
            return [m.awards[0].k for m in seen if type(m) is Batch]

        def batch(k):
            return encode(Batch((Award(k, 3, 1, 5, -1, 0, (), 1),)), 1)

        marker = encode(Exit("marker"), COORD)
        await put(keys.all, batch(1))
        await until(lambda: len(bus._deferred) == 1, "the batch did not arrive")
        for _ in range(20):
            await asyncio.sleep(0)   # the loop is free: nothing was queued for it
        assert batches() == []
        await put(keys.inbox(0), marker)   # the next message takes it first
        await until(lambda: any(type(m) is Exit for m in seen), "the next message did not come")
        kinds = [type(m).__name__ for m in seen if type(m) is not Begin]
        assert kinds == ["Batch", "Exit"] and batches() == [1]
        assert not bus._deferred
        await put(keys.all, batch(2))
        await until(lambda: len(bus._deferred) == 1, "the second batch did not arrive")
        assert batches() == [1]
        bus.drain()   # the tick takes it
        assert batches() == [1, 2]
        may_wait["now"] = False   # (a message of the agent waits for entries)
        await put(keys.all, batch(3))
        await until(lambda: batches() == [1, 2, 3], "a batch that may not wait did not wake the loop")
        assert not bus._deferred
        assert bus.rejected == 0, bus.reasons
        bus.close()


async def test_a_message_to_me_may_wait_for_the_next_one():
    # Issue 17: a message to this process alone waits too while
    # ``defer_own`` says so (the leader's results of a round, until the
    # last): the next one it does not defer takes it first.
    from protocol.messages import Result

    async with hub_and_bus("deferred-results") as (hub, session, bus):
        inbox = bus.keys.inbox(0)
        seen, until, put = await _listening(hub, bus)
        bus.defer_own = lambda raw: peek_result(raw) == (4, 2, 1)

        def results():
            return [m.r for m in seen if type(m) is Result]

        await put(inbox, encode(Result(4, 2, 1, ()), 1))
        await until(lambda: len(bus._deferred) == 1, "the result did not arrive")
        for _ in range(20):
            await asyncio.sleep(0)   # the loop is free: nothing was queued for it
        assert results() == []
        await put(inbox, encode(Result(4, 3, 1, ()), 1))   # one that may not wait wakes the loop
        await until(lambda: len(results()) == 2, "the next result did not wake the loop")
        assert results() == [2, 3] and not bus._deferred
        assert bus.rejected == 0, bus.reasons
        bus.close()


# ------------------------------------------------------------ 6. agents started by hand

async def test_agents_started_by_hand(tmp_path):
    gm, starts = setup("office")  # its 4 default robots
    n = len(starts)
    cfg = RunConfig()
    ref = plan_in_process(gm, starts, cfg).plan
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = "by-hand"
    task = asyncio.ensure_future(zrun(gm, starts, cfg, SwarmOptions(
        spawn=False, run_id=run, listen=[endpoint])))
    procs = []
    try:
        for i in range(n):
            procs.append(await start_hand_agent(endpoint, run, i, tmp_path / f"agent{i}.err"))
        res = await task
        codes = await reap(procs, 15.0)
    finally:
        await cancel(task)
        await reap(procs, 0.0)
    errs = {i: (tmp_path / f"agent{i}.err").read_text() for i in range(n)}
    assert codes == {i: 0 for i in range(n)}, (codes, errs)
    assert_same_plan(res.plan, ref)
    assert res.stats["pids"] == {i: p.pid for i, p in enumerate(procs)}


# --------------------------------------------- 7. an agent that never answers, bounded

async def test_missing_agent_is_left_out_within_bounded_time(tmp_path):
    """One of three robots never comes: after the ready timeout the run goes
    on without it, covers everything and marks it dead."""
    gm, starts = setup("office", 3, 6)
    n = len(starts)
    missing = n - 1
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = "one-missing"
    procs = []
    t0 = time.monotonic()
    task = asyncio.ensure_future(plan_over_zenoh(gm, starts, RunConfig(), SwarmOptions(
        spawn=False, run_id=run, listen=[endpoint], ready_timeout=5)))
    try:
        for i in range(n - 1):
            procs.append(await start_hand_agent(endpoint, run, i, tmp_path / f"agent{i}.err"))
        res = await asyncio.wait_for(task, 30)
        elapsed = time.monotonic() - t0
        codes = await reap(procs, 10.0)
    finally:
        await cancel(task)
        await reap(procs, 0.0)
    assert res.stats["dead"] == [missing]
    assert res.plan["robots"][missing]["alive"] is False
    chk = check_plan(res.plan)
    assert chk.ok and chk.metrics["coverage_rate"] == 1.0, chk.problems
    assert elapsed < 20, f"plan_over_zenoh took {elapsed:.1f} s with ready_timeout=5"
    errs = {i: (tmp_path / f"agent{i}.err").read_text() for i in range(n - 1)}
    assert codes == {i: 0 for i in range(n - 1)}, (codes, errs)


async def test_an_agent_leaves_when_the_coordinator_is_gone_by_the_time_it_subscribed(tmp_path):
    """A coordinator that served the config but whose liveliness token had
    already gone when the agent subscribed to it: no DELETE will ever reach
    the agent, so it must ask, and leave (not wait out its start timeout)."""
    from protocol.runspec import RunSpec, encode_spec

    gm = load_map("office")
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = "coord-gone-early"
    keys = Keys(run)
    spec = encode_spec(RunSpec(run=run, map_name=gm.name, grid=tuple(gm.grid_strings()),
                               starts=tuple(gm.default_starts), auctioneer="round-robin",
                               max_iter=100, batch=64))
    router = await asyncio.to_thread(zenoh.open, zenoh_config(mode="router", listen=[endpoint]))
    served = []
    agent = None
    try:
        def answer(query):
            served.append(1)
            query.reply(keys.config, spec)

        # the coordinator's ghost: its config queryable, but no token any more
        queryable = router.declare_queryable(keys.config, answer)
        agent = await start_hand_agent(endpoint, run, 0, tmp_path / "agent.err")
        codes = await reap([agent], 40.0)   # (it would wait 60 s for a Begin)
        queryable.undeclare()
    finally:
        if agent is not None:
            await reap([agent], 0.0)
        await asyncio.to_thread(router.close)
    err = (tmp_path / "agent.err").read_text()
    assert served, f"the agent never asked for the config: {err}"
    assert codes == {0: 0}, err
    assert "Traceback" not in err, err


async def test_hand_agents_leave_when_the_coordinator_is_killed(tmp_path):
    """No exit message at all: the agents only see the coordinator's liveliness
    token vanish (the hub is an external router that stays up)."""
    gm = load_map("office")
    n = len(gm.default_starts)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = "coord-killed"
    router = await asyncio.to_thread(zenoh.open, zenoh_config(mode="router", listen=[endpoint]))
    procs = []
    coord = None
    try:
        coord = start_cli(["run", "--map", "office", "--no-spawn", "--run-id", run,
                           "--connect", endpoint, "--quiet"], tmp_path / "coord.err")
        # all but one robot: the coordinator keeps waiting for the last hello
        hellos = HelloWatcher(router, run, n - 1)
        for i in range(n - 1):
            procs.append(await start_hand_agent(endpoint, run, i, tmp_path / f"agent{i}.err"))
        # they start, fetch the config, say hello (on a slow machine this takes a while)
        heard = await asyncio.to_thread(hellos.all.wait, 60)
        hellos.close()
        assert heard, f"hellos heard only from {sorted(hellos.robots)}"
        assert coord.poll() is None, (tmp_path / "coord.err").read_text()
        assert all(p.returncode is None for p in procs), "an agent left before the coordinator died"
        os.kill(coord.pid, signal.SIGKILL)
        await asyncio.to_thread(coord.wait)
        codes = await reap(procs, 30.0)
    finally:
        if coord is not None:
            kill_group(coord.pid)
            if coord.poll() is None:
                coord.kill()
                coord.wait()
        await reap(procs, 0.0)
        await asyncio.to_thread(router.close)
    errs = {i: (tmp_path / f"agent{i}.err").read_text() for i in range(n - 1)}
    assert None not in codes.values(), f"agents still running 30 s after the coordinator died: {errs}"
    assert codes == {i: 0 for i in range(n - 1)}, (codes, errs)


async def test_half_the_agents_killed_at_random_moments():
    """SIGKILL of half the agents, one by one at random moments of the run:
    the survivors still cover everything; the dead are marked."""
    import random as _random

    gm, starts = setup("random:60x60:0.1:mega:2", 12, 3)
    rng = _random.Random(7)
    victims = sorted(rng.sample(range(len(starts)), len(starts) // 2))
    task = asyncio.ensure_future(plan_over_zenoh(gm, starts, RunConfig(), SwarmOptions(
        ready_timeout=15)))
    agents: list[int] = []
    try:
        agents = await forked_agents(task, len(starts))
        for r in victims:
            await asyncio.sleep(rng.uniform(0.0, 0.4))
            os.kill(agents[r], signal.SIGKILL)
        res = await asyncio.wait_for(task, 120)
    finally:
        await cancel(task)
    chk = check_plan(res.plan)
    assert chk.ok and chk.metrics["coverage_rate"] == 1.0, chk.problems
    dead = set(res.stats["dead"])
    # a victim killed after it reported may still be in the plan; none alive is dead
    assert dead <= set(victims)
    for r in res.plan["robots"]:
        assert r["alive"] == (r["id"] not in dead)
    left = await asyncio.to_thread(wait_pids_gone, agents, 2.0)
    assert left == []


# --------------------------------------------- message faults on the real transport

async def test_duplicated_and_delayed_messages_over_zenoh_change_nothing(monkeypatch):
    """Every agent wraps its Zenoh bus in a seeded FaultyBus that doubles 20 %
    of what it sends and delays everything by up to 3 ms (so messages overtake
    each other): the plan is the fault-free one, with no recovery needed."""
    gm, starts = setup("office", 6, 3)
    cfg = RunConfig(improve=True)
    ref = plan_in_process(gm, starts, cfg).plan
    monkeypatch.setenv("ASTC_FAULTS", "dup=0.2,jitter=0.003,seed=5")
    res = await zrun(gm, starts, cfg)
    assert res.stats["recoveries"] == []
    assert_same_plan(res.plan, ref)


async def test_lost_messages_over_zenoh_still_give_a_complete_plan(monkeypatch):
    """5 % of every agent's messages are lost: stalls are noticed and the run
    resumes from the log (a new epoch); the plan is complete, nobody dropped."""
    gm, starts = setup("living-room", None, 0)
    monkeypatch.setenv("ASTC_FAULTS", "loss=0.05,seed=3")
    res = await asyncio.wait_for(plan_over_zenoh(gm, starts, RunConfig(), SwarmOptions(
        stall_timeout=0.5)), 180)
    chk = check_plan(res.plan)
    assert chk.ok and chk.metrics["coverage_rate"] == 1.0, chk.problems
    assert res.stats["dead"] == []
    assert res.stats["recoveries"], "with 5 % loss some message should have been lost"


def test_which_broadcasts_may_wait():
    # Issue 17: the agent's predicate for its bus (agents.process): a
    # Batch, or a Round whose auctioneers do not include me, may wait; a
    # Round naming me, any other broadcast, or anything while a message of
    # mine waits for entries, may not.  The peeks read authenticated
    # envelopes too, and garbage is never deferred.
    from types import SimpleNamespace

    from agents.process import broadcast_may_wait
    from protocol.codec import peek_auctioneers
    from protocol.messages import Award, Batch, Round

    idle, waiting = SimpleNamespace(held=[]), SimpleNamespace(held=["a Turn"])
    award = Award(5, 3, 1, 5, -1, 0, (), 1)
    for key in (None, b"k" * 32):
        batch = encode(Batch((award,)), 1, 0, key)
        rnd = encode(Round(4, 2, (1, 3, 7), (award,)), 0, 0, key, 9)
        assert peek_auctioneers(rnd) == [1, 3, 7]
        assert broadcast_may_wait(batch, idle, 2)
        assert broadcast_may_wait(rnd, idle, 2)
        assert not broadcast_may_wait(rnd, idle, 3)
        assert not broadcast_may_wait(batch, waiting, 2)
        assert not broadcast_may_wait(rnd, waiting, 2)
        assert not broadcast_may_wait(encode(Done(4, ()), 0, 0, key), idle, 2)
        assert not broadcast_may_wait(encode(Begin((0, 1)), COORD, 0, key), idle, 2)
    assert not broadcast_may_wait(b"\x96\x03", idle, 2)
    assert not broadcast_may_wait(rnd[:12], idle, 2)   # (cut short: no auctioneers read)
    assert peek_auctioneers(b"junk") is None


def test_which_results_may_wait():
    # Issue 17: the leader's predicate for its own inbox (agents.process):
    # the results of the round it leads wait until the last of its other
    # auctioneers' has come, counted on arrival; results of another round or
    # from outside the round, and garbage, never wait.
    from types import SimpleNamespace

    from agents.process import ResultsMayWait
    from agents.rounds import RoundInProgress
    from protocol.messages import Award, Result

    for key in (None, b"k" * 32):
        def res(k, r, who, award=()):
            return encode(Result(k, r, who, award), who, 0, key)

        leader = SimpleNamespace(held=[], round=RoundInProgress(4, 2, (0, 1, 3, 7)))
        wait = ResultsMayWait(0)
        assert peek_result(res(4, 2, 3)) == (4, 2, 3)
        assert wait(res(4, 2, 1), leader)
        assert wait(res(4, 2, 1), leader)          # a copy: still two to come
        assert not wait(res(4, 2, 5), leader)      # not an auctioneer of the round
        assert not wait(res(4, 1, 3), leader)      # another round
        award = (Award(5, 9, 3, 7, -1, 0, (), 3),)
        assert wait(res(4, 2, 3, award), leader)
        assert not wait(res(4, 2, 7), leader)      # the last of the others: it wakes me
        assert not wait(res(4, 2, 7), leader)
        # the next round counts afresh; I am not one of its auctioneers here
        leader.round = RoundInProgress(6, 3, (1, 3))
        assert wait(res(6, 3, 3), leader)
        assert not wait(res(6, 3, 1), leader)
        # a message of mine held for entries changes nothing: results bring
        # none, and each is counted, so the last still wakes me (review)
        leader.held = ["an Announce"]
        leader.round = RoundInProgress(8, 4, (1, 3, 7))
        assert wait(res(8, 4, 1), leader)
        leader.held = []
        assert wait(res(8, 4, 3), leader)
        assert not ResultsMayWait(0)(res(4, 2, 1), SimpleNamespace(held=[], round=None))
        assert not wait(encode(Begin((0, 1)), COORD, 0, key), leader)
        assert not wait(b"\x96\x03", leader) and not wait(res(8, 4, 7)[:9], leader)
        assert not wait(res(8, 4, 7), leader)
    assert peek_result(b"junk") is None
