"""Missions with a robot failing while the fleet covers (issue 16): our
hand-over against the baselines, on the same failures.

    python benchmarks/missions.py            # 100x100/60 and a docked office
    python benchmarks/missions.py --quick    # the docked office only
    python benchmarks/missions.py --zenoh    # also 6 real runs at 60 robots (latency)
    python benchmarks/missions.py --mixed    # also 100x100/60 at 1 and 2 cells/s (x 40)

Each case is planned once (the default mode); then one robot is killed at
25, 50 and 75 % of the mission, for a few robots, in the deterministic
mission simulation (sim.mission: the executors, simulated robots, mission
core; mission time is simulated, 40 cells/s).  Strategies:

* none: no re-planning (the dead robot's cells are lost);
* takeover: the survivor that can start soonest walks the dead robot's whole
  remaining path after its own (Hazon and Kaminka's idea on our paths);
* full: the agents re-plan everything left, from where the robots are (a
  new planning problem of the travel model, coordinator.replan);
* ours: pieces of the dead robot's remaining walk, each a detour of the
  survivor that can take it with the least delay (coordinator.handover),
  re-auctioned: the survivors' bidders price them (agents.handover_bids);
* priced: the same, the coordinator pricing the work itself (no bids:
  ``--handover coordinator``).

With --mixed, a mixed fleet too (issue 16, item 3): robot i at 1 cell/s for
even i, 2 for odd i (planned so), on the mission 40 and 80 cells/s, on one
clock of ticks (stc.speeds.mission_clock); its ``full`` is not run (the full
re-planning times every robot alike).

For each: the completion time over the ideal (the failure time plus the
cells left then over the survivors' total speed), the cells never covered,
repeated coverage (entries of covered cells over covered cells, minus 1),
the wall seconds the re-planning computed (the coordinator's, and here, in
one process, the agents' too: their bids, or their planning for "full"),
and those of the whole simulated mission (its re-planning with it; "none"
shows the rest).  With --zenoh, real `astc-swarm run
--execute` runs at 60 robots, one robot SIGKILLed mid-way, three with the
survivors' re-auction and three with the coordinator pricing the work
itself (``--handover coordinator``), alternating: the re-plan latency
plan.json records (failure seen -> new paths sent).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordinator.plan import RunConfig  # noqa: E402
from coordinator.planner import plan_in_process  # noqa: E402
from execution.check import check_timeline  # noqa: E402
from execution.speeds import ideal_completion  # noqa: E402
from sim.mission import MissionFaults, simulate_mission  # noqa: E402
from stc.maps import load_map, random_starts  # noqa: E402
from stc.maps.starts import docked_starts  # noqa: E402

SPEED = 40.0
# ("priced": ours with the coordinator pricing the work itself, no bids:
# ``--handover coordinator``)
STRATEGIES = ("none", "takeover", "full", "ours", "priced")


def cases(quick: bool, mixed: bool = False):
    office = load_map("office")
    out = [("docked office, 6 robots", office, docked_starts(office, 6), None)]
    if not quick:
        gm = load_map("random:100x100:0:mega:1")
        out.append(("100x100, 60 robots", gm, random_starts(gm, 60, 1), None))
        if mixed:
            out.append(("100x100, 60 robots at 1 and 2 cells/s", gm, random_starts(gm, 60, 1),
                        tuple(1.0 if i % 2 == 0 else 2.0 for i in range(60))))
    return out


def run_case(name, gm, starts, victims, speeds=None):
    plan = plan_in_process(gm, starts, RunConfig(improve=True, speeds=speeds)).plan
    paths = {r["id"]: [tuple(x) for x in r["path"]] for r in plan["robots"] if r["alive"]}
    # each robot's mission speed (cells/s): SPEED, or its planned speed times SPEED
    v = [SPEED * (speeds[r] if speeds else 1.0) for r in range(len(starts))]
    T = max((len(p) - 1) / v[r] for r, p in paths.items())
    rows = []
    for frac in (0.25, 0.5, 0.75):
        for victim in victims:
            t_fail = frac * T
            if t_fail * v[victim] >= len(paths[victim]) - 1:
                continue
            rec = {"case": name, "fail_at": frac, "robot": victim}
            ideal = None
            for strategy in STRATEGIES:
                if speeds and strategy == "full":
                    continue
                t0 = time.perf_counter()
                m = simulate_mission(gm.free, starts, paths,
                                     MissionFaults(kills=[(t_fail, victim)]),
                                     speed=SPEED, strategy="handover"
                                     if strategy in ("ours", "priced") else strategy,
                                     speeds=v if speeds else None,
                                     auction=strategy != "priced")
                wall = time.perf_counter() - t0
                chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures,
                                     tolerance=0.002 if speeds else 0.0,
                                     speeds=dict(enumerate(v)) if speeds else None)
                tr = m.core.tracker
                if ideal is None:
                    # the cells left when it failed, over the survivors' speed
                    seen = m.failures[0].t
                    first = {}
                    for e in m.rows:
                        first.setdefault((e.row, e.col), e.t)
                    left = tr.reachable - sum(1 for t in first.values() if t <= seen)
                    ideal = ideal_completion(seen, left, [v[r] for r in paths if r != victim])
                entered = sum(1 for e in m.rows)
                rec[strategy] = {"end_over_ideal": round(m.end / ideal, 4),
                                 "compute_s": round(sum(m.compute_s), 3),
                                 "lost": tr.reachable - tr.covered_count,
                                 "repeated": round(entered / max(1, tr.covered_count) - 1, 4),
                                 "replan_s": round(wall, 3), "ok": chk.ok}
            rows.append(rec)
            print(json.dumps(rec), flush=True)
    return rows


def zenoh_latency(robots: int = 60, handover: str = "auction") -> dict:
    """A real run at ``robots`` robots: SIGKILL one mid-mission; plan.json's
    latency (``handover``: the re-auction, or the coordinator's own pricing)."""
    out = Path(tempfile.mkdtemp()) / "out"
    cmd = [sys.executable, "-m", "cli", "run", "--map", "random:100x100:0:mega:1", "--robots",
           str(robots), "--seed", "1", "--execute", "--speed", str(SPEED), "--out", str(out),
           "--quiet", "--handover", handover]
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True)
    try:
        path = out / "timeline.csv"
        while not (path.exists() and path.read_text().count("\n") > robots * 80):
            if proc.poll() is not None:
                raise RuntimeError("the run ended before the kill")
            time.sleep(0.05)
        kids = subprocess.run(["pgrep", "-s", str(proc.pid), "^astc-agent-"],
                              capture_output=True, text=True).stdout.split()
        victim = int(sorted(kids, key=int)[-1])  # the last agent forked
        os.kill(victim, signal.SIGKILL)
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    ex = json.loads((out / "plan.json").read_text())["execution"]
    return {"robots": robots, "handover": handover, "failures": ex["failures"],
            "latency_s": ex["replan_latency_s"], "reauction": ex["reauction"],
            "covered": ex["covered"], "reachable": ex["reachable"], "check": ex["check"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--zenoh", action="store_true")
    ap.add_argument("--mixed", action="store_true", help="also a mixed fleet (1 and 2 cells/s)")
    args = ap.parse_args(argv)
    allrows = []
    for name, gm, starts, speeds in cases(args.quick, args.mixed):
        allrows += run_case(name, gm, starts, victims=(0, 3, 5), speeds=speeds)
    print()
    print("| case | strategy | completion / ideal (median, worst) | cells lost (max) | "
          "repeated coverage (median) | re-plan compute, s (median) | "
          "simulated mission, wall s (median) | timelines ok |")
    print("|---|---|---|---|---|---|---|---|")
    for name in dict.fromkeys(r["case"] for r in allrows):
        rs = [r for r in allrows if r["case"] == name]
        for s in STRATEGIES:
            if s not in rs[0]:
                continue
            e = [r[s]["end_over_ideal"] for r in rs]
            print(f"| {name} | {s} | {statistics.median(e):.3f}, {max(e):.3f} | "
                  f"{max(r[s]['lost'] for r in rs)} | "
                  f"{statistics.median(r[s]['repeated'] for r in rs):.3f} | "
                  f"{statistics.median(r[s]['compute_s'] for r in rs):.3f} | "
                  f"{statistics.median(r[s]['replan_s'] for r in rs):.2f} | "
                  f"{sum(r[s]['ok'] for r in rs)}/{len(rs)} |")
        ours = [r["ours"]["end_over_ideal"] for r in rs]
        take = [r["takeover"]["end_over_ideal"] for r in rs]
        faster = statistics.median(1 - a / b for a, b in zip(ours, take))
        print(f"| {name} | ours vs takeover | {faster:.1%} faster at the median | | | | | |")
        same = sum(r["ours"]["end_over_ideal"] == r["priced"]["end_over_ideal"] for r in rs)
        print(f"| {name} | ours vs priced | the same completion on {same}/{len(rs)} | | | | | |")
    if args.zenoh:
        # the re-auction and the coordinator's own pricing, side by side
        # (alternating, so a loaded machine weighs on both alike)
        got: dict[str, list[float]] = {"auction": [], "coordinator": []}
        for _ in range(3):
            for how in got:
                rec = zenoh_latency(handover=how)
                print(json.dumps(rec), flush=True)
                got[how] += rec["latency_s"]
        for how, xs in got.items():
            print(f"re-plan latency over Zenoh at 60 robots, {how}: median "
                  f"{statistics.median(xs):.2f} s of {', '.join(f'{x:.2f}' for x in xs)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
