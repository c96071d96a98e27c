"""The timeline checker: a real mission's timeline passes, and each kind of
broken timeline is caught with one line."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coordinator.plan import RunConfig
from outputs.files import write_plan
from coordinator.planner import plan_in_process
from execution.check import check_files, check_timeline
from execution.executor import ExecConfig, Executor
from execution.robot import SimulatedRobot
from execution.timeline import Entry, Failure, FailuresWriter, TimelineWriter
from stc.maps import load_map, random_starts

from test_execution_harness import make_mission, planned

FREE = np.ones((2, 4), dtype=bool)
STARTS = {0: (0, 0), 1: (1, 3)}


def ok_rows():
    # Robot 0 along row 0 to the right, robot 1 along row 1 to the left.
    return [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 1, 3),
            Entry(1.0, 0, 0, 1), Entry(1.0, 1, 1, 2),
            Entry(2.0, 0, 0, 2), Entry(2.0, 1, 1, 1),
            Entry(3.0, 0, 0, 3), Entry(3.0, 1, 1, 0)]


def problems(rows, failures=(), free=FREE, starts=STARTS, **kw):
    return check_timeline(rows, free, starts, failures, **kw).problems


def test_a_good_timeline_passes_with_its_metrics():
    res = check_timeline(ok_rows(), FREE, STARTS)
    assert res.ok, res.problems
    assert res.metrics["coverage_rate"] == 1.0 and res.metrics["completion_s"] == 3.0
    assert res.metrics["repeated"] == 0


def test_a_missed_cell():
    rows = [e for e in ok_rows() if (e.row, e.col) != (1, 0)]
    assert problems(rows) == ["1 reachable free cells never entered, e.g. [1, 0]"]


def test_a_jump_an_obstacle_and_off_the_map():
    rows = ok_rows()[:-1] + [Entry(3.0, 1, 0, 1)]        # (1,1) -> (0,1) fine ...
    rows2 = ok_rows() + [Entry(4.0, 0, 1, 1)]            # (0,3) -> (1,1): a jump
    assert any("jump from [0, 3] to [1, 1]" in p for p in problems(rows2))
    free = FREE.copy()
    free[1, 1] = False
    assert any("on an obstacle" in p for p in problems(ok_rows(), free=free))
    assert any("off the map" in p for p in problems(ok_rows() + [Entry(4.0, 0, 0, 4)]))
    assert not any("jump" in p for p in problems(rows))


def test_two_robots_in_one_cell_and_a_swap():
    # Robot 1 goes into (1,1) at 3.0, but robot 0 went down there at 2.5 (from (0,1)).
    rows = [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 1, 3), Entry(1.0, 0, 0, 1),
            Entry(2.5, 0, 1, 1), Entry(3.0, 1, 1, 2), Entry(3.5, 1, 1, 1)]
    assert "robots 0 and 1 are both in [1, 1] at t=3.5" in problems(rows)
    # Following a robot out of a cell at the same instant is no meeting ...
    follow = [Entry(0.0, 0, 0, 1), Entry(0.0, 1, 0, 0), Entry(1.0, 0, 0, 2), Entry(1.0, 1, 0, 1)]
    assert not any("both" in p for p in problems(follow, starts={0: (0, 1), 1: (0, 0)}))
    # ... but swapping cells is passing through each other.
    swap = [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 0, 1), Entry(1.0, 0, 0, 1), Entry(1.0, 1, 0, 0)]
    assert "robots 0 and 1 swap [0, 0] and [0, 1] at t=1" in problems(
        swap, starts={0: (0, 0), 1: (0, 1)})
    # Two robots on one start.
    assert any("both in [0, 0] at t=0" in p for p in problems(
        [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 0, 0)], starts={0: (0, 0), 1: (0, 0)}))


def test_a_stopped_robot_stays_where_it_stopped():
    # Robot 1 is lost at 1.0 in (1,2); robot 0 later drives through (1,2).
    rows = [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 1, 3), Entry(1.0, 1, 1, 2),
            Entry(1.0, 0, 0, 1), Entry(2.0, 0, 0, 2), Entry(3.0, 0, 1, 2)]
    assert "robots 1 and 0 are both in [1, 2] at t=3" in problems(rows, [Failure(1.0, 1, "killed")])


def test_a_bump_into_a_robot_that_just_died_is_counted_within_the_grace_only():
    """Robot 1 dies in (1,2), seen at t=1.0; robot 0 enters (1,2) at t=3:
    within a grace of 2.5 s (no re-plan could have reached it) a bump,
    counted; with 1.5 s, or none, a meeting like any other."""
    rows = [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 1, 3), Entry(1.0, 1, 1, 2),
            Entry(1.0, 0, 0, 1), Entry(2.0, 0, 0, 2), Entry(3.0, 0, 1, 2)]
    dead = [Failure(1.0, 1, "killed")]
    res = check_timeline(rows, FREE, STARTS, dead, grace=2.5)
    assert "robots 1 and 0 are both in [1, 2] at t=3" not in " ".join(res.problems)
    assert res.metrics["bumps"] == 1
    for grace in (1.5, 0.0):
        res = check_timeline(rows, FREE, STARTS, dead, grace=grace)
        assert "robots 1 and 0 are both in [1, 2] at t=3" in res.problems
        assert res.metrics["bumps"] == 0
    # a meeting long before the robot died, or not in the cell it died in,
    # is no bump, whatever the grace (review: it used to be)
    early = [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 0, 2), Entry(1.0, 0, 0, 1), Entry(2.0, 1, 0, 1),
             Entry(3.0, 1, 0, 2), Entry(4.0, 0, 0, 0)]
    res = check_timeline(early, np.ones((1, 4), dtype=bool), {0: (0, 0), 1: (0, 2)},
                         [Failure(9.0, 0, "killed")], grace=5.0)
    assert "robots 0 and 1 are both in [0, 1] at t=2" in res.problems
    assert res.metrics["bumps"] == 0
    # two live robots that meet are never a bump, whatever the grace
    live = [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 0, 2), Entry(1.0, 0, 0, 1), Entry(1.0, 1, 0, 1)]
    assert any("both in [0, 1]" in p for p in problems(live, grace=100.0))


def test_cells_a_dead_robot_cuts_off_are_counted_not_missed():
    """A 1x5 corridor: robot 1 steps from (0,1) into (0,2) and dies there;
    (0,3) and (0,4) are behind it, out of robot 0's reach for good."""
    free = np.ones((1, 5), dtype=bool)
    starts = {0: (0, 0), 1: (0, 1)}
    rows = [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 0, 1), Entry(1.0, 1, 0, 2)]
    res = check_timeline(rows, free, starts, [Failure(1.5, 1, "killed")])
    assert res.ok, res.problems
    assert res.metrics["cut_off"] == 2
    # alive, it just stopped: the cells are missed
    res = check_timeline(rows, free, starts)
    assert "2 reachable free cells never entered, e.g. [0, 3]" in res.problems
    # a live robot beyond it could have covered them: missed too
    starts3 = {0: (0, 0), 1: (0, 1), 2: (0, 4)}
    res = check_timeline(rows + [Entry(0.0, 2, 0, 4)], free, starts3, [Failure(1.5, 1, "killed")])
    assert "1 reachable free cells never entered, e.g. [0, 3]" in res.problems


