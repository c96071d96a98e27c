"""Map loading: built-ins, text, MovingAI, ROS map_server and random maps."""
from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from stc.errors import InputError
from stc.maps import builtin_info, builtin_names, load_map, parse_starts
from stc.maps import _design

BENCH = Path("/work/shared/benchmarks")


# ---------------------------------------------------------------- helpers

def n_components(free: np.ndarray) -> int:
    """4-connected components of the free cells (an independent BFS)."""
    seen = np.zeros_like(free)
    n = 0
    for start in zip(*np.nonzero(free)):
        if seen[start]:
            continue
        n += 1
        seen[start] = True
        queue = deque([start])
        while queue:
            r, c = queue.popleft()
            for p in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if (0 <= p[0] < free.shape[0] and 0 <= p[1] < free.shape[1]
                        and free[p] and not seen[p]):
                    seen[p] = True
                    queue.append(p)
    return n


def mega_blocked_counts(free: np.ndarray) -> np.ndarray:
    """Blocked unit cells in each full 2x2 mega cell."""
    h, w = free.shape[0] // 2 * 2, free.shape[1] // 2 * 2
    b = ~free[:h, :w]
    return b.reshape(h // 2, 2, w // 2, 2).sum(axis=(1, 3))


def write(tmp_path: Path, name: str, text: str) -> str:
    p = tmp_path / name
    p.write_text(text, newline="")
    return str(p)


def expect_error(spec: str, *parts: str, **kw) -> str:
    with pytest.raises(InputError) as e:
        load_map(spec, **kw)
    msg = str(e.value)
    assert "\n" not in msg
    for part in parts:
        assert part in msg, (part, msg)
    return msg


# ---------------------------------------------------------------- built-ins

BUILTINS = {  # name: rows, cols, free cells, default robots (paper Table 2)
    "free": (20, 20, 400, 2),
    "free-40": (40, 40, 1600, 6),
    "outdoor": (30, 30, 738, 4),
    "outdoor-40": (40, 40, 1276, 6),
    "bar-maze": (30, 30, 744, 3),
    "office": (40, 40, 1271, 4),
    "living-room": (20, 20, 303, 2),
    "circular-maze": (30, 30, 658, 2),
}


def test_builtin_names_are_the_paper_environments():
    assert sorted(builtin_names()) == sorted(BUILTINS)


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_builtin_size_free_count_and_connectivity(name):
    rows, cols, n_free, robots = BUILTINS[name]
    g = load_map(name)
    assert (g.rows, g.cols) == (rows, cols)
    assert int(g.free.sum()) == n_free
    assert n_components(g.free) == 1
    assert g.default_robots == robots
    assert g.name == name


@pytest.mark.parametrize("name", sorted(set(BUILTINS) - {"free", "free-40"}))
def test_builtin_has_partially_blocked_mega_cells(name):
    counts = mega_blocked_counts(load_map(name).free)
    assert ((counts >= 1) & (counts <= 3)).sum() >= 10


def test_free_builtins_are_all_free():
    assert load_map("free").free.all() and load_map("free-40").free.all()


def test_builtins_include_diagonal_half_blocked_mega_cells():
    total = 0
    for name in BUILTINS:
        b = ~load_map(name).free
        h, w = b.shape
        m = b.reshape(h // 2, 2, w // 2, 2)
        a, bb, c, d = m[:, 0, :, 0], m[:, 0, :, 1], m[:, 1, :, 0], m[:, 1, :, 1]
        total += int(((a & d & ~bb & ~c) | (bb & c & ~a & ~d)).sum())
    assert total >= 5


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_builtin_default_starts_are_valid_and_in_distinct_mega_cells(name):
    g = load_map(name)
    starts = parse_starts([f"{r},{c}" for r, c in g.default_starts], g)
    assert len(starts) == g.default_robots
    assert len({(r // 2, c // 2) for r, c in starts}) == len(starts)


def test_builtin_info_matches_the_maps():
    info = {d["name"]: d for d in builtin_info()}
    for name, (rows, cols, n_free, robots) in BUILTINS.items():
        d = info[name]
        assert (d["rows"], d["cols"], d["free_cells"], d["default_robots"]) == (rows, cols, n_free, robots)
        assert d["description"] and "\n" not in d["description"]


def test_builtin_files_match_their_design_script():
    for name, make in _design.DESIGNS.items():
        data = Path(_design.__file__).with_name("data") / f"{name}.txt"
        assert data.read_text() == make().text(), name


# ---------------------------------------------------------------- plain text

def test_text_map_with_crlf_and_trailing_blank_lines(tmp_path):
    p = write(tmp_path, "a.txt", "..#\r\n.@.\r\n...\r\n\r\n\n")
    g = load_map(p)
    assert g.free.tolist() == [[True, True, False], [True, False, True], [True, True, True]]
    assert g.source == p and g.resolution_m is None


def test_map_extension_with_plain_text_content(tmp_path):
    g = load_map(write(tmp_path, "plain.map", "....\n.##.\n....\n"))
    assert (g.rows, g.cols, int(g.free.sum())) == (3, 4, 10)


def test_txt_extension_with_movingai_content(tmp_path):
    p = write(tmp_path, "mai.txt", "type octile\nheight 2\nwidth 3\nmap\n.T.\nG@S\n")
    g = load_map(p)
    assert g.free.tolist() == [[True, False, True], [True, False, True]]


def test_text_ragged_row(tmp_path):
    p = write(tmp_path, "r.txt", "...\n...\n..\n")
    expect_error(p, f"{p}:3:", "row has 2 cells, expected 3")


def test_text_unknown_character(tmp_path):
    p = write(tmp_path, "u.txt", "....\n..x.\n")
    expect_error(p, f"{p}:2:3: unknown character 'x'")


def test_text_blank_line_inside_the_map_is_a_ragged_row(tmp_path):
    p = write(tmp_path, "b.txt", "..\n\n..\n")
    expect_error(p, f"{p}:2:", "row has 0 cells, expected 2")


def test_text_empty_and_all_blocked(tmp_path):
    p = write(tmp_path, "e.txt", "\n\n")
    expect_error(p, f"{p}: map is empty")
    q = write(tmp_path, "blocked.txt", "##\n@#\n")
    expect_error(q, f"{q}: map has no free cell")


def test_missing_file(tmp_path):
    p = str(tmp_path / "nope.txt")
    expect_error(p, f"{p}: no such file")


def test_cell_size_and_origin_give_a_text_map_a_frame(tmp_path):
    p = write(tmp_path, "f.txt", "...\n...\n")
    g = load_map(p, cell_size=0.5, origin=(10.0, -2.0))
    assert g.resolution_m == 0.5 and g.origin_m == (10.0, -2.0)
    assert g.cell_to_metres(1, 0) == pytest.approx((10.25, -1.75))  # bottom-left cell
    assert g.cell_to_metres(0, 2) == pytest.approx((11.25, -1.25))
    assert load_map("free", cell_size=0.3).origin_m == (0.0, 0.0)
    expect_error(p, "--origin", origin=(1.0, 1.0))
    expect_error(p, "--cell-size", cell_size=-1.0)


# ---------------------------------------------------------------- MovingAI

def mai(body: str, h: int = 2, w: int = 3) -> str:
    return f"type octile\nheight {h}\nwidth {w}\nmap\n{body}"


def test_movingai_unknown_character(tmp_path):
    p = write(tmp_path, "m.map", mai("...\n.#.\n"))
    expect_error(p, f"{p}:6:2: unknown character '#'")


def test_movingai_wrong_row_length_and_count(tmp_path):
    p = write(tmp_path, "len.map", mai("...\n....\n"))
    expect_error(p, f"{p}:6:", "row has 4 cells, expected 3")
    q = write(tmp_path, "few.map", mai("...\n"))
    expect_error(q, q, "1 rows, expected 2")
    r = write(tmp_path, "many.map", mai("...\n...\n...\n"))
    expect_error(r, f"{r}:7:", "more than 2 rows")


def test_movingai_header_errors_name_the_line(tmp_path):
    p = write(tmp_path, "h.map", "type octile\nheight x\nwidth 3\nmap\n...\n")
    expect_error(p, f"{p}:2:", "height")
    q = write(tmp_path, "w.map", "type octile\nheight 1\nbreadth 3\nmap\n...\n")
    expect_error(q, f"{q}:3:", "width")
    r = write(tmp_path, "nomap.map", "type octile\nheight 1\nwidth 3\nmop\n...\n")
    expect_error(r, f"{r}:4:", "'map'")


BENCH_MAPS = {  # from /work/shared/benchmarks/README.md
    "floor_large.map": (60, 60, 3040),
    "terrain_large.map": (64, 64, 2956),
    "ht_chantry.map": (150, 150, 8136),
    "AR0205SR.map": (220, 220, 13088),
    "NewYork1.map": (256, 256, 47220),
    "ht_chantry-partial-0.109-0.map": (150, 150, 7249),
    "ht_chantry-partial-0.200-5.map": (150, 150, 6509),
    "AR0205SR-partial-0.055-3.map": (220, 220, 12375),
}


@pytest.mark.parametrize("name", sorted(BENCH_MAPS))
def test_benchmark_maps_load_with_readme_sizes(name):
    g = load_map(str(BENCH / name))
    assert (g.rows, g.cols, int(g.free.sum())) == BENCH_MAPS[name]
    assert g.name == name[:-4]


# ---------------------------------------------------------------- ROS map_server

def ros_map(tmp_path: Path, pixels, *, res=0.1, origin="[1.0, 2.0, 0.0]", negate=0,
            image="m.pgm", extra="", mode="L") -> str:
    arr = np.array(pixels, dtype=np.uint8)
    if mode == "RGBA":
        arr = np.dstack([arr, arr, arr, np.full(arr.shape, 128, np.uint8)])
    Image.fromarray(arr, mode).save(tmp_path / image)
    return write(tmp_path, "m.yaml", f"image: {image}\nresolution: {res}\norigin: {origin}\n"
                 f"negate: {negate}\noccupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}")


W, B, U = 254, 0, 205  # free, occupied and unknown grey levels (map_saver's)


def test_ros_one_pixel_per_cell(tmp_path):
    p = ros_map(tmp_path, [[W, B, W], [U, W, W]])
    g = load_map(p)
    assert g.free.tolist() == [[True, False, True], [False, True, True]]
    assert g.resolution_m == pytest.approx(0.1) and g.origin_m == (1.0, 2.0)
    # Row 1 is the bottom row: its cells' centres are half a pixel above the origin.
    assert g.cell_to_metres(1, 0) == pytest.approx((1.05, 2.05))
    assert g.cell_to_metres(0, 2) == pytest.approx((1.25, 2.15))


def test_ros_negate_flips_the_grey_levels(tmp_path):
    p = ros_map(tmp_path, [[W, B]], negate=1)
    assert load_map(p).free.tolist() == [[False, True]]


def test_ros_resample_integer_factor_anchored_at_lower_left(tmp_path):
    # 5 rows x 5 cols of pixels, cells of 2x2 pixels: 3x3 cells, of which the
    # top row and right column stick out of the image (so are blocked).
    px = np.full((5, 5), W)
    px[4, 0] = B   # bottom-left pixel -> bottom-left cell [2, 0]
    px[1, 2] = U   # unknown pixel: row 1 from the top is row 3 from the bottom -> cell [1, 1]
    g = load_map(ros_map(tmp_path, px), cell_size=0.2)
    assert (g.rows, g.cols) == (3, 3)
    assert g.free.tolist() == [[False, False, False],
                               [True, False, False],
                               [False, True, False]]
    assert g.resolution_m == 0.2 and g.origin_m == (1.0, 2.0)
    assert g.cell_to_metres(2, 0) == pytest.approx((1.1, 2.1))
    assert g.cell_to_metres(1, 1) == pytest.approx((1.3, 2.3))


def test_ros_resample_non_integer_factor(tmp_path):
    # 2.5 pixels per cell along 5 columns: pixel centres 0.5, 1.5 -> cell 0,
    # 2.5, 3.5, 4.5 -> cell 1.  One row of 5 pixels is half a cell high, so
    # use 5 rows: rows from the bottom 0, 1 -> cell row 1; 2, 3, 4 -> cell row 0.
    px = np.full((5, 5), W)
    px[0, 2] = B   # top row, column 2 -> cell [0, 1]
    g = load_map(ros_map(tmp_path, px), cell_size=0.25)
    assert g.free.tolist() == [[True, False], [True, True]]
    px[0, 2] = W
    px[3, 1] = B   # second row from the bottom, column 1 -> cell [1, 0]
    g = load_map(ros_map(tmp_path, px), cell_size=0.25)
    assert g.free.tolist() == [[True, True], [False, True]]


def test_ros_png_with_alpha(tmp_path):
    p = ros_map(tmp_path, [[W, B], [W, W]], image="m.png", mode="RGBA")
    assert load_map(p).free.tolist() == [[True, False], [True, True]]


def test_ros_yaml_recognised_by_content(tmp_path):
    p = ros_map(tmp_path, [[W, B]])
    q = tmp_path / "map.cfg"
    q.write_text(Path(p).read_text())
    assert load_map(str(q)).free.tolist() == [[True, False]]


def test_ros_origin_override(tmp_path):
    p = ros_map(tmp_path, [[W, W]])
    assert load_map(p, origin=(-3.0, 4.0)).origin_m == (-3.0, 4.0)


def test_ros_indoor_real_at_half_a_metre():
    yaml_path = str(BENCH / "indoor_real.yaml")
    grid = load_map(yaml_path, cell_size=0.5)
    assert (grid.rows, grid.cols) == (46, 56)          # 460 x 560 px / 10
    assert grid.resolution_m == 0.5 and grid.origin_m == (0.0, 0.0)
    # Independent check: a cell is free iff its 10x10 pixel block is free.
    px = np.asarray(Image.open(BENCH / "indoor_real.pgm"), dtype=float)
    free_px = (255 - px) / 255 < 0.196
    want = free_px.reshape(46, 10, 56, 10).all(axis=(1, 3))
    assert np.array_equal(grid.free, want)
    assert 1000 < grid.free.sum() < 46 * 56
    full = load_map(yaml_path)
    assert (full.rows, full.cols) == (460, 560) and full.free.sum() == free_px.sum()


def test_ros_invalid_yaml_names_line_and_column(tmp_path):
    p = write(tmp_path, "bad.yaml", "image: m.pgm\nresolution: [0.1\norigin: [0, 0, 0]\n")
    msg = expect_error(p, "invalid YAML")
    assert msg.startswith(f"{p}:") and msg.split(":")[1].isdigit() and msg.split(":")[2].isdigit()


def test_ros_missing_key_and_bad_values(tmp_path):
    p = write(tmp_path, "m.yaml", "image: m.pgm\norigin: [0, 0, 0]\nnegate: 0\n"
              "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    expect_error(p, p, "missing key 'resolution'")
    p = ros_map(tmp_path, [[W]], res=-0.05)
    expect_error(p, f"{p}:2:", "resolution")
    p = ros_map(tmp_path, [[W]], origin="[1.0]")
    expect_error(p, f"{p}:3:", "origin")
    p = ros_map(tmp_path, [[W]], negate=3)
    expect_error(p, f"{p}:4:", "negate")
    p = write(tmp_path, "list.yaml", "- image\n- resolution\n")
    expect_error(p, p, "not a ROS map")


def test_ros_missing_and_unreadable_image(tmp_path):
    p = ros_map(tmp_path, [[W]])
    (tmp_path / "m.pgm").unlink()
    expect_error(p, f"{p}: cannot read image 'm.pgm'")
    (tmp_path / "m.pgm").write_bytes(b"not an image at all")
    expect_error(p, f"{p}: cannot read image 'm.pgm'")


def test_ros_cell_size_smaller_than_resolution(tmp_path):
    p = ros_map(tmp_path, [[W]])
    expect_error(p, p, "smaller than the map resolution", cell_size=0.05)


# ---------------------------------------------------------------- random maps

def test_random_defaults_are_mega_aligned():
    g = load_map("random")
    assert (g.rows, g.cols) == (40, 40) and g.name == "random"
    counts = mega_blocked_counts(g.free)
    assert set(np.unique(counts)) <= {0, 4}
    assert int((~g.free).sum()) == 320           # 0.2 of 1600
    assert n_components(g.free) == 1


def test_random_is_deterministic_and_seeded():
    a, b = load_map("random:30x30:0.25:unit:7"), load_map("random:30x30:0.25:unit:7")
    assert np.array_equal(a.free, b.free)
    c = load_map("random:30x30:0.25:unit:8")
    assert not np.array_equal(a.free, c.free)


class _Work:
    """Counts the random-map generator's work: its local tests and the steps
    of its exact searches (their queues' pops)."""

    def __init__(self, monkeypatch):
        import collections

        import stc.maps.random_map as rm

        self.local = self.steps = 0
        work = self

        class CountingDeque(collections.deque):
            def popleft(self):
                work.steps += 1
                return super().popleft()

        def local(*a):
            work.local += 1
            return safe(*a)

        safe = rm._locally_safe
        monkeypatch.setattr(rm, "deque", CountingDeque)
        monkeypatch.setattr(rm, "_locally_safe", local)


@pytest.mark.parametrize("kind", ["mega", "unit"])
def test_random_100x100_exact_count_in_linear_work(kind, monkeypatch):
    """The paper's 100x100 class with 1612 blocked cells: each obstacle is
    cleared by the local test, at most twice per obstacle, and no exact
    search walks the map (its wall time is benchmarks/random_maps.py's)."""
    work = _Work(monkeypatch)
    g = load_map(f"random:100x100:1612:{kind}:3")
    assert int((~g.free).sum()) == 1612
    assert n_components(g.free) == 1
    blocks = 1612 // (4 if kind == "mega" else 1)
    assert blocks <= work.local <= 2 * blocks
    assert work.steps <= g.free.size


def test_random_dense_map_searches_stay_linear(monkeypatch):
    """At 45 % unit obstacles many blocks need the exact search; the searches
    in lock step stop when the smaller side is used up, so together they walk
    the map a few times, not once per block."""
    work = _Work(monkeypatch)
    g = load_map("random:100x100:0.45:unit:3")
    assert int((~g.free).sum()) == 4500 and n_components(g.free) == 1
    assert 0 < work.steps <= 3 * g.free.size


def test_random_256x256_connected():
    g = load_map("random:256x256:0.2:unit:1")
    assert int((~g.free).sum()) == round(0.2 * 256 * 256)
    assert n_components(g.free) == 1


def test_random_odd_size():
    g = load_map("random:31x45:0.3:mega:2")
    assert (g.rows, g.cols) == (31, 45)
    assert abs(int((~g.free).sum()) - round(0.3 * 31 * 45)) <= 3
    assert n_components(g.free) == 1
    g = load_map("random:31x45:101:mega:2")   # odd count: the 1x1 corner mega cell helps
    assert int((~g.free).sum()) == 101 and n_components(g.free) == 1


@pytest.mark.parametrize("spec, part", [
    ("random:40y40", "bad size '40y40' (expected ROWSxCOLS)"),
    ("random:0x5", "bad size '0x5'"),
    ("random:40x40:1.5", "bad density '1.5'"),
    ("random:40x40:lots", "bad density 'lots'"),
    ("random:40x40:0.2:hex", "bad kind 'hex'"),
    ("random:40x40:0.2:mega:-1", "bad seed '-1'"),
    ("random:40x40:321:mega", "321 blocked cells cannot be made of whole mega cells"),
    ("random:10x10:100:unit", "no free cell"),
    ("random:4x4:0.2:mega:1:extra", "bad spec"),
])
def test_random_bad_specs(spec, part):
    expect_error(spec, "random map:", part)


@settings(max_examples=40, deadline=None)
@given(rows=st.integers(1, 14), cols=st.integers(1, 14), frac=st.floats(0, 0.95),
       seed=st.integers(0, 2**32), mega=st.booleans())
def test_random_property_connected_with_exact_count(rows, cols, frac, seed, mega):
    # Any count below the map size is reachable: a connected region always
    # has a cell (or, on even grids, a mega cell) whose removal keeps it connected.
    if mega:
        rows, cols = 2 * ((rows + 1) // 2), 2 * ((cols + 1) // 2)
        n = 4 * min(int(frac * rows * cols / 4), rows * cols // 4 - 1)
    else:
        n = min(int(frac * rows * cols), rows * cols - 1)
    kind = "mega" if mega else "unit"
    g = load_map(f"random:{rows}x{cols}:{n}:{kind}:{seed}")
    assert int((~g.free).sum()) == n
    assert n_components(g.free) == 1
    if mega:
        assert set(np.unique(mega_blocked_counts(g.free))) <= {0, 4}
