"""``astc-swarm bench``: a tiny suite end to end, the paper's lower bounds, the
mega-cell bound, and the CSV against re-planned rows."""
from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from bench.bounds import lower_bound, mega_bound, mega_cells, start_bound, target
from bench.command import command_line
from bench.paper import PAPER_TABLE2, PAPER_TABLE3, BenchError, check_paper_lb, same_to_4_digits
from bench import rows
from bench.rows import (BENCHMARKS_ENV, MODES, QUICK_REAL, REAL_MAPS, Row, benchmarks_dir, load,
                        real_rows, resolve, table2_rows, table3_rows, travel_rows)
from bench.runner import CSV_COLUMNS, plan_row, run_row, run_rows, zenoh_fits
from bench.suite import Suite, default_suite, run_bench
from bench.summary import targets
from bench.sweeps import Sweeps, fig8_orders
from cli import main
from stc.errors import InputError
from stc.maps import builtin_names, random_starts

BENCHMARKS = Path(os.environ.get("ASTC_BENCHMARKS")
                  or Path(__file__).resolve().parent.parent.parent / "shared" / "benchmarks")
needs_shared = pytest.mark.skipif(not (BENCHMARKS / "indoor_real.yaml").is_file(),
                                  reason="../shared/benchmarks is not here (ASTC_BENCHMARKS)")


def grid(text: str) -> np.ndarray:
    """'.' free, '#' blocked; rows split by whitespace."""
    return np.array([[ch == "." for ch in row] for row in text.split()], dtype=bool)


PNGS = ("fig7_bias_ratio.png", "makespan_vs_robots.png", "fig8_decision_orders.png",
        "runtime_vs_size.png", "table3_ratio.png")


def tiny_suite() -> Suite:
    t2 = [r for r in table2_rows() if r.id in ("free/2", "living-room/4")]
    t3 = table3_rows(1, (2,))  # 16x16, 5 robots, 20 blocked cells
    real = real_rows(BENCHMARKS, ("indoor_real.yaml",))
    sweeps = Sweeps(fig7_maps=("random:12x12:0.1:unit:1",), fig7_robots=(1, 2), fig7_start_sets=2,
                    fig8_maps=("random:12x12:0.1:unit:1",), fig8_robots=(2, 3), fig8_orders=3,
                    table2_start_seeds=2)
    return Suite(table2=t2, table3=t3, real=real, sweeps=sweeps)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    if not (BENCHMARKS / "indoor_real.yaml").is_file():
        pytest.skip("../shared/benchmarks is not here")
    out = tmp_path_factory.mktemp("bench")
    suite = tiny_suite()
    res = run_bench(out, suite, jobs=1, command="astc-swarm bench --out X (test)")
    return out, suite, res


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# -- a tiny bench end to end -------------------------------------------------------

def test_tiny_bench_writes_every_file(tiny):
    out, _, res = tiny
    assert res.ok
    for name in ("report.md", "report.csv", "fig7.csv", "fig8.csv", "table2_starts.csv") + PNGS:
        assert (out / name).is_file(), name
        assert out / name in res.files
    for name in PNGS:
        with Image.open(out / name) as im:
            assert im.format == "PNG"
            assert im.size[0] > 300 and im.size[1] > 200


def test_csv_has_every_row_in_both_modes(tiny):
    out, suite, _ = tiny
    rows = read_csv(out / "report.csv")
    with open(out / "report.csv", newline="") as f:
        assert next(csv.reader(f)) == list(CSV_COLUMNS)
    got = sorted((r["id"], r["mode"], r["transport"]) for r in rows)
    want = sorted((row.id, m, "in-process") for row in suite.rows for m in MODES)
    assert got == want
    for r in rows:
        assert r["check_ok"] == "True", r
        assert float(r["coverage_rate"]) == 1.0
        assert int(r["makespan"]) >= float(r["lower_bound"])
        assert math.isclose(float(r["ratio"]), int(r["makespan"]) / float(r["lower_bound"]),
                            rel_tol=1e-5)
        assert float(r["target"]) == pytest.approx(max(1.05 * float(r["lower_bound"]),
                                                       int(r["mega_bound"])), abs=1e-5)
    paper = {r["id"]: r for r in rows if r["mode"] == "paper"}
    assert float(paper["free/2"]["paper_makespan"]) == 200.0
    assert float(paper["living-room/4"]["paper_rc"]) == pytest.approx(7.591e-2)
    assert float(paper["16x16/5r/20b/s0"]["paper_runtime_s"]) == pytest.approx(1e-3)
    assert paper["indoor_real"]["rows"] == "46" and paper["indoor_real"]["cols"] == "56"


