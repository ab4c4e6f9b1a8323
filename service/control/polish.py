"""Anytime answers: a proven lower bound for an LP-checked plan, and a MILP polish warm-started from it.

A learned plan is feasible but not proven good. Two solves on the same state's arrays (the ``Problem`` the
fixed-integer LP was loaded from: no second assembly) turn it into an answer with a certified quality:

- the LP relaxation of the MILP, warm from the fixed LP's basis on the same ``Highs`` object (tens of ms on
  Beijing): a lower bound for every schedule of the state;
- the polish: the MILP on a fresh ``Highs`` object, started from the plan's whole column vector (HiGHS takes it
  as the incumbent at once), within the time left in the budget. It can only keep or improve the plan, and its
  dual bound tightens the lower bound.

The certified gap is ``(objective - bound) / objective``: the answer is proven no further than that from the
optimum (up to the solvers' feasibility tolerances, 1e-7).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import StrEnum

from service.mpc.highs import HighsModel
from service.mpc.problem import Problem
from service.mpc.results import MpcResult

MIN_POLISH_S = 0.05  # below this a MILP cannot even load and presolve: the polish is skipped


class PolishOutcome(StrEnum):
    IMPROVED = "improved"  # the MILP found a cheaper schedule: it is the answer
    UNCHANGED = "unchanged"  # the MILP ran and found nothing cheaper (or proved the plan within its gap)
    FAILED = "failed"  # the MILP raised, or returned no schedule: the plan stands
    SKIPPED = "skipped"  # off, no time left, or the plan already certified within the polish gap


class BoundSource(StrEnum):
    MILP = "milp"  # HiGHS' dual bound of the polish (or of the MILP fallback)
    LP_RELAXATION = "lp_relaxation"  # the optimum of the MILP's LP relaxation


@dataclass(frozen=True)
class Quality:
    """How good an answer is proven to be: its objective and the best lower bound found within the budget."""

    objective: float
    bound: float | None
    bound_source: BoundSource | None

    @property
    def certified_gap_pct(self) -> float | None:
        """``(objective - bound) / |objective| * 100``, clipped at 0 (a bound a tolerance above the objective)."""
        if self.bound is None:
            return None
        return max(0.0, (self.objective - self.bound) / max(abs(self.objective), 1e-9) * 100.0)

    def tightened(self, bound: float | None, source: BoundSource) -> Quality:
        """This quality with ``bound`` if it is a better (higher) one."""
        if bound is None or not math.isfinite(bound) or (self.bound is not None and bound <= self.bound):
            return self  # no bound (HiGHS reports -inf when it proved nothing), or not a better one
        return Quality(self.objective, min(bound, self.objective), source)


@dataclass(frozen=True)
class Polish:
    """What the polish did: outcome, wall time (s), objective decrease (absolute and %), and why."""

    outcome: PolishOutcome
    time_s: float = 0.0
    improvement: float = 0.0
    improvement_pct: float = 0.0
    status: str | None = None  # the MILP's status
    reason: str | None = None
    descent_moves: int = 0  # single-change moves the descent kept before the MILP (service.mpc.descent)
    descent_improvement: float = 0.0  # objective decrease by those moves (absolute)


def relaxation_bound(model: HighsModel, time_limit: float) -> float | None:
    """The LP-relaxation bound on ``model`` (in LP mode after its fixed solve); None when it fails or has no time."""
    if time_limit < MIN_POLISH_S / 5:
        return None
    try:
        bound = model.solve_relaxation(time_limit)
    except Exception:  # noqa: BLE001 - a missing bound is an answer without a certificate, not an error
        return None
    return bound if math.isfinite(bound) else None


def polish(problem: Problem, plan: MpcResult, time_limit: float, mip_rel_gap: float, threads: int = 1,
           guard_s: float = 0.25, running: set | None = None, lock: threading.Lock | None = None,
           clock: Callable[[], float] = time.perf_counter) -> tuple[MpcResult | None, Polish]:
    """Run the MILP of ``problem`` from ``plan`` for at most ``time_limit`` s: ``(the MILP's result or None, Polish)``.

    The result is the answer only when the outcome is ``improved``; otherwise it is returned for its bound.

    HiGHS keeps to ``time_limit`` at its own checkpoints, which can be far apart (a long presolve, a sub-MIP
    heuristic, or a loaded machine: up to 2 s past a 5 s limit were seen). So the solve runs in its own thread and
    the caller waits ``time_limit + guard_s``, then cancels the solve and waits one more ``guard_s`` for HiGHS to
    hand back its incumbent; after that it answers with ``plan`` at once, while the cancelled solve winds down in
    the background (its result is dropped). ``running`` (a set under
    ``lock``) holds the model until its solve has ended, so that the owner can cancel it, e.g. at shutdown.
    Never raises: a failure is an outcome.
    """
    t0 = clock()
    try:
        model = HighsModel(problem, threads)
        model.interruptible()
        model.track_incumbents()
    except Exception as exc:  # noqa: BLE001 - the learned plan stands whatever the polish does
        return None, Polish(PolishOutcome.FAILED, clock() - t0, reason=f"{type(exc).__name__}: {exc}"[:200])
    box: dict = {}
    ended = threading.Event()

    def solve() -> None:
        try:
            box["res"] = model.solve_milp(time_limit, mip_rel_gap, start_point=plan.primal)
        except Exception as exc:  # noqa: BLE001
            box["exc"] = exc
        finally:
            if running is not None and lock is not None:
                with lock:
                    running.discard(model)
            ended.set()

    if running is not None and lock is not None:
        with lock:
            running.add(model)
    threading.Thread(target=solve, name="polish", daemon=True).start()
    if not ended.wait(time_limit + guard_s):
        model.cancel()  # HiGHS stops at its next checkpoint and returns its incumbent: wait one more guard for it
        if not ended.wait(guard_s):
            late = f"HiGHS was still running {2 * guard_s:g} s after its {time_limit:.3g} s limit: cancelled"
            best = _incumbent(model)  # the best schedule it found before (kept by its callback)
            if best is not None and plan.objective is not None and best.objective is not None:
                done = _judge(plan, best, clock() - t0, "cancelled")
                if done.outcome == PolishOutcome.IMPROVED:
                    return best, replace(done, reason=late + "; its best schedule so far is answered")
            return None, Polish(PolishOutcome.FAILED, clock() - t0, status="cancelled", reason=late + ", the plan stands")
    if "exc" in box:
        err = box["exc"]
        return None, Polish(PolishOutcome.FAILED, clock() - t0, reason=f"{type(err).__name__}: {err}"[:200])
    res: MpcResult = box["res"]
    spent = clock() - t0
    if not res.status.feasible or res.objective is None or plan.objective is None:  # its bound still counts
        return res, Polish(PolishOutcome.FAILED, spent, status=res.status.value,
                            reason=f"the MILP ended {res.status.value} without a schedule")
    return res, _judge(plan, res, spent, res.status.value)


def _judge(plan: MpcResult, res: MpcResult, spent: float, status: str) -> Polish:
    """Improved or unchanged. HiGHS may return the start itself (the same objective up to round-off): only a real
    decrease replaces the plan."""
    assert plan.objective is not None and res.objective is not None
    gain = plan.objective - res.objective
    if gain > 1e-9 * max(abs(plan.objective), 1.0):
        return Polish(PolishOutcome.IMPROVED, spent, gain, gain / max(abs(plan.objective), 1e-9) * 100, status)
    return Polish(PolishOutcome.UNCHANGED, spent, 0.0, 0.0, status)


def _incumbent(model: HighsModel) -> MpcResult | None:
    try:
        return model.incumbent_result()
    except Exception:  # noqa: BLE001 - no incumbent: the plan stands
        return None
