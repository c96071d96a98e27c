"""Benchmark of the Zenoh swarm (issue 3): round latency, messages, wall time.

    python benchmarks/swarm.py            # the three README cases
    python benchmarks/swarm.py --quick    # office only

For each case it runs ``astc-swarm run --paper`` (the paper's auction alone)
as a user would (a fresh process, agent start-up included) and reports the
end-to-end wall time, then runs it once more with every process tracing its
sends and receives (``ASTC_TRACE``) to measure:

* auction round: from the auctioneer's first announcement to the last bid
  it receives (auctions that need no other bidder take no messages at all
  and are counted apart);
* hop: one message from ``put`` to the receiver's handler;
* auction period: the auction phase's wall time divided by the auctions
  (turn hand-over, bidding and all processing).

The last columns are the end-to-end wall time of the default ``astc-swarm
run`` (the auction in concurrent rounds, then the improvement phase), and
the critical path in hops (plan.json's ``metrics.critical_path_hops``: the
longest chain of messages each sent after the one before arrived) with the
message count, for ``--paper`` (one auction at a time) and the default.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CASES = [
    ("office, 6 robots", ["--map", "office", "--robots", "6", "--seed", "1"]),
    ("64x64, 20 robots", ["--map", "random:64x64:0:mega:1", "--robots", "20", "--seed", "1"]),
    ("100x100, 60 robots, 1612 blocked",
     ["--map", "random:100x100:1612:mega:1", "--robots", "60", "--seed", "1"]),
]


def run_cli(args: list[str], out: Path, env: dict | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cli", "run", *args, "--quiet",
                    "--out", str(out)], cwd=ROOT, check=True, env=env)
    return time.perf_counter() - t0


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def analyse(trace_prefix: str) -> dict:
    ev = []
    for f in glob.glob(trace_prefix + ".*"):
        robot = int(f.rsplit(".", 1)[1])
        for e in json.load(open(f)):
            if e[1] in ("send", "recv"):
                ev.append((e[0], robot, e[1], e[2], e[3], e[4]))
    ev.sort()
    sends, hops = {}, []
    announce_at: dict[int, float] = {}
    last_bid: dict[int, float] = {}
    for t, robot, kind, typ, k, peer in ev:
        if kind == "send":
            sends[(typ, k, peer)] = t
            if typ == "Announce":
                announce_at.setdefault(k, t)
        else:
            t0 = sends.pop((typ, k, robot), None)
            if t0 is not None and typ != "Batch":
                hops.append((t - t0) * 1e3)
            if typ == "Bid":
                last_bid[k] = t
    rounds = [(last_bid[k] - announce_at[k]) * 1e3 for k in announce_at if k in last_bid]
    begin = min(t for t, _, kind, typ, _, _ in ev if kind == "recv" and typ == "Begin")
    done = min(t for t, _, kind, typ, _, _ in ev if kind == "send" and typ == "Done")
    return {"rounds": rounds, "hops": hops, "auction_s": done - begin}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the first case")
    opts = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in CASES[:1] if opts.quick else CASES:
            out = Path(tmp) / "plain"
            wall = run_cli(args + ["--paper"], out)
            plan = json.loads((out / "plan.json").read_text())
            m = plan["metrics"]
            prefix = os.path.join(tmp, "trace")
            for f in glob.glob(prefix + ".*"):
                os.remove(f)
            env = dict(os.environ, ASTC_TRACE=prefix)
            traced = Path(tmp) / "traced"
            run_cli(args + ["--paper"], traced, env)
            tplan = json.loads((traced / "plan.json").read_text())
            assert tplan["robots"] == plan["robots"], "traced run differs"
            a = analyse(prefix)
            wall_improved = run_cli(args, Path(tmp) / "improved")
            mi = json.loads((Path(tmp) / "improved" / "plan.json").read_text())["metrics"]
            rows.append((name, len(plan["robots"]), m, wall, a, wall_improved, mi))
            print(f"done: {name}", file=sys.stderr)
    print("| case | robots | auctions | messages | messages/auction | auctions with bidders "
          "| round median (ms) | round p99 (ms) | hop median (ms) | hop p99 (ms) "
          "| auction period (ms) | wall, end to end (s) | wall with the improvement (s) "
          "| critical path, --paper (hops / messages) | critical path, default (hops / messages) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, n, m, wall, a, wall_improved, mi in rows:
        r, h = a["rounds"], a["hops"]
        period = a["auction_s"] * 1e3 / max(1, m["auctions"])
        print(f"| {name} | {n} | {m['auctions']} | {m['messages']} | "
              f"{m['messages'] / max(1, m['auctions']):.2f} | {len(r)} | "
              f"{statistics.median(r) if r else float('nan'):.2f} | {pct(r, 0.99):.2f} | "
              f"{statistics.median(h):.2f} | {pct(h, 0.99):.2f} | {period:.2f} | {wall:.1f} | "
              f"{wall_improved:.1f} | {m.get('critical_path_hops', '?')} / {m['messages']} | "
              f"{mi.get('critical_path_hops', '?')} / {mi['messages']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
