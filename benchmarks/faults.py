"""Fault injection, counted (issue 4): each fault, how many runs, how many
complete plans.

    python benchmarks/faults.py            # the README table
    python benchmarks/faults.py --runs 2   # quicker

Real processes over Zenoh on loopback for kills, pauses, floods, forged bids
and side-by-side runs; the deterministic simulation (the sim package) for
message loss, duplication and reordering, where a seed fixes everything.  A
plan is complete when the checker passes it and it covers every free cell
reachable from the surviving robots.
"""
from __future__ import annotations

import argparse
import asyncio
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import msgpack  # noqa: E402
import zenoh  # noqa: E402

from coordinator.inprocess import make_agents  # noqa: E402
from coordinator.plan import RunConfig, build_plan  # noqa: E402
from coordinator.planner import plan_in_process  # noqa: E402
from coordinator.swarm import SwarmOptions, free_port, plan_over_zenoh  # noqa: E402
from protocol.codec import CODES, Limits  # noqa: E402
from protocol.keys import Keys  # noqa: E402
from protocol.messages import PROTOCOL_VERSION, Bid  # noqa: E402
from protocol.zenoh_bus import zenoh_config  # noqa: E402
from sim import Faults, Simulation  # noqa: E402
from stc.checker import check_plan  # noqa: E402
from stc.graph import build_graph  # noqa: E402
from stc.maps import load_map, random_starts  # noqa: E402
from stc.roots import assign_roots  # noqa: E402

MAP = "random:40x40:0.1:mega:4"


def complete(plan: dict) -> bool:
    chk = check_plan(plan)
    return chk.ok and chk.metrics["coverage_rate"] == 1.0


async def swarm_with(n: int, seed: int, act, **opt) -> dict:
    """One real run; ``act(pids, loop)`` injects the fault once it begins."""
    gm = load_map(MAP)
    starts = random_starts(gm, n, seed)
    loop = asyncio.get_running_loop()
    opts = SwarmOptions(on_begin=lambda pids: loop.call_soon(act, pids), **opt)
    res = await asyncio.wait_for(plan_over_zenoh(gm, starts, RunConfig(), opts), 180)
    return res.plan


def later(delay: float, fn) -> None:
    threading.Timer(delay, fn).start()


def kill_one(rng):
    def act(pids):
        r = rng.randrange(len(pids))
        later(rng.uniform(0.0, 0.5), lambda: _signal(pids[r], signal.SIGKILL))
    return act