def test_sweep_csvs(tiny):
    out, _, _ = tiny
    f7 = read_csv(out / "fig7.csv")
    assert len(f7) == 2 * 2 * len(MODES)  # robots x start sets x modes
    assert {int(r["robots"]) for r in f7} == {1, 2}
    f8 = read_csv(out / "fig8.csv")
    assert len(f8) == 2 * (3 + 1) * len(MODES)  # robots x (sequential + 3 orders) x modes
    seq = [r for r in f8 if r["sequential"] == "True"]
    assert len(seq) == 2 * len(MODES)
    for r in f8:
        assert sorted(map(int, r["order"].split())) == list(range(int(r["robots"])))


def test_table2_start_seeds_replan_the_random_start_rows(tiny):
    """Only living-room/4 of the tiny suite has random starts: seeds 0 and 1
    in both modes, and seed 0 is the plan of its Table 2 row."""
    out, _, _ = tiny
    got = read_csv(out / "table2_starts.csv")
    assert sorted((r["map"], r["mode"], int(r["start_seed"])) for r in got) == sorted(
        ("living-room", m, s) for m in MODES for s in (0, 1))
    rows = {r["mode"]: r for r in read_csv(out / "report.csv") if r["id"] == "living-room/4"}
    for r in got:
        if r["start_seed"] == "0":
            assert r["makespan"] == rows[r["mode"]]["makespan"]
    md = (out / "report.md").read_text()
    lines = [ln for ln in md.splitlines() if ln.startswith("| living-room/4 |")]
    assert len(lines) == len(MODES) and "start seeds 0..1" in md
    for ln in lines:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        mode, paper, under, beyond = cells[1], float(cells[2]), cells[3], cells[4]
        lo, hi = int(cells[5]), int(cells[7])
        mine = [r for r in got if r["mode"] == mode]
        mk = [int(r["makespan"]) for r in mine]
        assert (lo, hi) == (min(mk), max(mk))
        assert under == f"{sum(m <= paper for m in mk)}/2"
        assert beyond == f"{sum(int(r['start_bound']) > paper for r in mine)}/2"
    for r in got:  # the bound is the one for the seed's starts, and no plan beats it
        gm = load(r["map"], None)
        assert int(r["start_bound"]) == start_bound(gm, random_starts(gm, 4, int(r["start_seed"]))).makespan
        assert int(r["makespan"]) >= int(r["start_bound"])


def test_report_md_has_command_machine_and_tables(tiny):
    out, suite, _ = tiny
    md = (out / "report.md").read_text()
    assert md.splitlines()[2] == "Made by: `astc-swarm bench --out X (test)`"
    for needle in ("machine:", "CPUs", "python ", "date:", "## Columns", "## Table 2",
                   "## Table 3", "## Real maps", "## Fig. 7", "## Fig. 8",
                   "## Issue 6 targets", "All plans complete and valid"):
        assert needle in md, needle
    for png in PNGS[:4]:
        assert f"({png})" in md
    t2 = [ln for ln in md.splitlines() if ln.startswith("| free 20x20 |")]
    assert len(t2) == 1 and t2[0].count("|") == 23  # 22 columns
    assert t2[0].split("|")[7].strip() == "200"  # the start bound: no cut beats LB on a free map
    assert any(ln.startswith("| small 16x16, 20 blocked |") for ln in md.splitlines())
    real = [ln for ln in md.splitlines() if ln.startswith("| indoor_real.yaml @ 0.5 m |")]
    assert len(real) == len(MODES) and all(ln.rstrip().endswith("| ok |") for ln in real)


