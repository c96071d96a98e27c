"""Every message the agents and the coordinator exchange, and the one
registry the codec derives its tables from.

Messages are NamedTuples so they encode as compact msgpack arrays (see
``codec``) and cost nothing to build in the hot path.  Robot ids are ints;
vertices are STC vertex numbers (row-major, see ``stc.graph``).

Each message type is registered with ``@message(code, field kinds...)``: its
wire code, the kind of each field (what the decoder checks it against), the
field that names its sender (a bid must come from its bidder) and whether
only the coordinator may send it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Union

# (4: a Replan may name "travel-rounds", which an agent of version 3 would plan
# in the start model; 5: a mission's membership, Members and MembersAck, and
# the epoch in a Splice; 6: a hand-over's re-auction, HandoverCall and HandoverBid)
PROTOCOL_VERSION = 6

# Destinations of an outgoing message, besides a robot id (>= 0).
ALL = -1
COORD = -2


@dataclass(frozen=True)
class Spec:
    """How one message type travels: see ``message``."""
    code: int
    kinds: tuple[str, ...]       # one field kind per field (protocol.codec.FIELD_KINDS)
    speaker: str | None = None   # the field that must equal the sender
    from_coord: bool = False     # only the coordinator may send it


REGISTRY: dict[type, Spec] = {}


def message(code: int, *kinds: str, speaker: str | None = None, from_coord: bool = False):
    """Register a message type (a class decorator)."""
    def register(cls):
        assert len(kinds) == len(cls._fields), f"{cls.__name__}: one kind per field"
        assert all(s.code != code for s in REGISTRY.values()), f"code {code} taken"
        assert speaker is None or speaker in cls._fields
        REGISTRY[cls] = Spec(code, kinds, speaker, from_coord)
        return cls
    return register


# -- the log ------------------------------------------------------------------
# The award log is a run of numbered entries (``k`` from 1): awards, and the
# few entries that change the phase or the membership.  Entries that are not
# awards share one layout on the wire (3 fields; an award has 8).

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


RESET_TAG, RESTORE_TAG, RELEASE_TAG = 1, 2, 3


class Reset(NamedTuple):
    """Improvement, step 1: every vertex but the roots is released (the
    partition before it is kept, to be restored)."""
    k: int
    robot: int = -1          # (unused: one layout for every entry that is not an award)
    tag: int = RESET_TAG


class Restore(NamedTuple):
    """Back to the partition from before the Reset (the paper's plan won)."""
    k: int
    robot: int = -1
    tag: int = RESTORE_TAG


class Release(NamedTuple):
    """Robot ``robot`` has left the run: its vertices are unassigned again."""
    k: int
    robot: int
    tag: int = RELEASE_TAG


Entry = Union[Award, Reset, Restore, Release]
SPECIAL_ENTRIES = {RESET_TAG: Reset, RESTORE_TAG: Restore, RELEASE_TAG: Release}


# -- the run ------------------------------------------------------------------

@message(9, "robot", "count", speaker="robot")
class Hello(NamedTuple):
    """Agent -> coordinator: subscribed, configured and ready."""
    robot: int
    pid: int


@message(2, "robots", from_coord=True)
class Begin(NamedTuple):
    """Coordinator -> all: every agent is ready; the first auctioneer starts."""
    robots: tuple[int, ...]  # the members, in id order


@message(8, "robot", "cost", "edges", "vertices", "cells", "count", "count", "count", "count",
         speaker="robot")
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
    hops: int = 0  # the longest chain of messages it received (the critical path)


@message(10, "reason", from_coord=True)
class Exit(NamedTuple):
    """Coordinator -> all: the plan is collected; leave."""
    reason: str


@message(22, "count", "reason", from_coord=True)
class Replan(NamedTuple):
    """Coordinator -> all: plan again, now in ``model`` (``start``: areas hold
    their starts; ``travel``: the run config's travel roots and offsets;
    ``travel-rounds``: those, the auctions in rounds), from epoch ``epoch``
    on: each agent starts afresh and says hello."""
    epoch: int
    model: str


# -- the auction (Algorithms 1-3) -------------------------------------------------

@message(3, "count", "passes", "entries")
class Turn(NamedTuple):
    """Holder -> next auctioneer: your turn, after ``k`` auctions and ``passes``
    consecutive passes.  ``tail`` holds the awards since the last batch."""
    k: int
    passes: int
    tail: tuple[Entry, ...]


@message(4, "count", "robot", "vertex", "entries", speaker="auctioneer")
class Announce(NamedTuple):
    """Auctioneer -> an eligible bidder: auction number ``k + 1`` is for ``vertex``."""
    k: int
    auctioneer: int
    vertex: int
    tail: tuple[Entry, ...]


@message(5, "count", "robot", "vertex", "bool", "cost", "cost?", speaker="bidder")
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


@message(6, "entries")
class Batch(NamedTuple):
    """Auctioneer -> all, every few auctions: the awards since the last batch."""
    awards: tuple[Entry, ...]


@message(7, "count", "entries")
class Done(NamedTuple):
    """Holder -> all: every robot is asleep (or maxIter is spent)."""
    k: int
    tail: tuple[Entry, ...]


# -- concurrent auctions in rounds (agents.rounds; beyond the paper) -------------

@message(20, "count", "count", "robots", "entries")
class Round(NamedTuple):
    """Leader -> all: round ``r`` of concurrent auctions, on the log at ``k``
    (``tail``: the entries since the last round); each of ``auctioneers``
    holds one auction."""
    k: int
    r: int
    auctioneers: tuple[int, ...]
    tail: tuple[Entry, ...]


@message(21, "count", "count", "robot", "entries", speaker="auctioneer")
class Result(NamedTuple):
    """Auctioneer -> leader: its auction of round ``r``: the award it decided
    (one entry, numbered k + 1), or none (it passed)."""
    k: int
    r: int
    auctioneer: int
    award: tuple[Entry, ...]


# -- membership changes (fault tolerance) ---------------------------------------

@message(17, "count", "count", from_coord=True)
class Pause(NamedTuple):
    """Coordinator -> all: membership is changing (a robot died, or the run
    stalled); stop, and say how far your log goes, with the entries after
    ``since`` (what the coordinator has).  Starts epoch ``epoch``."""
    epoch: int
    since: int


@message(18, "count", "robot", "count", "entries", speaker="robot")
class Paused(NamedTuple):
    """Agent -> coordinator: stopped at log position ``applied``; ``tail``
    holds its latest log entries."""
    epoch: int
    robot: int
    applied: int
    tail: tuple[Entry, ...]


@message(19, "count", "robots", "entries", from_coord=True)
class Resume(NamedTuple):
    """Coordinator -> all: go on with these members, after these log entries
    (the missing ones, and a Release for each robot that left)."""
    epoch: int
    members: tuple[int, ...]
    entries: tuple[Entry, ...]


# -- the improvement phase (beyond the paper) -------------------------------------

@message(14, "count", "entries")
class Grow(NamedTuple):
    """The regrowth's turn (improvement phase), to the robot that grows next,
    after ``k`` log entries; or, from the robot growing every tree to
    itself, its next batch of vertices (see Improve)."""
    k: int
    tail: tuple[Entry, ...]


@message(11, "count", "entries")
class Improve(NamedTuple):
    """The improvement phase's next step (the next chain search), after
    ``k`` awards: the robot holding the phase sends it to itself, so that
    what came in meanwhile (a pause, above all) is answered between steps.
    ``tail`` holds the awards since the last batch."""
    k: int
    tail: tuple[Entry, ...]


@message(12, "count", "robot", "count", "vertices", "vertices", "entries", speaker="initiator")
class Quote(NamedTuple):
    """Initiator -> a robot on a chain (one being tried, or one asked ahead,
    ``agents.quotes``): your exact cost if you gain the piece ``gains`` and
    then give away the piece ``gives`` (either may be empty)?"""
    k: int
    initiator: int
    attempt: int
    gains: tuple[int, ...]
    gives: tuple[int, ...]
    tail: tuple[Entry, ...]


@message(13, "count", "robot", "count", "bool", "cost?", "cost?", speaker="robot")
class QuoteReply(NamedTuple):
    """Robot -> initiator: feasible?, the cost after gaining, the final cost."""
    k: int
    robot: int
    attempt: int
    ok: bool
    cost_gain: int
    cost_final: int


@message(15, "count", "robot", "entries", speaker="holder")
class Measure(NamedTuple):
    """Holder -> all, at the end of the improvement phase: how long are your
    paths, now and in the paper's plan?"""
    k: int
    holder: int
    tail: tuple[Entry, ...]


@message(16, "count", "robot", "count", "count", speaker="robot")
class Measured(NamedTuple):
    """Robot -> holder: its path length now and with its tree from before the regrowth."""
    k: int
    robot: int
    now: int
    before: int



# -- execution (issue 16): driving the planned paths ----------------------------
# Mission time travels in whole milliseconds (``t_ms``): a "count", so no
# float field kind is needed and every agent's clock reads the same on the wire.

@message(40, "robot", "count", "cells", from_coord=True)
class Execute(NamedTuple):
    """Coordinator -> one agent: drive ``path``, your final timed path (as in
    plan.json: lead-ins re-timed, so not quite the path you reported); mission
    time 0 is ``delay_ms`` after this arrives (a short delay lets every agent
    get its own before anyone moves)."""
    robot: int
    delay_ms: int
    path: tuple[tuple[int, int], ...]


@message(41, "robot", "count", "count", "count", "count", "count", speaker="robot")
class Pose(NamedTuple):
    """Agent -> coordinator, rate-limited: at mission time ``t_ms`` the robot
    was in ``(row, col)``, the cell of step ``step`` of its path, with
    ``remaining`` steps still to go (the path's length may change: splices)."""
    robot: int
    step: int
    row: int
    col: int
    t_ms: int
    remaining: int


@message(42, "robot", "reached", speaker="robot")
class Progress(NamedTuple):
    """Agent -> coordinator: the steps its robot reached, in order, each
    ``(step, row, col, t_ms)``.  Steps are sent again until acknowledged
    (ProgressAck), so a receiver keeps the first copy of each step."""
    robot: int
    reached: tuple[tuple[int, int, int, int], ...]


@message(43, "robot", "count", from_coord=True)
class ProgressAck(NamedTuple):
    """Coordinator -> an agent: every step of ``robot`` up to ``step`` is in."""
    robot: int
    step: int


@message(45, "robot", "count", "cells", "count", "count", from_coord=True)
class Splice(NamedTuple):
    """Coordinator -> one agent, after a re-planning: from step ``step`` on,
    your path is ``path`` (``path[0]`` is the cell of that step), with step
    ``step`` due at mission time ``at_ms``; planned for the mission's
    membership ``epoch`` (a splice of an older one than the agent knows is
    stale: a later hand-over replaced it)."""
    robot: int
    step: int
    path: tuple[tuple[int, int], ...]
    at_ms: int
    epoch: int = 0


@message(46, "count", "robots", from_coord=True)
class Members(NamedTuple):
    """Coordinator -> every robot of the mission, when robots are lost: the
    mission's membership number ``epoch`` (1, 2, ...: one per hand-over) and
    the robots still in it.  A member acknowledges it (MembersAck; it is sent
    again until it does); a robot that is not in it halts for good."""
    epoch: int
    alive: tuple[int, ...]


@message(47, "robot", "count", speaker="robot")
class MembersAck(NamedTuple):
    """Agent -> coordinator: ``robot`` knows membership ``epoch``."""
    robot: int
    epoch: int


@message(48, "robot", "count", "count", "count", "count", "cells", "cells", "cells",
         from_coord=True)
class HandoverCall(NamedTuple):
    """Coordinator -> one survivor, when a robot is lost: the call of a
    sealed-bid re-auction of its work left (coordinator.handover).  Bid
    your travel costs for ``cells`` (the work: the cells nobody has covered,
    which the lost robot was to): the steps from each of them to each cell
    of ``path``, your path from step ``lo`` to ``hi + 1`` (from the first
    step you can still be told to leave it at to the last before a lost
    robot's cell), and to each of ``cells``, up to ``horizon`` steps, not
    through ``blocked`` (cells lost robots may stand in)."""
    robot: int
    auction: int
    horizon: int
    lo: int
    hi: int
    cells: tuple[tuple[int, int], ...]
    path: tuple[tuple[int, int], ...]
    blocked: tuple[tuple[int, int], ...]


@message(49, "robot", "count", "table", speaker="robot")
class HandoverBid(NamedTuple):
    """Survivor -> coordinator: its bid in re-auction ``auction``: row k of
    ``table`` (little-endian int16, one row per cell of the call's
    ``cells``) holds the steps from cell k to each cell of the call's
    ``path``, then to each of its ``cells``; -1 where there is no way
    within the horizon."""
    robot: int
    auction: int
    table: bytes


@message(44, "robot", "count", "count", "reason", speaker="robot")
class Fault(NamedTuple):
    """Agent -> coordinator: its robot stopped advancing at step ``step``
    (``kind`` "stuck": it still reports its pose; "silent": it reports
    nothing; "link": it halted, its steps unacknowledged too long; "refused":
    it could not follow a splice and halted)."""
    robot: int
    step: int
    t_ms: int
    kind: str
