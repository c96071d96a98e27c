"""The improvement phase's runtime against the paper's A-STC alone, on the
Table 3 classes (the bench's "runtime table3" check, at most 2x), summed
over seeds 0 and 1 of each class, in one process.  Run it in two trees side
by side (e.g. a git worktree of an older commit) to tell a change from the
machine's drift:

    python benchmarks/improvement_runtime.py
    (cd OLD_TREE && python /path/to/this/benchmarks/improvement_runtime.py)
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path.cwd()))   # the tree it is run in

from bench.paper import PAPER_TABLE3  # noqa: E402
from coordinator.plan import RunConfig  # noqa: E402
from coordinator.planner import plan_in_process  # noqa: E402
from stc.maps import load_map, random_starts  # noqa: E402


def main() -> None:
    tot = {"paper": 0.0, "improved": 0.0}
    for scale, n, r, c, k, *_ in PAPER_TABLE3:
        for s in range(2):
            gm = load_map(f"random:{r}x{c}:{k}:mega:{s}")
            starts = random_starts(gm, n, s)
            for mode, cfg in (("paper", RunConfig(seed=s)),
                              ("improved", RunConfig(improve=True, travel="never", seed=s))):
                t = time.perf_counter()
                plan_in_process(gm, starts, cfg)
                tot[mode] += time.perf_counter() - t
    print(f"paper {tot['paper']:.2f} s, improved {tot['improved']:.2f} s, "
          f"ratio {tot['improved'] / tot['paper']:.3f}")


if __name__ == "__main__":
    main()