def test_csv_numbers_are_the_plans_metrics(tiny):
    out, suite, _ = tiny
    rows = {(r["id"], r["mode"]): r for r in read_csv(out / "report.csv")}
    row = suite.table3[0]
    for mode in MODES:
        rec = rows[(row.id, mode)]
        res, _ = plan_row(row, mode)  # the same row, re-planned directly
        m = res.plan["metrics"]
        assert int(rec["makespan"]) == m["makespan"]
        for k in ("lower_bound", "coverage_rate", "repeated_coverage", "bias_ratio"):
            assert float(rec[k]) == pytest.approx(m[k], abs=1e-9), k
        assert int(rec["auctions"]) == m["auctions"]
        assert int(rec["messages"]) == res.stats["sent"]
        assert int(rec["robots"]) == len(res.plan["robots"])
        assert int(rec["reachable_cells"]) == round(m["lower_bound"] * len(res.plan["robots"]))
        assert [r["start"] for r in res.plan["robots"]] == [list(s) for s in resolve(row)[1]]


# -- the paper's figures -----------------------------------------------------------

def test_table2_lower_bounds_are_the_papers_for_every_builtin():
    rows = table2_rows()
    assert len(rows) == len(PAPER_TABLE2) == 15
    assert {r.map_spec for r in rows} == set(builtin_names())
    for row in rows:
        gm, starts, how = resolve(row)
        assert len(starts) == row.robots
        assert how == ("default" if row.robots == gm.default_robots else "random seed 0")
        lb = lower_bound(gm, starts)
        assert same_to_4_digits(lb, row.paper["lower_bound"]), (row.id, lb)
        # the built-ins have the paper's free-cell counts: no unreachable cell
        assert lb * row.robots == gm.free.sum()
        check_paper_lb(row, lb)


def test_table3_lower_bounds_are_the_papers_for_every_class():
    rows = table3_rows(1)
    assert len(rows) == len(PAPER_TABLE3) == 16
    for row, (_, n, r, c, k, lb_paper, *_) in zip(rows, PAPER_TABLE3):
        gm, starts, _ = resolve(row)
        assert (gm.rows, gm.cols, len(starts)) == (r, c, n)
        assert int((~gm.free).sum()) == k
        lb = lower_bound(gm, starts)
        assert lb == (r * c - k) / n
        assert same_to_4_digits(lb, lb_paper), (row.id, lb, lb_paper)


def test_a_wrong_lower_bound_stops_the_bench():
    row = dataclasses.replace(table2_rows()[0], paper={"lower_bound": 201.0})
    with pytest.raises(BenchError, match="lower bound"):
        run_row(row, "paper")


def test_same_to_4_digits():
    assert same_to_4_digits(317.75, 3.178e2)
    assert same_to_4_digits(900 / 7, 1.285e2)   # printed truncated in the paper
    assert same_to_4_digits(75.75, 7.575e1)
    assert not same_to_4_digits(318.9, 3.178e2)
    assert not same_to_4_digits(76.0, 7.575e1)


# -- the mega-cell bound -----------------------------------------------------------

def test_mega_cell_bound_on_a_hand_made_map():
    free = grid("""
        ....##
        ....##
        ..#...
        ......
    """)
    # mega cells: row 0: free, free, blocked; row 1: free, one cell blocked (still counts), free
    assert mega_cells(free) == 5
    starts = [(0, 0), (3, 5)]
    assert mega_bound(free, starts) == 4 * math.ceil(5 / 2) == 12
    assert mega_bound(free, [(0, 0)]) == 20
    assert mega_bound(free, [(0, 0), (0, 1), (3, 0), (3, 5), (2, 5)]) == 4


def test_mega_cell_bound_ignores_pockets_and_pads_odd_sizes():
    free = grid("""
        ..#.
        ..#.
    """)
    assert mega_cells(free) == 2
    assert mega_bound(free, [(0, 0)]) == 4  # the right-hand column is out of reach
    odd = np.ones((3, 3), dtype=bool)  # 2x2 mega cells, three of them partly outside
    assert mega_cells(odd) == 4
    assert mega_bound(odd, [(0, 0), (2, 2), (0, 2)]) == 8


