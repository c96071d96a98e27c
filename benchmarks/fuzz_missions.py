"""Fuzzed missions with failures (issue 16), in the deterministic simulation.

One plan (the default mode), then one simulated mission per seed and kind of
fault, each drawn from its seed:

  kills   3 robots (fewer in a small fleet) SIGKILLed at random moments
  lossy   2 kills, 5 % of messages lost, 5 % doubled, up to 20 ms late
  pause   one robot frozen past its lease (and back), one killed
  stuck   one robot stuck (its wheels), one killed

with random detection (5-100 ms) and re-plan latencies (10-200 ms).  Each
mission's timeline goes through ``execution.check`` (every reachable cell
entered or counted cut off, steps between neighbours, no two robots in a
cell, nobody entering where a lost robot may stand beyond the bump grace:
the splices' margin plus the re-plan latency, plus the lease for a frozen
robot),
and each lost robot must really have stopped where its failure says it may
stand, with nobody driving into it.  A line per mission, a summary, exit 1
if any failed:

    python benchmarks/fuzz_missions.py --map office --robots 6 --starts 2 \\
        --speeds 40,80 --seeds 0:30
"""
from __future__ import annotations

import argparse
import random
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from coordinator.plan import RunConfig  # noqa: E402
from coordinator.planner import plan_in_process  # noqa: E402
from execution.check import check_timeline  # noqa: E402
from sim.mission import MissionFaults, simulate_mission  # noqa: E402
from stc.maps import load_map, random_starts  # noqa: E402

KINDS = ("kills", "lossy", "pause", "stuck")


def planned(spec: str, robots: int | None, starts_seed: int, speeds: list[float]):
    """(map, starts, paths, each robot's speed, the plan's mission time in s)."""
    gm = load_map(spec)
    starts = random_starts(gm, robots, starts_seed) if robots else list(gm.default_starts)
    sp = [speeds[i % len(speeds)] for i in range(len(starts))]
    mixed = len(set(sp)) > 1
    plan = plan_in_process(gm, starts, RunConfig(improve=True,
                                                 speeds=tuple(sp) if mixed else None)).plan
    paths = {r["id"]: [tuple(x) for x in r["path"]] for r in plan["robots"] if r["alive"]}
    T = (plan["metrics"]["mission_time_s"] if mixed
         else max(len(p) for p in paths.values()) / sp[0])
    return gm, starts, paths, sp, T


def faults(kind: str, ids: list[int], T: float, rng: random.Random) -> MissionFaults:
    f = MissionFaults(detect=rng.uniform(0.005, 0.1))
    if kind == "kills":
        v = rng.sample(ids, min(3, len(ids) - 1))
        f.kills = sorted(zip(sorted(rng.uniform(0.05, 0.9) * T for _ in v), v))
    elif kind == "lossy":
        f.kills = [(rng.uniform(0.1, 0.9) * T, r) for r in rng.sample(ids, 2)]
        f.loss, f.dup, f.delay = 0.05, 0.05, 0.02
    elif kind == "pause":
        v = rng.choice(ids)
        f.pauses = [(rng.uniform(0.1, 0.8) * T, rng.uniform(0.2, 0.5) * T, v)]
        f.lease = 0.1 * T
        f.kills = [(rng.uniform(0.1, 0.9) * T, rng.choice([r for r in ids if r != v]))]
    elif kind == "stuck":
        v = rng.sample(ids, 2)
        f.stuck = [(rng.uniform(0.1, 0.8) * T, v[0])]
        f.kills = [(rng.uniform(0.1, 0.9) * T, v[1])]
    else:
        raise ValueError(f"unknown kind {kind!r} (one of {', '.join(KINDS)})")
    return f


def stopped_where_said(m, grace: float) -> list[str]:
    """Each lost robot stopped in its last reported cell or one its failure
    blocks, and nobody entered where it stopped after ``grace``."""
    bad = []
    for f in m.failures:
        real = m.stopped.get(f.robot)
        if real is None:
            continue
        last = [(e.row, e.col) for e in m.rows if e.robot == f.robot][-1]
        if real not in {last, *f.may_be_in}:
            bad.append(f"robot {f.robot} stopped in {list(real)}, outside its blocked cells")
        into = [e for e in m.rows if e.robot != f.robot and (e.row, e.col) == real
                and e.t > f.t + grace]
        if into:
            bad.append(f"robot {into[0].robot} drove into lost robot {f.robot} at t={into[0].t}")
    return bad


def one(case, kind: str, seed: int) -> list[str]:
    """The problems of one mission (empty: it passed)."""
    gm, starts, paths, sp, T = case
    rng = random.Random(seed)
    latency = rng.uniform(0.01, 0.2)
    f = faults(kind, sorted(paths), T, rng)
    kw = dict(speed=sp[0]) if len(set(sp)) == 1 else dict(speeds=sp)
    m = simulate_mission(gm.free, starts, paths, f, seed=seed, replan_latency=latency,
                         time_limit=20 * T + 10, **kw)
    # a robot close behind one that fails bumps into it before any re-plan
    # can reach it: within the splices' margin and the re-plan latency, and,
    # for a frozen one, the lease too (it stands still, unseen, until then)
    grace = m.core.margin_used_s + latency + (f.lease if f.pauses else 0.0)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures,
                         tolerance=0.002, grace=grace, speeds=dict(enumerate(sp)))
    bad = list(chk.problems)
    if chk.metrics["covered"] + chk.metrics["cut_off"] != chk.metrics["reachable"]:
        bad.append(f"covered {chk.metrics['covered']} + cut off {chk.metrics['cut_off']} "
                   f"!= reachable {chk.metrics['reachable']}")
    if kind != "lossy":   # (a lossy wire may drop the report of where it stopped)
        bad += stopped_where_said(m, grace)
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="office")
    ap.add_argument("--robots", type=int, default=None, help="random starts (default: the map's)")
    ap.add_argument("--starts", type=int, default=0, help="the random starts' seed")
    ap.add_argument("--speeds", default="40", help="cells/s, robot i at the (i mod k)-th")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", default="0:20", help="A:B (seeds A..B-1) or N (0..N-1)")
    args = ap.parse_args(argv)
    speeds = [float(x) for x in args.speeds.split(",")]
    a, _, b = args.seeds.partition(":")
    seeds = range(int(a), int(b)) if b else range(int(a))
    t0 = time.perf_counter()
    case = planned(args.map, args.robots, args.starts, speeds)
    print(f"planned {args.map}: {len(case[2])} robots, mission {case[4]:.2f} s, "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    failed = total = 0
    for kind in args.kinds.split(","):
        for seed in seeds:
            total += 1
            try:
                bad = one(case, kind, seed)
            except Exception as e:   # (a crash is a failure of its own, with its trace)
                traceback.print_exc()
                bad = [f"{type(e).__name__}: {e}"]
            failed += bool(bad)
            print(f"{'FAIL' if bad else 'ok'} {kind} {seed}" + (f": {bad[:3]}" if bad else ""),
                  flush=True)
    print(f"{total - failed}/{total} missions passed")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
