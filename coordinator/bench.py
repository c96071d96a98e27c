"""``astc-swarm bench``: the paper's experiments (section 4) and the real maps.

It writes ``report.md``, ``report.csv`` (one line per planned row, mode and
transport), ``fig7.csv`` / ``fig8.csv`` (the sweep points) and PNG plots:

* Table 2: the paper's 15 environment instances on our built-in maps (the
  paper's A-STC makespan, Rc and LB beside ours; our LB must equal the
  paper's, which is checked);
* Table 3: the paper's 16 random-map classes, several seeds each (mega-cell
  obstacles, free space connected, random starts), with the paper's makespan
  and running time, the ratio to LB and issue 6's target
  ``max(1.05 LB, 4 ceil(free mega cells / robots))``;
* the real maps of ``../shared/benchmarks`` (MovingAI maps with their starts,
  the ROS map resampled to 0.5 m with random starts);
* Fig. 7 (Br against robots), Fig. 8 (makespan over random decision orders),
  makespan against robots and runtime against map size.

Every row runs in two modes: ``paper`` (the paper's A-STC alone,
``RunConfig(improve=False)``) and ``improved`` (``improve=True``, the
improvement phase of issue 6).  ``run_rows`` plans a given list of rows and
``run_bench`` a whole ``Suite``, so a test can run a tiny one.
"""
from __future__ import annotations

import csv
import io
import math
import os
import platform
import statistics
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path

import numpy as np

from stc.grid import GridMap
from stc.metrics import reachable_cells

from .plan import RunConfig

MODES = ("paper", "improved")
# ../shared/benchmarks beside the checkout (ASTC_BENCHMARKS overrides it).
BENCHMARKS_DIR = Path(os.environ.get("ASTC_BENCHMARKS") or
                      Path(__file__).resolve().parent.parent.parent / "shared" / "benchmarks")
# Seeds fixed here so that every run of the bench plans the same inputs.
TABLE2_START_SEED = 0     # random starts for Table 2 counts other than a map's default
REAL_RANDOM_SEED = 0      # random starts of the ROS map
FIG_START_SEED0 = 100     # Fig. 7 start sets use seeds 100, 101, ...
FIG8_PERM_SEED = 8        # seed of Fig. 8's permutations (+ robot count)
TARGET_FACTOR = 1.05      # issue 6: makespan <= max(1.05 LB, mega-cell bound)


class BenchError(RuntimeError):
    """The bench's inputs disagree with the paper (e.g. a lower bound)."""


# -- the paper's figures ---------------------------------------------------------

# Table 2 (A-STC columns): environment, robots, space size, LB (s), makespan (s), Rc.
# The paper chooses the robot with the minimum estimated cost as auctioneer here.
PAPER_TABLE2 = (
    ("free", 2, "20x20", 2.000e2, 2.000e2, 0.0),
    ("free", 6, "40x40", 2.667e2, 2.680e2, 0.0),
    ("free", 8, "40x40", 2.000e2, 2.040e2, 0.0),
    ("outdoor", 4, "30x30", 1.845e2, 2.440e2, 2.683e-1),
    ("outdoor", 6, "40x40", 2.127e2, 2.980e2, 3.668e-1),
    ("outdoor", 8, "40x40", 1.595e2, 2.340e2, 4.013e-1),
    ("bar-maze", 3, "30x30", 2.480e2, 2.760e2, 9.812e-2),
    ("bar-maze", 6, "30x30", 1.240e2, 1.380e2, 7.527e-2),
    ("office", 4, "40x40", 3.178e2, 3.760e2, 1.660e-1),
    ("office", 6, "40x40", 2.118e2, 2.480e2, 1.660e-1),
    ("office", 8, "40x40", 1.589e2, 1.880e2, 1.715e-1),
    ("living-room", 2, "20x20", 1.515e2, 1.620e2, 6.271e-2),
    ("living-room", 4, "20x20", 7.575e1, 8.400e1, 7.591e-2),
    ("circular-maze", 2, "30x30", 3.290e2, 3.920e2, 1.626e-1),
    ("circular-maze", 8, "30x30", 8.225e1, 1.120e2, 1.748e-1),
)

# Our built-in map for each Table 2 environment and size.
BUILTIN_FOR = {("free", "20x20"): "free", ("free", "40x40"): "free-40",
               ("outdoor", "30x30"): "outdoor", ("outdoor", "40x40"): "outdoor-40",
               ("bar-maze", "30x30"): "bar-maze", ("office", "40x40"): "office",
               ("living-room", "20x20"): "living-room",
               ("circular-maze", "30x30"): "circular-maze"}

# Table 3 (A-STC columns): scale, robots, rows, cols, blocked cells, LB (s),
# makespan (s), running time (s).  Each robot is auctioneer in turn here.
PAPER_TABLE3 = (
    ("small", 2, 20, 20, 0, 2.000e2, 2.000e2, 4.000e-3),
    ("small", 7, 30, 30, 0, 1.285e2, 1.320e2, 1.800e-2),
    ("small", 5, 16, 16, 20, 4.720e1, 4.800e1, 1.000e-3),
    ("small", 7, 30, 40, 164, 1.480e2, 1.760e2, 4.200e-2),
    ("medium", 10, 64, 44, 0, 2.816e2, 2.840e2, 2.500e-1),
    ("medium", 15, 64, 64, 0, 2.730e2, 2.760e2, 1.100e-1),
    ("medium", 20, 64, 64, 0, 2.048e2, 2.080e2, 2.220e-1),
    ("medium", 10, 64, 48, 320, 2.752e2, 2.800e2, 8.200e-2),
    ("medium", 15, 64, 64, 640, 2.304e2, 2.440e2, 6.130e-1),
    ("medium", 20, 64, 64, 1272, 1.412e2, 1.640e2, 2.860e-1),
    ("large", 40, 80, 80, 0, 1.600e2, 2.040e2, 1.016e0),
    ("large", 60, 100, 100, 0, 1.667e2, 1.840e2, 1.737e0),
    ("large", 80, 100, 100, 0, 1.250e2, 1.440e2, 1.126e0),
    ("large", 40, 80, 80, 1204, 1.299e2, 1.520e2, 5.750e-1),
    ("large", 60, 100, 100, 1612, 1.398e2, 1.760e2, 3.956e0),
    ("large", 80, 100, 100, 1612, 1.049e2, 1.200e2, 7.130e-1),
)
# --quick's Table 3 classes (indices into PAPER_TABLE3).
QUICK_TABLE3 = (0, 2, 3, 4, 9, 14)

# The real maps: file, starts file (None: random starts), robots, cell size (m).
REAL_MAPS = (
    ("floor_large.map", "floor_large.starts", None, None),
    ("terrain_large.map", "terrain_large.starts", None, None),
    ("ht_chantry.map", "ht_chantry.starts", None, None),
    ("ht_chantry-partial-0.109-0.map", "ht_chantry-partial-0.109-0.starts", None, None),
    ("ht_chantry-partial-0.200-5.map", "ht_chantry-partial-0.200-5.starts", None, None),
    ("AR0205SR.map", "AR0205SR.starts", None, None),
    ("AR0205SR-partial-0.055-3.map", "AR0205SR-partial-0.055-3.starts", None, None),
    ("NewYork1.map", "NewYork1.starts", None, None),
    ("indoor_real.yaml", None, 8, 0.5),
)
QUICK_REAL = ("floor_large.map", "terrain_large.map", "indoor_real.yaml")

# Zenoh runs only the rows that fit this 2-core machine.
ZENOH_MAX_ROBOTS = 20
ZENOH_MAX_SIDE = 64


def digits4_unit(x: float) -> float:
    """One unit in the 4th significant digit of x (the paper prints 4 digits)."""
    if x == 0:
        return 1e-12
    return 10.0 ** (math.floor(math.log10(abs(x))) - 3)


def same_to_4_digits(ours: float, paper: float) -> bool:
    """The paper's 4-digit figure is ours rounded or truncated (900/7 = 128.57
    is printed 1.285e2)."""
    return abs(ours - paper) < digits4_unit(paper) * (1 + 1e-9)


