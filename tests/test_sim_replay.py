"""``python -m sim``: the replay command of the fault simulation."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from sim.replay import build_parser, main

ROOT = Path(__file__).resolve().parent.parent


def run(argv, capsys):
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:  # argparse usage errors exit instead of returning
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


def test_help_documents_every_option_and_which_times_are_simulated():
    p = subprocess.run([sys.executable, "-m", "sim", "--help"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    text = " ".join(p.stdout.split())
    for action in build_parser()._actions:
        if "--help" in action.option_strings:
            continue
        assert action.help and len(action.help) > 15, action.option_strings
        for opt in action.option_strings:
            assert opt in text, opt
    assert "SIMULATED" in text and "fake clock" in text and "REAL" in text
    # each time-valued option is named among the simulated ones
    times = text[text.index("Times:"):text.index("REAL")]
    for opt in ("--latency", "--jitter", "--lease", "--time-limit", "--kill-at", "--pause-at",
                "time="):
        assert opt in times, opt
    assert "wall=" in text[text.index("REAL"):]


def _line(out: str) -> dict:
    first = out.splitlines()[0]
    return dict(re.findall(r"(\w+)=(\[[^\]]*\]|\S+)", first))


def test_a_replay_is_the_same_run_again_and_kills_whom_it_is_told(capsys):
    argv = ["--map", "living-room", "--robots", "4", "--seed", "5", "--dup", "0.1",
            "--jitter", "0.002", "--kill-at", "0.05:2", "--wire"]
    rc, out, err = run(argv, capsys)
    assert rc == 0, err
    first = _line(out)
    assert first["finished"] == "True" and first["dead"] == "[2]"
    assert first["reports"] == "[0, 1, 3]"
    assert re.search(r"time=\d+\.\d+s \(simulated\)", out)
    assert re.search(r"^wall=\d+\.\d+s \(real\)$", out, re.M)
    assert re.search(r"^plan: makespan \d+, coverage rate 1\.000, check ok$", out, re.M)
    rc2, out2, _ = run(argv, capsys)
    assert rc2 == 0 and out2.splitlines()[:2] == out.splitlines()[:2]
    # another seed is another run (the scheduler's draws come from the seed)
    _, out3, _ = run([a if a != "5" else "6" for a in argv], capsys)
    assert out3.splitlines()[0] != out.splitlines()[0]


@pytest.mark.parametrize("argv,needle", [
    (["--loss", "1"], "--loss"),
    (["--jitter", "-0.1"], "--jitter"),
    (["--kill", "5"], "--kill: 5 robots to kill but only 4"),
    (["--kill-at", "0.1:4"], "--kill-at: no robot 4"),
    (["--kill-at", "0.1"], "T:ROBOT"),
    (["--pause-at", "0.5:0.2:1"], "--pause-at"),
    (["--map", "offfice"], "offfice"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    rc, out, err = run(argv, capsys)
    assert rc == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("python -m sim: error:"), err
    assert needle in lines[0]
