"""The anytime step after an LP-checked plan: its certificate, a scan of other plans, the descent, and the polish.

The fixed-integer LP proves a plan feasible, not good. :meth:`Anytime.refine` bounds it by the LP relaxation,
LP-checks the demand-built plans and the members' plans after the winner, each member's units in the planned
train order too (the cheapest starts the descent), runs the descent (:mod:`service.mpc.descent`), then the MILP
polish (:mod:`service.control.polish`), each in its share of the polish cap; a plan the certificate leaves above
``polish_target_gap`` may use the time up to ``polish_max_s``. With the polish off and the certificate on, a
plan certified above ``polish_target_gap`` still gives way to the cheapest of the members' plans (the networks
alone, within the budget).
A fallback rung's plan (the shifted previous plan, the minimum composition) takes the same step, with no member
left to scan: when no network is feasible, the demand-built plans and the descent matter most (on a midday
state at 2.5 times the demand the shifted plan alone was 11 % above the optimum). A plan the scan finds then is
named ``fallback:<plan>`` (e.g. ``fallback:demand:load@0.75``), so that the source still says the networks gave
none. The MILP rung is its own bound.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from service.control.candidates import Candidate, member_plans, own_plans
from service.control.config import ControlConfig
from service.control.outcome import DESCENT, FALLBACK, POLISH, RELAXATION, Attempt
from service.control.polish import (
    MIN_POLISH_S,
    BoundSource,
    Extension,
    Polish,
    PolishOutcome,
    Quality,
    polish,
    relaxation_bound,
)
from service.errors import StateError, UsageError
from service.mpc.descent import certified_limit, descend
from service.mpc.highs import HighsModel
from service.mpc.problem import integer_values
from service.mpc.results import MpcResult, SolveStatus
from service.mpc.solve import LpSession
from service.mpc.state import Integers, MpcState
from service.network.case import Network

RESERVE_S = 0.05  # s kept back from the polish for reading its schedule, so the answer stays inside the budget


def solve_fixed(
    model: HighsModel,
    source: str,
    ints: Integers,
    time_limit: float,
    attempts: list[Attempt],
    clock: Callable[[], float],
) -> MpcResult:
    """The fixed-integer LP of ``ints`` on ``model``, recorded in ``attempts`` as ``source``; a plan of the wrong
    shape is an ``error`` result, not an exception (that member is skipped)."""
    t = clock()
    try:
        res = model.solve_fixed(ints, time_limit)
    except ValueError as exc:  # a prediction of the wrong shape (StateError)
        attempts.append(Attempt(source, f"error: {exc}"[:200], clock() - t))
        return MpcResult(SolveStatus.ERROR, None, None, None, 0.0, 0)
    attempts.append(Attempt(source, res.status.value, clock() - t, res.iterations, res.objective))
    return res


@dataclass(frozen=True)
class Call:
    """What the anytime step knows of its control call: the state, the stream's previous plan, the members'
    plans in rank order, the call's start ``t0`` and ``deadline`` (clock readings), its attempts (appended to), and
    how many members the controller's planned-order pass LP-checked."""

    state: MpcState
    previous: tuple[int, Integers] | None
    candidates: list[Integers]
    t0: float
    deadline: float
    attempts: list[Attempt]
    reordered: int  # members whose compositions in the planned train order the controller LP-checked


@dataclass(frozen=True)
class Refined:
    """The answer after the anytime step: its plan and source, the members LP-checked, its quality and polish."""

    result: MpcResult
    source: str
    tried: int
    quality: Quality
    polish: Polish


