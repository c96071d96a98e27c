"""NewYork1 (256x256, 47,220 free cells, 100 robots) in-process and over
Zenoh with 100 agent processes (issue 5, item 4).

    python benchmarks/scale.py

Prints the in-process runtimes (paper mode and improved), then the Zenoh
runs' wall times, whether each plan equals the in-process one, how many
recoveries (membership epochs) the run needed, and each agent process's
memory, read from /proc while the auction runs: RSS, and the private part
(memory no other process shares).
"""
from __future__ import annotations

import asyncio
import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordinator.plan import RunConfig  # noqa: E402
from coordinator.planner import plan_in_process  # noqa: E402
from coordinator.swarm import SwarmOptions, plan_over_zenoh  # noqa: E402
from stc.checker import check_plan  # noqa: E402
from stc.maps import load_map, load_starts_file  # noqa: E402

BENCH = ROOT.parent / "shared" / "benchmarks"


def memory(pid: int) -> tuple[float, float] | None:
    """(RSS, private) in MiB."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return None
    kb = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].endswith(":") and parts[1].isdigit():
            kb[parts[0][:-1]] = int(parts[1])
    private = kb.get("Private_Clean", 0) + kb.get("Private_Dirty", 0)
    return kb.get("Rss", 0) / 1024, private / 1024


def main() -> int:
    gm = load_map(str(BENCH / "NewYork1.map"))
    starts = load_starts_file(str(BENCH / "NewYork1.starts"))
    rows = []
    paths = {}
    for improve in (False, True):
        t = time.perf_counter()
        res = plan_in_process(gm, starts, RunConfig(improve=improve))
        wall = time.perf_counter() - t
        m = res.plan["metrics"]
        assert check_plan(res.plan).ok
        paths[improve] = res.plan["robots"]
        rows.append((f"in-process, {'improved' if improve else '--paper'}", m["makespan"],
                     m["runtime_s"], wall, "", ""))

    mem: list[tuple[float, float]] = []

    def sample(pids: dict) -> None:
        time.sleep(2.0)  # well into the auction
        for pid in pids.values():
            got = memory(pid)
            if got:
                mem.append(got)

    def on_begin(pids):
        threading.Thread(target=sample, args=(pids,), daemon=True).start()

    for improve in (False, True):
        mem.clear()
        t = time.perf_counter()
        res = asyncio.run(plan_over_zenoh(gm, starts, RunConfig(improve=improve),
                                          SwarmOptions(on_begin=on_begin)))
        wall = time.perf_counter() - t
        m = res.plan["metrics"]
        assert check_plan(res.plan).ok
        rows.append((f"Zenoh, 100 agent processes, {'improved' if improve else '--paper'}",
                     m["makespan"], m["runtime_s"], wall,
                     "yes" if res.plan["robots"] == paths[improve] else "no",
                     len(res.stats["recoveries"])))
        if mem and not improve:
            rss = [a for a, _ in mem]
            priv = [b for _, b in mem]
            mem_line = (f"memory per agent process ({len(mem)} sampled): RSS median "
                        f"{statistics.median(rss):.0f} MiB (max {max(rss):.0f}), private median "
                        f"{statistics.median(priv):.0f} MiB (max {max(priv):.0f})")
    print("| NewYork1, 100 robots | makespan | planner runtime (s) | wall (s) "
          "| plan = in-process | recoveries |")
    print("|---|---|---|---|---|---|")
    for name, mk, rt, wall, same, rec in rows:
        print(f"| {name} | {mk} | {rt:.1f} | {wall:.1f} | {same} | {rec} |")
    print()
    print(mem_line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
