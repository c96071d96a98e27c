"""What the bench plans: a row (one map, its starts and the paper's figures
for it), the rows of Table 2, Table 3 and the real maps, and how a row's map
and starts are resolved."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from stc.errors import InputError
from stc.grid import GridMap

from .paper import BUILTIN_FOR, PAPER_TABLE2, PAPER_TABLE3, BenchError

# Every row of Table 2, Table 3 and the real maps runs in two modes: the
# paper's A-STC alone (RunConfig(improve=False)) and with the improvement
# phase (improve=True), both with every area holding its start (issue 6's
# modes, kept as they were when travel came: travel="never").
MODES = ("paper", "improved")
# Issue 15's section runs the command line's default: the improvement phase
# and travel when it pays (travel="auto"); Table 2 and Table 3 run in it too.
DEFAULT = "default"
MODE_CONFIG = {"paper": {"improve": False, "travel": "never"},
               "improved": {"improve": True, "travel": "never"},
               DEFAULT: {"improve": True, "travel": "auto"}}
# Seeds fixed here so that every run of the bench plans the same inputs.
TABLE2_START_SEED = 0     # random starts for Table 2 counts other than a map's default
REAL_RANDOM_SEED = 0      # random starts of the ROS map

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

# Issue 15's instances.  Docked starts (stc.maps.docked_starts: the robots
# packed round one free cell, one per mega cell): every built-in map with its
# default robot count, the warehouse of benchmarks/maps (docked in the middle
# of its dock room) and every real map with its .starts robot count; mazes
# with random starts, seeds 0..9.
WAREHOUSE = Path(__file__).resolve().parent.parent / "benchmarks" / "maps" / "warehouse.map"
WAREHOUSE_ROBOTS, WAREHOUSE_DOCK = 10, (32, 6)
MAZES = (("64x64", 0.31, 20), ("100x100", 0.31, 60))
MAZE_SEEDS = 10
QUICK_TRAVEL_BUILTIN = ("office", "living-room")
QUICK_TRAVEL_REAL = ("floor_large.map",)
QUICK_MAZE_SEEDS = 2
# The shared benchmark maps beside a checkout (../shared/benchmarks).  A
# non-editable install has no source tree, hence --maps and ASTC_BENCHMARKS.
SOURCE_TREE_BENCHMARKS = Path(__file__).resolve().parent.parent.parent / "shared" / "benchmarks"
BENCHMARKS_ENV = "ASTC_BENCHMARKS"


@dataclass(frozen=True)
class Row:
    """One planning instance of the bench."""
    section: str                 # "table2" | "table3" | "real" | "travel"
    id: str                      # unique in a suite
    group: str                   # aggregation key (a Table 3 class, a travel class; else = id)
    map_spec: str                # for stc.maps.load_map
    robots: int
    starts: str = "default"      # "default" | "random" | "docked" | path of a .starts file
    start_seed: int | None = None
    dock: tuple[int, int] | None = None   # docked starts: round this cell (None: the map's top-left)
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
        gm = load(spec, None)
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


def real_rows(base: Path, names: tuple[str, ...] | None = None) -> list[Row]:
    """The real maps of ``base`` (the shared benchmarks), all or those named."""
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


def travel_rows(base: Path | None, quick: bool = False, seeds: int | None = None) -> list[Row]:
    """Issue 15's instances: docked starts on every built-in map, the
    warehouse (when the source tree's benchmarks/maps has it) and the real
    maps of ``base`` (None: none), and the mazes, ``seeds`` seeds each
    (default 10; ``quick``: a few of each kind)."""
    from stc.maps import builtin_names, load_starts_file

    out = []
    for name in builtin_names():
        if quick and name not in QUICK_TRAVEL_BUILTIN:
            continue
        n = load(name, None).default_robots
        out.append(Row("travel", f"{name}/docked", "docked", name, n, starts="docked",
                       label=f"{name} (built-in)"))
    if WAREHOUSE.is_file():
        out.append(Row("travel", "warehouse/docked", "docked", str(WAREHOUSE), WAREHOUSE_ROBOTS,
                       starts="docked", dock=WAREHOUSE_DOCK, label="warehouse.map (benchmarks/maps)"))
    for fname, starts, n, cell in REAL_MAPS if base is not None else ():
        if quick and fname not in QUICK_TRAVEL_REAL:
            continue
        stem = fname.rsplit(".", 1)[0]
        if starts is not None:
            n = len(load_starts_file(base / starts))
        out.append(Row("travel", f"{stem}/docked", "docked", str(base / fname), n,
                       starts="docked", cell_size=cell,
                       label=fname + (f" @ {cell} m" if cell else "")))
    k = seeds if seeds is not None else (QUICK_MAZE_SEEDS if quick else MAZE_SEEDS)
    for size, density, n in MAZES:
        for s in range(k if size == MAZES[0][0] or not quick else 1):
            out.append(Row("travel", f"maze {size}/{n}/s{s}", f"maze {size}/{n}",
                           f"random:{size}:{density}:mega:{s}", n, starts="random", start_seed=s,
                           label=f"maze {size}, {density:.0%} of mega cells blocked"))
    return out


def benchmarks_dir(maps: Path | None, names: tuple[str, ...] | None = None,
                   env: dict | None = None) -> Path:
    """Where the shared benchmark maps are: ``maps`` (--maps) if given, else
    $ASTC_BENCHMARKS, else the source tree's ../shared/benchmarks.  The one
    chosen must hold the real maps ``names`` (all when None) with their
    starts files; else InputError, naming where it looked."""
    env = os.environ if env is None else env
    if maps is not None:
        where, how = Path(maps), "--maps"
    elif env.get(BENCHMARKS_ENV):
        where, how = Path(env[BENCHMARKS_ENV]), BENCHMARKS_ENV
    else:
        where, how = SOURCE_TREE_BENCHMARKS, "the default, ../shared/benchmarks beside the packages"
    if not where.is_dir():
        hint = "" if how == "--maps" else f"; give --maps DIR or set {BENCHMARKS_ENV}"
        raise InputError(f"bench: no shared benchmark maps: {where} ({how}) is not a "
                         f"directory{hint}")
    needed = [f for fname, starts, _, _ in REAL_MAPS if names is None or fname in names
              for f in (fname, starts) if f is not None]
    missing = [f for f in needed if not (where / f).is_file()]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise InputError(f"bench: {where} ({how}) has no {missing[0]}{more}: not the shared "
                         "benchmark maps")
    return where


@lru_cache(maxsize=64)
def load(spec: str, cell_size: float | None) -> GridMap:
    from stc.maps import load_map

    return load_map(spec, cell_size=cell_size)


def resolve(row: Row) -> tuple[GridMap, list[tuple[int, int]], str]:
    """The row's map, starts and a description of where the starts came from."""
    from stc.maps import load_starts_file, random_starts

    gm = load(row.map_spec, row.cell_size)
    if row.starts == "default":
        if not gm.default_starts or len(gm.default_starts) != row.robots:
            raise BenchError(f"{row.id}: map has no default starts for {row.robots} robots")
        return gm, list(gm.default_starts), "default"
    if row.starts == "random":
        return gm, random_starts(gm, row.robots, row.start_seed or 0), f"random seed {row.start_seed}"
    if row.starts == "docked":
        from stc.maps import docked_starts

        starts = docked_starts(gm, row.robots, row.dock)
        return gm, starts, f"docked round [{starts[0][0]}, {starts[0][1]}]"
    starts = load_starts_file(row.starts)
    return gm, starts, Path(row.starts).name
