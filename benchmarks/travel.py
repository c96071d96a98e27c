"""Issue 15's instances, planned in-process with and without travel.

    python benchmarks/travel.py                 # docked, warehouse, real maps, mazes, runtime
    python benchmarks/travel.py --only docked   # groups: docked real mazes runtime tables
    python benchmarks/travel.py --only tables   # Table 3 (3 seeds) and Table 2 (20 start seeds)
    python benchmarks/travel.py --seeds 3       # fewer maze seeds

For each instance: LB (reachable free cells / robots), E (the longest walk,
over free cells, from the nearest start: some robot must walk it), LB + E,
the makespan of today's plan (the improvement phase, areas holding their
starts: ``travel="never"``), of the travel model alone (``"always"``) and of
the default (``"auto"``: the better of both when travel may pay; the model
it chose), each one's ratio to LB + E and the runtimes.  Every plan must
pass ``stc.checker.check_plan``.  Then the summary against issue 15's
targets.  Docked starts: ``stc.maps.docked_starts`` (robots on the free
cells nearest one dock cell, one per mega cell).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.rows import benchmarks_dir
from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from stc.checker import check_plan
from stc.entries import walking_bound
from stc.maps import (
    builtin_names,
    docked_starts,
    load_map,
    load_starts_file,
    random_starts,
)
from stc.metrics import reachable_cells

WAREHOUSE = ROOT / "benchmarks" / "maps" / "warehouse.map"
WAREHOUSE_DOCK = (32, 6)      # the middle of its dock room
REAL = ("floor_large", "terrain_large", "ht_chantry", "ht_chantry-partial-0.109-0",
        "ht_chantry-partial-0.200-5", "AR0205SR", "AR0205SR-partial-0.055-3", "NewYork1")
MAZES = (("random:64x64:0.31:mega:{s}", 20), ("random:100x100:0.31:mega:{s}", 60))
RUNTIME = ("random:100x100:1612:mega:{s}", 60)
DOCKED_FACTOR, MAZE_MEDIAN, MAZE_WORST, RUNTIME_FACTOR = 1.1, 1.1, 1.2, 2.0


def instances(groups, seeds: int):
    if "docked" in groups:
        for name in builtin_names():
            gm = load_map(name)
            yield "docked", f"{name} docked", gm, docked_starts(gm, gm.default_robots)
        gm = load_map(str(WAREHOUSE))
        yield "docked", "warehouse docked", gm, docked_starts(gm, 10, WAREHOUSE_DOCK)
    if "real" in groups:
        for stem in REAL:
            gm = load_map(str(benchmarks_dir(None) / f"{stem}.map"))
            n = len(load_starts_file(benchmarks_dir(None) / f"{stem}.starts"))
            yield "docked", f"{stem} docked", gm, docked_starts(gm, n)
        gm = load_map(str(benchmarks_dir(None) / "indoor_real.yaml"), cell_size=0.5)
        yield "docked", "indoor_real@0.5 docked", gm, docked_starts(gm, 8)
    if "mazes" in groups:
        for spec, n in MAZES:
            for s in range(seeds):
                gm = load_map(spec.format(s=s))
                cls = spec.split(":")[1] + f"/{n}"
                yield f"maze {cls}", f"{spec.format(s=s)} n={n}", gm, random_starts(gm, n, s)
    if "runtime" in groups:
        spec, n = RUNTIME
        for s in range(3):
            gm = load_map(spec.format(s=s))
            yield "runtime", f"{spec.format(s=s)} n={n}", gm, random_starts(gm, n, s)


def tables(seeds3: int, seeds2: int) -> bool:
    """Table 3's classes (``seeds3`` seeds each) against their targets, and
    Table 2's rows (random-start rows over ``seeds2`` start seeds, their
    median) against the paper's makespans, in the default mode and today's."""
    from bench.bounds import TARGET_FACTOR, mega_bound
    from bench.rows import resolve, table2_rows, table3_rows

    ok_all = True
    print(f"{'Table 3 class':24s} {'target':>7s} {'today':>7s} {'default':>7s} {'worst':>6s} "
          f"{'travel chosen':>13s} {'ok':>3s}")
    by: dict[str, list] = {}
    for row in table3_rows(seeds3):
        gm, starts, _ = resolve(row)
        lb = float(reachable_cells(gm.free, starts).sum()) / len(starts)
        target = max(TARGET_FACTOR * lb, mega_bound(gm.free, starts))
        today, _, _ = plan(gm, starts, "never")
        dflt, _, _ = plan(gm, starts, "auto")
        by.setdefault(row.group, []).append((target, today["metrics"]["makespan"],
                                             dflt["metrics"]["makespan"],
                                             dflt["config"]["model"] == "travel"))
    for g, rs in by.items():
        ok = all(d <= t + 1e-9 for t, _, d, _ in rs)
        ok_all &= ok
        print(f"{g:24s} {statistics.mean(r[0] for r in rs):7.1f} "
              f"{statistics.mean(r[1] for r in rs):7.1f} {statistics.mean(r[2] for r in rs):7.1f} "
              f"{max(r[2] for r in rs):6d} {sum(r[3] for r in rs):>10d}/{len(rs)} "
              f"{'ok' if ok else 'NO':>3s}", flush=True)
    print()
    print(f"{'Table 2 row':22s} {'paper':>5s} {'seeds':>5s} {'today med':>9s} {'dflt med':>8s} "
          f"{'dflt worst':>10s} {'travel chosen':>13s} {'ok':>3s}")
    for row in table2_rows():
        seeds = [None] if row.starts == "default" else list(range(seeds2))
        today, dflt, chosen = [], [], 0
        for sd in seeds:
            r = row if sd is None else type(row)(**{**row.__dict__, "start_seed": sd})
            gm, starts, _ = resolve(r)
            cfg_plan = plan_cfg(gm, starts, row.auctioneer)
            today.append(cfg_plan("never")["metrics"]["makespan"])
            d = cfg_plan("auto")
            dflt.append(d["metrics"]["makespan"])
            chosen += d["config"]["model"] == "travel"
        paper = row.paper["makespan"]
        ok = statistics.median(dflt) <= paper
        ok_all &= ok
        print(f"{row.id:22s} {paper:5.0f} {len(seeds):5d} {statistics.median(today):9g} "
              f"{statistics.median(dflt):8g} {max(dflt):10d} {chosen:>10d}/{len(seeds)} "
              f"{'ok' if ok else 'NO':>3s}", flush=True)
    return ok_all


def plan_cfg(gm, starts, auctioneer: str):
    def go(travel: str) -> dict:
        res = plan_in_process(gm, starts, RunConfig(auctioneer=auctioneer, improve=True,
                                                    travel=travel))
        chk = check_plan(res.plan)
        if not chk.ok:
            raise SystemExit(f"{gm.name}: {travel} plan fails the check: {chk.problems[:3]}")
        return res.plan
    return go


def plan(gm, starts, travel: str) -> tuple[dict, float, dict]:
    t0 = time.perf_counter()
    res = plan_in_process(gm, starts, RunConfig(improve=True, travel=travel))
    dt = time.perf_counter() - t0
    chk = check_plan(res.plan)
    if not chk.ok:
        raise SystemExit(f"{gm.name}: {travel} plan fails the check: {chk.problems[:3]}")
    return res.plan, dt, res.stats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=["docked", "real", "mazes", "runtime"])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--table3-seeds", type=int, default=3)
    ap.add_argument("--table2-seeds", type=int, default=20)
    args = ap.parse_args(argv)
    if "tables" in args.only:
        ok = tables(args.table3_seeds, args.table2_seeds)
        print(f"tables: {'all within targets' if ok else 'some MISSED'}")
        if args.only == ["tables"]:
            return 0 if ok else 1
    rows = []
    head = (f"{'instance':44s} {'n':>4s} {'LB':>7s} {'E':>4s} {'LB+E':>7s} | {'today':>5s} "
            f"{'ratio':>5s} | {'travel':>6s} {'ratio':>5s} | {'default':>7s} {'ratio':>5s} "
            f"{'model':>6s} | {'s today':>7s} {'s trav':>6s} {'s dflt':>6s}")
    print(head)
    print("-" * len(head))
    for group, name, gm, starts in instances(set(args.only), args.seeds):
        n = len(starts)
        lb = float(reachable_cells(gm.free, starts).sum()) / n
        E = walking_bound(gm.free, starts)
        today, t_today, _ = plan(gm, starts, "never")
        trav, t_trav, _ = plan(gm, starts, "always")
        dflt, t_dflt, _ = plan(gm, starts, "auto")
        mk = [p["metrics"]["makespan"] for p in (today, trav, dflt)]
        r = [m / (lb + E) for m in mk]
        rows.append({"group": group, "name": name, "lb": lb, "E": E, "mk": mk, "ratio": r,
                     "model": dflt["config"]["model"], "s": (t_today, t_trav, t_dflt)})
        print(f"{name:44s} {n:4d} {lb:7.1f} {E:4d} {lb + E:7.1f} | {mk[0]:5d} {r[0]:5.3f} | "
              f"{mk[1]:6d} {r[1]:5.3f} | {mk[2]:7d} {r[2]:5.3f} {dflt['config']['model']:>6s} | "
              f"{t_today:7.2f} {t_trav:6.2f} {t_dflt:6.2f}", flush=True)
    print()
    print("summary against issue 15's targets (default plans; this machine):")
    ok_all = True
    docked = [x for x in rows if x["group"] == "docked"]
    if docked:
        worst = max(docked, key=lambda x: x["ratio"][2])
        bad = [x["name"] for x in docked if x["ratio"][2] > DOCKED_FACTOR]
        ok_all &= not bad
        print(f"- docked: {len(docked) - len(bad)}/{len(docked)} within {DOCKED_FACTOR} (LB+E); "
              f"worst {worst['ratio'][2]:.3f} ({worst['name']}){'; over: ' + ', '.join(bad) if bad else ''}")
    for cls in sorted({x["group"] for x in rows if x["group"].startswith("maze")}):
        rs = [x["ratio"][2] for x in rows if x["group"] == cls]
        med, worst = statistics.median(rs), max(rs)
        ok = med <= MAZE_MEDIAN and worst <= MAZE_WORST
        ok_all &= ok
        print(f"- {cls}: {len(rs)} seeds, median {med:.3f} (<= {MAZE_MEDIAN}), worst {worst:.3f} "
              f"(<= {MAZE_WORST}) {'ok' if ok else 'MISSED'}")
    rt = [x for x in rows if x["group"] == "runtime"]
    if rt:
        today_s = sum(x["s"][0] for x in rt)
        dflt_s = sum(x["s"][2] for x in rt)
        ok = dflt_s <= RUNTIME_FACTOR * today_s
        ok_all &= ok
        print(f"- runtime {RUNTIME[0].format(s='S')}/{RUNTIME[1]}: default {dflt_s / len(rt):.2f} s "
              f"against today {today_s / len(rt):.2f} s mean over {len(rt)} seeds "
              f"({dflt_s / today_s:.2f}x, <= {RUNTIME_FACTOR}x) {'ok' if ok else 'MISSED'}")
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
