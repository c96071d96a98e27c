"""benchmarks/fuzz_missions.py: fuzzed missions pass, and a broken
hand-over is caught."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "fuzz_missions.py"


@pytest.fixture(scope="module")
def fuzz():
    spec = importlib.util.spec_from_file_location("fuzz_missions", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


ARGS = ["--map", "random:20x20:0.1:mega:1", "--robots", "4", "--speeds", "40,80",
        "--seeds", "2"]


def test_fuzzed_missions_pass(fuzz, capsys):
    assert fuzz.main(ARGS) == 0
    out = capsys.readouterr().out
    assert "8/8 missions passed" in out


def test_a_hand_over_that_hands_nothing_over_is_caught(fuzz, capsys, monkeypatch):
    from coordinator import handover

    monkeypatch.setattr(handover, "hand_over", lambda *a, **k: None)
    assert fuzz.main(ARGS[:-1] + ["1", "--kinds", "kills"]) == 1
    assert "FAIL kills 0" in capsys.readouterr().out
