"""Mixed fleets (issue 16, item 3) on Table 3's open classes: half the robots
at 1 cell/s, half at 2, planned in-process; the mission time (the longest
path's time, len(path) / speed) against the speed-weighted LB (reachable
free cells / the fleet's total speed).  Target: at most 1.05 LB.

    python benchmarks/speeds.py             # 3 seeds per class, default and --paper
    python benchmarks/speeds.py --seeds 1 --no-paper

Each class's map is the bench's (``random:RxC:0:mega:SEED``, no obstacles)
with the bench's random starts for that seed; robot i runs at 1 cell/s for
even i and 2 cells/s for odd i.  The default mode is what ``astc-swarm run
--speeds`` plans (the improvement phase, travel when it pays).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

TARGET = 1.05


def open_classes():
    from bench.paper import PAPER_TABLE3

    return [(r, c, n) for _, n, r, c, k, *_ in PAPER_TABLE3 if k == 0]


def fleet(n: int) -> tuple[float, ...]:
    return tuple(1.0 if i % 2 == 0 else 2.0 for i in range(n))


def run_case(r: int, c: int, n: int, seed: int, improve: bool) -> dict:
    from coordinator.plan import RunConfig
    from coordinator.planner import plan_in_process
    from stc.checker import check_plan
    from stc.maps import load_map, random_starts
    from stc.metrics import reachable_cells
    from stc.speeds import time_lower_bound

    gm = load_map(f"random:{r}x{c}:0:mega:{seed}")
    starts = random_starts(gm, n, seed)
    speeds = fleet(n)
    t0 = time.perf_counter()
    res = plan_in_process(gm, starts, RunConfig(improve=improve, seed=seed, speeds=speeds))
    wall = time.perf_counter() - t0
    plan = res.plan
    chk = check_plan(plan)
    lb = time_lower_bound(int(reachable_cells(gm.free, starts).sum()), speeds)
    cells = [len(rob["path"]) for rob in plan["robots"]]
    slow = [x for x, v in zip(cells, speeds) if v == 1.0]
    fast = [x for x, v in zip(cells, speeds) if v == 2.0]
    mt = plan["metrics"]["mission_time_s"]
    return {"lb": lb, "time": mt, "ratio": mt / lb, "ok": chk.ok and chk.metrics["coverage_rate"] == 1,
            "cells_ratio": statistics.mean(fast) / statistics.mean(slow),
            "model": plan["config"]["model"], "wall": wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds per class (default 3)")
    ap.add_argument("--no-paper", action="store_true", help="the default mode only")
    args = ap.parse_args(argv)
    modes = [("default", True)] + ([] if args.no_paper else [("--paper", False)])
    head = ["class (size, robots)", "robots at 1 / 2 cells/s", "speed-weighted LB (s)"]
    for name, _ in modes:
        head += [f"{name}: mission time (s) per seed", f"{name}: ratio mean / worst"]
    head += ["default: fast/slow cells", "default: model", "default: in-process s",
             f"default <= {TARGET} LB"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    misses = 0
    all_ok = True
    for r, c, n in open_classes():
        row = [f"{r}x{c}, {n} robots", f"{(n + 1) // 2} / {n // 2}"]
        got = {}
        for name, improve in modes:
            got[name] = [run_case(r, c, n, s, improve) for s in range(args.seeds)]
            all_ok &= all(x["ok"] for x in got[name])
        lbs = {round(x["lb"], 6) for x in got["default"]}
        row.append(" / ".join(f"{v:.2f}" for v in sorted(lbs)))
        for name, _ in modes:
            xs = got[name]
            row.append(", ".join(f"{x['time']:g}" for x in xs))
            ratios = [x["ratio"] for x in xs]
            row.append(f"{statistics.mean(ratios):.3f} / {max(ratios):.3f}")
        d = got["default"]
        worst = max(x["ratio"] for x in d)
        misses += worst > TARGET
        row.append(f"{statistics.mean(x['cells_ratio'] for x in d):.2f}")
        row.append(", ".join(sorted({x["model"] for x in d})))
        row.append(f"{statistics.mean(x['wall'] for x in d):.2f}")
        row.append("yes" if worst <= TARGET else "NO")
        print("| " + " | ".join(row) + " |", flush=True)
    classes = len(open_classes())
    print(f"\n{classes - misses}/{classes} classes at most {TARGET} x the speed-weighted LB on every "
          f"seed (default mode); every plan checked valid and complete: "
          f"{'yes' if all_ok else 'NO'}")
    return 0 if misses == 0 and all_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
