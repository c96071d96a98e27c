"""Executed missions over Zenoh (issue 16): `astc-swarm run --execute` as a
user runs it, one agent process per robot driving a simulated robot, and
robots killed (SIGKILL), frozen past their lease (SIGSTOP) or stuck while
they cover.  The timeline the run writes is checked by execution.check,
which trusts only the map, the starts and the rows; the run must end, with
the dead robots marked, and leave no process behind."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import BENCHMARKS

from execution.check import check_files
from test_swarm import (PY, ROOT, describe_group, kill_group, wait_agents,
                        wait_group_gone)

SPEED = 80.0


def start_mission(tmp_path: Path, map_args: list[str], extra: list[str] = (),
                  env: dict | None = None, speed: list[str] | None = None
                  ) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "out"
    err = open(tmp_path / "stderr", "wb")
    try:
        proc = subprocess.Popen([PY, "-m", "cli", "run", *map_args, "--execute",
                                 *(speed or ["--speed", str(SPEED)]),
                                 "--out", str(out), "--quiet", *extra],
                                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                env={**os.environ, **(env or {})})
    finally:
        err.close()
    return proc, out


def wait_rows(out: Path, proc: subprocess.Popen, rows: int, timeout: float = 120.0) -> None:
    """Until the mission's timeline has this many rows (it is written as it runs)."""
    deadline = time.monotonic() + timeout
    path = out / "timeline.csv"
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"the run ended early ({proc.returncode})"
        if path.exists() and path.read_text().count("\n") > rows:
            return
        time.sleep(0.02)
    pytest.fail(f"the timeline did not reach {rows} rows within {timeout} s")


def finish(proc: subprocess.Popen, out: Path, tmp_path: Path, timeout: float = 180.0) -> dict:
    try:
        rc = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the mission did not end; stderr: {(tmp_path / 'stderr').read_text()[-2000:]}")
    text = (tmp_path / "stderr").read_text()
    assert rc == 0, f"exit {rc}: {text[-3000:]}"
    assert "Traceback" not in text, text
    chk = check_files(out / "timeline.csv", out / "plan.json", out / "failures.csv",
                      tolerance=0.002, grace=1.0)
    assert chk.ok, chk.problems
    assert wait_group_gone(proc.pid, 15.0), f"left behind: {describe_group(proc.pid)}"
    return json.loads((out / "plan.json").read_text())


CASES = [
    (["--map", "office"], 4),
    (["--map", "random:40x40:0.1:mega:2", "--robots", "8", "--seed", "3"], 8),
]


INDOOR = BENCHMARKS / "indoor_real.yaml"


@pytest.mark.parametrize("map_args,n", [
    *CASES,
    # the ROS map of ../shared/benchmarks at 0.5 m
    pytest.param(["--map", str(INDOOR), "--cell-size", "0.5", "--robots", "6", "--seed", "2"], 6,
                 marks=[pytest.mark.slow,
                        pytest.mark.skipif(not INDOOR.exists(),
                                           reason="shared benchmarks not found")]),
], ids=["office", "random-40x40", "real-map"])
def test_a_robot_killed_while_it_covers_is_replaced(tmp_path, map_args, n):
    """One SIGKILLed while it covers: the run ends with every cell it could
    reach entered, the bag written, the dead robot marked."""
    proc, out = start_mission(tmp_path, map_args)
    try:
        _, agents = wait_agents(proc, n, 60)
        victim = random.Random(n).randrange(n)
        wait_rows(out, proc, n + 60 * n)     # well into the mission
        os.kill(agents[victim], signal.SIGKILL)
        plan = finish(proc, out, tmp_path)
    finally:
        kill_group(proc.pid)
    ex = plan["execution"]
    assert [f["robot"] for f in ex["failures"]] == [victim]
    assert ex["covered"] + ex["cut_off"] == ex["reachable"] and ex["check"] == "ok"
    assert ex["alive"] == [r != victim for r in range(n)]
    assert len(ex["replan_latency_s"]) == 1
    # the survivors re-auctioned its work, bids coming from their own
    # processes over Zenoh (one slow on a loaded machine may miss the call)
    [auction] = ex["reauction"]
    assert auction["rounds"] >= 1 and auction["bids"] >= 1 and ex["handover"] == "auction"
    assert (out / "rosbag2" / "metadata.yaml").exists()
    # the survivors agreed on who is left: one membership, every survivor
    # acknowledged it
    [m] = ex["membership"]
    assert m["epoch"] == 1 and m["alive"] == [r for r in range(n) if r != victim]
    assert m["agreed_s"] is not None and m["agreed_s"] >= 0


