"""The online controller (paper Alg. 3): ensemble candidates checked by the fixed-integer LP, then a fallback ladder.

For each ensemble member in rank order the predicted integers are fixed and the LP is solved warm on one
``LpSession``; the first feasible one wins. With ``top_k > 1`` members are solved ``top_k`` at a time in
threads (each its own ``Highs``) and the cheapest feasible of the batch wins. When no member is feasible the
ladder is (a) the shifted previous plan, (b) minimum composition in the planned order, (c) a short MILP.
The whole call keeps to a wall-time budget: every solve gets the time that is left.

Stages timed here, each named for what it times: ``validate`` (the validator on the state), ``assemble``
(the LP/MILP arrays and loading them into HiGHS, with the previous basis), ``reduce`` (the ensemble's state
reduction and normalisation; 0 for a predictor without that stage), ``infer`` (the networks' forward passes
and decoding) and ``solve`` (every LP/MILP attempt). The answer is data (:class:`ControlResult` with a :class:`ControlStatus`); only misuse raises.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from service.control.fallback import initial_plan, shifted_plan
from service.control.predictor import Predictor, StagedPredictor
from service.mpc.heuristics import keep_order
from service.mpc.highs import HighsModel
from service.mpc.results import ControlStatus, MpcResult, SolveStatus
from service.mpc.solve import LpSession, assemble
from service.mpc.state import Decision, Integers, MpcState
from service.mpc.validation import Tolerances, check_state
from service.network.case import Network

SHIFT, KEEP_ORDER, MILP = "fallback:shift", "fallback:keep_order", "fallback:milp"


@dataclass(frozen=True)
class Attempt:
    """One solve: which candidate, its status, wall time (s), simplex iterations and objective."""

    source: str
    status: str
    time: float
    iterations: int = 0
    objective: float | None = None


@dataclass(frozen=True)
class ControlConfig:
    budget_s: float = 10.0
    milp_s: float = 5.0
    top_k: int = 1
    highs_threads: int = 1
    warm_across_requests: bool = True
    tolerances: Tolerances = Tolerances()  # slack of the state validator's rules (RESCHED_STATE_TOLERANCE_*)


@dataclass(frozen=True)
class ControlResult:
    status: ControlStatus
    source: str | None  # "network:<rank>" or a fallback name; None without a schedule
    result: MpcResult | None
    attempts: tuple[Attempt, ...]
    networks_tried: int
    model_version: str
    timings: dict[str, float] = field(default_factory=dict)  # s per stage: validate, assemble, reduce, infer, solve
    reason: str | None = None

    @property
    def rank(self) -> int | None:
        return int(self.source.split(":")[1]) if self.source and self.source.startswith("network:") else None

    @property
    def objective(self) -> float | None:
        return None if self.result is None else self.result.objective

    def decision(self) -> Decision:
        if self.result is None:
            raise ValueError(f"a {self.status} control result carries no decision")
        return self.result.decision()


class Controller:
    """Thread-safe: each call has its own ``LpSession``; the previous plan and basis are shared under a lock."""

    def __init__(self, network: Network, ensemble: Predictor, config: ControlConfig = ControlConfig(),
                 clock: Callable[[], float] = time.perf_counter):
        self.network = network
        self.ensemble = ensemble
        self.config = config
        self.clock = clock
        self._lock = threading.Lock()
        self._infer_lock = threading.Lock()  # one inference at a time: torch models need not be re-entrant
        self._previous: dict[int, tuple[int, Integers]] = {}  # horizon -> (s0, integers answered)
        self._basis: dict[int, object] = {}  # horizon -> HiGHS basis of the last feasible LP
        self._pool = ThreadPoolExecutor(config.top_k, thread_name_prefix="topk") if config.top_k > 1 else None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    def restore(self, s0: int, integers: Integers, horizon: int) -> None:
        """Take ``integers`` answered for ``s0`` as the previous plan (fallback (a)), e.g. the last stored decision
        after a restart; a plan already remembered by this process wins."""
        with self._lock:
            self._previous.setdefault(horizon, (s0, integers))

    # ------------------------------------------------------------------------------------------ the call

    def decide(self, state: MpcState, record: bool = True, budget_s: float | None = None) -> ControlResult:
        """Answer one state. ``record=False`` (warm-up) leaves the previous plan untouched; its basis is kept
        only while there is none, so the first real request starts warm too.

        Raises :class:`StateError` for a state that does not fit the network (nothing else on purpose).
        """
        clock, cfg = self.clock, self.config
        t0 = clock()
        deadline = t0 + (cfg.budget_s if budget_s is None else budget_s)
        check_state(self.network, state, cfg.tolerances)  # the one validation of this state: StateError on misuse
        t_valid = clock()
        problem, _ = assemble(self.network, state, cfg.tolerances)
        session = LpSession.assembled(problem, cfg.highs_threads)
        if cfg.warm_across_requests:
            with self._lock:
                basis = self._basis.get(state.horizon)
            if basis is not None:
                try:
                    session.model.set_basis(basis)
                except Exception:  # noqa: BLE001 - a stale basis only costs speed
                    pass
        t1 = clock()
        attempts: list[Attempt] = []
        t_reduced = t1
        candidates: list[Integers] = []
        try:
            with self._infer_lock:
                if isinstance(self.ensemble, StagedPredictor) and len(self.ensemble):
                    x = self.ensemble.reduce(state)
                    t_reduced = clock()
                    candidates = list(self.ensemble.infer(x))
                elif len(self.ensemble):
                    candidates = list(self.ensemble.predict(state))
        except Exception as exc:  # noqa: BLE001 - a broken network must not stop the fallbacks
            attempts.append(Attempt("infer", f"error: {type(exc).__name__}: {exc}"[:200], clock() - t1))
            candidates = []
        t2 = clock()
        timings = {"validate": t_valid - t0, "assemble": t1 - t_valid, "reduce": t_reduced - t1,
                   "infer": t2 - t_reduced}

        def finish(status, source, res, tried, reason=None, model=None):
            timings["solve"] = clock() - t2
            out = ControlResult(status, source, res, tuple(attempts), tried, self.ensemble.version, timings, reason)
            if status == ControlStatus.OK and (record or state.horizon not in self._basis):
                self._remember(state, res, model, plan=record)
            return out

        # --- the ensemble
        tried = 0
        k = max(1, cfg.top_k)
        for start in range(0, len(candidates), k):
            if deadline - clock() <= 0:
                return finish(ControlStatus.BUDGET_EXHAUSTED, None, None, tried,
                              f"the {cfg.budget_s} s budget ran out after {tried} ensemble members")
            batch = list(enumerate(candidates[start:start + k], start))
            tried += len(batch)
            wins = self._solve_batch(session, batch, deadline, attempts)
            if wins:
                rank, res, model = min(wins, key=lambda w: (w[1].objective, w[0]))
                return finish(ControlStatus.OK, f"network:{rank}", res, tried, model=model)

        # --- the fallback ladder
        with self._lock:
            prev = self._previous.get(state.horizon)
        if prev is not None and prev[0] == state.s0 - 1:
            shift = shifted_plan(self.network, prev[1], state.horizon)
        elif prev is not None and prev[0] == state.s0:
            shift = prev[1]  # the same state again (a retry): the same plan
        else:
            shift = initial_plan(self.network, state.horizon)
        for source, ints in ((SHIFT, shift), (KEEP_ORDER, keep_order(self.network, state.horizon))):
            left = deadline - clock()
            if left <= 0:
                return finish(ControlStatus.BUDGET_EXHAUSTED, None, None, tried,
                              f"the {cfg.budget_s} s budget ran out before {source}")
            res = self._attempt(session.model, source, ints, left, attempts)
            if res.status.feasible:
                return finish(ControlStatus.OK, source, res, tried, model=session.model)
        left = min(cfg.milp_s, deadline - clock())
        if left <= 0:
            return finish(ControlStatus.BUDGET_EXHAUSTED, None, None, tried, f"the {cfg.budget_s} s budget ran out before {MILP}")
        t = clock()
        # A short MILP, warm-started from the best prediction (or the shifted plan): an incumbent from the start.
        milp = HighsModel(session.problem, cfg.highs_threads)
        try:
            res = milp.solve_milp(left, start=candidates[0] if candidates else shift)
        except ValueError:  # a prediction of the wrong shape cannot seed the search
            res = HighsModel(session.problem, cfg.highs_threads).solve_milp(left)
        attempts.append(Attempt(MILP, res.status.value, clock() - t, res.iterations, res.objective))
        if res.status.feasible:
            return finish(ControlStatus.OK, MILP, res, tried)
        if res.status == SolveStatus.INFEASIBLE:
            return finish(ControlStatus.INFEASIBLE, None, None, tried,
                          "no schedule satisfies the constraints: every ensemble member and fallback plan is infeasible "
                          "and the MILP proves the state infeasible (check depot stock, history times and compositions)")
        return finish(ControlStatus.BUDGET_EXHAUSTED, None, None, tried,
                      f"no feasible schedule found: the MILP ended with status {res.status.value} within {left:.3g} s")

    # ------------------------------------------------------------------------------------------ helpers

    def _attempt(self, model: HighsModel, source: str, ints: Integers, time_limit: float,
                 attempts: list[Attempt]) -> MpcResult:
        t = self.clock()
        try:
            res = model.solve_fixed(ints, time_limit)
        except ValueError as exc:  # a prediction of the wrong shape (StateError): that member is skipped
            attempts.append(Attempt(source, f"error: {exc}"[:200], self.clock() - t))
            return MpcResult(SolveStatus.ERROR, None, None, None, 0.0, 0)
        attempts.append(Attempt(source, res.status.value, self.clock() - t, res.iterations, res.objective))
        return res

    def _solve_batch(self, session: LpSession, batch, deadline: float, attempts: list[Attempt]):
        """Solve ``[(rank, integers)]``; returns the feasible ones as ``(rank, result, model)``."""
        if len(batch) == 1 or self._pool is None:
            out = []
            for rank, ints in batch:
                res = self._attempt(session.model, f"network:{rank}", ints, max(deadline - self.clock(), 1e-3), attempts)
                if res.status.feasible:
                    out.append((rank, res, session.model))
            return out

        def one(i_rank_ints):
            i, (rank, ints) = i_rank_ints
            model = session.model if i == 0 else HighsModel(session.problem, self.config.highs_threads)
            local: list[Attempt] = []
            res = self._attempt(model, f"network:{rank}", ints, max(deadline - self.clock(), 1e-3), local)
            return rank, res, model, local

        out = []
        for rank, res, model, local in self._pool.map(one, enumerate(batch)):
            attempts.extend(local)
            if res.status.feasible:
                out.append((rank, res, model))
        return out

    def _remember(self, state: MpcState, res: MpcResult, model: HighsModel | None, plan: bool = True) -> None:
        basis = None
        if model is not None and model.mode == "lp" and self.config.warm_across_requests:
            try:
                basis = model.basis()
            except Exception:  # noqa: BLE001
                basis = None
        with self._lock:
            if plan and res.integers is not None:
                self._previous[state.horizon] = (state.s0, res.integers)
            if basis is not None:
                self._basis[state.horizon] = basis
