"""What one message costs the process that receives it (issue 17): the CPU a
subscriber spends per message, with the agents' Zenoh config and runtime.

    python benchmarks/receive_cost.py               # 3 subscribers, 2000 messages (~20 s)
    python benchmarks/receive_cost.py --subs 6 --messages 4000

A router (as the coordinator's), one publisher and ``--subs`` subscriber
processes, each its own Python; the publisher sends 600-byte messages (a
Round with its awards is about that) every 2 ms.  Two ways to hand a message
to the code, each in its own run:

- ``loop``: as the agents do (protocol.zenoh_bus): the Zenoh callback copies
  the payload and hands it to the asyncio loop (``call_soon_threadsafe``);
- ``direct``: the work done in the Zenoh callback itself (no second thread
  woken; not what the agents do: an agent's state belongs to its loop).

It prints each subscriber's CPU (user + system, getrusage) per message and
its voluntary context switches per message.  With 100 agent processes every
broadcast costs this 100 times: why NewYork1 over Zenoh is CPU-bound on 2
cores (README, "Planning at network speed").
"""
from __future__ import annotations

import argparse
import asyncio
import os
import resource
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

KEY = "astc-bench/receive-cost"


def _config(mode: str, endpoint: str, listen: bool):
    from protocol.zenoh_bus import zenoh_config
    if listen:
        return zenoh_config(mode=mode, listen=[endpoint])
    return zenoh_config(mode=mode, connect=[endpoint], connect_timeout_ms=5000)


def router(endpoint: str) -> None:
    import zenoh
    s = zenoh.open(_config("router", endpoint, True))
    try:
        sys.stdin.read()   # until the parent closes our stdin
    finally:
        s.close()


def publisher(endpoint: str, n: int) -> None:
    import zenoh
    s = zenoh.open(_config("client", endpoint, False))
    try:
        pub = s.declare_publisher(KEY, express=True)
        # wait until every subscriber is matched: a put before that is lost
        deadline = time.monotonic() + 20
        while pub.matching_status.matching is False and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)   # (matching says one is there; give the others their routes)
        payload = os.urandom(600)
        for _ in range(n):
            pub.put(payload)
            time.sleep(0.002)
        for _ in range(20):   # the end mark, repeated: one may be lost to nobody
            pub.put(b"END")
            time.sleep(0.05)
    finally:
        s.close()


def subscriber(endpoint: str, how: str) -> None:
    import zenoh
    from protocol.zenoh_bus import use_one_thread_runtime
    use_one_thread_runtime()

    async def main() -> None:
        loop = asyncio.get_running_loop()
        done = asyncio.Event()
        count = [0]

        def handle(raw: bytes) -> None:
            if raw == b"END":
                done.set()
                return
            count[0] += 1

        s = zenoh.open(_config("client", endpoint, False))
        try:
            if how == "loop":
                def cb(sample) -> None:
                    loop.call_soon_threadsafe(handle, sample.payload.to_bytes())
            else:
                lock = threading.Lock()

                def cb(sample) -> None:
                    raw = sample.payload.to_bytes()
                    if raw == b"END":
                        loop.call_soon_threadsafe(done.set)
                        return
                    with lock:
                        count[0] += 1
            sub = s.declare_subscriber(KEY, cb)
            print("ready", flush=True)
            r0 = resource.getrusage(resource.RUSAGE_SELF)
            await done.wait()
            r1 = resource.getrusage(resource.RUSAGE_SELF)
            sub.undeclare()
            n = max(count[0], 1)
            cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
            print(f"{count[0]} {cpu / n * 1e6:.1f} {(r1.ru_nvcsw - r0.ru_nvcsw) / n:.2f}", flush=True)
        finally:
            s.close()

    asyncio.run(main())


def run(how: str, subs: int, n: int, port: int) -> list[tuple[int, float, float]]:
    endpoint = f"tcp/127.0.0.1:{port}"
    me = [sys.executable, __file__]
    r = subprocess.Popen(me + ["--role", "router", "--endpoint", endpoint],
                         stdin=subprocess.PIPE, text=True)
    procs = []
    try:
        time.sleep(0.5)
        procs = [subprocess.Popen(me + ["--role", "sub", "--how", how, "--endpoint", endpoint],
                                  stdout=subprocess.PIPE, text=True) for _ in range(subs)]
        for p in procs:
            assert p.stdout.readline().strip() == "ready"
        subprocess.run(me + ["--role", "pub", "--endpoint", endpoint, "--messages", str(n)],
                       check=True, timeout=600)
        out = []
        for p in procs:
            got, cpu, csw = p.stdout.readline().split()
            p.wait(timeout=30)
            out.append((int(got), float(cpu), float(csw)))
        return out
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        r.stdin.close()
        r.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--role", default="main", choices=("main", "router", "pub", "sub"))
    ap.add_argument("--how", default="loop", choices=("loop", "direct"))
    ap.add_argument("--endpoint", default="")
    ap.add_argument("--subs", type=int, default=3)
    ap.add_argument("--messages", type=int, default=2000)
    ap.add_argument("--port", type=int, default=17461)
    a = ap.parse_args()
    if a.role == "router":
        return router(a.endpoint)
    if a.role == "pub":
        return publisher(a.endpoint, a.messages)
    if a.role == "sub":
        return subscriber(a.endpoint, a.how)
    print(f"{a.subs} subscribers, {a.messages} messages of 600 bytes every 2 ms, "
          f"{os.cpu_count()} cores\n")
    print("| handed over | messages received (each subscriber) | CPU per message, us (median) "
          "| voluntary context switches per message |")
    print("|---|---|---|---|")
    for how in ("loop", "direct"):
        got = run(how, a.subs, a.messages, a.port)
        print(f"| {how} | {', '.join(str(g[0]) for g in got)} | "
              f"{statistics.median(g[1] for g in got):.1f} | "
              f"{statistics.median(g[2] for g in got):.2f} |", flush=True)


if __name__ == "__main__":
    main()
