"""One hash of the plans of a fixed set of cases, in both modes: a refactoring
that must not change any plan prints the same hashes before and after.

    python benchmarks/plan_hash.py            # one line per case, then the total
    python benchmarks/plan_hash.py --quick    # the cheaper half

Each case is planned in-process (the default, with the improvement phase, and
``--paper``); a case's hash covers every robot's tree, path and cost.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SHARED = Path(os.environ.get("ASTC_BENCHMARKS") or ROOT.parent / "shared" / "benchmarks")

# (map, robots or None for the map's default starts, seed, starts file, cell size)
CASES = [
    ("office", None, 0, None, None),
    ("living-room", None, 0, None, None),
    ("bar-maze", None, 0, None, None),
    ("circular-maze", None, 0, None, None),
    ("office", 8, 3, None, None),
    ("random:30x30:0.15:unit:2", 6, 7, None, None),
    ("random:64x64:0.1:mega:3", 20, 1, None, None),
    ("random:64x64:1272:mega:0", 20, 0, None, None),
    ("random:100x100:1612:mega:1", 60, 1, None, None),
    ("floor_large.map", None, 0, "floor_large.starts", None),
    ("indoor_real.yaml", 8, 0, None, 0.5),
    ("ht_chantry-partial-0.109-0.map", None, 0, "ht_chantry-partial-0.109-0.starts", None),
]
QUICK = 7   # the first this many cases


def case_plans(spec, robots, seed, starts_file, cell, improve: bool) -> dict:
    from coordinator.plan import RunConfig
    from coordinator.planner import plan_in_process
    from stc.maps import load_map, load_starts_file, random_starts

    if spec.endswith((".map", ".yaml")):
        spec = str(SHARED / spec)
    gm = load_map(spec, cell_size=cell)
    if starts_file:
        starts = load_starts_file(str(SHARED / starts_file))
    elif robots is not None:
        starts = random_starts(gm, robots, seed)
    else:
        starts = list(gm.default_starts)
    return plan_in_process(gm, starts, RunConfig(improve=improve)).plan


def digest(plan: dict) -> str:
    robots = [(r["id"], r["alive"], r["tree"], r["path"], r["estimated_cost"])
              for r in plan["robots"]]
    return hashlib.sha256(json.dumps(robots, separators=(",", ":")).encode()).hexdigest()[:16]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"the first {QUICK} cases only")
    args = ap.parse_args(argv)
    total = hashlib.sha256()
    for case in CASES[:QUICK] if args.quick else CASES:
        for improve in (True, False):
            plan = case_plans(*case, improve)
            h = digest(plan)
            total.update(h.encode())
            name = case[0] + (f"/{case[1]}/s{case[2]}" if case[1] else "")
            mode = "default" if improve else "paper"
            print(f"{name:40s} {mode:8s} makespan {plan['metrics']['makespan']:5d}  {h}")
    print(f"total {total.hexdigest()[:16]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