def test_the_benchs_target_on_a_mega_aligned_map(tmp_path):
    """The target the bench computes and records for a row: max(1.05 LB,
    mega bound), whichever is larger."""
    m = tmp_path / "free8.txt"
    m.write_text("........\n" * 8)
    three = tmp_path / "three.starts"
    three.write_text("0,0;7,7;0,7\n")
    one = tmp_path / "one.starts"
    one.write_text("3,3\n")
    recs = {}
    for name, starts in (("three", three), ("one", one)):
        row = Row("real", name, name, str(m), 0, starts=str(starts), label="free8")
        recs[name], plan = run_row(row, "paper")
        assert plan is not None and recs[name]["check_ok"] is True, recs[name]["error"]
        assert row.name == "free8"
    # 16 mega cells over 3 robots: 4 * 6 = 24 > 1.05 * 64 / 3 = 22.4
    r = recs["three"]
    assert (r["lower_bound"], r["mega_bound"]) == (round(64 / 3, 6), 24)
    assert r["target"] == 24
    # one robot: 1.05 * 64 = 67.2 > 4 * 16 = 64
    r = recs["one"]
    assert (r["lower_bound"], r["mega_bound"], r["target"]) == (64.0, 64, 67.2)
    assert target(64 / 3, 24) == 24 and target(64.0, 64) == 67.2


def test_a_row_whose_start_bound_is_above_the_papers_makespan_is_named_out_of_reach():
    """bar-maze/6 from seed 0: one vertex cuts off most of the maze with one
    start, so no plan of disjoint areas reaches the paper's 138; living-room/4
    is worse than the paper too, but its start bound is only LB."""
    rows = {r.id: r for r in table2_rows()}
    recs = [run_row(rows[i], mode)[0] for i in ("bar-maze/6", "living-room/4") for mode in MODES]
    bar = [r for r in recs if r["id"] == "bar-maze/6"]
    assert all(r["start_bound"] == 156 and r["makespan"] >= 156 and r["check_ok"] for r in bar)
    line = next(t for t in targets(recs, []) if "on every row" in t[0])
    assert "worse: bar-maze/6, living-room/4" in line[1]
    assert line[1].endswith("from these starts: bar-maze/6 (156 > 138)") and line[2] == "FAIL"


# -- suites and the command --------------------------------------------------------

@needs_shared
def test_default_suites():
    full = default_suite(BENCHMARKS)
    assert len(full.table2) == 15
    assert len(full.table3) == 16 * 3 and len({r.group for r in full.table3}) == 16
    assert len(full.real) == 9
    assert {r.auctioneer for r in full.table2} == {"min-cost"}
    assert {r.auctioneer for r in full.table3} == {"round-robin"}
    assert full.sweeps.fig7_robots == tuple(range(1, 11)) and full.sweeps.fig8_orders == 200
    quick = default_suite(BENCHMARKS, quick=True)
    assert len(quick.table3) < len(full.table3) and len(quick.real) == 3
    assert {r.id for r in quick.real} == {"floor_large", "terrain_large", "indoor_real"}
    assert len(default_suite(BENCHMARKS, seeds=2).table3) == 32
    for row in full.real:
        if row.starts not in ("default", "random"):
            assert Path(row.starts).name.endswith(".starts")


def test_fig8_orders_are_permutations_with_the_sequential_first():
    orders = fig8_orders(6, 10)
    assert orders[0] == tuple(range(6)) and len(orders) == 11
    assert all(sorted(o) == list(range(6)) for o in orders)
    assert len(set(orders)) > 5
    assert orders == fig8_orders(6, 10)


def test_bench_command_rejects_bad_seeds(tmp_path, capsys):
    rc = main(["bench", "--out", str(tmp_path / "x"), "--seeds", "0"])
    err = capsys.readouterr().err
    assert rc == 2 and "--seeds" in err
    assert not (tmp_path / "x").exists()


