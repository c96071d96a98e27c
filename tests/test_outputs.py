"""Outputs read from a plan dict: the PNG, the GIF and the metric waypoints.

Plans are built by hand here so these tests do not depend on the planner.
"""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from PIL import Image, ImageSequence

from outputs.animate import write_gif
from outputs.plot import DEAD_RGB, render_plan, robot_colours, vertex_cells, vertex_centre
from outputs.waypoints import waypoints, write_nav_paths, write_paths_csv

# Closed STC tour of a 4x4 free map around the U-shaped tree
# (0,0)-(0,1)-(1,1)-(1,0) of mega cells; every cell once, 4-neighbour steps.
TOUR = [[0, 0], [0, 1], [0, 2], [0, 3], [1, 3], [2, 3], [3, 3], [3, 2],
        [3, 1], [3, 0], [2, 0], [2, 1], [2, 2], [1, 2], [1, 1], [1, 0]]
TREE = [[[0, 0], [0, 1]], [[0, 1], [1, 1]], [[1, 1], [1, 0]]]


def _map(grid, res=None, origin=None):
    return {"name": "t", "rows": len(grid), "cols": len(grid[0]), "grid": grid,
            "resolution_m": res, "origin_m": origin}


def _robot(i, path, tree=(), alive=True, start=None):
    return {"id": i, "start": start or path[0], "alive": alive, "tree": list(tree),
            "estimated_cost": float(len(path)), "path": path}


def one_robot_plan():
    return {"format": "astc-plan/1", "map": _map(["...."] * 4),
            "robots": [_robot(0, TOUR, TREE)],
            "metrics": {"makespan": 16, "lower_bound": 16.0}, "config": {}}


def two_robot_plan(dead_third=False):
    """4x8 map: robot 0 on the left half, robot 1 the same tour shifted right."""
    right = [[r, c + 4] for r, c in TOUR]
    tree1 = [[[a[0], a[1] + 2], [b[0], b[1] + 2]] for a, b in TREE]
    robots = [_robot(0, TOUR, TREE), _robot(1, right, tree1)]
    if dead_third:
        robots.append(_robot(2, [], alive=False, start=[1, 5]))
    return {"format": "astc-plan/1", "map": _map(["........"] * 4), "robots": robots,
            "metrics": {"makespan": 16, "lower_bound": 16.0}, "config": {}}


def _rgb255(c):
    return np.round(np.asarray(c) * 255)


def _count_near(img: np.ndarray, rgb, tol=6) -> int:
    return int((np.abs(img[..., :3].astype(int) - _rgb255(rgb)).max(axis=-1) <= tol).sum())


# ----------------------------------------------------------------- plot ---

def test_vertex_cells_and_centres():
    free = np.array([[True, False, True, True],
                     [False, True, True, False]])
    # Mega cell (0,0) has its two free cells on a diagonal: split vertices.
    assert vertex_cells(free, [0, 0, 0]) == [(0, 0)]
    assert vertex_cells(free, [0, 0, 1]) == [(1, 1)]
    assert vertex_centre(free, [0, 0, 1]) == (1.0, 1.0)
    # Mega cell (0,1): three free cells, centre is their mean (x=col, y=row).
    assert vertex_cells(free, [0, 1]) == [(0, 2), (0, 3), (1, 2)]
    assert vertex_centre(free, [0, 1]) == pytest.approx((7 / 3, 1 / 3))


def test_render_plan_size_and_robot_colour(tmp_path):
    out = tmp_path / "plan.png"
    render_plan(one_robot_plan(), out)
    assert out.stat().st_size > 1000
    img = np.asarray(Image.open(out).convert("RGB"))
    # 4x4 map: two 400 px panels + 3 x 20 px margins; 400 + 20 + 60 px title band.
    assert img.shape[:2] == (480, 860)
    colour = robot_colours(1)[0]
    assert _count_near(img, colour) > 200  # tree lines, path line, start marker
    # The whole region is shaded: the middle of cell [3,0] in the left panel.
    shade = 0.65 + 0.35 * colour
    y, x = 60 + int(3.5 * 100), 20 + int(0.5 * 100)
    assert np.abs(img[y - 5:y + 5, x - 5:x + 5].astype(int) - _rgb255(shade)).max() <= 3


