"""The online controller (paper Alg. 3): ensemble candidates checked by the fixed-integer LP, then a fallback ladder.

For each ensemble member in rank order the predicted integers are fixed and the LP is solved warm on one
``LpSession``; the first feasible one wins. With ``top_k > 1`` members are solved ``top_k`` at a time in
threads (each its own ``Highs``) and the cheapest feasible of the batch wins. When no member's plan is feasible,
each member's compositions are tried again in the planned train order (``network:<rank>+planned_order``). When
none of those is feasible either the ladder is (a) the shifted previous plan, (b) minimum composition in the
planned order, (c) a short MILP.
The whole call keeps to a wall-time budget: every solve gets the time that is left.

An LP-checked answer then takes the anytime step (:mod:`service.control.anytime`): certificate, scan, descent and
polish; every answer carries a :class:`Quality`. Warm starts (the basis and the previous plan) are kept per
dispatch stream (:mod:`service.control.streams`).

Stages timed here, each named for what it times: ``validate`` (the validator on the state), ``assemble``
(the LP/MILP arrays and loading them into HiGHS, with the previous basis), ``reduce`` (the ensemble's state
reduction and normalisation, and its out-of-distribution screen; 0 for a predictor without that stage), ``infer`` (the networks' forward passes
and decoding) and ``solve`` (every LP/MILP attempt). The answer is data (:class:`ControlResult` with a :class:`ControlStatus`); only misuse raises.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

from service.control.anytime import Anytime, Call, solve_fixed
from service.control.candidates import in_planned_order
from service.control.config import ControlConfig
from service.control.fallback import initial_plan, shifted_plan
from service.control.outcome import KEEP_ORDER, MILP, PLANNED_ORDER, SHIFT, Attempt, ControlResult, ControlStatus
from service.control.polish import BoundSource, Polish, PolishOutcome, Quality
from service.control.predictor import InDistribution, Predictor, ScreenedPredictor, StagedPredictor
from service.control.streams import DEFAULT_STREAM, StreamCache
from service.mpc.heuristics import keep_order
from service.mpc.highs import HighsModel
from service.mpc.results import MpcResult, SolveStatus
from service.mpc.solve import LpSession, assemble
from service.mpc.state import Integers, MpcState
from service.mpc.validation import check_state
from service.network.case import Network


class Controller:
    """Thread-safe: each call has its own ``LpSession``; the warm starts per stream are shared under a lock."""

    def __init__(
        self,
        network: Network,
        ensemble: Predictor,
        config: ControlConfig | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ):
        self.network = network
        self.ensemble = ensemble
        self.config = config = config or ControlConfig.offline()
        self.clock = clock
        self._infer_lock = threading.Lock()  # one inference at a time: torch models need not be re-entrant
        self.streams = StreamCache(config.streams)
        self.anytime = Anytime(network, config, clock)
        self._pool = ThreadPoolExecutor(config.top_k, thread_name_prefix="topk") if config.top_k > 1 else None

    def cancel(self) -> None:
        """Stop every polish in flight: each answers with its learned plan (or the better incumbent it already has)."""
        with self.anytime.lock:
            running = list(self.anytime.polishing)
        for model in running:
            model.cancel()

    def close(self, wait_s: float = 10.0) -> None:
        """Cancel the polishes in flight and give them ``wait_s`` to wind down (HiGHS must not outlive the process)."""
        self.cancel()
        end = time.monotonic() + wait_s
        while self.anytime.polishing and time.monotonic() < end:
            time.sleep(0.01)
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    def restore(self, s0: int, integers: Integers, horizon: int, stream: str = DEFAULT_STREAM) -> None:
        """Take ``integers`` answered for ``s0`` as the stream's previous plan (fallback (a)), e.g. its last stored
        decision after a restart; a plan already remembered by this process wins."""
        self.streams.restore(stream, horizon, (s0, integers))

    # ------------------------------------------------------------------------------------------ the call

    def decide(
        self, state: MpcState, record: bool = True, budget_s: float | None = None, stream: str = DEFAULT_STREAM
    ) -> ControlResult:
        """Answer one state of dispatch ``stream``. ``record=False`` (warm-up) leaves the previous plan untouched;
        its basis is kept only while the stream has none, so the first real request starts warm too.

        Raises :class:`StateError` for a state that does not fit the network (nothing else on purpose).
        """
        clock, cfg = self.clock, self.config
        t0 = clock()
        deadline = t0 + (cfg.budget_s if budget_s is None else budget_s)
        check_state(self.network, state, cfg.tolerances)  # the one validation of this state: StateError on misuse
        t_valid = clock()
        problem, _ = assemble(self.network, state, cfg.tolerances)
        session = LpSession.assembled(problem, cfg.highs_threads)
        warm = self.streams.get(stream, state.horizon)
        if cfg.warm_across_requests:
            # A stream's own basis; a new stream borrows the latest one of the same layout (better than cold).
            basis = warm.basis if warm.basis is not None else self.streams.latest_basis(state.horizon)
            if basis is not None:
                try:
                    session.model.set_basis(basis)
                except Exception:  # noqa: BLE001 - a stale basis only costs speed
                    pass
        t1 = clock()
        attempts: list[Attempt] = []
        t_reduced = t1
        candidates: list[Integers] = []
        screened: InDistribution | None = None
        try:
            with self._infer_lock:
                if isinstance(self.ensemble, StagedPredictor) and len(self.ensemble):
                    x = self.ensemble.reduce(state)
                    if isinstance(self.ensemble, ScreenedPredictor):
                        screened = self.ensemble.screen(state, x)
                    t_reduced = clock()
                    candidates = list(self.ensemble.infer(x))
                elif len(self.ensemble):
                    candidates = list(self.ensemble.predict(state))
        except Exception as exc:  # noqa: BLE001 - a broken network must not stop the fallbacks
            attempts.append(Attempt("infer", f"error: {type(exc).__name__}: {exc}"[:200], clock() - t1))
            candidates = []
        t2 = clock()
        timings = {
            "validate": t_valid - t0,
            "assemble": t1 - t_valid,
            "reduce": t_reduced - t1,
            "infer": t2 - t_reduced,
        }

        def finish(status, source, res, tried, reason=None, basis=None, quality=None, polished=None):
            timings["solve"] = clock() - t2
            out = ControlResult(
                status,
                source,
                res,
                tuple(attempts),
                tried,
                self.ensemble.version,
                timings,
                reason,
                quality,
                polished,
                stream,
                in_distribution=screened,
            )
            if status == ControlStatus.OK and (record or warm.basis is None):
                self.streams.update(
                    stream,
                    state.horizon,
                    basis if cfg.warm_across_requests else None,
                    (state.s0, res.integers) if record else None,
                )
            return out

        def conclude(source, res, model, tried, reordered):
            """An LP-checked answer: keep its basis (before the relaxation moves it), bound it, polish it.
            ``reordered``: the members whose units in the planned order were LP-checked."""
            basis = _basis_of(model) if cfg.warm_across_requests else None
            call = Call(state, warm.previous, candidates, t0, deadline, attempts, reordered)
            done = self.anytime.refine(session, model, call, res, source, tried, record)
            return finish(
                ControlStatus.OK,
                done.source,
                done.result,
                done.tried,
                basis=basis,
                quality=done.quality,
                polished=done.polish,
            )

        # --- the ensemble: each member's plan, then each member's compositions in the planned train order. Far
        # from the training demand it is a member's return pattern that fails (at every line x2.5 at midday every
        # member's plan is infeasible, and its units in the planned order are within 0.005 % of the optimum).
        tried = 0
        k = max(1, cfg.top_k)
        own = list(enumerate(candidates))
        for suffix in ("", PLANNED_ORDER):
            plans = own if not suffix else in_planned_order(self.network, own)
            for start in range(0, len(plans), k):
                if deadline - clock() <= 0:
                    return finish(
                        ControlStatus.BUDGET_EXHAUSTED,
                        None,
                        None,
                        tried,
                        f"the {cfg.budget_s} s budget ran out after {tried} ensemble members",
                    )
                batch = plans[start : start + k]
                tried = max(tried, batch[-1][0] + 1)
                wins = self._solve_batch(session, batch, deadline, attempts, suffix)
                if wins:
                    rank, res, model = min(wins, key=lambda w: (w[1].objective, w[0]))
                    return conclude(f"network:{rank}{suffix}", res, model, tried, batch[-1][0] + 1 if suffix else 0)

        # --- the fallback ladder
        prev = warm.previous
        if prev is not None and prev[0] == state.s0 - 1:
            shift = shifted_plan(self.network, prev[1], state.horizon)
        elif prev is not None and prev[0] == state.s0:
            shift = prev[1]  # the same state again (a retry): the same plan
        else:
            shift = initial_plan(self.network, state.horizon)
        for source, ints in ((SHIFT, shift), (KEEP_ORDER, keep_order(self.network, state.horizon))):
            left = deadline - clock()
            if left <= 0:
                return finish(
                    ControlStatus.BUDGET_EXHAUSTED,
                    None,
                    None,
                    tried,
                    f"the {cfg.budget_s} s budget ran out before {source}",
                )
            res = self._attempt(session.model, source, ints, left, attempts)
            if res.status.feasible:
                return conclude(source, res, session.model, tried, len(candidates))
        left = min(cfg.milp_s, deadline - clock())
        if left <= 0:
            return finish(
                ControlStatus.BUDGET_EXHAUSTED, None, None, tried, f"the {cfg.budget_s} s budget ran out before {MILP}"
            )
        t = clock()
        # A short MILP, warm-started from the best prediction (or the shifted plan): an incumbent from the start.
        milp = HighsModel(session.problem, cfg.highs_threads)
        try:
            res = milp.solve_milp(left, start=candidates[0] if candidates else shift)
        except ValueError:  # a prediction of the wrong shape cannot seed the search
            res = HighsModel(session.problem, cfg.highs_threads).solve_milp(left)
        attempts.append(Attempt(MILP, res.status.value, clock() - t, res.iterations, res.objective))
        if res.status.feasible and res.objective is not None:
            return finish(
                ControlStatus.OK,
                MILP,
                res,
                tried,
                quality=Quality(res.objective, None, None).tightened(res.dual_bound, BoundSource.MILP),
                polished=Polish(PolishOutcome.SKIPPED, reason="the answer is the MILP's"),
            )
        if res.status == SolveStatus.INFEASIBLE:
            return finish(
                ControlStatus.INFEASIBLE,
                None,
                None,
                tried,
                "no schedule satisfies the constraints: every ensemble member and fallback plan is infeasible "
                "and the MILP proves the state infeasible (check depot stock, history times and compositions)",
            )
        return finish(
            ControlStatus.BUDGET_EXHAUSTED,
            None,
            None,
            tried,
            f"no feasible schedule found: the MILP ended with status {res.status.value} within {left:.3g} s",
        )

    # ------------------------------------------------------------------------------------------ helpers

    def _attempt(
        self, model: HighsModel, source: str, ints: Integers, time_limit: float, attempts: list[Attempt]
    ) -> MpcResult:
        return solve_fixed(model, source, ints, time_limit, attempts, self.clock)

    def _solve_batch(self, session: LpSession, batch, deadline: float, attempts: list[Attempt], suffix: str = ""):
        """Solve ``[(rank, integers)]`` (attempts named ``network:<rank><suffix>``); returns the feasible ones as
        ``(rank, result, model)``."""
        if len(batch) == 1 or self._pool is None:
            out = []
            for rank, ints in batch:
                res = self._attempt(
                    session.model, f"network:{rank}{suffix}", ints, max(deadline - self.clock(), 1e-3), attempts
                )
                if res.status.feasible:
                    out.append((rank, res, session.model))
            return out

        def one(i_rank_ints):
            i, (rank, ints) = i_rank_ints
            model = session.model if i == 0 else HighsModel(session.problem, self.config.highs_threads)
            local: list[Attempt] = []
            res = self._attempt(model, f"network:{rank}{suffix}", ints, max(deadline - self.clock(), 1e-3), local)
            return rank, res, model, local

        out = []
        for rank, res, model, local in self._pool.map(one, enumerate(batch)):
            attempts.extend(local)
            if res.status.feasible:
                out.append((rank, res, model))
        return out


def _basis_of(model: HighsModel):
    try:
        return model.basis() if model.mode == "lp" else None
    except Exception:  # noqa: BLE001 - no basis only costs the next request speed
        return None