# -- rows ------------------------------------------------------------------------

@dataclass(frozen=True)
class Row:
    """One planning instance of the bench."""
    section: str                 # "table2" | "table3" | "real"
    id: str                      # unique in a suite
    group: str                   # aggregation key (a Table 3 class; else = id)
    map_spec: str                # for stc.maps.load_map
    robots: int
    starts: str = "default"      # "default" | "random" | path of a .starts file
    start_seed: int | None = None
    cell_size: float | None = None
    auctioneer: str = "round-robin"
    label: str = ""              # the map as the report names it
    paper: dict = field(default_factory=dict, hash=False, compare=False)

    @property
    def name(self) -> str:
        return self.label or self.map_spec


def table2_rows() -> list[Row]:
    out = []
    for env, n, size, lb, mk, rc in PAPER_TABLE2:
        spec = BUILTIN_FOR[(env, size)]
        gm = _load(spec, None)
        default = n == gm.default_robots
        out.append(Row("table2", f"{spec}/{n}", f"{spec}/{n}", spec, n,
                       starts="default" if default else "random",
                       start_seed=None if default else TABLE2_START_SEED,
                       auctioneer="min-cost", label=f"{env} {size}",
                       paper={"lower_bound": lb, "makespan": mk, "repeated_coverage": rc}))
    return out


def table3_class_id(i: int) -> str:
    _, n, r, c, k, *_ = PAPER_TABLE3[i]
    return f"{r}x{c}/{n}r/{k}b"


def table3_rows(seeds: int, classes: tuple[int, ...] | None = None) -> list[Row]:
    out = []
    for i in (classes if classes is not None else range(len(PAPER_TABLE3))):
        scale, n, r, c, k, lb, mk, rt = PAPER_TABLE3[i]
        cid = table3_class_id(i)
        for s in range(seeds):
            out.append(Row("table3", f"{cid}/s{s}", cid, f"random:{r}x{c}:{k}:mega:{s}", n,
                           starts="random", start_seed=s, auctioneer="round-robin",
                           label=f"{scale} {r}x{c}, {k} blocked",
                           paper={"lower_bound": lb, "makespan": mk, "runtime_s": rt}))
    return out


def real_rows(names: tuple[str, ...] | None = None, base: Path = BENCHMARKS_DIR) -> list[Row]:
    out = []
    for fname, starts, n, cell in REAL_MAPS:
        if names is not None and fname not in names:
            continue
        stem = fname.rsplit(".", 1)[0]
        path = base / fname
        if starts is not None:
            out.append(Row("real", stem, stem, str(path), 0, starts=str(base / starts),
                           label=fname))
        else:
            out.append(Row("real", stem, stem, str(path), n, starts="random",
                           start_seed=REAL_RANDOM_SEED, cell_size=cell,
                           label=f"{fname} @ {cell} m"))
    return out


@lru_cache(maxsize=64)
def _load(spec: str, cell_size: float | None) -> GridMap:
    from stc.maps import load_map

    return load_map(spec, cell_size=cell_size)


def resolve(row: Row) -> tuple[GridMap, list[tuple[int, int]], str]:
    """The row's map, starts and a description of where the starts came from."""
    from stc.maps import load_starts_file, random_starts

    gm = _load(row.map_spec, row.cell_size)
    if row.starts == "default":
        if not gm.default_starts or len(gm.default_starts) != row.robots:
            raise BenchError(f"{row.id}: map has no default starts for {row.robots} robots")
        return gm, list(gm.default_starts), "default"
    if row.starts == "random":
        return gm, random_starts(gm, row.robots, row.start_seed or 0), f"random seed {row.start_seed}"
    starts = load_starts_file(row.starts)
    return gm, starts, Path(row.starts).name


def lower_bound(gm: GridMap, starts) -> float:
    """The paper's LB: reachable free cells / robots."""
    return float(reachable_cells(gm.free, list(starts)).sum()) / len(starts)


