"""Mixed-speed helpers: time on a path, the speed-weighted bound, --speeds."""
from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from execution.executor import Executor
from execution.robot import SimulatedRobot
from execution.speeds import (arrival_time, fair_shares, ideal_completion, makespan_time,
                              parse_speeds, path_time, speed_weighted_lower_bound)


def test_times_on_a_path():
    p = [(0, 0), (0, 1), (0, 1), (0, 2)]
    assert path_time(p, 2.0) == 2.0          # 4 cells at 2 cells/s
    assert arrival_time(p, 2.0) == 1.5       # its last cell entered at step 3
    assert makespan_time([p, p[:2]], [2.0, 0.5]) == 4.0
    with pytest.raises(ValueError):
        makespan_time([p], [1.0, 2.0])
    with pytest.raises(ValueError):
        path_time(p, 0.0)


def test_arrival_time_is_when_the_simulated_robot_gets_there():
    p = [(0, c) for c in range(9)] + [(0, 8), (1, 8)]
    for v in (1.0, 3.0, 40.0):
        ex = Executor(0, p, SimulatedRobot(v), v)
        k = 0
        while not ex.done:
            ex.on_tick(k * 0.001)
            k += 1
        assert ex.t_step == pytest.approx(arrival_time(p, v))


def test_the_speed_weighted_lower_bound_and_fair_shares():
    # Half at 1 cell/s, half at 2 (the mixed fleet).
    speeds = [1.0, 1.0, 2.0, 2.0]
    assert speed_weighted_lower_bound(600, speeds) == 100.0
    assert speed_weighted_lower_bound(600, [1.0] * 4) == 150.0     # the paper's LB
    assert fair_shares(600, speeds) == [100.0, 100.0, 200.0, 200.0]
    assert ideal_completion(30.0, 120, [1.0, 2.0]) == 70.0
    with pytest.raises(ValueError):
        speed_weighted_lower_bound(10, [])


@given(st.lists(st.floats(0.1, 100), min_size=1, max_size=20), st.integers(1, 10 ** 6))
def test_fair_shares_finish_together_at_the_bound(speeds, cells):
    shares = fair_shares(cells, speeds)
    assert sum(shares) == pytest.approx(cells)
    lb = speed_weighted_lower_bound(cells, speeds)
    for s, v in zip(shares, speeds):
        assert s / v == pytest.approx(lb)


def test_parse_speeds():
    assert parse_speeds("1,2,2.5", 3) == [1.0, 2.0, 2.5]
    assert parse_speeds("40", 3) == [40.0, 40.0, 40.0]
    for bad, n in (("1,2", 3), ("1,x", 2), ("0,1", 2), ("-1", 1), ("inf", 1), ("nan", 1), ("", 1)):
        with pytest.raises(ValueError) as e:
            parse_speeds(bad, n)
        assert "\n" not in str(e.value) and "speed" in str(e.value)
