"""Robot starts: --starts parsing and validation, .starts files, random starts."""
from __future__ import annotations

from pathlib import Path

import pytest

from stc.errors import InputError
from stc.maps import load_map, load_starts_file, parse_starts, random_starts

BENCH = Path("/work/shared/benchmarks")


@pytest.fixture(scope="module")
def grid40():
    # 40x40, all free: only the map size matters for these checks.
    return load_map("free-40")


def err(tokens, grid) -> str:
    with pytest.raises(InputError) as e:
        parse_starts(tokens, grid)
    return str(e.value)


def test_parse_tokens_and_semicolon_lists(grid40):
    assert parse_starts(["1,2", "3,4"], grid40) == [(1, 2), (3, 4)]
    assert parse_starts(["1,2;3,4", "5,6"], grid40) == [(1, 2), (3, 4), (5, 6)]


def test_parse_at_file(tmp_path, grid40):
    f = tmp_path / "s.starts"
    f.write_text("0,0;39,39\n")
    assert parse_starts([f"@{f}", "7,7"], grid40) == [(0, 0), (39, 39), (7, 7)]


def test_malformed_cell(grid40):
    assert err(["1,2", "x"], grid40) == "--starts: bad cell 'x' (expected ROW,COL)"
    assert err(["1;2"], grid40) == "--starts: bad cell '1' (expected ROW,COL)"


def test_off_the_map(grid40):
    assert err(["0,0", "1,1", "50,3"], grid40) == "--starts: robot 2 at [50, 3] is off the 40x40 map"
    assert "robot 0 at [-1, 0] is off" in err(["-1,0"], grid40)


def test_on_an_obstacle(tmp_path):
    p = tmp_path / "m.txt"
    p.write_text(".....\n....#\n")
    g = load_map(str(p))
    assert err(["0,0", "1,4"], g) == "--starts: robot 1 at [1, 4] is on an obstacle"


def test_duplicates(grid40):
    assert err(["5,5", "1,1", "2,2", "5,5"], grid40) == "--starts: robots 0 and 3 share cell [5, 5]"


def test_no_robots(grid40):
    assert err([], grid40) == "--starts: no robots"
    assert err([";"], grid40) == "--starts: no robots"


def test_at_file_errors(tmp_path, grid40):
    missing = tmp_path / "none.starts"
    assert err([f"@{missing}"], grid40) == f"--starts: {missing}: no such file"
    bad = tmp_path / "bad.starts"
    bad.write_text("1,2;3\n")
    assert err([f"@{bad}"], grid40) == f"--starts: {bad}:1:5: bad cell '3' (expected ROW,COL)"
    assert err([f"@{tmp_path}"], grid40) == f"--starts: {tmp_path}: is a directory, not a starts file"
    empty = tmp_path / "empty.starts"
    empty.write_text("\n ;\n")
    assert err([f"@{empty}"], grid40) == f"--starts: {empty}: no starts in file"


def test_a_bad_start_from_a_file_names_its_file_line_and_column(tmp_path):
    p = tmp_path / "m.txt"
    p.write_text("....\n...#\n....\n")
    g = load_map(str(p))
    f = tmp_path / "s.starts"
    f.write_text("0,0; 2,3\n  1,3\n")
    assert err([f"@{f}"], g) == f"--starts: {f}:2:3: robot 2 at [1, 3] is on an obstacle"
    f.write_text("0,0;0,1\n0,0;9,9\n")
    assert err([f"@{f}"], g) == f"--starts: {f}:2:1: robots 0 and 2 share cell [0, 0]"
    f.write_text("0,0\n\n0,1;7,2\n")
    assert err([f"@{f}"], g) == f"--starts: {f}:3:5: robot 2 at [7, 2] is off the 3x4 map"
    # a start given on the command line after the file has no file position
    f.write_text("0,0\n")
    assert err([f"@{f}", "0,0"], g) == "--starts: robots 0 and 1 share cell [0, 0]"


BENCH_ROBOTS = {"floor_large": 18, "terrain_large": 20, "ht_chantry": 32, "AR0205SR": 42,
                "NewYork1": 100, "ht_chantry-partial-0.109-0": 32,
                "ht_chantry-partial-0.200-5": 32, "AR0205SR-partial-0.055-3": 42}


@pytest.mark.parametrize("name", sorted(BENCH_ROBOTS))
def test_benchmark_starts_files(name):
    starts = load_starts_file(BENCH / f"{name}.starts")
    assert len(starts) == BENCH_ROBOTS[name]
    g = load_map(str(BENCH / f"{name}.map"))
    assert parse_starts([f"@{BENCH / name}.starts"], g) == starts


def test_random_starts_distinct_mega_cells_and_deterministic():
    g = load_map("office")
    a = random_starts(g, 30, seed=5)
    assert a == random_starts(g, 30, seed=5)
    assert a != random_starts(g, 30, seed=6)
    assert len({(r // 2, c // 2) for r, c in a}) == 30
    assert all(g.free[r, c] for r, c in a)
    assert parse_starts([f"{r},{c}" for r, c in a], g) == a


def test_random_starts_use_every_mega_cell_when_asked():
    g = load_map("free")            # 20x20: 100 mega cells
    s = random_starts(g, 100, seed=0)
    assert sorted({(r // 2, c // 2) for r, c in s}) == [(i, j) for i in range(10) for j in range(10)]


def test_random_starts_odd_grid():
    g = load_map("random:7x9:0:unit")   # 4x5 = 20 mega cells, edge ones smaller
    s = random_starts(g, 20, seed=1)
    assert len({(r // 2, c // 2) for r, c in s}) == 20


def test_random_starts_errors():
    g = load_map("free")
    with pytest.raises(InputError, match=r"^--robots: need at least 1 robot$"):
        random_starts(g, 0, seed=0)
    with pytest.raises(InputError) as e:
        random_starts(g, 500, seed=0)
    assert str(e.value) == "--robots: 500 robots but only 100 mega cells have a free cell"