@pytest.mark.parametrize("name", [r"bad$\frac$name", "cost $5 or $6", "[red]x[/red]:mega:"])
def test_a_map_name_is_drawn_as_text_not_mathtext(tmp_path, name):
    """The map name is the user's: '$...$' must not be parsed as mathtext
    (an unbalanced formula made matplotlib raise)."""
    plan = one_robot_plan()
    plan["map"]["name"] = name
    render_plan(plan, tmp_path / "plan.png")
    with Image.open(tmp_path / "plan.png") as im:
        assert im.size == (860, 480)
    assert write_gif(plan, tmp_path / "plan.gif", max_frames=4) == 4
    assert len(_frames(tmp_path / "plan.gif")[0]) == 4


def test_render_plan_two_robots_each_in_own_colour(tmp_path):
    out = tmp_path / "two.png"
    render_plan(two_robot_plan(dead_third=True), out, title="custom title")
    img = np.asarray(Image.open(out).convert("RGB"))
    # 4x8 map: panels 400 x 200 px.
    assert img.shape[:2] == (280, 860)
    c0, c1 = robot_colours(2)
    assert not np.allclose(c0, c1)
    pw, ph = 400, 200
    cell = pw / 8
    # Left panel regions: cell [3,0] belongs to robot 0, cell [3,7] to robot 1.
    for (r, c), colour in (((3, 0), c0), ((3, 7), c1)):
        y, x = int(60 + (r + 0.5) * cell), int(20 + (c + 0.5) * cell)
        px = img[y, x].astype(int)
        assert np.abs(px - _rgb255(0.65 + 0.35 * colour)).max() <= 3, (r, c, px)
    # Right panel: each robot's path line is drawn in its own colour.
    right = img[60:60 + ph, 2 * 20 + pw:2 * 20 + 2 * pw]
    left_half, right_half = right[:, : pw // 2], right[:, pw // 2:]
    assert _count_near(left_half, c0) > 100 and _count_near(left_half, c1) == 0
    assert _count_near(right_half, c1) > 100 and _count_near(right_half, c0) == 0
    # The dead robot is a grey cross at [1,5] in both panels.
    for x0 in (20, 2 * 20 + pw):
        y, x = int(60 + 1.5 * cell), int(x0 + 5.5 * cell)
        assert _count_near(img[y - 8:y + 9, x - 8:x + 9], DEAD_RGB, tol=10) > 10


def test_render_plan_many_robots_big_map_stays_small(tmp_path):
    rows = cols = 256
    robots = []
    for i in range(100):  # one column each, top to bottom
        c = 2 * i + 20
        robots.append(_robot(i, [[r, c] for r in range(rows)], alive=i != 7))
    plan = {"map": _map(["." * cols] * rows), "robots": robots, "metrics": {}}
    out = tmp_path / "big.png"
    render_plan(plan, out)
    assert 0 < out.stat().st_size < 3_000_000
    assert Image.open(out).size == (2 * 900 + 60, 900 + 80)


def test_palette_has_no_greys_and_distinct_first_colours():
    cols = robot_colours(100)
    assert cols.shape == (100, 3)
    spread = cols.max(axis=1) - cols.min(axis=1)
    assert (spread > 0.1).all()  # greys are reserved for obstacles and dead robots
    first = cols[:20]
    d = np.abs(first[:, None] - first[None]).max(axis=-1) + np.eye(20)
    assert d.min() > 0.05


# ------------------------------------------------------------- animate ---

def _frames(path):
    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)], im.size


@pytest.mark.parametrize("max_frames, expected", [(200, 16), (16, 16), (5, 4), (7, 6), (1, 1)])
def test_write_gif_frame_count(tmp_path, max_frames, expected):
    # makespan 16: ceil(16 / max_frames) steps a frame, the last on t = 16.
    out = tmp_path / "a.gif"
    n = write_gif(one_robot_plan(), out, max_frames=max_frames)
    frames, _ = _frames(out)
    assert n == expected == len(frames)