def test_command_line_is_rebuilt_from_the_arguments(tmp_path):
    from cli import build_parser

    args = build_parser().parse_args(["bench", "--out", "docs/bench", "--quick",
                                      "--transport", "zenoh", "--seeds", "2", "--maps", "m"])
    assert command_line(args) == \
        "astc-swarm bench --out docs/bench --maps m --quick --transport zenoh --seeds 2"
    args = build_parser().parse_args(["bench", "--out", "d"])
    assert command_line(args) == "astc-swarm bench --out d"


def test_the_default_output_is_outside_tracked_files():
    from cli import build_parser

    out = build_parser().parse_args(["bench"]).out
    assert out == Path("out/bench")
    ignored = (Path(__file__).resolve().parent.parent / ".gitignore").read_text().split()
    assert f"{out.parts[0]}/" in ignored


def _fake_maps(d: Path, names=None) -> Path:
    """A directory holding (empty) files named as the shared benchmark maps."""
    d.mkdir(parents=True, exist_ok=True)
    for fname, starts, _, _ in REAL_MAPS:
        if names is None or fname in names:
            for f in (fname, starts):
                if f:
                    (d / f).write_text("")
    return d


def test_where_the_shared_maps_are_found(tmp_path, monkeypatch):
    opt, env = _fake_maps(tmp_path / "opt"), _fake_maps(tmp_path / "env")
    assert benchmarks_dir(opt, env={BENCHMARKS_ENV: str(env)}) == opt  # --maps wins
    assert benchmarks_dir(None, env={BENCHMARKS_ENV: str(env)}) == env
    monkeypatch.setattr(rows, "SOURCE_TREE_BENCHMARKS", opt)
    assert benchmarks_dir(None, env={}) == opt                         # then the source tree
    quick = _fake_maps(tmp_path / "quick", QUICK_REAL)
    assert benchmarks_dir(quick, QUICK_REAL, env={}) == quick          # --quick needs only its own
    with pytest.raises(InputError) as e:
        benchmarks_dir(quick, None, env={})
    assert str(e.value) == (f"bench: {quick} (--maps) has no ht_chantry.map and 11 more: not "
                            "the shared benchmark maps")


@pytest.mark.parametrize("how", ["--maps", "env", "source tree"])
def test_no_shared_maps_is_one_line_naming_where_it_looked(tmp_path, monkeypatch, capsys, how):
    none = tmp_path / "no-maps"
    monkeypatch.delenv(BENCHMARKS_ENV, raising=False)
    argv = ["bench", "--quick", "--out", str(tmp_path / "out")]
    if how == "--maps":
        argv += ["--maps", str(none)]
        monkeypatch.setenv(BENCHMARKS_ENV, str(BENCHMARKS))  # --maps wins even over a good one
    elif how == "env":
        monkeypatch.setenv(BENCHMARKS_ENV, str(none))
    else:
        monkeypatch.setattr(rows, "SOURCE_TREE_BENCHMARKS", none)
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"astc-swarm: error: bench: no shared benchmark maps: {none} (")
    assert {"--maps": "(--maps)", "env": f"({BENCHMARKS_ENV})",
            "source tree": "(the default, ../shared/benchmarks beside the packages)"}[how] in lines[0]
    if how != "--maps":
        assert lines[0].endswith(f"give --maps DIR or set {BENCHMARKS_ENV}")
    assert not (tmp_path / "out").exists()


def test_bench_out_naming_a_file_is_refused_before_running(tmp_path, capsys):
    f = tmp_path / "report"
    f.write_text("")
    rc = main(["bench", "--quick", "--maps", str(_fake_maps(tmp_path / "m")), "--out", str(f)])
    err = capsys.readouterr().err
    assert rc == 2 and err.splitlines() == [f"astc-swarm: error: --out: {f} is a file, not a "
                                            "directory"]


def test_a_missing_map_is_reported_not_fatal(tmp_path):
    row = Row("real", "nope", "nope", str(tmp_path / "nope.map"), 0,
              starts=str(tmp_path / "nope.starts"), label="nope.map")
    recs = run_rows([row])
    assert [r["mode"] for r in recs] == list(MODES)
    for r in recs:
        assert r["check_ok"] is False and "no such file" in r["error"]
    res = run_bench(tmp_path / "out", Suite(real=[row]))
    assert not res.ok
    md = (tmp_path / "out" / "report.md").read_text()
    assert "FAILED" in md and "nope" in md