def kill_half(rng):
    def act(pids):
        for r in rng.sample(sorted(pids), len(pids) // 2):
            later(rng.uniform(0.0, 0.8), lambda r=r: _signal(pids[r], signal.SIGKILL))
    return act


def stop_past_lease(rng):
    def act(pids):
        r = rng.randrange(len(pids))
        t = rng.uniform(0.0, 0.3)
        later(t, lambda: _signal(pids[r], signal.SIGSTOP))
        later(t + 2.5, lambda: _signal(pids[r], signal.SIGCONT))
    return act


def _signal(pid: int, sig) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


def flood(endpoint: str, run: str, n: int, stop: threading.Event, forged: bool) -> None:
    s = zenoh.open(zenoh_config(mode="client", connect=[endpoint], connect_timeout_ms=20000))
    try:
        keys = Keys(run)
        rng = random.Random(1)
        while not stop.is_set():
            for r in range(n):
                if forged:
                    body = Bid(rng.randrange(300), r, rng.randrange(300), True, 1, -1)
                    raw = msgpack.packb((PROTOCOL_VERSION, CODES[Bid], r, 0, 0, body)) + bytes(16)
                else:
                    raw = rng.randbytes(rng.randrange(1, 400))
                s.put(keys.inbox(r), raw)
                s.put(keys.all, raw)
            time.sleep(0.002)
    finally:
        s.close()


async def flooded(seed: int, forged: bool) -> dict:
    gm = load_map(MAP)
    starts = random_starts(gm, 8, seed)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = f"flood-{seed}-{int(forged)}"
    stop = threading.Event()
    th = threading.Thread(target=flood, args=(endpoint, run, 8, stop, forged))
    task = asyncio.ensure_future(plan_over_zenoh(gm, starts, RunConfig(), SwarmOptions(
        listen=[endpoint], run_id=run)))
    await asyncio.sleep(0.3)
    th.start()
    try:
        res = await asyncio.wait_for(task, 180)
    finally:
        stop.set()
        await asyncio.to_thread(th.join)
    ref = plan_in_process(gm, starts, RunConfig()).plan
    return res.plan if res.plan["robots"] == ref["robots"] else {"format": "differs"}


async def side_by_side(seed: int) -> dict:
    gm = load_map(MAP)
    a, b = random_starts(gm, 6, seed), random_starts(gm, 6, seed + 1)
    ra, rb = await asyncio.gather(plan_over_zenoh(gm, a, RunConfig(), SwarmOptions()),
                                  plan_over_zenoh(gm, b, RunConfig(), SwarmOptions()))
    ok = (ra.plan["robots"] == plan_in_process(gm, a, RunConfig()).plan["robots"]
          and rb.plan["robots"] == plan_in_process(gm, b, RunConfig()).plan["robots"])
    return ra.plan if ok else {"format": "differs"}


def coordinator_killed(seed: int) -> bool:
    """SIGKILL of `astc-swarm run` mid-auction: every process of its group is
    gone within 10 s."""
    p = subprocess.Popen([sys.executable, "-m", "cli", "run", "--map", MAP,
                          "--robots", "12", "--seed", str(seed), "--quiet"], cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    time.sleep(2.0)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    os.killpg(p.pid, signal.SIGKILL)
    return False


def simulated(seed: int, faults: Faults, same_as_fault_free: bool) -> bool:
    gm = load_map("living-room")
    starts = random_starts(gm, 4, seed)
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    mk = lambda: make_agents(g, roots, auctioneer="round-robin",  # noqa: E731
                             max_iter=int(0.375 * gm.free.sum()), shared_view=False, improve=True)
    res = Simulation(mk(), faults, seed, wire=Limits(4, g.size)).run()
    if not res.finished:
        return False
    alive = [r in res.reports for r in range(4)]
    plan = build_plan(gm, g, starts, res.reports, alive, RunConfig(), 0, auctions=0, messages=0,
                      runtime_s=0.0).plan
    if not complete(plan):
        return False
    if same_as_fault_free:
        ref = Simulation(mk(), Faults(), seed, wire=Limits(4, g.size)).run()
        return {r: (m.edges, m.path) for r, m in res.reports.items()} == \
            {r: (m.edges, m.path) for r, m in ref.reports.items()}
    return True


async def main_async(runs: int, sims: int) -> list[tuple[str, int, int]]:
    rows = []

    async def real(name, make_plan):
        ok = 0
        for i in range(runs):
            try:
                plan = await make_plan(i)
                ok += plan.get("format") == "astc-plan/1" and complete(plan)
            except Exception as e:  # a failed run counts as not complete
                print(f"{name} run {i}: {type(e).__name__}: {e}", file=sys.stderr)
        rows.append((name, runs, ok))
        print(f"done: {name}", file=sys.stderr)

    await real("SIGKILL of 1 agent at a random moment (12 agents)",
               lambda i: swarm_with(12, i, kill_one(random.Random(i))))
    await real("SIGKILL of half the agents at random moments (12 agents)",
               lambda i: swarm_with(12, i, kill_half(random.Random(i))))
    await real("SIGSTOP past the lease (1 s), then SIGCONT (12 agents)",
               lambda i: swarm_with(12, i, stop_past_lease(random.Random(i)), lease_ms=1000))
    await real("garbage flood on the run's keys (8 agents; plan = fault-free)",
               lambda i: flooded(i, forged=False))
    await real("forged bids claiming every robot (8 agents; plan = fault-free)",
               lambda i: flooded(i, forged=True))
    await real("two runs side by side (6 agents each; plans = fault-free)", side_by_side)
    ok = sum(coordinator_killed(i) for i in range(runs))
    rows.append(("SIGKILL of the coordinator (12 agents): no process left within 10 s", runs, ok))
    for name, f, same in [
        ("simulated: 10% message loss", lambda r: Faults(loss=0.1), False),
        ("simulated: 30% duplication + reordering (plan = fault-free)",
         lambda r: Faults(dup=0.3, jitter=0.003), True),
        ("simulated: 5% loss + 1 kill + 1 pause past the lease",
         lambda r: Faults(loss=0.05, kills=[(r.uniform(0, 0.1), 1)],
                          pauses=[(r.uniform(0, 0.1), 2.5, 2)]), False)]:
        ok = sum(simulated(s, f(random.Random(s)), same) for s in range(sims))
        rows.append((name, sims, ok))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="real-process runs per fault")
    ap.add_argument("--sims", type=int, default=100, help="simulated runs per fault")
    a = ap.parse_args()
    rows = asyncio.run(main_async(a.runs, a.sims))
    print("| fault | runs | complete plans |")
    print("|---|---|---|")
    for name, n, ok in rows:
        print(f"| {name} | {n} | {ok} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