def test_write_gif_size_and_progress(tmp_path):
    out = tmp_path / "a.gif"
    write_gif(two_robot_plan(), out, max_frames=200, fps=20)
    frames, size = _frames(out)
    # 4x8 map: 75 px cells -> 600 x 300 map under a 28 px caption strip.
    assert size == (600, 328)
    c0, c1 = robot_colours(2)
    tint0, tint1 = 0.4 + 0.6 * c0, 0.4 + 0.6 * c1

    def cell(frame, r, c):
        return frame[int(28 + (r + 0.5) * 75) - 20, int((c + 0.5) * 75) - 20].astype(int)

    first, last = frames[0], frames[-1]
    # t = 1: only the start cells are covered; [3,3] is still white.
    assert np.abs(cell(first, 0, 0) - _rgb255(tint0)).max() <= 3
    assert (cell(first, 3, 3) == 255).all()
    # Last frame: every cell covered, each in its robot's tint.
    for r in range(4):
        for c in range(8):
            want = tint0 if c < 4 else tint1
            assert np.abs(cell(last, r, c) - _rgb255(want)).max() <= 3, (r, c)


# ----------------------------------------------------------- waypoints ---

def metric_plan():
    path0 = [[2, 0], [2, 1], [1, 1], [1, 0], [0, 0], [0, 1], [0, 2], [0, 3]]
    return {"map": _map(["...."] * 3, res=0.5, origin=[-10.0, -5.0]),
            "robots": [_robot(0, path0), _robot(1, [], alive=False, start=[2, 3]),
                       _robot(2, [[1, 3]])],
            "metrics": {}}


def test_waypoints_cell_centres():
    wps = waypoints(metric_plan())
    assert sorted(wps) == [0, 2]  # the dead robot has no path
    assert wps[0][0] == pytest.approx((-9.75, -4.75))   # cell [2,0]
    assert wps[0][-1] == pytest.approx((-8.25, -3.75))  # cell [0,3]
    assert wps[2] == [pytest.approx((-8.25, -4.25))]    # cell [1,3]


def test_waypoints_match_gridmap_frame():
    from stc.grid import GridMap

    gm = GridMap("t", np.ones((3, 4), bool), resolution_m=0.5, origin_m=(-10.0, -5.0))
    plan = metric_plan()
    for (r, c), xy in zip(plan["robots"][0]["path"], waypoints(plan)[0]):
        assert xy == pytest.approx(gm.cell_to_metres(r, c))


def test_write_paths_csv(tmp_path):
    out = tmp_path / "paths.csv"
    write_paths_csv(metric_plan(), out)
    rows = list(csv.reader(out.open()))
    assert rows[0] == ["robot", "seq", "x", "y"]
    assert len(rows) == 1 + 8 + 1
    assert rows[1] == ["0", "0", "-9.7500", "-4.7500"]
    assert rows[8] == ["0", "7", "-8.2500", "-3.7500"]
    assert rows[9] == ["2", "0", "-8.2500", "-4.2500"]


def test_write_nav_paths_shape_and_yaw(tmp_path):
    files = write_nav_paths(metric_plan(), tmp_path / "nav", frame_id="odom")
    assert [f.name for f in files] == ["robot_0_path.json", "robot_2_path.json"]
    msg = json.loads(files[0].read_text())
    header = {"frame_id": "odom", "stamp": {"sec": 0, "nanosec": 0}}
    assert msg["header"] == header
    poses = msg["poses"]
    assert len(poses) == 8
    assert all(p["header"] == header for p in poses)
    assert poses[0]["pose"]["position"] == pytest.approx({"x": -9.75, "y": -4.75, "z": 0.0})

    def yaw(p):
        q = p["pose"]["orientation"]
        assert q["x"] == 0 and q["y"] == 0
        assert q["z"] ** 2 + q["w"] ** 2 == pytest.approx(1.0)
        return 2 * math.atan2(q["z"], q["w"])

    # Moves: +x, +y (row up), -x, +y, +x, +x, +x; last pose keeps the last yaw.
    want = [0.0, math.pi / 2, math.pi, math.pi / 2, 0.0, 0.0, 0.0, 0.0]
    assert [yaw(p) for p in poses] == pytest.approx(want, abs=1e-9)
    single = json.loads(files[1].read_text())["poses"]
    assert len(single) == 1 and yaw(single[0]) == pytest.approx(0.0)


def test_no_metric_frame_is_an_error(tmp_path):
    plan = one_robot_plan()
    msg = "plan has no metric frame: use a ROS map or --cell-size with --origin"
    for call in (lambda: waypoints(plan), lambda: write_paths_csv(plan, tmp_path / "p.csv"),
                 lambda: write_nav_paths(plan, tmp_path / "nav")):
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == msg
    assert not (tmp_path / "p.csv").exists() and not (tmp_path / "nav").exists()