def test_nobody_may_enter_where_a_lost_robot_may_stand():
    """Robot 1 was last heard of in (1,3), lost at t=1.0, and may have driven
    on into (1,2) unheard (may_be_in).  Robot 0 covers the rest, then enters
    (1,2) at t=3: a problem (with a grace of 2.5 s: a bump, counted); (1,2)
    left uncovered is cut off, not missed."""
    rows = [Entry(0.0, 0, 0, 0), Entry(0.0, 1, 1, 3), Entry(0.5, 0, 1, 0), Entry(1.0, 0, 1, 1),
            Entry(1.5, 0, 0, 1), Entry(2.0, 0, 0, 2), Entry(2.5, 0, 0, 3), Entry(3.0, 0, 1, 2)]
    lost = [Failure(1.0, 1, "token gone", ((1, 2),))]
    res = check_timeline(rows, FREE, STARTS, lost)
    assert ("robot 0 enters [1, 2] at t=3, where robot 1, lost at t=1, may stand"
            in res.problems)
    res = check_timeline(rows, FREE, STARTS, lost, grace=2.5)
    assert res.metrics["bumps"] == 1
    assert not any("may stand" in p for p in res.problems)
    # without that entry, (1,2) is cut off (nobody may go in), not missed
    res = check_timeline(rows[:-1], FREE, STARTS, lost)
    assert res.ok, res.problems
    assert res.metrics["cut_off"] == 1
    # with no may_be_in, it is missed
    res = check_timeline(rows[:-1], FREE, STARTS, [Failure(1.0, 1, "token gone")])
    assert any("never entered" in p for p in res.problems)


