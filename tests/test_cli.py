"""The ``astc-swarm`` command line: run / maps / check, and bad input."""
from __future__ import annotations

import contextlib
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cli import main
from stc.checker import check_plan
from stc.maps import builtin_names

PREFIX = "astc-swarm: error:"


def cli(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:  # argparse usage errors exit instead of returning
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


def assert_bad_input(rc: int, out: str, err: str, *needles: str, prefix: str = PREFIX) -> str:
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in out + err
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith(prefix), line
    for n in needles:
        assert n in line, (n, line)
    return line


# -- a good run -----------------------------------------------------------------

@pytest.fixture(scope="module")
def quiet_run(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("run") / "lr"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["run", "--map", "living-room", "--in-process", "--out", str(out_dir), "--quiet"])
    return rc, out.getvalue(), err.getvalue(), out_dir


def test_quiet_run_writes_plan_and_png_and_prints_nothing(quiet_run):
    rc, out, err, out_dir = quiet_run
    assert rc == 0, err
    assert out == "" and err == ""
    plan = json.loads((out_dir / "plan.json").read_text())
    assert plan["format"] == "astc-plan/1"
    assert plan["map"]["name"] == "living-room"
    assert (plan["map"]["rows"], plan["map"]["cols"]) == (20, 20)
    assert sum(row.count(".") for row in plan["map"]["grid"]) == 303
    assert [r["start"] for r in plan["robots"]] == [[0, 0], [19, 19]]  # the default starts
    assert plan["config"]["auctioneer"] == "round-robin"
    res = check_plan(plan)
    assert res.ok, res.problems
    assert res.metrics["coverage_rate"] == 1.0
    with Image.open(out_dir / "plan.png") as im:
        im.load()
        assert im.width > 100 and im.height > 100
        # a drawing, not a blank canvas
        assert len(np.unique(np.asarray(im.convert("RGB")).reshape(-1, 3), axis=0)) > 3


def test_run_prints_a_summary(tmp_path, capsys):
    rc, out, err = cli(["run", "--map", "living-room", "--in-process", "--auctioneer", "min-cost",
                        "--out", tmp_path / "o"], capsys)
    assert rc == 0, err
    assert err == ""
    assert "makespan" in out
    assert "303" in out  # free cells
    plan = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert plan["config"]["auctioneer"] == "min-cost"
    assert str(plan["metrics"]["makespan"]) in out


def test_run_max_iter_is_recorded(tmp_path, capsys):
    rc, _, err = cli(["run", "--map", "living-room", "--in-process", "--max-iter", "7",
                      "--out", tmp_path, "--quiet"], capsys)
    assert rc == 0, err
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["config"]["max_iter"] == 7
    assert check_plan(plan).ok


def test_check_a_good_plan(quiet_run, capsys):
    plan_path = quiet_run[3] / "plan.json"
    rc, out, err = cli(["check", plan_path], capsys)
    assert rc == 0, err
    assert err == ""
    assert "ok" in out and "makespan" in out


def test_check_a_tampered_plan(quiet_run, tmp_path, capsys):
    plan = json.loads((quiet_run[3] / "plan.json").read_text())
    plan["metrics"]["makespan"] += 1
    del plan["robots"][0]["path"][5]
    bad = tmp_path / "tampered.json"
    bad.write_text(json.dumps(plan))
    rc, out, err = cli(["check", bad], capsys)
    assert rc == 1
    assert "Traceback" not in err
    assert "metric makespan" in err
    assert "jump" in err
    assert str(bad) in err


def test_maps_lists_every_builtin(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "160")
    rc, out, err = cli(["maps"], capsys)
    assert rc == 0, err
    names = builtin_names()
    assert len(names) == 8
    for n in names:
        assert re.search(rf"(^|\W){re.escape(n)}(\W|$)", out), n


def test_two_robots_in_one_mega_cell(tmp_path, capsys):
    # (0,0) and (0,1) are both in mega cell [0,0] of living-room
    rc, out, err = cli(["run", "--map", "living-room", "--starts", "0,0", "0,1", "--in-process",
                        "--out", tmp_path, "--quiet"], capsys)
    assert rc == 0, err
    assert out == "" and err == ""
    plan = json.loads((tmp_path / "plan.json").read_text())
    res = check_plan(plan)
    assert res.ok, res.problems
    paths = [r["path"] for r in plan["robots"]]
    assert [p[0] for p in paths] == [[0, 0], [0, 1]]
    # mega cell [0,0] is one STC vertex (3 free cells): exactly one tree holds it
    holders = [r["id"] for r in plan["robots"] if [0, 0] in [n for e in r["tree"] for n in e]]
    assert len(holders) == 1
    # and the other robot walks out of it at once
    other = paths[1 - holders[0]]
    assert (other[1][0] // 2, other[1][1] // 2) != (0, 0) or \
        (other[2][0] // 2, other[2][1] // 2) != (0, 0)


# -- bad input --------------------------------------------------------------------

SMALL = "....\n.#..\n....\n....\n"


@pytest.fixture
def small(tmp_path) -> Path:
    p = tmp_path / "small.txt"
    p.write_text(SMALL)
    return p


def test_robot_on_an_obstacle(small, capsys):
    r = cli(["run", "--map", small, "--starts", "1,1", "--in-process"], capsys)
    assert_bad_input(*r, "[1, 1]", "obstacle")


def test_robot_off_the_map(small, capsys):
    r = cli(["run", "--map", small, "--starts", "0,0", "9,2", "--in-process"], capsys)
    assert_bad_input(*r, "[9, 2]", "off the", "4x4")


def test_robot_at_negative_cell(small, capsys):
    r = cli(["run", "--map", small, "--starts=-1,0", "--in-process"], capsys)
    assert_bad_input(*r, "[-1, 0]", "off the")


def test_two_robots_in_one_cell(small, capsys):
    r = cli(["run", "--map", small, "--starts", "2,2", "2,2", "--in-process"], capsys)
    assert_bad_input(*r, "[2, 2]", "robots 0 and 1")


def test_no_robots(small, capsys):
    r = cli(["run", "--map", small, "--robots", "0", "--in-process"], capsys)
    assert_bad_input(*r, "--robots", "at least 1")


def test_more_random_robots_than_mega_cells(small, capsys):
    r = cli(["run", "--map", small, "--robots", "5", "--in-process"], capsys)
    assert_bad_input(*r, "5 robots", "4 mega cells")


def test_more_robots_than_free_vertices(small, capsys):
    # 4x4 has four mega cells, so four STC vertices; five distinct free start cells
    r = cli(["run", "--map", small, "--starts", "0,0", "0,1", "1,0", "2,2", "3,3", "--in-process"],
            capsys)
    assert_bad_input(*r, "5 robots", "4 free STC vertices")


def test_bad_start_token(small, capsys):
    r = cli(["run", "--map", small, "--starts", "1;2", "--in-process"], capsys)
    assert_bad_input(*r, "'1'")


@pytest.mark.parametrize("text,needles", [
    ("", ["map is empty"]),
    ("\n\n", ["map is empty"]),
    ("####\n####\n", ["no free cell"]),
    ("....\n...\n....\n", [":2:", "3 cells", "expected 4"]),
    ("....\n....\n..x.\n", [":3:3:", "unknown character", "'x'"]),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n.?.\n", [":6:2:", "unknown character"]),
])
def test_bad_map_file(tmp_path, capsys, text, needles):
    p = tmp_path / "bad.map"
    p.write_text(text)
    r = cli(["run", "--map", p, "--in-process", "--robots", "1"], capsys)
    assert_bad_input(*r, str(p), *needles)


def test_missing_map_file(tmp_path, capsys):
    p = tmp_path / "nope.txt"
    r = cli(["run", "--map", p, "--in-process"], capsys)
    assert_bad_input(*r, str(p), "no such file")


ROS_YAML = "image: {img}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n" \
           "occupied_thresh: 0.65\nfree_thresh: 0.196\n"


def test_ros_map_with_missing_image(tmp_path, capsys):
    y = tmp_path / "m.yaml"
    y.write_text(ROS_YAML.format(img="missing.pgm"))
    r = cli(["run", "--map", y, "--robots", "1", "--in-process"], capsys)
    assert_bad_input(*r, str(y), "missing.pgm")


def test_ros_map_with_corrupt_image(tmp_path, capsys):
    (tmp_path / "c.pgm").write_bytes(b"P5\n\x00\x01garbage")
    y = tmp_path / "c.yaml"
    y.write_text(ROS_YAML.format(img="c.pgm"))
    r = cli(["run", "--map", y, "--robots", "1", "--in-process"], capsys)
    assert_bad_input(*r, str(y), "c.pgm")


def test_ros_map_with_good_image_runs(tmp_path, capsys):
    # the same YAML with a readable image: the errors above are about the image
    px = np.full((20, 20), 254, dtype=np.uint8)
    px[5:8, 5:15] = 0
    Image.fromarray(px, mode="L").save(tmp_path / "ok.pgm")
    y = tmp_path / "ok.yaml"
    y.write_text(ROS_YAML.format(img="ok.pgm"))
    rc, out, err = cli(["run", "--map", y, "--robots", "2", "--in-process", "--out", tmp_path / "o",
                        "--quiet"], capsys)
    assert rc == 0, err
    plan = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert sum(row.count(".") for row in plan["map"]["grid"]) == 400 - 30
    assert check_plan(plan).ok


def test_invalid_yaml(tmp_path, capsys):
    y = tmp_path / "bad.yaml"
    y.write_text("image: [a.pgm, b\nresolution: 0.05\n")
    r = cli(["run", "--map", y, "--robots", "1", "--in-process"], capsys)
    line = assert_bad_input(*r, "invalid YAML")
    assert re.search(rf"{re.escape(str(y))}:\d+:\d+: ", line), line


def test_bad_origin_value(capsys):
    r = cli(["run", "--map", "living-room", "--cell-size", "0.5", "--origin", "nan,0",
             "--in-process"], capsys)
    assert_bad_input(*r, "--origin", "nan")


def test_origin_without_cell_size(capsys):
    r = cli(["run", "--map", "living-room", "--origin", "1,2", "--in-process"], capsys)
    assert_bad_input(*r, "--origin", "--cell-size")


# argparse-level errors: code 2, one line, the bad value, no traceback ...
ARGPARSE_BAD = [
    pytest.param(["run", "--map", "living-room", "--max-iter", "-1", "--in-process"],
                 ["--max-iter", "'-1'"], id="max-iter-negative"),
    pytest.param(["run", "--map", "living-room", "--max-iter", "x", "--in-process"],
                 ["--max-iter", "'x'"], id="max-iter-not-int"),
    pytest.param(["run", "--map", "living-room", "--cell-size", "0.5", "--origin", "abc",
                  "--in-process"], ["--origin", "'abc'"], id="origin-not-xy"),
    pytest.param(["run", "--map", "living-room", "--cell-size", "-1", "--in-process"],
                 ["--cell-size", "'-1'"], id="cell-size-negative"),
]


@pytest.mark.parametrize("argv,needles", ARGPARSE_BAD)
def test_bad_option_value(capsys, argv, needles):
    rc, out, err = cli(argv, capsys)
    assert_bad_input(rc, out, err, *needles, prefix="astc-swarm")


# ... with the common "astc-swarm: error:" prefix, naming the subcommand after
@pytest.mark.parametrize("argv,needles", ARGPARSE_BAD[:1] + ARGPARSE_BAD[2:3])
def test_bad_option_value_has_common_prefix(capsys, argv, needles):
    rc, out, err = cli(argv, capsys)
    assert_bad_input(rc, out, err, *needles)


def test_check_missing_file(tmp_path, capsys):
    p = tmp_path / "none.json"
    r = cli(["check", p], capsys)
    assert_bad_input(*r, str(p), "no such file")


def test_check_invalid_json(tmp_path, capsys):
    p = tmp_path / "broken.json"
    p.write_text('{"format": "astc-plan/1",\n  "map": }\n')
    r = cli(["check", p], capsys)
    assert_bad_input(*r, f"{p}:2:", "invalid JSON")


def test_check_json_that_is_not_an_object(tmp_path, capsys):
    p = tmp_path / "list.json"
    p.write_text("[1, 2]\n")
    r = cli(["check", p], capsys)
    assert_bad_input(*r, str(p), "not a plan")


def _tiny_plan() -> dict:
    return {"format": "astc-plan/1",
            "map": {"name": "t", "rows": 1, "cols": 2, "grid": [".."],
                    "resolution_m": None, "origin_m": None},
            "robots": [{"id": 0, "start": [0, 0], "alive": True, "tree": [],
                        "estimated_cost": 2.0, "path": [[0, 0], [0, 1]]}],
            "metrics": {"makespan": 2}}


def test_check_tiny_hand_made_plan(tmp_path, capsys):
    p = tmp_path / "tiny.json"
    p.write_text(json.dumps(_tiny_plan()))
    rc, out, err = cli(["check", p], capsys)
    assert rc == 0, err
    assert "makespan 2" in out


def _no_start(plan):
    del plan["robots"][0]["start"]


def _text_cell(plan):
    plan["robots"][0]["path"][1] = ["a", 1]


def _text_metric(plan):
    plan["metrics"]["makespan"] = "two"


@pytest.mark.parametrize("spoil", [_no_start, _text_cell, _text_metric])
def test_check_malformed_plan_reports_not_crashes(tmp_path, capsys, spoil):
    plan = _tiny_plan()
    spoil(plan)
    p = tmp_path / "malformed.json"
    p.write_text(json.dumps(plan))
    rc, out, err = cli(["check", p], capsys)
    assert rc in (1, 2)
    assert "Traceback" not in out + err
    assert err.strip() and str(p) in err


# -- errors found before planning, one line each ------------------------------------

@pytest.fixture
def no_planning(monkeypatch):
    """Planning fails the test: these errors must come before it."""
    import coordinator.planner

    def refuse(*a, **k):
        raise AssertionError("planned although the input was bad")

    monkeypatch.setattr(coordinator.planner, "plan_in_process", refuse)


def test_out_naming_a_file_is_refused_before_planning(tmp_path, capsys, no_planning):
    f = tmp_path / "plan.txt"
    f.write_text("keep me\n")
    r = cli(["run", "--map", "living-room", "--in-process", "--out", f], capsys)
    assert_bad_input(*r, "--out", str(f), "is a file, not a directory")
    r = cli(["run", "--map", "living-room", "--in-process", "--out", f / "sub"], capsys)
    assert_bad_input(*r, "--out", f"cannot create {f / 'sub'}", f"{f} is a file")
    assert f.read_text() == "keep me\n"


def test_animate_without_out_is_refused_before_planning(capsys, no_planning):
    r = cli(["run", "--map", "living-room", "--in-process", "--animate"], capsys)
    assert_bad_input(*r, "--animate", "needs --out")


def test_without_out_it_says_nothing_was_written(capsys):
    rc, out, err = cli(["run", "--map", "living-room", "--in-process"], capsys)
    assert rc == 0, err
    assert "makespan" in out and "wrote" not in out
    assert err.splitlines() == ["astc-swarm: nothing written (give --out DIR for plan.json "
                                "and plan.png)"]
    rc, out, err = cli(["run", "--map", "living-room", "--in-process", "--quiet"], capsys)
    assert (rc, out, err) == (0, "", "")


@pytest.mark.parametrize("spec,needles", [
    ("offfice", ["no such map or file 'offfice'", "(did you mean office?)"]),
    ("living-rom", ["'living-rom'", "did you mean living-room?"]),
    ("randon:20x20", ["'randon:20x20'", "did you mean random:20x20?"]),
    ("qqq", ["no such map or file 'qqq'", "built-in maps: free, ", "circular-maze"]),
])
def test_a_mistyped_map_name_gets_the_near_names(capsys, spec, needles, no_planning):
    r = cli(["run", "--map", spec, "--in-process"], capsys)
    assert_bad_input(*r, *needles)


def test_a_bad_start_in_a_starts_file_names_the_file_line_and_column(tmp_path, small, capsys,
                                                                    no_planning):
    f = tmp_path / "robots.starts"
    f.write_text("0,0\n2,2; 1,1\n")  # SMALL has its obstacle at [1, 1]
    r = cli(["run", "--map", small, "--starts", f"@{f}", "--in-process"], capsys)
    assert_bad_input(*r, f"--starts: {f}:2:6: robot 2 at [1, 1] is on an obstacle")
    f.write_text("0,0;0,x\n")
    r = cli(["run", "--map", small, "--starts", f"@{f}", "--in-process"], capsys)
    assert_bad_input(*r, f"{f}:1:5: bad cell '0,x'")
    r = cli(["run", "--map", small, "--starts", f"@{tmp_path / 'none'}", "--in-process"], capsys)
    assert_bad_input(*r, f"--starts: {tmp_path / 'none'}: no such file")


def _without(plan: dict, *paths: str) -> dict:
    """The plan with the fields at the dotted paths removed."""
    import copy

    plan = copy.deepcopy(plan)
    for p in paths:
        *up, last = p.split(".")
        obj = plan
        for k in up:
            obj = obj[int(k)] if isinstance(obj, list) else obj[k]
        del obj[last]
    return plan


@pytest.mark.parametrize("plan,needles", [
    (_without(_tiny_plan(), "map"), ["not a complete plan: missing map"]),
    (_without(_tiny_plan(), "map.grid", "robots.0.start"),
     ["missing map.grid; missing robots[0].start"]),
    (_without(_tiny_plan(), "robots"), ["missing robots"]),
    ({**_tiny_plan(), "map": {**_tiny_plan()["map"], "rows": "1"}},
     ["map.rows is a string, expected an integer"]),
    ({**_tiny_plan(), "robots": [5]}, ["robots[0] is a number, expected an object"]),
])
def test_check_names_what_a_plan_is_missing(tmp_path, capsys, plan, needles):
    p = tmp_path / "plan.json"
    p.write_text(json.dumps(plan))
    r = cli(["check", p], capsys)
    line = assert_bad_input(*r, f"{p}: ", *needles)
    assert "bad map" not in line and "KeyError" not in line


def test_version_is_the_installed_packages(capsys):
    from importlib.metadata import version

    rc, out, err = cli(["--version"], capsys)
    assert rc == 0 and err == ""
    assert out == f"astc-swarm {version('astc-swarm')}\n"
    assert re.fullmatch(r"astc-swarm \d+\.\d+\S*\n", out)


# -- user text is printed as it is -----------------------------------------------------

def test_the_readme_random_map_is_printed_as_given(tmp_path, capsys):
    # rich turns ':mega:' into an emoji and '[...]' into markup unless told not to
    spec = "random:64x64:0.1:mega:3"
    rc, out, err = cli(["run", "--map", spec, "--robots", "20", "--seed", "1", "--in-process"],
                       capsys)
    assert rc == 0, err
    assert spec in out
    assert "\N{CHEERING MEGAPHONE}" not in out


def test_map_file_and_out_names_with_markup_are_printed_as_given(tmp_path, capsys):
    name = "[bold]room[red]:mega:"
    m = tmp_path / f"{name}.txt"
    m.write_text(SMALL)
    out_dir = tmp_path / "[red]out:thumbs_up:"
    rc, out, err = cli(["run", "--map", m, "--robots", "2", "--in-process", "--out", out_dir],
                       capsys)
    assert rc == 0, err
    assert f"{name} 4x4, in-process, round-robin" in out
    assert f"wrote {out_dir / 'plan.json'}, {out_dir / 'plan.png'}" in out
    assert (out_dir / "plan.json").is_file()


# -- the installed entry point ------------------------------------------------------

def test_module_entry_point_bad_input_exits_2_without_traceback(tmp_path):
    root = Path(__file__).resolve().parent.parent
    missing = tmp_path / "missing.map"
    for argv in (["run", "--map", str(missing), "--in-process"],
                 ["run", "--map", "living-room", "--max-iter", "-1"]):
        p = subprocess.run([sys.executable, "-m", "cli", *argv], cwd=root,
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 2, (argv, p.stderr)
        assert "Traceback" not in p.stderr + p.stdout
        lines = p.stderr.splitlines()
        assert len(lines) == 1, p.stderr
        assert p.stdout == ""
    assert lines[0].startswith("astc-swarm")


@pytest.mark.parametrize("extra,needle", [
    (["--ros-domain", "3"], "--ros-domain: only with --ros2"),
    (["--stuck-after", "2"], "--stuck-after: only with --execute"),
    (["--no-spawn", "--in-process"], "--no-spawn: waits for agent processes"),
    (["--lease-ms", "1"], "at least 500"),
])
def test_options_that_make_no_sense_alone_are_refused(capsys, tmp_path, extra, needle):
    """The new user's trial: these were accepted (or failed late, in many lines)."""
    rc, out, err = cli(["run", "--map", "office", "--out", tmp_path / "o", *extra], capsys)
    assert_bad_input(rc, out, err, needle)
    assert not (tmp_path / "o").exists()


def test_zenoh_errors_say_what_without_rust_source_paths(capsys, tmp_path):
    rc, out, err = cli(["run", "--map", "office", "--connect", "garbage", "--quiet"], capsys)
    line = assert_bad_input(rc, out, err, "garbage", "Endpoints must be of the form")
    assert ".rs:" not in line and "Json5Err" not in line


def test_the_timeline_checker_says_a_missing_file_is_bad_input(tmp_path, capsys):
    from execution.check import main as check_main

    assert check_main([str(tmp_path / "none.csv"), str(tmp_path / "plan.json")]) == 2
    assert "none.csv: no such file" in capsys.readouterr().err


def test_in_process_refuses_a_bad_fault_spec_and_says_it_ignores_a_good_one(
        tmp_path, capsys, monkeypatch):
    # (a new user's trial: --in-process took ASTC_FAULTS=bogus=1 silently)
    monkeypatch.setenv("ASTC_FAULTS", "bogus=1")
    rc, out, err = cli(["run", "--map", "living-room", "--in-process", "--out", tmp_path / "a",
                        "--quiet"], capsys)
    assert rc == 2 and "ASTC_FAULTS" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "a" / "plan.json").exists()
    monkeypatch.setenv("ASTC_FAULTS", "delay=0.001")
    rc, out, err = cli(["run", "--map", "living-room", "--in-process", "--out", tmp_path / "b",
                        "--quiet"], capsys)
    assert rc == 0 and "--in-process ignores it" in err, err
    assert check_plan(json.loads((tmp_path / "b" / "plan.json").read_text())).ok