def mega_cells(free: np.ndarray) -> int:
    """Mega cells (2x2 blocks, outside counts as blocked) with a free cell."""
    rows, cols = free.shape
    pad = np.zeros((rows + rows % 2, cols + cols % 2), dtype=bool)
    pad[:rows, :cols] = free
    blocks = pad.reshape(pad.shape[0] // 2, 2, pad.shape[1] // 2, 2).any(axis=(1, 3))
    return int(blocks.sum())


def mega_bound(free: np.ndarray, starts) -> int:
    """Issue 6's mega-cell bound 4 ceil(M / n), M = mega cells holding a
    reachable free cell: the best an STC-style plan can do on a map whose mega
    cells are all wholly free (each of a robot's mega cells costs 4 steps)."""
    reach = reachable_cells(free, list(starts))
    return 4 * math.ceil(mega_cells(reach) / len(starts))


_CUT_BOUNDS: dict = {}


def start_bound(gm: GridMap, starts):
    """``stc.bounds``' cut bound for these starts (issue 6's Table 2 rows): no
    plan whose robots own disjoint connected areas has a smaller makespan.  The
    map's cut structure is kept, so many start sets on one map cost little."""
    from stc.bounds import CutBound, reachable_vertices
    from stc.graph import build_graph
    from stc.roots import assign_roots

    g = build_graph(gm.free)
    roots = [r.vertex for r in assign_roots(g, list(starts))]
    reach = reachable_vertices(g, roots)
    key = (gm.free.shape, gm.free.tobytes(), frozenset(reach))
    if key not in _CUT_BOUNDS:
        if len(_CUT_BOUNDS) >= 8:
            _CUT_BOUNDS.clear()
        _CUT_BOUNDS[key] = CutBound(g, reach)
    return _CUT_BOUNDS[key].bound(roots)


def check_paper_lb(row: Row, lb: float) -> None:
    paper = row.paper.get("lower_bound")
    if paper is not None and not same_to_4_digits(lb, paper):
        raise BenchError(f"{row.id}: our lower bound {lb:.4f} is not the paper's {paper:.4g}")


# -- running rows ---------------------------------------------------------------

CSV_COLUMNS = (
    "section", "id", "group", "map", "rows", "cols", "free_cells", "reachable_cells",
    "pockets", "pocket_cells", "robots", "starts", "auctioneer", "mode", "transport",
    "lower_bound", "mega_bound", "start_bound", "target", "makespan", "ratio", "coverage_rate",
    "repeated_coverage", "bias_ratio", "auctions", "messages", "runtime_s", "wall_s",
    "check_ok", "changed_by_improve", "same_as_in_process", "error",
    "paper_lower_bound", "paper_makespan", "paper_rc", "paper_runtime_s",
)


def _config(row: Row, mode: str, transport: str) -> RunConfig:
    # (the bench's modes are issue 6's, areas holding their starts; the travel
    # model of issue 15 is measured by benchmarks/travel.py)
    return RunConfig(auctioneer=row.auctioneer, seed=row.start_seed, transport=transport,
                     improve=(mode == "improved"), travel="never")


def plan_row(row: Row, mode: str, transport: str = "in-process"):
    """Plan one row as the bench does; returns (PlanResult, wall seconds)."""
    gm, starts, _ = resolve(row)
    cfg = _config(row, mode, transport)
    t0 = time.perf_counter()
    if transport == "in-process":
        from .planner import plan_in_process

        res = plan_in_process(gm, starts, cfg)
    else:
        import asyncio

        from .swarm import SwarmOptions, plan_over_zenoh

        res = asyncio.run(plan_over_zenoh(gm, starts, cfg, SwarmOptions()))
    return res, time.perf_counter() - t0


def _paths(plan: dict) -> list:
    return [r["path"] for r in plan["robots"]]


def run_row(row: Row, mode: str, transport: str = "in-process") -> tuple[dict, dict | None]:
    """Plan and check one row; returns (CSV record, plan or None on error)."""
    from stc.checker import check_plan

    try:
        gm, starts, starts_desc = resolve(row)
    except Exception as e:  # e.g. a map file that is not there: reported, not fatal
        rec = {c: "" for c in CSV_COLUMNS}
        rec.update(section=row.section, id=row.id, group=row.group, map=row.name,
                   robots=row.robots, mode=mode, transport=transport, check_ok=False,
                   error=f"{type(e).__name__}: {e}"[:300])
        return rec, None
    reach = reachable_cells(gm.free, starts)
    lb = float(reach.sum()) / len(starts)
    check_paper_lb(row, lb)
    mb = mega_bound(gm.free, starts)
    sb = start_bound(gm, starts).makespan if row.section == "table2" else ""
    rec = {c: "" for c in CSV_COLUMNS}
    rec.update(section=row.section, id=row.id, group=row.group, map=row.name, rows=gm.rows,
               cols=gm.cols, free_cells=int(gm.free.sum()), reachable_cells=int(reach.sum()),
               robots=len(starts), starts=starts_desc, auctioneer=row.auctioneer, mode=mode,
               transport=transport, lower_bound=round(lb, 6), mega_bound=mb, start_bound=sb,
               target=round(max(TARGET_FACTOR * lb, mb), 6),
               paper_lower_bound=row.paper.get("lower_bound", ""),
               paper_makespan=row.paper.get("makespan", ""),
               paper_rc=row.paper.get("repeated_coverage", ""),
               paper_runtime_s=row.paper.get("runtime_s", ""))
    try:
        res, wall = plan_row(row, mode, transport)
    except Exception as e:  # a failed row is reported, the bench goes on
        rec.update(check_ok=False, error=f"{type(e).__name__}: {e}"[:300])
        return rec, None
    m = res.plan["metrics"]
    chk = check_plan(res.plan)
    messages = m["messages"] if transport != "in-process" else res.stats.get("sent", 0)
    rec.update(pockets=len(res.pockets), pocket_cells=int(sum(res.pockets)),
               makespan=m["makespan"], ratio=round(m["makespan"] / lb, 6),
               coverage_rate=m["coverage_rate"], repeated_coverage=m["repeated_coverage"],
               bias_ratio=m["bias_ratio"], auctions=m["auctions"], messages=messages,
               runtime_s=m["runtime_s"], wall_s=round(wall, 4), check_ok=chk.ok,
               error="; ".join(chk.problems)[:300])
    if abs(m["lower_bound"] - lb) > 1e-4:
        rec["error"] = (rec["error"] + f"; plan LB {m['lower_bound']} != {lb:.6f}").strip("; ")
        rec["check_ok"] = False
    if sb != "" and m["makespan"] < sb:  # the bound or the plan is wrong
        rec["error"] = (rec["error"] + f"; makespan under the start bound {sb}").strip("; ")
        rec["check_ok"] = False
    return rec, res.plan


def zenoh_fits(row: Row, gm: GridMap | None = None) -> bool:
    gm = gm or _load(row.map_spec, row.cell_size)
    n = row.robots or len(resolve(row)[1])
    return n <= ZENOH_MAX_ROBOTS and max(gm.rows, gm.cols) <= ZENOH_MAX_SIDE


class Progress:
    """Progress lines on stderr."""

    def __init__(self, enabled: bool = True, stream=None):
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if self.enabled:
            el = time.perf_counter() - self.t0
            print(f"[bench {int(el // 60)}:{el % 60:04.1f}] {msg}", file=self.stream, flush=True)


def run_rows(rows: list[Row], modes=MODES, transport: str = "in-process",
             progress: Progress | None = None) -> list[dict]:
    """Plan every row in every mode in process, and over Zenoh too when
    ``transport == "zenoh"`` (for the rows that fit); returns the CSV records."""
    progress = progress or Progress(False)
    records = []
    total = len(rows)
    for k, row in enumerate(rows, start=1):
        plans = {}
        for mode in modes:
            rec, plan = run_row(row, mode)
            plans[mode] = plan
            records.append(rec)
            progress(_row_line(k, total, rec))
        if "paper" in plans and "improved" in plans:
            imp = next(r for r in reversed(records) if r["mode"] == "improved")
            if plans["paper"] is not None and plans["improved"] is not None:
                imp["changed_by_improve"] = _paths(plans["paper"]) != _paths(plans["improved"])
        if transport == "zenoh" and plans.get(modes[0]) is not None and zenoh_fits(row):
            for mode in modes:
                rec, plan = run_row(row, mode, "zenoh")
                if plan is not None and plans.get(mode) is not None:
                    rec["same_as_in_process"] = _paths(plan) == _paths(plans[mode])
                records.append(rec)
                progress(_row_line(k, total, rec))
    return records


def _row_line(k: int, total: int, rec: dict) -> str:
    head = f"{rec['section']} {k}/{total} {rec['id']} {rec['mode']} {rec['transport']}:"
    if rec["makespan"] == "":
        return f"{head} FAILED {rec['error']}"
    ok = "ok" if rec["check_ok"] else f"CHECK FAILED {rec['error']}"
    return (f"{head} makespan {rec['makespan']} ({rec['ratio']:.3f} LB), "
            f"{rec['wall_s']:.2f} s, {ok}")


# -- the sweeps (Figs. 7 and 8) ------------------------------------------------

@dataclass(frozen=True)
class Sweeps:
    fig7_maps: tuple[str, ...] = ("random:40x40:0.1:unit:1", "random:40x40:0.2:unit:2")
    fig7_robots: tuple[int, ...] = tuple(range(1, 11))
    fig7_start_sets: int = 10
    fig8_maps: tuple[str, ...] = ("random:40x40:0.1:unit:1", "random:40x40:0.2:unit:2")
    fig8_robots: tuple[int, ...] = (2, 6, 10)
    fig8_orders: int = 200
    # Table 2's rows with random starts, planned again from start seeds 0..S-1:
    # the paper does not give its starts, so one seed alone says little.
    table2_start_seeds: int = 20


QUICK_SWEEPS = Sweeps(fig7_maps=("random:40x40:0.1:unit:1",), fig7_start_sets=2,
                      fig8_maps=("random:40x40:0.1:unit:1",), fig8_robots=(2, 6, 10),
                      fig8_orders=20, table2_start_seeds=3)


def fig8_orders(n: int, orders: int) -> list[tuple[int, ...]]:
    """The sequential order (robot ids 0..n-1) then ``orders`` random ones."""
    rng = np.random.default_rng(FIG8_PERM_SEED * 1000 + n)
    return [tuple(range(n))] + [tuple(int(x) for x in rng.permutation(n)) for _ in range(orders)]


def _sweep_task(task: tuple) -> list[dict]:
    """One chunk of a sweep (run in a worker process when --jobs > 1)."""
    from stc.maps import random_starts

    from .planner import plan_in_process

    kind, spec, n, mode, items, auctioneer = task
    gm = _load(spec, None)
    out = []
    for item in items:
        if kind in ("fig7", "starts"):
            starts = random_starts(gm, n, item)
        else:
            k, order = item
            base = random_starts(gm, n, FIG_START_SEED0)
            starts = [base[i] for i in order]
        res = plan_in_process(gm, starts, RunConfig(auctioneer=auctioneer,
                                                    improve=(mode == "improved")))
        m = res.plan["metrics"]
        rec = {"map": spec, "robots": n, "mode": mode, "makespan": m["makespan"],
               "lower_bound": m["lower_bound"], "bias_ratio": m["bias_ratio"],
               "repeated_coverage": m["repeated_coverage"],
               "coverage_rate": m["coverage_rate"], "runtime_s": m["runtime_s"]}
        if kind in ("fig7", "starts"):
            rec["start_seed"] = item
            if kind == "starts":
                rec["start_bound"] = start_bound(gm, starts).makespan
        else:
            rec["order"] = " ".join(map(str, order))
            rec["sequential"] = k == 0  # the first is the sequential order 0..n-1
        out.append(rec)
    return out


def run_sweeps(sw: Sweeps, modes=MODES, jobs: int = 1, progress: Progress | None = None,
               table2: list[Row] = ()) -> tuple[list[dict], list[dict], list[dict]]:
    """Fig. 7, Fig. 8 and the Table 2 start seeds (rows of ``table2`` with
    random starts), each a list of records."""
    progress = progress or Progress(False)
    tasks = []
    for spec in sw.fig7_maps:
        for n in sw.fig7_robots:
            for mode in modes:
                seeds = [FIG_START_SEED0 + s for s in range(sw.fig7_start_sets)]
                tasks.append(("fig7", spec, n, mode, seeds, "round-robin"))
    for spec in sw.fig8_maps:
        for n in sw.fig8_robots:
            orders = list(enumerate(fig8_orders(n, sw.fig8_orders)))
            for mode in modes:
                for i in range(0, len(orders), 25):
                    tasks.append(("fig8", spec, n, mode, orders[i:i + 25], "round-robin"))
    for row in table2:
        if row.starts == "random":
            for mode in modes:
                seeds = list(range(sw.table2_start_seeds))
                for i in range(0, len(seeds), 10):
                    tasks.append(("starts", row.map_spec, row.robots, mode, seeds[i:i + 10],
                                  row.auctioneer))
    results: list[list[dict]] = [None] * len(tasks)  # type: ignore[list-item]
    runs = sum(len(t[4]) for t in tasks)
    progress(f"sweeps: {runs} plans (Fig. 7, Fig. 8, Table 2 start seeds) on {jobs} worker(s)")
    done = 0
    if jobs > 1 and len(tasks) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as ex:
            futs = {ex.submit(_sweep_task, t): i for i, t in enumerate(tasks)}
            for f in as_completed(futs):
                results[futs[f]] = f.result()
                done += 1
                if done % max(1, len(tasks) // 10) == 0 or done == len(tasks):
                    progress(f"sweeps: {done}/{len(tasks)} chunks")
    else:
        for i, t in enumerate(tasks):
            results[i] = _sweep_task(t)
            done += 1
            if done % max(1, len(tasks) // 10) == 0 or done == len(tasks):
                progress(f"sweeps: {done}/{len(tasks)} chunks")
    out: dict[str, list[dict]] = {"fig7": [], "fig8": [], "starts": []}
    for t, res in zip(tasks, results):
        out[t[0]].extend(res)
    return out["fig7"], out["fig8"], out["starts"]


# -- a whole bench ---------------------------------------------------------------

@dataclass
class Suite:
    table2: list[Row] = field(default_factory=list)
    table3: list[Row] = field(default_factory=list)
    real: list[Row] = field(default_factory=list)
    sweeps: Sweeps | None = None

    @property
    def rows(self) -> list[Row]:
        return self.table2 + self.table3 + self.real


def default_suite(quick: bool = False, seeds: int | None = None) -> Suite:
    seeds = seeds if seeds is not None else (1 if quick else 3)
    return Suite(table2=table2_rows(),
                 table3=table3_rows(seeds, QUICK_TABLE3 if quick else None),
                 real=real_rows(QUICK_REAL if quick else None),
                 sweeps=QUICK_SWEEPS if quick else Sweeps())


@dataclass
class BenchResult:
    records: list[dict]
    fig7: list[dict]
    fig8: list[dict]
    files: list[Path]
    ok: bool
    wall_s: float
    starts: list[dict] = field(default_factory=list)   # Table 2 start seeds


def run_bench(out: Path, suite: Suite, *, transport: str = "in-process", jobs: int = 1,
              command: str = "astc-swarm bench", progress: Progress | None = None,
              modes=MODES) -> BenchResult:
    """Run a suite and write its report into ``out``."""
    progress = progress or Progress(False)
    t0 = time.perf_counter()
    load0 = _loadavg()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    records = run_rows(suite.rows, modes, transport, progress)
    fig7, fig8, starts = (run_sweeps(suite.sweeps, modes, jobs, progress, suite.table2)
                          if suite.sweeps else ([], [], []))
    wall = time.perf_counter() - t0
    files = write_report(out, records, fig7, fig8, command=command, wall_s=wall,
                         transport=transport, suite=suite, load=(load0, _loadavg()),
                         starts=starts)
    ok = all(r["check_ok"] is True and r["coverage_rate"] == 1.0 for r in records)
    progress(f"wrote {', '.join(str(f) for f in files)}")
    return BenchResult(records, fig7, fig8, files, ok, wall, starts)


# -- writing the report ---------------------------------------------------------

def _num(x, fmt="{:.3f}") -> str:
    if x == "" or x is None:
        return "-"
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return fmt.format(x)


def _mean(xs) -> float:
    xs = [x for x in xs if x != "" and x is not None]
    return statistics.fmean(xs) if xs else float("nan")


def _md_table(head: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in body]
    return "\n".join(lines)


def write_csv(path: Path, records: list[dict], columns=None) -> None:
    columns = list(columns or (records[0].keys() if records else CSV_COLUMNS))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in records:
        w.writerow(r)
    path.write_text(buf.getvalue())


def machine_info() -> dict:
    info = {"nproc": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "cpu": platform.processor() or "?"}
    try:
        info["nproc"] = len(os.sched_getaffinity(0))
    except AttributeError:
        pass
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                info["memory"] = f"{int(line.split()[1]) / 2**20:.1f} GiB"
                break
    except OSError:
        pass
    return info


def _by(records, **eq) -> list[dict]:
    return [r for r in records if all(r[k] == v for k, v in eq.items())]


def _ok_mark(ok: bool) -> str:
    return "pass" if ok else "FAIL"


def table3_summary(records: list[dict]) -> list[dict]:
    """One dict per Table 3 class and mode (in-process runs)."""
    out = []
    groups = list(dict.fromkeys(r["group"] for r in records if r["section"] == "table3"))
    for g in groups:
        for mode in MODES:
            rs = [r for r in _by(records, section="table3", group=g, mode=mode,
                                 transport="in-process") if r["makespan"] != ""]
            if not rs:
                continue
            out.append({
                "group": g, "mode": mode, "map": rs[0]["map"], "robots": rs[0]["robots"],
                "seeds": len(rs), "lower_bound": _mean(r["lower_bound"] for r in rs),
                "paper_lower_bound": rs[0]["paper_lower_bound"],
                "paper_makespan": rs[0]["paper_makespan"],
                "paper_runtime_s": rs[0]["paper_runtime_s"],
                "makespan": _mean(r["makespan"] for r in rs),
                "worst_makespan": max(r["makespan"] for r in rs),
                "mean_ratio": _mean(r["ratio"] for r in rs),
                "worst_ratio": max(r["ratio"] for r in rs),
                "mega_bound": max(r["mega_bound"] for r in rs),
                "target": _mean(r["target"] for r in rs),
                "pass": all(r["makespan"] <= r["target"] + 1e-9 for r in rs),
                "rc": _mean(r["repeated_coverage"] for r in rs),
                "br": _mean(r["bias_ratio"] for r in rs),
                "runtime_s": _mean(r["runtime_s"] for r in rs),
                "messages": _mean(r["messages"] for r in rs),
                "check_ok": all(r["check_ok"] is True for r in rs),
            })
    return out


def _targets(records: list[dict], t3: list[dict]) -> list[tuple[str, str, str]]:
    """Issue 6's 'done when' items, measured: (item, figure, pass/FAIL)."""
    out = []
    imp3 = [s for s in t3 if s["mode"] == "improved"]
    if imp3:
        n_ok = sum(s["pass"] for s in imp3)
        out.append(("Table 3: every class (all seeds) makespan <= max(1.05 LB, mega bound)",
                    f"{n_ok}/{len(imp3)} classes", _ok_mark(n_ok == len(imp3))))
    # the improved mode's Table 2 rows, by id
    t2 = {r["id"]: r for r in _by(records, section="table2", transport="in-process", mode="improved")
          if r["makespan"] != ""}
    ids = list(t2)
    if ids:
        worse = [i for i, r in t2.items() if r["makespan"] > r["paper_makespan"]
                 or r["repeated_coverage"] > r["paper_rc"] + 0.5 * digits4_unit(max(r["paper_rc"], 1e-3))]
        mk = _mean(r["makespan"] / r["paper_makespan"] for r in t2.values())
        rc_ours = _mean(r["repeated_coverage"] for r in t2.values())
        rc_paper = _mean(r["paper_rc"] for r in t2.values())
        beyond = [f"{i} ({t2[i]['start_bound']} > {t2[i]['paper_makespan']:.0f})"
                  for i in worse if _above(t2[i]["start_bound"], t2[i]["paper_makespan"])]
        out.append(("Table 2: makespan and Rc no worse than the paper's A-STC on every row",
                    f"{len(ids) - len(worse)}/{len(ids)} rows" + (f" (worse: {', '.join(worse)})" if worse else "")
                    + (f"; start bound above the paper's makespan, so out of reach for any plan with "
                       f"disjoint connected areas from these starts: {', '.join(beyond)}" if beyond else ""),
                    _ok_mark(not worse)))
        out.append(("Table 2: better on average (mean makespan / paper's < 1, mean Rc < paper's)",
                    f"makespan {mk:.3f}x paper's, Rc {rc_ours:.4f} vs {rc_paper:.4f}",
                    _ok_mark(mk < 1 and rc_ours < rc_paper)))
    for sec in ("table2", "table3", "real"):
        p = sum(r["runtime_s"] for r in _by(records, section=sec, mode="paper", transport="in-process")
                if r["runtime_s"] != "")
        i = sum(r["runtime_s"] for r in _by(records, section=sec, mode="improved", transport="in-process")
                if r["runtime_s"] != "")
        if p > 0 and i > 0:
            out.append((f"runtime {sec}: improved <= 2x paper-only (total over the section)",
                        f"{i:.2f} s vs {p:.2f} s ({i / p:.2f}x)", _ok_mark(i <= 2 * p)))
    big = [s for s in imp3 if s["group"] == "100x100/60r/1612b"]
    if big:
        out.append(("100x100 / 60 robots / 1612 blocked: improved runtime < paper's 3.956 s",
                    f"{big[0]['runtime_s']:.3f} s (mean of {big[0]['seeds']})",
                    _ok_mark(big[0]["runtime_s"] < 3.956)))
    z = [r for r in records if r["transport"] == "zenoh" and r["mode"] == "improved"]
    if z:
        same = sum(r["same_as_in_process"] is True for r in z)
        out.append(("over Zenoh the improved plan equals the in-process one",
                    f"{same}/{len(z)} rows", _ok_mark(same == len(z))))
    return out


COLUMN_NOTES = """\
- **LB** (lower bound, the paper's section 4): reachable free unit cells / robots, in time
  steps (one step = one cell at velocity D; the paper's "(s)"). *paper LB* is the paper's
  printed figure; ours must agree with it to its 4 printed digits (checked: the bench stops
  otherwise).
- **makespan**: the longest robot path, in cells (`len(path)`, the start cell included, as in
  the paper: 200 for 2 robots on a free 20x20). **ratio** = makespan / LB.
- **Rc** (repeated coverage, Eq. 17), **Cr** (coverage rate, Eq. 16: 1.000 = complete), **Br**
  (bias ratio of the estimated makespan, Eq. 15).
- **start bound** (Table 2): no plan whose robots own disjoint connected areas holding their
  starts (the paper's A-STC included) has a smaller makespan from these starts
  (`stc.bounds`): where one or two vertices cut a part of the map off, the part and the cut
  can only be covered by the robots starting in the part and the cut vertices' owners.
  Where it is above the paper's makespan, the paper's figure is out of reach on our map and
  starts.
- **mega bound** = 4 ceil(M / n), M = mega cells (2x2 blocks) holding a reachable free cell; on
  maps whose mega cells are wholly free or wholly blocked (Table 3) no STC plan does better.
  **target** = max(1.05 LB, mega bound) (issue 6); **pass** = every seed of the class is at or
  under its target.
- **runtime**: the planner's own time (`metrics.runtime_s`: graph, auction, improvement if on,
  paths), map loading and checking excluded; over Zenoh it is end to end, agent processes
  started included. **wall**: the bench's time around the planning call.
- **messages**: messages sent on the bus (in-process: the in-memory bus; Zenoh: puts of the
  coordinator and all agents).
- **check**: `stc.checker.check_plan` (complete, valid moves, no collisions, disjoint connected
  trees) passed and the plan's LB is ours.
- **modes**: *paper* = `RunConfig(improve=False)`, the paper's A-STC alone; *improved* =
  `RunConfig(improve=True)` (issue 6's improvement phase). *changed* = the improved plan's paths
  differ from the paper mode's.
- **pockets**: free areas no robot can reach (count and cells): reported, not covered, not failed."""


def _above(bound, makespan) -> bool:
    return bound != "" and makespan != "" and bound > makespan


def _loadavg() -> float | None:
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def write_report(out: Path, records: list[dict], fig7: list[dict], fig8: list[dict], *,
                 command: str, wall_s: float, transport: str, suite: Suite,
                 load: tuple[float | None, float | None] = (None, None),
                 starts: list[dict] = ()) -> list[Path]:
    out = Path(out)
    files = []
    write_csv(out / "report.csv", records, CSV_COLUMNS)
    files.append(out / "report.csv")
    if starts:
        write_csv(out / "table2_starts.csv", starts)
        files.append(out / "table2_starts.csv")
    if fig7:
        write_csv(out / "fig7.csv", fig7)
        files.append(out / "fig7.csv")
    if fig8:
        write_csv(out / "fig8.csv", fig8)
        files.append(out / "fig8.csv")
    pngs = write_plots(out, records, fig7, fig8)
    files += pngs

    mi = machine_info()
    t3 = table3_summary(records)
    md = [f"# astc-swarm bench report", "",
          f"Made by: `{command}`", "",
          f"- date: {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
          f"- machine: {mi['nproc']} CPUs ({mi['cpu']}), {mi.get('memory', '?')}, {mi['platform']}",
          f"- python {mi['python']}, numpy {np.__version__}",
          f"- transport: in-process" + (" and Zenoh (rows with <= 20 robots on <= 64x64)"
                                       if transport == "zenoh" else ""),
          f"- bench wall time: {wall_s:.1f} s; 1-minute load average {_num(load[0], '{:.1f}')} "
          f"at the start, {_num(load[1], '{:.1f}')} at the end (runtimes are wall-clock times "
          "on a shared machine: a load above the CPU count inflates them)", ""]
    bad = [r for r in records if r["check_ok"] is not True]
    md += ["**All plans complete and valid.**" if not bad else
           f"**{len(bad)} plan(s) FAILED**: " + "; ".join(f"{r['id']} {r['mode']} {r['transport']}: "
                                                         f"{r['error']}" for r in bad[:10]), ""]
    imp = [r for r in records if r["mode"] == "improved" and r["transport"] == "in-process"]
    if imp:
        changed = sum(r["changed_by_improve"] is True for r in imp)
        md += [f"Improvement phase: `improve=True` changed the plan of {changed} of {len(imp)} rows"
               + (" (it has not landed yet, or it finds nothing to improve: both modes are equal)."
                  if changed == 0 else "."), ""]
    md += ["## Columns", "", COLUMN_NOTES, ""]

    targets = _targets(records, t3)
    if targets:
        md += ["## Issue 6 targets (improved mode)", "",
               _md_table(["target", "measured", ""], [list(t) for t in targets]), ""]

    t2 = _by(records, section="table2", transport="in-process")
    if t2:
        md += ["## Table 2: the paper's environments", "",
               "Built-in maps with the paper's free-cell counts; the robot with the minimum "
               "estimated cost is auctioneer (as in the paper). Starts: the map's default starts "
               f"for its default robot count, otherwise `random_starts(map, n, seed={TABLE2_START_SEED})`.",
               ""]
        body = []
        for row in suite.table2:
            p = next((r for r in t2 if r["id"] == row.id and r["mode"] == "paper"), None)
            i = next((r for r in t2 if r["id"] == row.id and r["mode"] == "improved"), None)
            if p is None and i is None:
                continue
            a = p or i
            body.append([a["map"], a["id"].split("/")[0], a["robots"], a["starts"],
                         _num(a["paper_lower_bound"], "{:.4g}"), _num(a["lower_bound"], "{:.2f}"),
                         _num(a["start_bound"], "{}"), _num(a["paper_makespan"], "{:.0f}"), _num(a["paper_rc"], "{:.4f}"),
                         *_mode_cells(p, t2_cols=True), *_mode_cells(i, t2_cols=True),
                         "yes" if i and i["changed_by_improve"] is True else ""])
        md += [_md_table(["environment", "map", "robots", "starts", "paper LB", "LB",
                          "start bound", "paper makespan", "paper Rc",
                          "paper-mode makespan", "ratio", "Rc", "Br", "runtime s", "msgs",
                          "improved makespan", "ratio", "Rc", "Br", "runtime s", "msgs",
                          "changed"], body), ""]
        md += [_t2_summary(t2), ""]
        if starts:
            md += _t2_starts_section(starts, suite)

    if t3:
        md += ["## Table 3: random maps with mega-cell obstacles", "",
               "Maps `random:ROWSxCOLS:BLOCKED:mega:SEED` (whole 2x2 blocks, free space connected), "
               "starts `random_starts(map, n, SEED)`, seeds 0..S-1; each robot is auctioneer in "
               "turn (as in the paper). Means over the seeds; *worst* = the seed with the "
               "highest ratio.", ""]
        body = []
        groups = list(dict.fromkeys(s["group"] for s in t3))
        for g in groups:
            p = next((s for s in t3 if s["group"] == g and s["mode"] == "paper"), None)
            i = next((s for s in t3 if s["group"] == g and s["mode"] == "improved"), None)
            a = p or i
            body.append([a["map"], a["robots"], a["seeds"], _num(a["paper_lower_bound"], "{:.4g}"),
                         _num(a["lower_bound"], "{:.2f}"), a["mega_bound"], _num(a["target"], "{:.1f}"),
                         _num(a["paper_makespan"], "{:.0f}"), _num(a["paper_runtime_s"], "{:.3f}"),
                         *_t3_cells(p), *_t3_cells(i)])
        md += [_md_table(["class", "robots", "seeds", "paper LB", "LB", "mega bound", "target",
                          "paper makespan", "paper runtime s",
                          "paper-mode makespan", "mean ratio", "worst ratio", "runtime s", "pass",
                          "improved makespan", "mean ratio", "worst ratio", "runtime s", "pass"],
                         body), ""]
        for mode in MODES:
            ss = [s for s in t3 if s["mode"] == mode]
            if ss:
                md.append(f"- {mode} mode: mean ratio to LB {_mean(s['mean_ratio'] for s in ss):.3f}, "
                          f"worst {max(s['worst_ratio'] for s in ss):.3f}; "
                          f"{sum(s['pass'] for s in ss)}/{len(ss)} classes at or under target; "
                          f"mean makespan / paper's {_mean(s['makespan'] / s['paper_makespan'] for s in ss):.3f}")
        md.append("")

    real = _by(records, section="real", transport="in-process")
    if real:
        md += ["## Real maps (`../shared/benchmarks`)", "",
               "Each MovingAI map with its `.starts`; `indoor_real.yaml` resampled to 0.5 m "
               f"cells with `random_starts(map, 8, seed={REAL_RANDOM_SEED})`. Round-robin "
               "auctioneer.", ""]
        body = []
        for row in suite.real:
            for mode in MODES:
                r = next((x for x in real if x["id"] == row.id and x["mode"] == mode), None)
                if r is None:
                    continue
                body.append([r["map"], f"{r['rows']}x{r['cols']}", r["free_cells"],
                             r["reachable_cells"], f"{_num(r['pockets'], '{}')} / {_num(r['pocket_cells'], '{}')}",
                             r["robots"], mode, _num(r["lower_bound"], "{:.2f}"), r["mega_bound"],
                             _num(r["makespan"], "{}"), _num(r["ratio"]), _num(r["repeated_coverage"], "{:.4f}"),
                             _num(r["coverage_rate"]), _num(r["runtime_s"], "{:.3f}"),
                             "ok" if r["check_ok"] is True else f"FAIL: {r['error']}"])
        md += [_md_table(["map", "size", "free cells", "reachable", "pockets / cells", "robots",
                          "mode", "LB", "mega bound", "makespan", "ratio", "Rc", "Cr", "runtime s",
                          "check"], body), ""]

    z = [r for r in records if r["transport"] == "zenoh"]
    if z:
        md += ["## Over Zenoh", "",
               "One agent process per robot over Zenoh (embedded router on loopback); only rows "
               f"with <= {ZENOH_MAX_ROBOTS} robots on maps <= {ZENOH_MAX_SIDE}x{ZENOH_MAX_SIDE}. "
               "*same* = the paths equal the in-process plan's.", ""]
        body = []
        for r in z:
            ip = next((x for x in records if x["id"] == r["id"] and x["mode"] == r["mode"]
                       and x["transport"] == "in-process"), None)
            body.append([r["id"], r["robots"], r["mode"], _num(r["makespan"], "{}"),
                         _num(r["messages"], "{}"), _num(ip["messages"] if ip else "", "{}"),
                         _num(r["wall_s"], "{:.2f}"), _num(ip["wall_s"] if ip else "", "{:.3f}"),
                         "yes" if r["same_as_in_process"] is True else "NO",
                         "ok" if r["check_ok"] is True else f"FAIL: {r['error']}"])
        md += [_md_table(["row", "robots", "mode", "makespan", "Zenoh msgs", "in-process msgs",
                          "Zenoh wall s", "in-process wall s", "same", "check"], body), ""]
        zw = [r["wall_s"] for r in z if r["wall_s"] != ""]
        if zw:
            md += [f"Zenoh wall time: total {sum(zw):.1f} s over {len(zw)} runs, "
                   f"max {max(zw):.2f} s.", ""]

    sw = suite.sweeps
    if fig7:
        md += ["## Fig. 7: bias ratio against robots", "",
               f"40x40 maps with unit-cell obstacles (mega cells partially blocked): "
               f"{', '.join('`' + m + '`' for m in sw.fig7_maps)}; {sw.fig7_start_sets} start sets "
               f"per robot count (`random_starts(map, n, {FIG_START_SEED0}+k)`), round-robin "
               "auctioneer. The paper: Br below 0.08 and about flat.", "",
               "![Fig. 7](fig7_bias_ratio.png)", ""]
        md += [_fig7_table(fig7, sw), ""]
        md += ["![makespan against robots](makespan_vs_robots.png)", "",
               "Makespan against robots: the Fig. 7 runs (mean over maps and start sets) with "
               "their mean LB.", ""]
    if fig8:
        md += ["## Fig. 8: makespan over random decision orders", "",
               f"Round-robin auctioneer with the robots' ids permuted (the starts list permuted): "
               f"the sequential order 0..n-1 plus {sw.fig8_orders} random permutations per robot "
               f"count; starts `random_starts(map, n, {FIG_START_SEED0})`. Maps: "
               f"{', '.join('`' + m + '`' for m in sw.fig8_maps)}.", "",
               "![Fig. 8](fig8_decision_orders.png)", "", _fig8_table(fig8), ""]
    if any(p.name == "runtime_vs_size.png" for p in pngs):
        md += ["## Runtime against map size", "",
               "In-process planner runtime against reachable free cells (Table 3 seeds and the real "
               "maps), both modes; the paper's Table 3 running times (C++, Xeon E5 @2.6 GHz) for "
               "reference.", "", "![runtime against size](runtime_vs_size.png)", ""]
    md += ["## Files", "",
           "- `report.csv`: one line per row, mode and transport (the columns above, plus "
           "`auctions`, `wall_s`, `error`).",
           "- `fig7.csv`, `fig8.csv`, `table2_starts.csv`: every sweep run (map, robots, mode, "
           "start seed or order, makespan, LB, Br, Rc, runtime).", ""]
    (out / "report.md").write_text("\n".join(md))
    files.insert(0, out / "report.md")
    return files


def _mode_cells(r: dict | None, t2_cols: bool = False) -> list[str]:
    if r is None or r["makespan"] == "":
        return ["-"] * 6 if t2_cols else ["-"] * 5
    mk = str(r["makespan"]) + ("" if r["check_ok"] is True else " (check FAILED)")
    return [mk, _num(r["ratio"]), _num(r["repeated_coverage"], "{:.4f}"), _num(r["bias_ratio"]),
            _num(r["runtime_s"], "{:.3f}"), _num(r["messages"], "{}")]


def _t3_cells(s: dict | None) -> list[str]:
    if s is None:
        return ["-"] * 5
    return [f"{s['makespan']:.1f}" + ("" if s["check_ok"] else " (check FAILED)"),
            f"{s['mean_ratio']:.3f}", f"{s['worst_ratio']:.3f}", f"{s['runtime_s']:.3f}",
            _ok_mark(s["pass"])]


def _t2_starts_section(starts: list[dict], suite: Suite) -> list[str]:
    n_seeds = suite.sweeps.table2_start_seeds
    body = []
    for row in suite.table2:
        paper = row.paper.get("makespan")
        for mode in MODES:
            got = [r for r in starts if (r["map"], r["robots"], r["mode"]) ==
                   (row.map_spec, row.robots, mode)]
            if not got:
                continue
            mk = sorted(r["makespan"] for r in got)
            seed0 = next((r["makespan"] for r in got if r["start_seed"] == TABLE2_START_SEED), "")
            beyond = sum(_above(r.get("start_bound", ""), paper) for r in got)
            body.append([row.id, mode, _num(paper, "{:.0f}"), f"{sum(m <= paper for m in mk)}/{len(mk)}",
                         f"{beyond}/{len(mk)}",
                         str(mk[0]), _num(statistics.median(mk), "{:g}"), str(mk[-1]),
                         _num(seed0, "{}"),
                         _num(_mean([r["repeated_coverage"] for r in got]), "{:.4f}"),
                         _num(row.paper.get("repeated_coverage"), "{:.4f}")])
    if not body:
        return []
    return ["### Table 2 rows with random starts: start seeds 0.." f"{n_seeds - 1}", "",
            "The paper does not give its starts. The rows above with random starts are planned "
            f"again from `random_starts(map, n, seed)` for {n_seeds} seeds (min-cost auctioneer): "
            "how often each mode is at or under the paper's makespan, and the spread. *Out of "
            "reach*: seeds whose start bound is above the paper's makespan (no plan with disjoint "
            "connected areas reaches it from those starts).", "",
            _md_table(["row", "mode", "paper makespan", "seeds at or under it", "out of reach", "min", "median",
                       "max", f"seed {TABLE2_START_SEED} (above)", "mean Rc", "paper Rc"], body), ""]


def _t2_summary(t2: list[dict]) -> str:
    lines = []
    for mode in MODES:
        rs = [r for r in t2 if r["mode"] == mode and r["makespan"] != ""]
        if not rs:
            continue
        le = sum(r["makespan"] <= r["paper_makespan"] for r in rs)
        lines.append(f"- {mode} mode: mean ratio to LB {_mean(r['ratio'] for r in rs):.3f} "
                     f"(paper's A-STC {_mean(r['paper_makespan'] / r['paper_lower_bound'] for r in rs):.3f}); "
                     f"mean makespan / paper's {_mean(r['makespan'] / r['paper_makespan'] for r in rs):.3f}; "
                     f"makespan <= paper's on {le}/{len(rs)} rows; "
                     f"mean Rc {_mean(r['repeated_coverage'] for r in rs):.4f} "
                     f"(paper's {_mean(r['paper_rc'] for r in rs):.4f}); "
                     f"mean Br {_mean(r['bias_ratio'] for r in rs):.3f}")
    return "\n".join(lines)


def fig7_stats(fig7: list[dict]) -> dict[tuple[str, int], dict]:
    """Per (mode, robots): mean and max Br, mean makespan and LB (over maps and starts)."""
    acc = defaultdict(list)
    for r in fig7:
        acc[(r["mode"], r["robots"])].append(r)
    return {k: {"br_mean": _mean(x["bias_ratio"] for x in v),
                "br_max": max(x["bias_ratio"] for x in v),
                "makespan": _mean(x["makespan"] for x in v),
                "lb": _mean(x["lower_bound"] for x in v),
                "rc": _mean(x["repeated_coverage"] for x in v), "runs": len(v)}
            for k, v in sorted(acc.items())}


def _fig7_table(fig7: list[dict], sw: Sweeps) -> str:
    st = fig7_stats(fig7)
    robots = sorted({k[1] for k in st})
    head = ["robots"]
    for mode in MODES:
        if any(k[0] == mode for k in st):
            head += [f"{mode}: mean Br", "max Br", "mean makespan / LB", "mean Rc"]
    body = []
    for n in robots:
        row = [str(n)]
        for mode in MODES:
            s = st.get((mode, n))
            if s is not None:
                row += [f"{s['br_mean']:.4f}", f"{s['br_max']:.4f}",
                        f"{s['makespan'] / s['lb']:.3f}", f"{s['rc']:.4f}"]
        body.append(row)
    return _md_table(head, body)


def _fig8_table(fig8: list[dict]) -> str:
    acc = defaultdict(list)
    seq = {}
    for r in fig8:
        acc[(r["map"], r["robots"], r["mode"])].append(r["makespan"])
        if r["sequential"]:
            seq[(r["map"], r["robots"], r["mode"])] = r["makespan"]
    body = []
    for (m, n, mode), v in sorted(acc.items(), key=lambda kv: (kv[0][0], kv[0][1], MODES.index(kv[0][2]))):
        body.append([f"`{m}`", n, mode, len(v), seq.get((m, n, mode), "-"), min(v),
                     f"{statistics.median(v):.0f}", max(v), f"{statistics.fmean(v):.1f}",
                     f"{statistics.pstdev(v):.1f}", f"{(max(v) - min(v)) / statistics.fmean(v):.3f}"])
    return _md_table(["map", "robots", "mode", "orders", "sequential", "min", "median", "max",
                      "mean", "std", "(max-min)/mean"], body)


# -- plots -------------------------------------------------------------------------

_MODE_STYLE = {"paper": {"color": "tab:blue", "marker": "o"},
               "improved": {"color": "tab:orange", "marker": "s"}}
_LINES = ("-", "--", ":", "-.")


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _axes(w: float, h: float):
    """A figure of w x h inches with one set of axes."""
    fig = _figure(w, h)
    return fig, fig.add_subplot(1, 1, 1)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(str(path), format="png")
    return path


def _short(spec: str) -> str:
    return spec.replace("random:", "")


def write_plots(out: Path, records: list[dict], fig7: list[dict], fig8: list[dict]) -> list[Path]:
    """The PNGs: Fig. 7, Fig. 8, makespan against robots, runtime against size,
    and Table 3's ratios; returns the files written."""
    files = []
    if fig7:
        files.append(_plot_fig7(out / "fig7_bias_ratio.png", fig7))
        files.append(_plot_makespan(out / "makespan_vs_robots.png", fig7))
    if fig8:
        files.append(_plot_fig8(out / "fig8_decision_orders.png", fig8))
    rt = [r for r in records if r["section"] in ("table3", "real") and r["transport"] == "in-process"
          and r["runtime_s"] != ""]
    if rt:
        files.append(_plot_runtime(out / "runtime_vs_size.png", rt))
    t3 = table3_summary(records)
    if t3:
        files.append(_plot_table3(out / "table3_ratio.png", t3))
    return files


def _by_map_mode(points: list[dict]):
    """{(map, mode): {robots: [points]}}, and the maps in order of appearance."""
    acc = defaultdict(lambda: defaultdict(list))
    for r in points:
        acc[(r["map"], r["mode"])][r["robots"]].append(r)
    return acc, list(dict.fromkeys(r["map"] for r in points))


def _plot_fig7(path: Path, fig7: list[dict]) -> Path:
    fig, ax = _axes(7, 4.5)
    acc, maps = _by_map_mode(fig7)
    for (m, mode), per in acc.items():
        ns = sorted(per)
        ys = [_mean(x["bias_ratio"] for x in per[n]) for n in ns]
        ax.plot(ns, ys, linestyle=_LINES[maps.index(m) % 4], label=f"{_short(m)} ({mode})",
                **_MODE_STYLE[mode])
    ax.axhline(0.08, color="grey", linewidth=0.8, linestyle="--")
    ax.text(1, 0.081, "paper: Br < 0.08", color="grey", fontsize=8, va="bottom")
    ax.set_xlabel("robots")
    ax.set_ylabel("mean bias ratio Br (Eq. 15)")
    ax.set_title("Fig. 7: bias ratio against the number of robots")
    ax.set_xticks(sorted({r["robots"] for r in fig7}))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _plot_makespan(path: Path, fig7: list[dict]) -> Path:
    fig, ax = _axes(7, 4.5)
    acc, maps = _by_map_mode(fig7)
    lb_drawn: set[str] = set()
    for (m, mode), per in acc.items():
        ns = sorted(per)
        ax.plot(ns, [_mean(x["makespan"] for x in per[n]) for n in ns],
                linestyle=_LINES[maps.index(m) % 4], label=f"{_short(m)} ({mode})",
                **_MODE_STYLE[mode])
        if m not in lb_drawn:
            lb_drawn.add(m)
            ax.plot(ns, [_mean(x["lower_bound"] for x in per[n]) for n in ns], color="black",
                    linewidth=0.8, linestyle=_LINES[maps.index(m) % 4],
                    label=f"{_short(m)} LB")
    ax.set_yscale("log")
    ax.set_xlabel("robots")
    ax.set_ylabel("makespan (cells), log scale")
    ax.set_title("Makespan against the number of robots (40x40)")
    ax.set_xticks(sorted({r["robots"] for r in fig7}))
    ax.grid(alpha=0.3, which="both")
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    ax.legend(uniq.values(), uniq.keys(), fontsize=8)
    return _save(fig, path)


def _plot_fig8(path: Path, fig8: list[dict]) -> Path:
    """Small multiples: one panel per (map, robot count), each with its own
    makespan scale, so that a spread of a few cells shows."""
    maps = list(dict.fromkeys(r["map"] for r in fig8))
    ns = sorted({r["robots"] for r in fig8})
    modes = [m for m in MODES if any(r["mode"] == m for r in fig8)]
    fig = _figure(1.9 * len(ns) + 1, 2.6 * len(maps) + 0.8)
    for i, m in enumerate(maps):
        for j, n in enumerate(ns):
            ax = fig.add_subplot(len(maps), len(ns), i * len(ns) + j + 1)
            data, seq = [], []
            for mode in modes:
                rs = [r for r in fig8 if r["map"] == m and r["robots"] == n and r["mode"] == mode]
                data.append([r["makespan"] for r in rs])
                seq.append(next((r["makespan"] for r in rs if r["sequential"]), float("nan")))
            if not any(data):
                ax.set_visible(False)
                continue
            bp = ax.boxplot(data, positions=range(len(modes)), widths=0.6, patch_artist=True,
                            flierprops={"markersize": 2})
            for b, mode in zip(bp["boxes"], modes):
                b.set_facecolor(_MODE_STYLE[mode]["color"])
                b.set_alpha(0.5)
            ax.scatter(range(len(modes)), seq, marker="*", s=70, color="black", zorder=3)
            ax.set_xticks(range(len(modes)))
            ax.set_xticklabels(modes, fontsize=7)
            ax.tick_params(axis="y", labelsize=7)
            ax.set_title(f"{n} robots", fontsize=8)
            ax.grid(alpha=0.3, axis="y")
            if j == 0:
                ax.set_ylabel(f"({chr(97 + i)}) {_short(m)}\nmakespan (cells)", fontsize=8)
    fig.suptitle("Fig. 8: makespan over random decision orders (box: all orders; "
                 "star: the sequential order)", fontsize=10)
    return _save(fig, path)


def _plot_runtime(path: Path, recs: list[dict]) -> Path:
    fig, ax = _axes(7, 4.5)
    for mode in MODES:
        for sec, mk in (("table3", None), ("real", "^")):
            rs = [r for r in recs if r["mode"] == mode and r["section"] == sec]
            if rs:
                st = dict(_MODE_STYLE[mode])
                if mk:
                    st["marker"] = mk
                ax.scatter([r["reachable_cells"] for r in rs], [r["runtime_s"] for r in rs],
                           s=18, alpha=0.7, label=f"{'Table 3' if sec == 'table3' else 'real maps'} ({mode})",
                           **st)
    px = [r * c - k for _, _, r, c, k, *_ in PAPER_TABLE3]
    py = [row[7] for row in PAPER_TABLE3]
    ax.scatter(px, py, marker="x", color="grey", s=20, label="paper Table 3 (C++)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("reachable free cells")
    ax.set_ylabel("planner runtime (s), in-process")
    ax.set_title("Runtime against map size")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def _plot_table3(path: Path, t3: list[dict]) -> Path:
    groups = list(dict.fromkeys(s["group"] for s in t3))
    fig, ax = _axes(max(6.0, 0.6 * len(groups) + 2), 4.5)
    x = np.arange(len(groups))
    modes = [m for m in MODES if any(s["mode"] == m for s in t3)]
    width = 0.8 / (len(modes) + 1)
    paper = []
    for g in groups:
        s = next(s for s in t3 if s["group"] == g)
        paper.append(s["paper_makespan"] / s["lower_bound"])
    ax.bar(x - width * len(modes) / 2, paper, width, color="grey", alpha=0.6, label="paper A-STC")
    for j, mode in enumerate(modes):
        ss = [next((s for s in t3 if s["group"] == g and s["mode"] == mode), None) for g in groups]
        xs = x - width * len(modes) / 2 + (j + 1) * width
        ax.bar(xs, [s["mean_ratio"] if s else 0 for s in ss], width,
               color=_MODE_STYLE[mode]["color"], alpha=0.7, label=f"{mode} (mean)")
        ax.scatter(xs, [s["worst_ratio"] if s else np.nan for s in ss], marker="v", color="black",
                   s=14, zorder=3, label="worst seed" if j == 0 else None)
    tgt = []
    for g in groups:
        s = next(s for s in t3 if s["group"] == g)
        tgt.append(s["target"] / s["lower_bound"])
    ax.scatter(x, tgt, marker="_", s=300, color="red", zorder=4, label="target / LB")
    ax.axhline(1.0, color="black", linewidth=0.6)
    ax.set_xticks(x)
    ax.set_xticklabels(groups, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("makespan / LB")
    ax.set_ylim(0.95, max(max(paper), max(s["worst_ratio"] for s in t3)) * 1.05)
    ax.set_title("Table 3: makespan / LB per class")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    return _save(fig, path)


# -- the command -----------------------------------------------------------------

def command_line(args) -> str:
    parts = ["astc-swarm", "bench", "--out", str(args.out)]
    if args.quick:
        parts.append("--quick")
    if args.transport != "in-process":
        parts += ["--transport", args.transport]
    if args.seeds is not None:
        parts += ["--seeds", str(args.seeds)]
    if getattr(args, "jobs", None) is not None:
        parts += ["--jobs", str(args.jobs)]
    return " ".join(parts)


def main_from_args(args) -> int:
    from stc.errors import InputError

    if args.seeds is not None and args.seeds < 1:
        raise InputError("--seeds: need at least 1")
    jobs = args.jobs if getattr(args, "jobs", None) is not None else min(2, os.cpu_count() or 1)
    if jobs < 1:
        raise InputError("--jobs: need at least 1")
    progress = Progress(True)
    suite = default_suite(args.quick, args.seeds)
    progress(f"{len(suite.rows)} rows x {len(MODES)} modes"
             + (" (+ Zenoh where they fit)" if args.transport == "zenoh" else "")
             + f", then the sweeps; writing to {args.out}")
    try:
        res = run_bench(args.out, suite, transport=args.transport, jobs=jobs,
                        command=command_line(args), progress=progress)
    except BenchError as e:
        print(f"astc-swarm: bench: {e}", file=sys.stderr)
        return 1
    progress(f"done in {res.wall_s:.1f} s" + ("" if res.ok else ": some plans FAILED (see report.md)"))
    return 0 if res.ok else 1