def test_a_dead_robot_must_not_move_and_time_must_not_run_back():
    out = problems(ok_rows(), [Failure(1.5, 1, "killed")])
    assert "robot 1 was lost at t=1.5 but enters [1, 1] at t=2" in out
    assert "robot 1 was lost at t=1.5 but enters [1, 0] at t=3" in out
    # Within the tolerance of the clocks it is no problem.
    assert problems(ok_rows(), [Failure(1.9995, 1, "killed")], tolerance=0.001) == [
        "robot 1 was lost at t=1.9995 but enters [1, 0] at t=3"]
    back = ok_rows()[:4] + [Entry(0.5, 0, 0, 2)] + ok_rows()[5:]
    assert any("t=0.5 comes after t=1" in p for p in problems(back))


def test_a_robot_must_start_at_its_start_at_zero():
    rows = [Entry(0.5, 0, 0, 0)] + ok_rows()[1:]
    assert any("robot 0: first entry [0, 0] at t=0.5" in p for p in problems(rows))
    assert "robot 7 is in the timeline but has no start" in problems(ok_rows() + [Entry(0, 7, 0, 0)])


@settings(max_examples=30, deadline=None)
@given(k=st.integers(0, 10 ** 6), kind=st.sampled_from(["drop", "teleport", "stay-late"]))
def test_any_broken_step_of_a_real_missions_timeline_is_caught(k, kind):
    rows = list(MISSION[1])
    free, starts = MISSION[0], MISSION[2]
    i = 1 + k % (len(rows) - 1)
    while rows[i].t == 0:
        i += 1
    e = rows[i]
    if kind == "drop":
        # Removing an entry makes a jump, a miss, or both.
        del rows[i]
        if (e.row, e.col) in {(x.row, x.col) for x in rows} and _neighbours_after_drop(rows, e):
            return      # a repeated cell whose removal leaves a valid walk: nothing to catch
    elif kind == "teleport":
        rows[i] = e._replace(row=(e.row + 2) % free.shape[0])
    else:
        # One entry 1000 s late: its robot's next entry runs back in time.
        rows[i] = e._replace(t=e.t + 1000)
        if not [x for j, x in enumerate(rows) if x.robot == e.robot and j > i]:
            return      # its last entry: being late breaks nothing
    assert check_timeline(rows, free, starts).problems


def _neighbours_after_drop(rows, e) -> bool:
    mine = [x for x in rows if x.robot == e.robot]
    return all(abs(a.row - b.row) + abs(a.col - b.col) <= 1 for a, b in zip(mine, mine[1:]))


def _mission():
    free, paths = planned("random:12x12:0.1:mega:7", 3, 4)
    m = make_mission(paths, free, {r: 50.0 for r in paths})
    m.run(until=30.0)
    return free, m.rows, {r: p[0] for r, p in paths.items()}


MISSION = _mission()


def test_the_real_mission_used_above_passes():
    assert check_timeline(MISSION[1], MISSION[0], MISSION[2]).ok


