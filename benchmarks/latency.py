"""Planning at network speed (issue 17): what latency costs, the critical
path, NewYork1 over 100 agent processes, and the start-up, each as runs side
by side on this machine.

    python benchmarks/latency.py                 # everything (~10 minutes on 2 cores)
    python benchmarks/latency.py --skip-newyork  # without NewYork1
    python benchmarks/latency.py --old DIR       # also the start-up of the code in DIR
                                                 # (e.g. a git worktree of an older commit)
    python benchmarks/latency.py --only startup --old DIR --repeat 8   # one part alone
    python benchmarks/latency.py --only chains --old DIR   # the improvement phase's quotes

1. 100x100/60/1612 over Zenoh (60 agent processes), the default mode
   (auctions in rounds) and ``--auctions sequential``, each without and with
   ``ASTC_FAULTS=delay=0.005`` (5 ms more on every message an agent sends),
   alternated ``--repeat`` times: the planner's runtime (plan.json) and the
   ratio with/without delay.
2. The critical path in hops (plan.json's metrics.critical_path_hops: the
   longest chain of messages each sent after the one before arrived), in one
   process, rounds against one auction at a time.
3. NewYork1 (100 robots): in one process against 100 agent processes over
   Zenoh, alternated: wall time, and whether the plans are equal.
4. Start-up of the 60-robot run: from the command to the first auction
   (the coordinator's Begin): the imports and the map, then the Zenoh
   coordinator's ``ready_s`` (its call to the first auction; the agents'
   leaving after the plan is no part of it), for this code and, with --old,
   the code in DIR.
5. The improvement phase's chains on maps with partially blocked mega cells
   (where they need quotes), for this code and, with --old, the code in DIR:
   in one process the critical path, makespan and runtime; then the first
   of them over Zenoh without and with 5 ms more per message, alternated.
   The plans must be equal.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("ASTC_BENCHMARKS") or ROOT.parent / "shared" / "benchmarks")
CASE = ["--map", "random:100x100:1612:mega:1", "--robots", "60", "--seed", "1"]


def cli(args: list[str], env: dict | None = None, tree: Path = ROOT) -> tuple[dict, float]:
    out = Path(tempfile.mkdtemp())
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cli", "run", *args, "--quiet", "--out", str(out)],
                   cwd=tree, check=True, env={**os.environ, **(env or {})})
    wall = time.perf_counter() - t
    return json.loads((out / "plan.json").read_text()), wall


def paths(plan: dict):
    return [r["path"] for r in plan["robots"]]


def delay_runs(repeat: int) -> None:
    print("## 1. 100x100/60/1612 over Zenoh, 5 ms more per message")
    print("| auctions | delay | runtime s (runs) | median | ratio to no delay |")
    print("|---|---|---|---|---|")
    for mode in ("concurrent", "sequential"):
        got = {0: [], 5: []}
        for _ in range(repeat):
            for ms in (0, 5):
                env = {"ASTC_FAULTS": f"delay={ms / 1000}"} if ms else {}
                plan, _ = cli(CASE + ["--auctions", mode], env)
                got[ms].append(plan["metrics"]["runtime_s"])
        base = statistics.median(got[0])
        for ms in (0, 5):
            med = statistics.median(got[ms])
            print(f"| {mode} | {ms} ms | {', '.join(f'{x:.1f}' for x in got[ms])} | {med:.1f} | "
                  f"{med / base:.2f} |", flush=True)


def critical_path() -> None:
    sys.path.insert(0, str(ROOT))
    from coordinator.plan import RunConfig
    from coordinator.planner import plan_in_process
    from stc.maps import load_map, random_starts

    print("\n## 2. The critical path, 100x100/60/1612, in one process")
    print("| auctions | mode | critical path (hops) | messages | makespan |")
    print("|---|---|---|---|---|")
    gm = load_map("random:100x100:1612:mega:1")
    starts = random_starts(gm, 60, 1)
    for improve in (False, True):
        for conc in (False, True):
            res = plan_in_process(gm, starts, RunConfig(improve=improve, concurrent=conc))
            m = res.plan["metrics"]
            print(f"| {'rounds' if conc else 'one at a time'} | "
                  f"{'default' if improve else '--paper'} | {m['critical_path_hops']} | "
                  f"{res.stats['sent']} | {m['makespan']} |", flush=True)


def newyork(repeat: int) -> None:
    print("\n## 3. NewYork1, 100 robots: one process against 100 agent processes")
    args = ["--map", str(SHARED / "NewYork1.map"), "--starts", f"@{SHARED / 'NewYork1.starts'}"]
    walls = {"in-process": [], "zenoh": []}
    same = []
    for _ in range(repeat):
        a, wa = cli(args + ["--in-process"])
        b, wb = cli(args)
        walls["in-process"].append(wa)
        walls["zenoh"].append(wb)
        same.append(paths(a) == paths(b))
    ia, zb = statistics.median(walls["in-process"]), statistics.median(walls["zenoh"])
    print("| in-process wall s | Zenoh wall s | ratio | plans equal |")
    print("|---|---|---|---|")
    print(f"| {', '.join(f'{x:.1f}' for x in walls['in-process'])} | "
          f"{', '.join(f'{x:.1f}' for x in walls['zenoh'])} | {zb / ia:.2f} | {all(same)} |",
          flush=True)


STARTUP = r"""
import asyncio, sys, time
t0 = time.perf_counter()
sys.path.insert(0, ".")
from coordinator.plan import RunConfig
from coordinator.swarm import SwarmOptions, plan_over_zenoh
from stc.maps import load_map, random_starts
gm = load_map("random:100x100:1612:mega:1")
starts = random_starts(gm, 60, 1)
before = time.perf_counter() - t0    # the imports and the map
res = asyncio.run(plan_over_zenoh(gm, starts, RunConfig(), SwarmOptions()))
# (ready_s: from the call to the first auction; what follows the plan, the
# agents' leaving, is no part of the start-up)
print(before + res.stats["phases"]["ready_s"])
"""


def startup(old: Path | None, repeat: int) -> None:
    print("\n## 4. Start-up of the 60-robot run: command to the first auction (s)")
    trees = [("this code", ROOT)] + ([("old", old)] if old else [])
    got = {name: [] for name, _ in trees}
    for _ in range(repeat):
        for name, tree in trees:
            r = subprocess.run([sys.executable, "-c", STARTUP], cwd=tree, check=True,
                               capture_output=True, text=True)
            got[name].append(float(r.stdout.split()[-1]))
    print("| code | runs | median |")
    print("|---|---|---|")
    for name, _ in trees:
        print(f"| {name} | {', '.join(f'{x:.2f}' for x in got[name])} | "
              f"{statistics.median(got[name]):.2f} |", flush=True)
    if old:
        print(f"\nratio of the medians, this code / old: "
              f"{statistics.median(got['this code']) / statistics.median(got['old']):.2f}")


# maps whose partially blocked mega cells make the chains ask for quotes
QUOTED = [["--map", "random:64x64:0.31:unit:1", "--robots", "20", "--seed", "0"],
          ["--map", "random:100x100:0.31:unit:1", "--robots", "60", "--seed", "0"],
          ["--map", str(SHARED / "ht_chantry-partial-0.109-0.map"),
           "--starts", f"@{SHARED / 'ht_chantry-partial-0.109-0.starts'}"]]


def chains(old: Path | None, repeat: int) -> None:
    """The improvement phase's chains on maps where they need quotes: this
    code quotes the chains that share no robot at once (agents.quotes)."""
    trees = [("this code", ROOT)] + ([("old", old)] if old else [])
    print("\n## 5. The improvement phase's quotes, in one process")
    print("| case | code | critical path (hops) | makespan | runtime s | plan equals this code's |")
    print("|---|---|---|---|---|---|")
    reference = None    # the first case's plan, this code, in one process
    for case in QUOTED:
        label = Path(case[1]).name + (f"/{case[3]}" if case[2] == "--robots" else "")
        if not case[1].startswith("random:") and not Path(case[1]).is_file():
            print(f"| {label} | (left out: not in {SHARED}; set ASTC_BENCHMARKS) | | | | |")
            continue
        first = None
        for name, tree in trees:
            plan, _ = cli(case + ["--in-process"], tree=tree)
            m = plan["metrics"]
            same = "-" if first is None else paths(plan) == first
            first = first or paths(plan)
            reference = reference or first
            print(f"| {label} | {name} | "
                  f"{m['critical_path_hops']} | {m['makespan']} | {m['runtime_s']:.1f} | "
                  f"{same} |", flush=True)
    case = QUOTED[0]
    print(f"\n## 5b. {case[1]}/{case[3]} over Zenoh, 5 ms more per message")
    print("| code | delay | runtime s (runs) | median | plans equal the in-process plan |")
    print("|---|---|---|---|---|")
    got = {(name, ms): [] for name, _ in trees for ms in (0, 5)}
    same = {key: True for key in got}
    for _ in range(repeat):
        for ms in (0, 5):
            for name, tree in trees:
                env = {"ASTC_FAULTS": f"delay={ms / 1000}"} if ms else {}
                plan, _ = cli(case, env, tree=tree)
                got[(name, ms)].append(plan["metrics"]["runtime_s"])
                same[(name, ms)] &= paths(plan) == reference
    for (name, ms), xs in got.items():
        print(f"| {name} | {ms} ms | {', '.join(f'{x:.1f}' for x in xs)} | "
              f"{statistics.median(xs):.1f} | {same[(name, ms)]} |", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--skip-newyork", action="store_true")
    ap.add_argument("--old", type=Path, help="a tree of older code, for the start-up")
    ap.add_argument("--only", choices=("delay", "critical", "newyork", "startup", "chains"),
                    help="one part alone")
    args = ap.parse_args(argv)
    parts = [args.only] if args.only else ["delay", "critical", "newyork", "startup", "chains"]
    if args.skip_newyork and "newyork" in parts:
        parts.remove("newyork")
    for part in parts:
        if part == "delay":
            delay_runs(args.repeat)
        elif part == "critical":
            critical_path()
        elif part == "newyork":
            newyork(args.repeat)
        elif part == "chains":
            chains(args.old, args.repeat)
        else:
            startup(args.old, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