def test_a_mixed_fleet_drives_at_its_speeds_and_a_killed_robot_is_replaced(tmp_path):
    """Issue 16, item 3, on a mission: robots at 40 and 80 cells/s drive
    their plan on one clock of ticks, one is SIGKILLed; the checker (which
    reads each robot's speed from plan.json) fails a robot that enters cells
    faster than its speed."""
    map_args, n = CASES[1]
    speeds = [40.0 if r % 2 == 0 else 80.0 for r in range(n)]
    proc, out = start_mission(tmp_path, map_args,
                              speed=["--speeds", ",".join(f"{v:g}" for v in speeds)])
    try:
        _, agents = wait_agents(proc, n, 60)
        victim = random.Random(7).randrange(n)
        wait_rows(out, proc, n + 30 * n)
        os.kill(agents[victim], signal.SIGKILL)
        plan = finish(proc, out, tmp_path)
    finally:
        kill_group(proc.pid)
    ex = plan["execution"]
    assert [r["speed"] for r in plan["robots"]] == speeds
    assert ex["speed"] is None and ex["ticks_per_s"] == 80.0
    assert [f["robot"] for f in ex["failures"]] == [victim]
    assert ex["covered"] + ex["cut_off"] == ex["reachable"] and ex["check"] == "ok"
    # the fast robots went at 80 cells/s, the slow at 40
    rows = [line.split(",") for line in (out / "timeline.csv").read_text().splitlines()[1:]]
    gap = {}
    for r in range(n):
        ts = [float(t) for t, rr, *_ in rows if int(rr) == r]
        gap[r] = min(b - a for a, b in zip(ts, ts[1:]))
    assert all(abs(gap[r] - 1 / speeds[r]) < 0.003 for r in range(n)), gap


@pytest.mark.slow
def test_three_robots_killed_one_after_another(tmp_path):
    """1, then 2 more, at random moments of the mission."""
    map_args, n = CASES[1]
    proc, out = start_mission(tmp_path, map_args)
    rng = random.Random(5)
    victims = rng.sample(range(n), 3)
    try:
        _, agents = wait_agents(proc, n, 60)
        rows = n
        for v in victims:
            rows += rng.randrange(20, 60) * n
            wait_rows(out, proc, rows)
            os.kill(agents[v], signal.SIGKILL)
        plan = finish(proc, out, tmp_path)
    finally:
        kill_group(proc.pid)
    ex = plan["execution"]
    assert sorted(f["robot"] for f in ex["failures"]) == sorted(victims)
    assert ex["alive"] == [r not in victims for r in range(n)]
    # one membership per hand-over, each without the robots lost so far; the
    # last agreed by every survivor
    ms = ex["membership"]
    assert [m["epoch"] for m in ms] == list(range(1, len(ms) + 1)) and ms
    assert ms[-1]["alive"] == [r for r in range(n) if r not in victims]
    assert ms[-1]["agreed_s"] is not None
    assert ex["covered"] + ex["cut_off"] == ex["reachable"]