def test_the_files_are_read_and_bad_files_are_one_problem(tmp_path, capsys):
    gm = load_map("living-room")
    starts = random_starts(gm, 2, 1)
    plan = plan_in_process(gm, starts, RunConfig()).plan
    write_plan(plan, tmp_path)
    wall = 0.0
    with TimelineWriter(tmp_path / "timeline.csv") as tw:
        for r in plan["robots"]:
            ex = Executor(r["id"], [tuple(c) for c in r["path"]], SimulatedRobot(100.0), 100.0,
                          ExecConfig(resend_after=None))
            prev = None
            for k in range(2000):
                for _, m in ex.on_tick(k * 0.01):
                    for q in getattr(m, "reached", ()):
                        if (q[1], q[2]) != prev:
                            tw.write([Entry(q[3] / 1000, r["id"], q[1], q[2])], wall)
                            prev = (q[1], q[2])
                wall += 0.01
    res = check_files(tmp_path / "timeline.csv", tmp_path / "plan.json")
    # Each robot alone is fine; together these two never collide on this plan.
    assert res.ok, res.problems
    with FailuresWriter(tmp_path / "failures.csv") as fw:
        fw.write([Failure(0.05, 0, "killed")], 0.0)
    res = check_files(tmp_path / "timeline.csv", tmp_path / "plan.json", tmp_path / "failures.csv")
    assert any("robot 0 was lost at t=0.05" in p for p in res.problems)
    (tmp_path / "bad.csv").write_text("t,robot,row,col\n1,2\n")
    res = check_files(tmp_path / "bad.csv", tmp_path / "plan.json")
    assert len(res.problems) == 1 and "bad.csv:2:" in res.problems[0]
    spoilt = dict(plan, map=dict(plan["map"], rows=3))
    (tmp_path / "spoilt.json").write_text(json.dumps(spoilt))
    res = check_files(tmp_path / "timeline.csv", tmp_path / "spoilt.json")
    assert len(res.problems) == 1 and "spoilt.json" in res.problems[0]
    res = check_files(tmp_path / "timeline.csv", tmp_path / "missing.json")
    assert len(res.problems) == 1
    # The command line: a line per problem and the exit code.
    from execution.check import main

    capsys.readouterr()
    assert main([str(tmp_path / "timeline.csv"), str(tmp_path / "plan.json")]) == 0
    assert capsys.readouterr().out.startswith("ok: ")
    assert main([str(tmp_path / "timeline.csv"), str(tmp_path / "plan.json"),
                 str(tmp_path / "failures.csv")]) == 1
    assert "robot 0 was lost at t=0.05" in capsys.readouterr().out
    assert main([]) == 2


@pytest.mark.parametrize("tol,meetings", [(0.0, 1), (0.001, 0)])
def test_tolerance_makes_near_instants_one(tol, meetings):
    # Robot 1 follows robot 0 out of (0,1), its clock a millisecond ahead.
    rows = [Entry(0.0, 0, 0, 1), Entry(0.0, 1, 0, 0), Entry(1.0, 1, 0, 1), Entry(1.001, 0, 0, 2),
            Entry(2.0, 0, 0, 3), Entry(2.0, 1, 1, 1), Entry(3.0, 1, 1, 0), Entry(3.0, 0, 1, 3),
            Entry(4.0, 0, 1, 2)]
    out = problems(rows, starts={0: (0, 1), 1: (0, 0)}, tolerance=tol)
    assert len([p for p in out if "both" in p]) == meetings
    assert len(out) == meetings


def test_a_stopped_mission_need_not_have_entered_every_cell_but_is_checked_otherwise():
    """A mission stopped by Ctrl-C (plan.json's ``execution.interrupted_s``):
    the cells it never reached are no problem; a jump still is."""
    part = ok_rows()[:4]
    assert any("never entered" in p for p in problems(part))
    assert problems(part, complete=False) == []
    jump = part + [Entry(2.0, 0, 0, 3)]
    assert any("jump" in p for p in problems(jump, complete=False))
