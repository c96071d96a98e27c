"""Mission pictures: the coverage-over-time PNG and the mission GIF."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from outputs.plot import robot_colours
from execution.executor import ExecConfig
from execution.plots import (coverage_curve, frame_times, ideal_curve, plot_coverage,
                             write_mission_gif)
from execution.timeline import Entry, Failure

from test_execution_harness import make_mission, planned


@pytest.fixture(scope="module")
def mission():
    free, paths = planned("office", 3, 1)
    m = make_mission(paths, free, {r: 60.0 for r in paths}, cfg=ExecConfig(stuck_after=0.3))
    m.run(until=1.5, stop_when_done=False)
    m.drivers[2].kill(1.5)
    m.run(until=60.0)
    return free, paths, m


def test_the_coverage_curve_rises_to_what_was_covered_and_stops_at_the_failure(mission):
    free, paths, m = mission
    curve = coverage_curve(m.rows, free, [p[0] for p in paths.values()])
    ts = [t for t, _ in curve]
    fr = [f for _, f in curve]
    assert ts == sorted(ts) and fr == sorted(fr)
    assert fr[-1] == pytest.approx(m.tracker.covered_fraction) and fr[-1] < 1.0
    assert np.allclose(curve, m.tracker.coverage_curve())
    # Three robots, each one new cell per step at 60/s, at most (times in ms).
    for t, f in curve:
        assert f * m.tracker.reachable <= 3 + 3 * 60 * (t + 0.0005) + 1e-6


def test_the_ideal_curve_is_the_live_robots_total_speed():
    ideal = ideal_curve(100, {0: 1.0, 1: 2.0}, [Failure(10.0, 1, "killed")], horizon=60.0)
    at = dict(ideal)
    assert at[0.0] == pytest.approx(0.02)
    assert at[10.0] == pytest.approx((2 + 30) / 100)
    # After the failure, 1 cell/s: full at 10 + 68 s, beyond the horizon.
    assert at[60.0] == pytest.approx((32 + 50) / 100)
    full = ideal_curve(50, {0: 1.0, 1: 1.0}, [], horizon=60.0)
    assert (24.0, 1.0) in full and full[-1] == (60.0, 1.0)


def test_the_coverage_png_has_the_line_and_a_marker_per_failure(mission, tmp_path):
    free, paths, m = mission
    curve = coverage_curve(m.rows, free, [p[0] for p in paths.values()])
    out = plot_coverage(curve, m.tracker.failures, tmp_path / "coverage.png",
                        ideal=ideal_curve(m.tracker.reachable, {r: 60.0 for r in paths},
                                          m.tracker.failures, curve[-1][0]),
                        title="office $x$ [b]")
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert img.shape[:2] == (450, 800)
    red = (abs(img[..., 0] - 214) < 30) & (img[..., 1] < 80) & (img[..., 2] < 80)   # tab:red
    blue = (img[..., 0] < 60) & (abs(img[..., 1] - 119) < 30) & (img[..., 2] > 150)  # tab:blue
    assert red.sum() > 50 and blue.sum() > 200
    # Without failures, no red.
    out2 = plot_coverage(curve, [], tmp_path / "c2.png")
    img2 = np.asarray(Image.open(out2).convert("RGB")).astype(int)
    red2 = (abs(img2[..., 0] - 214) < 30) & (img2[..., 1] < 80) & (img2[..., 2] < 80)
    assert red2.sum() == 0


def test_the_gif_has_at_most_max_frames_and_shows_the_coverage(mission, tmp_path):
    free, paths, m = mission
    out = tmp_path / "mission.gif"
    n = write_mission_gif(m.rows, free, len(paths), m.tracker.failures, out, name="office",
                          max_frames=50)
    im = Image.open(out)
    assert n == 50 and im.n_frames == 50
    assert max(im.size) <= 600
    assert out.stat().st_size < 400_000
    im.seek(im.n_frames - 1)
    last = np.asarray(im.convert("RGB")).astype(int)
    # Robot 0's tint covers about the cells it entered first.
    s = min(600 // free.shape[1], (600 - 22) // free.shape[0])
    tint = np.round(255 * (0.45 + 0.55 * robot_colours(3)[0])).astype(int)
    mine = np.all(np.abs(last - tint) <= 3, axis=-1).sum() / (s * s)
    cells0 = int((m.tracker.covered_by == 0).sum())
    assert 0.8 * cells0 <= mine <= 1.05 * cells0
    im.seek(0)
    first = np.asarray(im.convert("RGB")).astype(int)
    assert np.all(np.abs(first - tint) <= 3, axis=-1).sum() < mine * s * s / 5


def test_frame_times_are_the_events_or_evenly_spaced():
    assert frame_times([0.0, 1.0, 1.0, 2.5], 10) == [0.0, 1.0, 2.5]
    ts = frame_times([k * 0.01 for k in range(1000)], 200)
    assert len(ts) == 200 and ts[-1] == pytest.approx(9.99)
    assert frame_times([], 5) == [0.0]


def test_a_tiny_mission_gif_keeps_every_frame(tmp_path):
    free = np.ones((2, 2), dtype=bool)
    rows = [Entry(0.0, 0, 0, 0), Entry(0.001, 0, 0, 1), Entry(0.002, 0, 1, 1), Entry(0.003, 0, 1, 0)]
    n = write_mission_gif(rows, free, 1, [], tmp_path / "t.gif", name="ünïcode ☃")
    assert n == 4 and Image.open(tmp_path / "t.gif").n_frames == 4