@pytest.mark.slow
def test_a_robot_frozen_past_its_lease_is_replaced_and_stays_put(tmp_path):
    """SIGSTOP past the 1 s lease, then SIGCONT: the others took it for lost;
    woken, it halts its robot at once and is told to leave."""
    map_args, n = CASES[1]
    proc, out = start_mission(tmp_path, map_args, ["--lease-ms", "1000"])
    try:
        _, agents = wait_agents(proc, n, 60)
        wait_rows(out, proc, n + 40 * n)
        os.kill(agents[2], signal.SIGSTOP)
        time.sleep(2.5)   # past its lease (the fault itself, not a synchronisation)
        os.kill(agents[2], signal.SIGCONT)
        plan = finish(proc, out, tmp_path)
    finally:
        kill_group(proc.pid)
    ex = plan["execution"]
    assert [f["robot"] for f in ex["failures"]] == [2]
    assert ex["covered"] + ex["cut_off"] == ex["reachable"]
    assert ex["alive"] == [r != 2 for r in range(n)]


def test_a_stuck_robot_is_found_and_replaced(tmp_path):
    """Robot 3's wheels stick 1 s into the mission (ASTC_ROBOT_FAULTS): it keeps
    reporting its pose but stops advancing; its executor says so after the
    --stuck-after time, and the others take its work."""
    map_args, n = CASES[0]
    proc, out = start_mission(tmp_path, map_args, ["--stuck-after", "0.5"],
                              env={"ASTC_ROBOT_FAULTS": "stuck=3@1.0"})
    try:
        plan = finish(proc, out, tmp_path)
    finally:
        kill_group(proc.pid)
    ex = plan["execution"]
    assert [(f["robot"], f["kind"]) for f in ex["failures"]] == [(3, "stuck")]
    assert ex["covered"] + ex["cut_off"] == ex["reachable"]
    assert ex["alive"] == [r != 3 for r in range(n)]


def test_ctrl_c_mid_mission_keeps_what_the_mission_did(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it)
    while the robots cover: the run exits 130 and leaves no process, and
    plan.json's ``execution`` says when it stopped and what was covered,
    beside the timeline, which the checker passes for a stopped mission (no
    robot lost to the interrupt, none entering cells after it)."""
    proc, out = start_mission(tmp_path, CASES[0][0], speed=["--speed", "20"])
    n = CASES[0][1]
    try:
        wait_agents(proc, n, 60)
        wait_rows(out, proc, n + 20 * n)     # well into the mission, far from its end
        os.killpg(proc.pid, signal.SIGINT)
        try:
            rc = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the run did not end on Ctrl-C; "
                        f"stderr: {(tmp_path / 'stderr').read_text()[-2000:]}")
        text = (tmp_path / "stderr").read_text()
        assert rc == 130, f"exit {rc}: {text[-3000:]}"
        assert "Traceback" not in text, text
        assert "astc-swarm: interrupted: the mission stopped at" in text, text
        assert wait_group_gone(proc.pid, 15.0), f"left behind: {describe_group(proc.pid)}"
    finally:
        kill_group(proc.pid)
    plan = json.loads((out / "plan.json").read_text())
    ex = plan["execution"]
    assert ex["interrupted_s"] > 0 and ex["completion_s"] is None
    assert ex["failures"] == [] and all(ex["alive"])         # nobody taken for lost
    rows = (out / "timeline.csv").read_text().splitlines()[1:]
    assert n + 20 * n < len(rows)
    assert 0 < ex["covered"] < ex["reachable"]
    assert ex["check"] == "ok"
    chk = check_files(out / "timeline.csv", out / "plan.json", out / "failures.csv",
                      tolerance=0.002)
    assert chk.ok, chk.problems
    assert chk.metrics["covered"] == ex["covered"]
    assert (out / "coverage.png").exists() and (out / "rosbag2" / "metadata.yaml").exists()
    cli = subprocess.run([PY, "-m", "execution.check", str(out / "timeline.csv"),
                          str(out / "plan.json"), str(out / "failures.csv")],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert cli.returncode == 0 and "stopped (Ctrl-C) at t=" in cli.stdout, cli.stdout + cli.stderr
