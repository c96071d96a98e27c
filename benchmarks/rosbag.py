"""What the rosbag2 folder costs next to the planning (issue 18: under 10 %).

    python benchmarks/rosbag.py [--repeat N]

Plans NewYork1 (256x256, 100 robots, its starts) in-process, then times
ros2.bag.write_rosbag on that plan: the first call (which also builds
rosbags' Jazzy typestore, as the first bag of a run does) and the median of
N more; then the same with a pose timeline of one pose per path cell (what
an executed mission would add).  Prints the figures and the ratios to the
planning time.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from stc.maps import load_map, load_starts_file

BENCH = ROOT.parent / "shared" / "benchmarks"


def timed_write(plan: dict, timeline=None) -> tuple[float, int]:
    from ros2.bag import write_rosbag

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        bag = write_rosbag(plan, d, timeline)
        dt = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in bag.iterdir())
    return dt, size


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    gm = load_map(str(BENCH / "NewYork1.map"))
    starts = load_starts_file(str(BENCH / "NewYork1.starts"))
    t0 = time.perf_counter()
    plan = plan_in_process(gm, starts, RunConfig(improve=True)).plan
    planning = time.perf_counter() - t0
    cells = sum(len(r["path"]) for r in plan["robots"])
    print(f"NewYork1: {len(starts)} robots, {cells} path cells, makespan "
          f"{plan['metrics']['makespan']}; planning (in-process) {planning:.2f} s")

    first, size = timed_write(plan)
    warm = [timed_write(plan)[0] for _ in range(args.repeat)]
    med = statistics.median(warm)
    print(f"write_rosbag (map + {len(starts)} plans, {size / 1e6:.1f} MB): first {first:.3f} s "
          f"({100 * first / planning:.1f} % of planning), median of {args.repeat} more "
          f"{med:.3f} s ({100 * med / planning:.1f} %)")

    timeline = [(float(k), r["id"], c[0], c[1]) for r in plan["robots"]
                for k, c in enumerate(r["path"])]
    tl = [timed_write(plan, timeline) for _ in range(max(1, args.repeat // 2))]
    tmed = statistics.median(t for t, _ in tl)
    print(f"write_rosbag with a timeline ({len(timeline)} poses, {tl[0][1] / 1e6:.1f} MB): "
          f"median {tmed:.3f} s ({100 * tmed / planning:.1f} % of planning)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
