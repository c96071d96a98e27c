"""Which model the coordinator asks the robots to plan, and which plan it keeps
(issue 15): the paper's model (every area holds its robot's start) or the
travel model (a robot walks to an area rooted elsewhere, ``stc.entries``).

The same choice serves both transports: ``first()`` names the model to plan,
``after(model, result)`` the next one (or None), and ``best()`` the plan to
keep (makespan, then total length).  ``config.model`` in plan.json says which.

When does travel pay?  ``choose_entries`` estimates the travel model's
makespan (its parts' largest walk plus Fig. 3 cost; pessimistic, 1.3-1.5 LB
on scattered starts).  The start model's makespan is at least 2E (the robot
covering the cell farthest from every start walks a closed tour from its
start through it).  So: no travel in the entries, the start model alone; 2E
at least the estimate (a docked fleet), the travel model first, and the start
model only if 2E is below its makespan; else the start model first, and the
travel model only if that makespan is above a perfect balance of the parts
and walks (``Entries.balanced``, its Fig. 3 costs scaled by the start plan's
real path length per cost).  A fleet under TRAVEL_ROUNDS_MIN robots, which
plans fast, skips that estimate (it plans the travel model whenever there is
travel), and, where its travel model auctions one at a time by default,
plans it in rounds too (TRAVEL_ROUNDS): up to three plans, the best kept.

With speeds (issue 16) every figure here is a time in seconds: plans compare
by ``mission_time_s``, the estimate is the parts' largest payment in time, 2E
is walked by the fastest robot, and the balance shares by speed.

With the way home (``--return``, ``RunConfig.return_home``) the entries
price every walk twice, and every plan ends where it starts: the start
model's makespan is then at least 2E + 1 (the closed walk through the
farthest cell, back to the start), the travel model's too.  The docked test
reads the entries' estimate with each walk counted once
(``Entries.one_way``), so a docked fleet still plans the travel model first;
the start model follows unless 2E + 1 is already the travel plan's makespan.
"""
from __future__ import annotations

import numpy as np

from stc.entries import Entries, choose_entries, walking_bound
from stc.graph import StcGraph
from stc.speeds import paces, ticks_per_second

from .plan import TRAVEL_MODES, TRAVEL_ROUNDS_MIN, PlanResult, RunConfig, in_rounds

START, TRAVEL = "start", "travel"
# The travel model again, its auctions in rounds: for a fleet whose travel
# model auctions one at a time (under TRAVEL_ROUNDS_MIN robots), rounds give
# a different plan, better on some starts and worse on others (issue 15's
# Table 2 rows: the medians over 20 start seeds of the better of both).
TRAVEL_ROUNDS = "travel-rounds"


def is_travel(model: str) -> bool:
    return model in (TRAVEL, TRAVEL_ROUNDS)


def auctions_in_rounds(cfg: RunConfig, model: str, robots: int) -> bool:
    """Are ``model``'s auctions held in rounds (plan.json's config.auctions)?"""
    return model == TRAVEL_ROUNDS or in_rounds(cfg, TRAVEL if is_travel(model) else START, robots)


def _time(res: PlanResult) -> float:
    """The plan's mission time, unrounded (with every speed 1, its makespan)."""
    return max((len(r["path"]) / r.get("speed", 1) for r in res.plan["robots"] if r["path"]),
               default=0.0)


def _key(res: PlanResult) -> tuple[float, int]:
    """Plans compare by mission time (makespan), then total length."""
    return (_time(res), sum(len(r["path"]) for r in res.plan["robots"]))


class ModelChoice:
    def __init__(self, g: StcGraph, free: np.ndarray, starts: list[tuple[int, int]],
                 cfg: RunConfig):
        if cfg.travel not in TRAVEL_MODES:
            raise ValueError(f"unknown travel mode {cfg.travel!r}")
        self.mode = cfg.travel
        self.plans: dict[str, PlanResult] = {}
        self.entries: Entries | None = None
        self.twice_e = 0
        self.note: dict = {}
        self.speeds = cfg.speeds
        self.home = cfg.return_home
        self.estimate = self.one_way = 0.0
        self.vmax = max(cfg.speeds or (1,))
        # a small fleet plans fast: the travel model whenever it has travel
        # (the balance below is an estimate), and in rounds too where by
        # default its auctions are one at a time
        self.small = cfg.improve and len(starts) < TRAVEL_ROUNDS_MIN
        self.rounds_too = (cfg.concurrent is None and cfg.improve
                           and not in_rounds(cfg, TRAVEL, len(starts)))
        if cfg.improve and cfg.travel != "never":   # (--paper never travels)
            self.entries = choose_entries(g, free, starts,
                                          pace=paces(cfg.speeds, len(starts)), home=self.home)
            tps = ticks_per_second(cfg.speeds)
            self.estimate = self.entries.estimate / tps
            self.one_way = self.entries.one_way / tps
            self.note["travel_estimate"] = self.estimate if cfg.speeds else self.entries.estimate
            if self.entries.travels:
                # the start model's least makespan (with the way home: one more cell)
                self.twice_e = (2 * walking_bound(free, starts) + int(self.home)) / self.vmax
            else:
                self.entries = None

    def first(self) -> str:
        if self.entries is None:
            return START
        if self.mode == "auto" and self.twice_e - int(self.home) / self.vmax < (
                self.one_way if self.home else self.estimate):
            return START   # scattered: the start model, travel only if it falls short
        return TRAVEL

    def after(self, model: str, res: PlanResult) -> str | None:
        """``res`` is the plan of ``model``: the next model to plan, or None."""
        self.plans[model] = res
        if self.entries is None:
            return None
        if model == TRAVEL and self.rounds_too:
            return TRAVEL_ROUNDS     # (the same model, its auctions in rounds)
        if self.mode != "auto" or START in self.plans and TRAVEL in self.plans:
            return None
        if model == START:
            if self.small:
                return TRAVEL
            robots = res.plan["robots"]
            scale = (sum(len(r["path"]) for r in robots)
                     / max(1.0, sum(r["estimated_cost"] for r in robots)))
            balanced = self.entries.balanced(scale, self.speeds)
            if _time(res) <= balanced:
                self.note["travel_estimate"] = balanced
                return None
            return TRAVEL
        # the travel model first: the start model only if it might beat it
        best = min(_time(r) for m, r in self.plans.items() if is_travel(m))
        return START if self.twice_e < best else None

    def best(self) -> PlanResult:
        # (a tie goes to the paper's model, then to one auction at a time)
        best = min(self.plans.values(), key=lambda r: (_key(r), r is not self.plans.get(START),
                                                       r is self.plans.get(TRAVEL_ROUNDS)))
        best.stats.update(self.note)
        for model, res in self.plans.items():
            if res is not best:
                best.stats[f"{model}_model_makespan"] = res.plan["metrics"]["makespan"]
        return best