class Anytime:
    """The anytime step of one controller: its configuration, network and clock, and the polishes in flight
    (``polishing``, under ``lock``) that :meth:`service.control.controller.Controller.cancel` stops."""

    def __init__(self, network: Network, config: ControlConfig, clock: Callable[[], float]):
        self.network = network
        self.config = config
        self.clock = clock
        self.lock = threading.Lock()
        self.polishing: set = set()  # HighsModels of polishes in flight

    def refine(
        self,
        session: LpSession,
        model: HighsModel,
        call: Call,
        res: MpcResult,
        source: str,
        tried: int,
        record: bool,
    ) -> Refined:
        """Bound the LP-checked ``res`` (from ``source`` on ``model``: a member or a fallback rung), and improve it
        within the polish cap counted from the call's start and before its deadline. ``record=False`` (the warm-up)
        wants the LP's basis, not seconds of MILP: no polish."""
        cfg, clock = self.config, self.clock
        t0, deadline, attempts = call.t0, call.deadline, call.attempts
        quality, polished = Quality(_objective(res), None, None), Polish(PolishOutcome.SKIPPED, reason="off")
        if cfg.certify or cfg.polish_s > 0:
            t = clock()
            bound = relaxation_bound(model, deadline - clock())
            attempts.append(Attempt(RELAXATION, "optimal" if bound is not None else "none", clock() - t, 0, bound))
            quality = quality.tightened(bound, BoundSource.LP_RELAXATION)
        if cfg.polish_s > 0 and not record:
            polished = Polish(PolishOutcome.SKIPPED, reason="warm-up")
        elif cfg.polish_s <= 0 and record and cfg.certify and not _certified(quality, cfg.polish_target_gap):
            # Without the polish the answer is still the ensemble's cheapest LP-checked plan once the certificate
            # says the first one may be far off (the networks alone: no own plans, no descent, no MILP).
            res, source, tried = self._members(model, call, res, source, tried, deadline - RESERVE_S)
            quality = Quality(_objective(res), quality.bound, quality.bound_source)
        elif cfg.polish_s > 0:
            until = min(t0 + cfg.polish_s, deadline)
            longest = min(t0 + max(cfg.polish_s, cfg.polish_max_s), deadline)
            # A plan the certificate leaves above the target gap may use the time past the cap in every step:
            # the own plans and the descent matter most exactly there (a loaded machine can spend the whole
            # cap on the learned plan and its certificate).
            need = longest > until and not _certified(quality, cfg.polish_target_gap)
            first_gap = quality.certified_gap_pct
            first = "learned" if source.startswith("network:") else "fallback"
            moved = (0, 0.0)
            if not _certified(quality, cfg.polish_mip_gap):
                res, source, tried, moved = self._improve(
                    model,
                    call,
                    res,
                    source,
                    tried,
                    longest if need else until,
                    cfg.polish_max_s if need else cfg.polish_s,
                    quality.bound,
                )
                quality = Quality(_objective(res), quality.bound, quality.bound_source)  # the state's bound
                if first == "fallback" and not source.startswith(FALLBACK):
                    source = FALLBACK + source  # the networks gave no plan: the answer still says so
            res, source, quality, polished = self._polish(session, res, source, quality, until, longest, t0, attempts)
            polished = replace(polished, descent_moves=moved[0], descent_improvement=moved[1])
            if need and polished.extended is None and clock() > until + RESERVE_S:
                done = _certified(quality, cfg.polish_target_gap)
                polished = replace(
                    polished,
                    extension_end="target" if done else "limit",
                    extended=(
                        f"the certified gap was {first_gap:.3g} % after the {first} plan, above the "
                        f"{cfg.polish_target_gap * 100:.3g} % target: the scan and the descent went on past the "
                        f"{cfg.polish_s:.3g} s polish cap, to {clock() - t0:.3g} s"
                    ),
                )
        return Refined(res, source, tried, quality, polished)

    def _improve(
        self,
        model: HighsModel,
        call: Call,
        res: MpcResult,
        source: str,
        tried: int,
        until: float,
        cap_s: float,
        bound: float | None,
    ) -> tuple[MpcResult, str, int, tuple[int, float]]:
        """The scan (own plans, then the members after the ``tried`` first) and the descent from its cheapest plan,
        each within its share of ``cap_s`` (the polish cap, or POLISH_MAX_S for a plan above the target gap) and
        before ``until``: the plan, its source, the members LP-checked so far, and the descent's (moves kept,
        objective decrease)."""
        cfg, clock, attempts = self.config, self.clock, call.attempts
        scan_until = min(until, clock() + cfg.polish_scan_share * cap_s)
        own = own_plans(self.network, call.state, call.previous) if cfg.own_plans else []
        res, source, _ = self._cheapest(model, own, res, source, scan_until, attempts)
        res, source, tried = self._members(model, call, res, source, tried, scan_until)
        # what the shares leave of the cap stays the MILP's, whose dual bound is the only way to a tighter certificate
        rest = max(0.0, 1.0 - cfg.polish_scan_share - cfg.polish_descent_share) * cap_s
        descent_until = min(until - rest, clock() + cfg.polish_descent_share * cap_s)
        res, source, moved = self._descend(model, res, source, descent_until, bound, attempts)
        return res, source, tried, moved

    def _members(
        self, model: HighsModel, call: Call, res: MpcResult, source: str, tried: int, until: float
    ) -> tuple[MpcResult, str, int]:
        """The cheapest of ``res`` and the members' plans not yet checked (:func:`member_plans`) until ``until``:
        the plan, its source, and the members with an LP solved (provenance counts every member the LP checked)."""
        ranked = member_plans(self.network, call.candidates, tried, call.reordered)
        rank = {c.name: r for r, c in ranked}
        res, source, checked = self._cheapest(model, [c for _, c in ranked], res, source, until, call.attempts)
        return res, source, max([tried, *(rank[name] + 1 for name in checked)])

    def _cheapest(
        self,
        model: HighsModel,
        plans: list[Candidate],
        res: MpcResult,
        source: str,
        until: float,
        attempts: list[Attempt],
    ) -> tuple[MpcResult, str, list[str]]:
        """The cheapest LP-checked plan of ``res`` and ``plans`` (checked in order on the winner's model, warm, until
        ``until``), its source (the plan's name when one is cheaper), and the names of the plans checked.

        The polish starts from this plan. The members ranked after the winner: the first feasible member's plan is
        not always the ensemble's best (on three late-afternoon states of the anytime benchmark another member's was
        0.73 % instead of 0.77 %, 1.0 % instead of 2.8 % and 0.24 % instead of 3.6 % above the optimum; with the scan
        the afternoon's mean gap after a 5 s polish fell from 0.40 % to 0.25 %, docs/service.md). The plans of
        :func:`service.control.candidates.own_plans` go first: a network trained on other demand proposes what it
        saw (in the early morning at half demand every member's plan cost 2.3 times the optimum, issue 30), and
        these few plans must not be crowded out by a member scan that takes its whole share.
        """
        best, best_source, checked = res, source, []
        fixed = [_integer_values(model, p.integers) for p in plans]  # (columns, values); None: another shape
        lower = np.full(len(plans), -np.inf)  # proven lower bounds on each plan's LP from the LPs solved so far
        for i, plan in enumerate(plans):
            if self.clock() >= until:
                break
            if best.objective is not None and lower[i] >= best.objective:
                continue  # proven no cheaper: no LP
            checked.append(plan.name)
            other = solve_fixed(model, plan.name, plan.integers, max(until - self.clock(), 1e-3), attempts, self.clock)
            here = fixed[i]
            if not other.status.feasible or other.objective is None or here is None:
                continue
            # The fixed LP's value is convex in the fixed integers and its reduced costs are a subgradient there
            # (service.mpc.descent): LP(v) >= LP(u) + g . (v - u) for every later plan v.
            g = model.reduced_costs()[here[0]]
            for j in range(i + 1, len(plans)):
                there = fixed[j]
                if there is not None:
                    lower[j] = max(lower[j], other.objective + float(g @ (there[1] - here[1])))
            if best.objective is not None and other.objective < best.objective:
                best, best_source = other, plan.name
        return best, best_source, checked

    def _descend(
        self, model: HighsModel, res: MpcResult, source: str, until: float, bound: float | None, attempts: list[Attempt]
    ) -> tuple[MpcResult, str, tuple[int, float]]:
        """The descent (:mod:`service.mpc.descent`) from the best member's plan on its warm model until ``until``,
        or until ``bound`` (the state's lower bound) certifies the plan within the polish gap, as the polish
        would stop: the cheaper plan (source ``+descent``) and (moves kept, objective decrease).

        Why before the MILP: on late-afternoon states the MILP's first seconds go to root cuts and find nothing,
        while single-unit changes close most of the gap (docs/service.md, "Anytime answers")."""
        if self.config.polish_descent_share <= 0 or self.clock() >= until or res.objective is None:
            return res, source, (0, 0.0)
        t = self.clock()
        found = descend(model, self.network, res, until, self.clock, certified_limit(bound, self.config.polish_mip_gap))
        if found.solves:
            attempts.append(
                Attempt(
                    DESCENT,
                    f"{found.moves} moves ({found.blocks} of several trains) in {found.solves} LPs",
                    self.clock() - t,
                    0,
                    found.result.objective,
                )
            )
        if not found.moves or found.result.objective is None:
            return res, source, (0, 0.0)
        return found.result, f"{source}+descent", (found.moves, res.objective - found.result.objective)

    def _polish(
        self,
        session: LpSession,
        res: MpcResult,
        source: str,
        quality: Quality,
        until: float,
        longest: float,
        t0: float,
        attempts: list[Attempt],
    ) -> tuple[MpcResult, str, Quality, Polish]:
        """The MILP from ``res`` until ``until`` (``polish_s`` after the call began, within the budget), or while
        the certified gap stays above ``polish_target_gap`` until ``longest`` (``polish_max_s``, within the budget):
        the better answer and its quality. Counting the cap from the call's start, not from the learned plan,
        keeps the whole answer within ``polish_s`` (``polish_max_s``) plus the guard however long the learned plan
        took (a loaded machine)."""
        cfg, clock = self.config, self.clock
        if _certified(quality, cfg.polish_mip_gap):
            return (
                res,
                source,
                quality,
                Polish(
                    PolishOutcome.SKIPPED,
                    reason=(
                        f"the LP relaxation already certifies {quality.certified_gap_pct:.3g} % <= the polish gap "
                        f"{cfg.polish_mip_gap * 100:.3g} %"
                    ),
                ),
            )
        now = clock()
        left, most = until - now - RESERVE_S, max(until, longest) - now - RESERVE_S
        if most < MIN_POLISH_S:
            return (
                res,
                source,
                quality,
                Polish(PolishOutcome.SKIPPED, reason=f"{max(most, 0.0):.3g} s left in the budget"),
            )
        extension = None
        if most > left + 1e-9:  # the time past the cap is granted only while the target gap is not proven
            extension = Extension(
                max(left, 0.0), cfg.polish_target_gap * 100, quality.bound, offset_s=now - t0, cap_label_s=cfg.polish_s
            )
        found, done = polish(
            session.problem,
            res,
            most if extension else left,
            cfg.polish_mip_gap,
            cfg.highs_threads,
            cfg.polish_guard_s,
            self.polishing,
            self.lock,
            clock,
            extension,
        )
        attempts.append(
            Attempt(
                POLISH,
                done.status or done.outcome.value,
                done.time_s,
                0 if found is None else found.iterations,
                None if found is None else found.objective,
            )
        )
        if found is not None:
            quality = quality.tightened(found.dual_bound, BoundSource.MILP)
        if done.outcome != PolishOutcome.IMPROVED or found is None or found.objective is None:
            return res, source, quality, done
        # The bound is the state's, not the plan's: it carries over to the cheaper schedule (capped at its objective).
        bound = None if quality.bound is None else min(quality.bound, found.objective)
        return found, f"{source}+polish", Quality(found.objective, bound, quality.bound_source), done


def _certified(quality: Quality, gap: float) -> bool:
    """Whether ``quality`` is already proven within the relative ``gap``: no polish (nor member scan) can help."""
    pct = quality.certified_gap_pct
    return pct is not None and pct <= gap * 100


def _objective(res: MpcResult) -> float:
    """The objective of an LP-checked plan (every plan this step holds has one)."""
    if res.objective is None:
        raise UsageError(
            f"the anytime step takes LP-checked plans; this one is {res.status.value}, without an objective"
        )
    return res.objective


def _integer_values(model: HighsModel, integers: Integers) -> tuple[np.ndarray, np.ndarray] | None:
    """The integer columns and values of ``integers``, None for a plan of another shape (its LP says so)."""
    try:
        return integer_values(model.problem, integers)
    except StateError:
        return None
