"""Every message the agents and the coordinator exchange.

Messages are NamedTuples so they encode as compact msgpack arrays (see
``codec``) and cost nothing to build in the hot path.  Robot ids are ints;
vertices are STC vertex numbers (row-major, see ``stc.graph``).
"""
from __future__ import annotations

from typing import NamedTuple

PROTOCOL_VERSION = 2

# Destinations of an outgoing message, besides a robot id (>= 0).
ALL = -1
COORD = -2



class Award(NamedTuple):
    """The result of auction number ``k`` (1-based): ``vertex`` goes to ``winner``.

    ``loser`` is the vertex's previous owner (-1 when it was unassigned; equal
    to ``winner`` when the owner kept it).  Both new estimated costs travel
    with it, so every view stays exact without asking anyone.  Auctions move
    one vertex; a transfer of the improvement phase may move ``vertex`` with
    the part of the giver's tree that hangs from it (``more``).
    """
    k: int
    vertex: int
    winner: int
    winner_cost: int
    loser: int
    loser_cost: int
    more: tuple[int, ...] = ()  # further vertices that move with ``vertex`` (a transfer)
    by: int = -1                # the auctioneer (or -1): where the turn goes on from


class Begin(NamedTuple):
    """Coordinator -> all: every agent is ready; the first auctioneer starts."""
    robots: tuple[int, ...]  # the members, in id order


class Turn(NamedTuple):
    """Holder -> next auctioneer: your turn, after ``k`` auctions and ``passes``
    consecutive passes.  ``tail`` holds the awards since the last batch."""
    k: int
    passes: int
    tail: tuple[Award, ...]


class Announce(NamedTuple):
    """Auctioneer -> an eligible bidder: auction number ``k + 1`` is for ``vertex``."""
    k: int
    auctioneer: int
    vertex: int
    tail: tuple[Award, ...]


class Bid(NamedTuple):
    """Bidder -> auctioneer (Algorithm 3).

    ``cost`` is the bidder's C_i when it owns the vertex, or C*_i (Eq. 13)
    when the vertex is next to its tree: the bid is 1/cost.  ``cost`` 0 is a
    bid of 0 (not adjacent).  ``infinite`` marks the bid for one's own start
    vertex (``cost`` then still holds C_i).  ``cost_if_lose`` is the owner's
    cost once it has deleted the vertex and rebuilt its tree (else -1).
    """
    k: int
    bidder: int
    vertex: int
    infinite: bool
    cost: int
    cost_if_lose: int


class Batch(NamedTuple):
    """Auctioneer -> all, every few auctions: the awards since the last batch."""
    awards: tuple[Award, ...]


class Done(NamedTuple):
    """Holder -> all: every robot is asleep (or maxIter is spent)."""
    k: int
    tail: tuple[Award, ...]


class Report(NamedTuple):
    """Agent -> coordinator: its final tree, cost and path, and what its
    transport counted (messages it published, messages it rejected)."""
    robot: int
    cost: int
    edges: tuple[tuple[int, int], ...]
    vertices: tuple[int, ...]
    path: tuple[tuple[int, int], ...]
    sent: int = 0
    rejected: int = 0
    k: int = 0     # the log position it reports at


class Pause(NamedTuple):
    """Coordinator -> all: membership is changing (a robot died, or the run
    stalled); stop, and say how far your log goes, with the entries after
    ``since`` (what the coordinator has).  Starts epoch ``epoch``."""
    epoch: int
    since: int


class Paused(NamedTuple):
    """Agent -> coordinator: stopped at log position ``applied``; ``tail``
    holds its latest log entries."""
    epoch: int
    robot: int
    applied: int
    tail: tuple[Award, ...]


class Resume(NamedTuple):
    """Coordinator -> all: go on with these members, after these log entries
    (the missing ones, and a RELEASE for each robot that left)."""
    epoch: int
    members: tuple[int, ...]
    entries: tuple[Award, ...]


RESET = -1    # Award.winner of a log entry that releases every vertex but the starts
RESTORE = -2  # Award.winner of a log entry that brings back the partition before RESET
RELEASE = -3  # Award.winner of a log entry that releases robot ``vertex``'s vertices (it died)


class Grow(NamedTuple):
    """The regrowth's turn (improvement phase), to the robot that grows next,
    after ``k`` log entries; or, from the robot growing every tree to
    itself, its next batch of vertices (see Improve)."""
    k: int
    tail: tuple[Award, ...]


class Improve(NamedTuple):
    """The improvement phase's next step (the next chain search), after
    ``k`` awards: the robot holding the phase sends it to itself, so that
    what came in meanwhile (a pause, above all) is answered between steps.
    ``tail`` holds the awards since the last batch."""
    k: int
    tail: tuple[Award, ...]


class Quote(NamedTuple):
    """Initiator -> a robot on a chain: your exact cost if you gain the piece
    ``gains`` and then give away the piece ``gives`` (either may be empty)?"""
    k: int
    initiator: int
    attempt: int
    gains: tuple[int, ...]
    gives: tuple[int, ...]
    tail: tuple[Award, ...]


class QuoteReply(NamedTuple):
    """Robot -> initiator: feasible?, the cost after gaining, the final cost."""
    k: int
    robot: int
    attempt: int
    ok: bool
    cost_gain: int
    cost_final: int


class Measure(NamedTuple):
    """Holder -> all, at the end of the improvement phase: how long are your
    paths, now and in the paper's plan?"""
    k: int
    holder: int
    tail: tuple[Award, ...]


class Measured(NamedTuple):
    """Robot -> holder: its path length now and with its tree from before the regrowth."""
    k: int
    robot: int
    now: int
    before: int


class Hello(NamedTuple):
    """Agent -> coordinator: subscribed, configured and ready."""
    robot: int
    pid: int


class Exit(NamedTuple):
    """Coordinator -> all: the plan is collected; leave."""
    reason: str


MESSAGE_TYPES = (Award, Begin, Turn, Announce, Bid, Batch, Done, Report, Hello, Exit, Improve,
                 Quote, QuoteReply, Grow, Measure, Measured, Pause, Paused, Resume)
