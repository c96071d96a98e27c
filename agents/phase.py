"""An agent's phase in the run, and every transition between phases.

Which stage the plan is in (the paper's auction, the regrowth, the chains)
is not here: that is written in the award log (``Reset``/``Restore``
entries), which every agent replays.  The phase is the agent's own life in
the run, changed only by the events below; anything else is a bug and
raises, as h11's state machine does.
"""
from __future__ import annotations

from enum import Enum


class Phase(Enum):
    WAITING = "waiting"    # the run has not begun for me: no Begin (or Resume) yet
    RUNNING = "running"    # auctioning, regrowing, improving: as the log says
    PAUSED = "paused"      # a membership change is under way (Pause ... Resume)
    DONE = "done"          # my report is out (a Resume may open the run again)
    DROPPED = "dropped"    # out of the run for good: the others took me for dead


W, R, P, D, X = Phase.WAITING, Phase.RUNNING, Phase.PAUSED, Phase.DONE, Phase.DROPPED

# event -> {phase it may happen in: the phase it leads to}
TRANSITIONS: dict[str, dict[Phase, Phase]] = {
    "begin": {W: R},                        # Begin, and I am a member
    "pause": {W: P, R: P, D: P, P: P},      # Pause of a newer epoch
    "resume": {P: R, W: R, R: R, D: R},     # Resume, and I am still a member (its Pause
                                            # may have been lost)
    "finish": {R: D},                       # my report goes out
    "drop": {W: X, R: X, P: X, D: X},       # not a member (Begin, Resume) or released
}


class PhaseError(RuntimeError):
    """An event that cannot happen in the agent's phase (a bug, not bad input)."""


def advance(phase: Phase, event: str) -> Phase:
    try:
        return TRANSITIONS[event][phase]
    except KeyError:
        raise PhaseError(f"{event!r} while {phase.value}") from None
