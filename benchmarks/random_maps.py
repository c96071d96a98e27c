"""Wall time of the seeded random maps (``random:...``): the paper's largest
Table 3 class (100x100, 1612 blocked cells) in both obstacle kinds, a dense
map that needs the exact searches, and a 256x256 map.

    python benchmarks/random_maps.py

The goal is under 1 s for each 100x100 map on the 2-core development
machine; the tests check the work (local tests, search steps) instead, which
does not depend on the machine (tests/test_maps.py).
"""
from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from stc.maps import load_map  # noqa: E402

SPECS = ("random:100x100:1612:mega:3", "random:100x100:1612:unit:3",
         "random:100x100:0.45:unit:3", "random:256x256:0.2:unit:1")
GOAL_S = 1.0   # for the 100x100 maps
REPEATS = 5


def main() -> int:
    ok = True
    print(f"{'map':30s} {'median s':>9s} {'max s':>7s}")
    for spec in SPECS:
        times = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            load_map(spec)
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        goal = "100x100" in spec
        ok &= not goal or med < GOAL_S
        mark = ("" if not goal else " ok" if med < GOAL_S else f" ABOVE the {GOAL_S} s goal")
        print(f"{spec:30s} {med:9.3f} {max(times):7.3f}{mark}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