def test_zenoh_rows_run_over_zenoh_too():
    row = next(r for r in table2_rows() if r.id == "free/2")
    big = table3_rows(1, (11,))[0]  # 60 robots: too many for Zenoh on this machine
    assert zenoh_fits(row) and not zenoh_fits(big)
    recs = run_rows([row], modes=("paper",), transport="zenoh")
    assert [(r["mode"], r["transport"]) for r in recs] == [("paper", "in-process"),
                                                          ("paper", "zenoh")]
    ip, z = recs
    assert z["check_ok"] is True, z["error"]
    assert z["same_as_in_process"] is True
    assert z["makespan"] == ip["makespan"] and z["messages"] > 0


# -- issue 15: docked fleets and mazes in the default mode -------------------------

def _bfs_far(free, starts) -> int:
    """The longest walk from the nearest start (plain BFS, not stc's)."""
    from collections import deque

    d = -np.ones(free.shape, dtype=int)
    q = deque()
    for s in starts:
        d[s] = 0
        q.append(s)
    while q:
        r, c = q.popleft()
        for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
            if 0 <= y[0] < free.shape[0] and 0 <= y[1] < free.shape[1] and free[y] and d[y] < 0:
                d[y] = d[r, c] + 1
                q.append(y)
    return int(d.max())


@needs_shared
def test_issue15_rows_are_every_docked_map_and_the_maze_classes():
    from stc.maps import load_starts_file

    full = travel_rows(BENCHMARKS)
    docked = [r for r in full if r.group == "docked"]
    assert {r.map_spec for r in docked if r.map_spec in builtin_names()} == set(builtin_names())
    for r in docked:
        assert r.section == "travel" and r.starts == "docked"
        if r.map_spec in builtin_names():
            assert r.robots == load(r.map_spec, None).default_robots
    wh = next(r for r in docked if r.id == "warehouse/docked")
    assert (wh.robots, wh.dock) == (10, (32, 6)) and Path(wh.map_spec).name == "warehouse.map"
    real = {Path(r.map_spec).name: r for r in docked if Path(r.map_spec).parent == BENCHMARKS}
    assert set(real) == {f for f, *_ in REAL_MAPS}
    for fname, starts, n, cell in REAL_MAPS:
        want = n if starts is None else len(load_starts_file(BENCHMARKS / starts))
        assert (real[fname].robots, real[fname].cell_size) == (want, cell)
    mazes = [r for r in full if r.group.startswith("maze")]
    assert sorted((r.map_spec, r.robots, r.start_seed) for r in mazes) == sorted(
        [(f"random:64x64:0.31:mega:{s}", 20, s) for s in range(10)]
        + [(f"random:100x100:0.31:mega:{s}", 60, s) for s in range(10)])
    assert len({r.id for r in full}) == len(full)
    quick = travel_rows(BENCHMARKS, quick=True)
    assert {r.id for r in quick} < {r.id for r in full} and len(quick) <= 8
    assert {r.group for r in quick} == {r.group for r in full}   # every class, a few of each
    suite = default_suite(BENCHMARKS)
    assert [r.id for r in suite.travel] == [r.id for r in full] and suite.default_mode
    assert [r.id for r in default_suite(BENCHMARKS, quick=True).travel] == [r.id for r in quick]


