"""A whole bench: the suite of rows and sweeps, run and written out."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from .paper import QUICK_TABLE3
from .report import loadavg, write_report
from .rows import DEFAULT, MODES, QUICK_REAL, Row, real_rows, table2_rows, table3_rows, travel_rows
from .runner import Progress, run_rows
from .sweeps import QUICK_SWEEPS, Sweeps, run_sweeps


@dataclass
class Suite:
    table2: list[Row] = field(default_factory=list)
    table3: list[Row] = field(default_factory=list)
    real: list[Row] = field(default_factory=list)
    sweeps: Sweeps | None = None
    # issue 15: its instances (docked fleets, mazes), planned in the default
    # mode; and ``default_mode``: Table 2 and Table 3 (and Table 2's start
    # seeds) in the default mode too, each row's modes one after another
    travel: list[Row] = field(default_factory=list)
    default_mode: bool = False

    @property
    def rows(self) -> list[Row]:
        return self.table2 + self.table3 + self.real + self.travel

    def modes_of(self, row: Row, modes=MODES) -> tuple[str, ...]:
        """The modes a row of this suite runs in."""
        if row.section == "travel":
            return (DEFAULT,)
        if self.default_mode and row.section in ("table2", "table3"):
            return (*modes, DEFAULT)
        return tuple(modes)


def default_suite(maps: Path, quick: bool = False, seeds: int | None = None) -> Suite:
    """The bench's suite (``--quick``: a small subset); ``maps`` holds the
    shared benchmark maps (``rows.benchmarks_dir``)."""
    seeds = seeds if seeds is not None else (1 if quick else 3)
    return Suite(table2=table2_rows(),
                 table3=table3_rows(seeds, QUICK_TABLE3 if quick else None),
                 real=real_rows(maps, QUICK_REAL if quick else None),
                 sweeps=QUICK_SWEEPS if quick else Sweeps(),
                 travel=travel_rows(maps, quick), default_mode=True)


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
    load0 = loadavg()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    records = []
    # rows in runs of the same modes, in the suite's order
    runs: list[tuple[tuple[str, ...], list[Row]]] = []
    for row in suite.rows:
        ms = suite.modes_of(row, modes)
        if runs and runs[-1][0] == ms:
            runs[-1][1].append(row)
        else:
            runs.append((ms, [row]))
    for ms, rows in runs:
        records += run_rows(rows, ms, transport, progress)
    start_modes = (*modes, DEFAULT) if suite.default_mode else tuple(modes)
    fig7, fig8, starts = (run_sweeps(suite.sweeps, modes, jobs, progress, suite.table2,
                                     start_modes) if suite.sweeps else ([], [], []))
    wall = time.perf_counter() - t0
    files = write_report(out, records, fig7, fig8, command=command, wall_s=wall,
                         transport=transport, suite=suite, load=(load0, loadavg()),
                         starts=starts)
    ok = all(r["check_ok"] is True and r["coverage_rate"] == 1.0 for r in records)
    progress(f"wrote {', '.join(str(f) for f in files)}")
    return BenchResult(records, fig7, fig8, files, ok, wall, starts)