def test_docked_starts_are_resolved_round_the_dock():
    row = next(r for r in travel_rows(None) if r.id == "warehouse/docked")
    gm, starts, how = resolve(row)
    assert len(starts) == 10 and starts[0] == (32, 6) and how == "docked round [32, 6]"
    assert len({(r // 2, c // 2) for r, c in starts}) == 10


def test_the_old_modes_never_travel_and_the_default_does():
    """paper and improved keep every area holding its start (issue 6's
    tables stay comparable); the default mode travels where it pays."""
    row = next(r for r in travel_rows(None) if r.id == "office/docked")
    recs = {m: run_row(row, m)[0] for m in ("paper", "improved", "default")}
    assert recs["paper"]["model"] == recs["improved"]["model"] == "start"
    assert recs["default"]["model"] == "travel"
    assert recs["default"]["makespan"] < recs["improved"]["makespan"]
    assert all(r["check_ok"] is True for r in recs.values())


def tiny_travel_suite() -> Suite:
    t2 = [r for r in table2_rows() if r.id in ("free/2", "living-room/4")]
    keep = ("office/docked", "living-room/docked", "warehouse/docked")
    travel = [r for r in travel_rows(None) if r.id in keep]
    travel.append(Row("travel", "maze 24x24/6/s1", "maze 24x24/6", "random:24x24:0.31:mega:1", 6,
                      starts="random", start_seed=1))
    sweeps = Sweeps(fig7_maps=(), fig8_maps=(), table2_start_seeds=3)
    return Suite(table2=t2, table3=table3_rows(1, (2,)), travel=travel, sweeps=sweeps,
                 default_mode=True)


@pytest.fixture(scope="module")
def tiny_travel(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench15")
    suite = tiny_travel_suite()
    res = run_bench(out, suite, jobs=1, command="astc-swarm bench --out Y (test)")
    return out, suite, res


def test_issue15_records_have_lb_and_e_from_the_maps(tiny_travel):
    out, suite, res = tiny_travel
    assert res.ok
    rows = read_csv(out / "report.csv")
    got = sorted((r["id"], r["mode"]) for r in rows)
    want = sorted([(row.id, m) for row in suite.table2 + suite.table3
                   for m in (*MODES, "default")] + [(row.id, "default") for row in suite.travel])
    assert got == want
    for row in suite.travel:
        rec = next(r for r in rows if r["id"] == row.id)
        gm, starts, _ = resolve(row)
        lb = lower_bound(gm, starts)
        e = _bfs_far(gm.free, starts)
        assert float(rec["lower_bound"]) == pytest.approx(lb, abs=1e-6)
        assert int(rec["walking_bound"]) == e
        assert float(rec["lb_plus_e"]) == pytest.approx(lb + e, abs=1e-6)
        assert float(rec["ratio_lb_e"]) == pytest.approx(int(rec["makespan"]) / (lb + e), abs=1e-6)
        assert int(rec["makespan"]) > e          # someone walks to the farthest cell
        plan = plan_row(row, "default")[0].plan   # the same row, re-planned directly
        assert rec["model"] == plan["config"]["model"]
        assert int(rec["makespan"]) == plan["metrics"]["makespan"]
    docked = {r["id"]: r for r in rows if r["section"] == "travel"}
    assert docked["office/docked"]["model"] == "travel"
    starts = read_csv(out / "table2_starts.csv")
    assert sorted({(r["map"], r["mode"]) for r in starts}) == sorted(
        ("living-room", m) for m in (*MODES, "default"))
    assert all(r["model"] == "start" for r in starts if r["mode"] != "default")


def test_issue15_report_has_its_section_and_targets(tiny_travel):
    out, suite, res = tiny_travel
    md = (out / "report.md").read_text()
    for needle in ("## Issue 15 targets (default mode)", "## Travel (issue 15)",
                   "### Table 2 in the default mode", "### Table 3 in the default mode",
                   "(travel_ratio.png)"):
        assert needle in md, needle
    rows = {r["id"]: r for r in read_csv(out / "report.csv") if r["section"] == "travel"}
    for rid, r in rows.items():
        line = next(ln for ln in md.splitlines() if ln.startswith(f"| {rid} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[7] == r["makespan"] and cells[8] == f"{float(r['ratio_lb_e']):.3f}"
        assert cells[10] == r["model"]
    wh = float(rows["warehouse/docked"]["ratio_lb_e"])
    target = next(ln for ln in md.splitlines() if ln.startswith("| docked starts:"))
    assert target.rstrip().endswith("| pass |" if wh <= 1.1 and all(
        float(r["ratio_lb_e"]) <= 1.1 for r in rows.values() if "docked" in r["id"]) else "| FAIL |")
    with Image.open(out / "travel_ratio.png") as im:
        assert im.format == "PNG" and im.size[0] > 300


def _rec(group, rid, ratio, model="travel", **kw):
    return {"section": "travel", "group": group, "id": rid, "mode": "default",
            "transport": "in-process", "makespan": 100, "ratio_lb_e": ratio, "model": model,
            "runtime_s": 1.0, "check_ok": True, **kw}


def test_issue15_targets_are_judged_from_the_records():
    from bench.summary import runtime_side_by_side, runtime_target, travel_classes, travel_targets

    recs = [_rec("docked", "a", 1.0), _rec("docked", "b", 1.12, "start"),
            *[_rec("maze m/1", f"m{i}", x) for i, x in enumerate((1.0, 1.05, 1.19))],
            *[_rec("maze n/2", f"n{i}", x) for i, x in enumerate((1.0, 1.11, 1.12))],
            _rec("maze w/3", "w0", 1.0), _rec("maze w/3", "w1", 1.21)]
    cls = {c["group"]: c for c in travel_classes(recs)}
    assert (cls["docked"]["within"], cls["docked"]["worst_id"], cls["docked"]["pass"]) == (1, "b", False)
    assert cls["docked"]["travel"] == 1
    assert cls["maze m/1"]["pass"] and cls["maze m/1"]["median"] == 1.05
    assert not cls["maze n/2"]["pass"]          # median 1.11 > 1.1
    assert not cls["maze w/3"]["pass"]          # worst 1.21 > 1.2, median 1.105 > 1.1 too
    assert cls["maze w/3"]["median"] == pytest.approx(1.105)
    t = travel_targets(recs, [], [])
    assert [x[2] for x in t] == ["FAIL", "pass", "FAIL", "FAIL"]
    assert "1/2 instances; worst 1.120 (b)" in t[0][1]
    recs[1]["ratio_lb_e"] = 1.1                  # at the target: within it
    assert travel_targets(recs, [], [])[0][2] == "pass"
    # runtime: the default mode against the improved one, summed over the seeds
    rt = [{"section": "table3", "group": "100x100/60r/1612b", "mode": m, "transport": "in-process",
           "runtime_s": s} for m, s in (("paper", 1.0), ("improved", 2.0), ("default", 4.5),
                                         ("paper", 1.0), ("improved", 2.0), ("default", 3.0))]
    got = runtime_side_by_side(rt)
    assert (got["paper"], got["improved"], got["default"], got["seeds"]) == (2.0, 4.0, 7.5, 2)
    line = runtime_target(rt)
    assert "7.50 s vs 4.00 s over 2 seeds (1.88x); paper mode 2.00 s (3.75x)" in line[1]
    assert line[2] == "pass"
    rt[-1]["runtime_s"] = 4.0                    # 8.5 > 2 x 4
    assert runtime_target(rt)[2] == "FAIL"


def test_table2_in_the_default_mode_is_the_median_over_the_start_seeds():
    from bench.summary import table2_default

    rows = {r.id: r for r in table2_rows()}
    t2 = [rows["free/2"], rows["office/6"]]
    recs = [{"section": "table2", "id": "free/2", "mode": m, "transport": "in-process",
             "makespan": 200, "model": "start"} for m in ("improved", "default")]
    starts = [{"map": "office", "robots": 6, "mode": "default", "makespan": mk,
               "model": "travel" if mk < 240 else "start"} for mk in (230, 250, 248, 260)]
    starts += [{"map": "office", "robots": 6, "mode": "improved", "makespan": 270}]
    got = {r["id"]: r for r in table2_default(recs, starts, t2)}
    assert (got["free/2"]["median"], got["free/2"]["pass"]) == (200, True)
    o = got["office/6"]
    assert (o["median"], o["worst"], o["best"], o["runs"]) == (249, 260, 230, 4)
    assert (o["paper"], o["pass"], o["at_or_under"], o["travel"]) == (248, False, 2, 1)
    assert o["improved_median"] == 270 and o["starts"] == "start seeds 0..3"
