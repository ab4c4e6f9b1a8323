"""The certified labeller: the MILP controller of data generation, with a MIP start and a certificate per step.

A step first solves two LPs: the MIP start's (the previous step's incumbent shifted by one service, since
consecutive states of an episode share all but one free service, and/or the bundled ensemble's plan, whichever
the LP rates lower) and the LP relaxation. When the relaxation's bound proves the start within ``mip_rel_gap``
(or ``mip_abs_gap``), that pair is the certificate and the MILP is skipped: about half the states, at a
fraction of a second. Otherwise a descent (:mod:`service.mpc.descent`, single changes ranked by the fixed LP's
duals) improves the start for up to ``descent_cpu`` CPU seconds, and is the certificate if the relaxation then
proves it; on the afternoon states it spares the MILP a long sub-MIP that HiGHS cannot interrupt. Failing that,
the MILP runs from the descent's plan with a CPU-time limit (and a wall-clock backstop) and stops at
``milp_gap``, by default the label gap itself: a slow state stops at its first certificate good enough for a
label instead of spending its whole limit on the last tenth of a per cent (docs/learning.md, "Certified
labels"). The incumbent is applied to the plant however the solve ended. It becomes a label when its certified
gap (:mod:`lab.learning.certificate`) is at most ``max_gap``. When the MILP finds no incumbent, the
minimum-units fallback drives the plant and the step has no label.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lab.simulation.episode import EpisodeController, NoSchedule, fallback, timed
from service.control.outcome import ControlStatus
from service.errors import ArgumentError
from service.inference.labels import decode, encode
from service.mpc.descent import certified_limit, descend
from service.mpc.highs import HighsModel
from service.mpc.results import MpcResult, SolveStatus
from service.mpc.solve import LpSession, assemble, solve_milp
from service.mpc.state import Integers, MpcState
from service.mpc.validation import check_state
from service.network.case import Network

STARTS = ("none", "previous", "ensemble", "both")
ABS_CAP = 0.8  # the absolute gap stays under this share of the label gap (labeller.abs_gap)


@dataclass(frozen=True)
class LabelSettings:
    """How one state is labelled (defaults: the measured choice, docs/learning.md "Certified labels")."""

    time_limit: float = 300.0  # s of wall clock per MILP: a backstop
    cpu_limit: float | None = 10.0  # s of CPU per MILP: the limit that decides (the same work however loaded)
    mip_rel_gap: float = 1e-3  # the relaxation shortcut's gap: a start this close to the relaxation is the label
    mip_abs_gap: float = 0.0  # objective units, capped per state (abs_gap; needs relaxation); 0 = off
    max_gap: float = 5e-3  # certified gap of a label
    start: str = "previous"  # MIP start: one of STARTS
    models: str = "models"  # the ensemble for start "ensemble"/"both"
    relaxation: bool = True  # certify the start by the LP relaxation first; the MILP only if that is not enough
    milp_gap: float = 5e-3  # the MILP's mip_rel_gap (after the shortcut failed): the label gap, so it stops at a label
    descent_cpu: float = (
        3.0  # s of CPU for a descent from the start when the shortcut fails (needs relaxation); 0 = off
    )

    def __post_init__(self):
        if self.start not in STARTS:
            raise ArgumentError(f"start: bad value {self.start!r} (expected one of {STARTS})")


def shift(network: Network, integers: Integers) -> Integers:
    """The integers of the next window: free service ``f + 1`` becomes ``f``, the last one is repeated.

    Goes through the classes so the result always satisfies the presolve rules (:func:`labels.decode`).
    """
    c = encode(network, integers)
    return decode(network, np.concatenate([c[:, 1:], c[:, -1:]], axis=1))


_PREDICTORS: dict[tuple[str, str], object] = {}


def _predictor(models: str, network: Network):
    """The bundled ensemble behind the service's controller (ensemble -> LP check), loaded once per process."""
    from service.control.config import ControlConfig
    from service.control.controller import Controller as ServiceController
    from service.control.registry import load_predictor

    key = (str(Path(models).resolve()), network.digest)
    if key not in _PREDICTORS:
        _PREDICTORS[key] = ServiceController(
            network, load_predictor(Path(models), network), ControlConfig.offline(budget_s=120.0)
        )
    return _PREDICTORS[key]


class CertifiedLabeller:
    """A closed-loop controller (``state -> ControlOutcome``) that keeps its last MILP result in ``milp``."""

    def __init__(self, network: Network, settings: LabelSettings = LabelSettings(), threads: int = 1):
        self.network = network
        self.settings = settings
        self.threads = threads
        self.previous: tuple[int, Integers] | None = None  # (s0, incumbent) of the last step
        self.milp: MpcResult | None = None
        self.start_source = "none"  # where the last MIP start came from
        self.descent_moves = 0  # moves the last step's descent kept
        self.control: EpisodeController = timed(self._control)

    def __call__(self, state: MpcState):
        return self.control(state)

    def starts(self, state: MpcState) -> list[tuple[str, Integers]]:
        s, out = self.settings.start, []
        if s in ("previous", "both") and self.previous is not None and self.previous[0] + 1 == state.s0:
            out.append(("previous", shift(self.network, self.previous[1])))
        if s in ("ensemble", "both"):
            res = _predictor(self.settings.models, self.network).decide(state, record=False)
            if res.result is not None and res.result.integers is not None:
                out.append(("ensemble", res.result.integers))
        return out

    def _start(self, state: MpcState) -> Integers | None:
        """The lowest-LP-objective candidate start (one LP each; an infeasible candidate is dropped)."""
        cands = self.starts(state)
        if len(cands) <= 1:
            self.start_source = cands[0][0] if cands else "none"
            return cands[0][1] if cands else None
        session = LpSession(self.network, state, self.threads)
        best: tuple[float, str, Integers] | None = None
        for name, ints in cands:
            r = session.solve(ints, 10.0)
            if r.objective is not None and (best is None or r.objective < best[0]):
                best = (r.objective, name, ints)
        self.start_source = best[1] if best else "none"
        return best[2] if best else None

    def abs_gap(self, bound: float) -> float:
        """The absolute gap of this state: ``mip_abs_gap``, capped at ``ABS_CAP * max_gap * |bound|`` where
        ``bound`` is the LP relaxation's (a lower bound on the optimum), so that a solve it stops always has a
        certified gap under ``max_gap``: a label. 0 without a finite bound."""
        st = self.settings
        if not st.mip_abs_gap or not np.isfinite(bound):
            return 0.0
        return min(st.mip_abs_gap, ABS_CAP * st.max_gap * abs(bound))

    def by_relaxation(self, state: MpcState, start: Integers | None) -> tuple[MpcResult | None, float, Integers | None]:
        """The LP relaxation's bound, the start's LP as a certified result if that bound already meets the
        shortcut's rule (else None), and the MILP's start (``start``, or the descent's plan from it).

        Both are proven: the relaxation bounds the MILP from below, the start is a feasible MILP solution. On a
        midday state the relaxation is within 1e-4 of the optimum and the two LPs cost about half the MILP.
        When the rule fails and ``descent_cpu`` is set, a descent (:mod:`service.mpc.descent`) improves the
        start on the same warm model until the rule holds or its CPU share is spent; its plan starts the MILP.
        """
        st = self.settings
        problem, build = assemble(self.network, state)
        model = HighsModel(problem, self.threads)
        bound = model.solve_relaxation(st.time_limit)
        if start is None or not np.isfinite(bound):
            return None, bound, start
        res = model.solve_fixed(start, st.time_limit)
        accepted = certified_limit(bound, st.mip_rel_gap, self.abs_gap(bound))  # the shortcut's rule as an objective
        if res.objective is not None and res.objective > accepted and st.descent_cpu > 0:
            found = descend(model, self.network, res, time.process_time() + st.descent_cpu, time.process_time, accepted)
            self.descent_moves = found.moves
            res = found.result
        if res.objective is None or res.objective > accepted:
            return None, bound, res.integers if res.integers is not None else start
        gap = max(res.objective - bound, 0.0) / max(abs(res.objective), 1e-9)
        return (
            replace(
                res, status=SolveStatus.OPTIMAL, mip_gap=gap, dual_bound=min(bound, res.objective), build_time=build
            ),
            bound,
            res.integers,
        )

    def _control(self, state: MpcState):
        st = self.settings
        start = self._start(state)
        res, bound = None, -np.inf
        self.descent_moves = 0
        if st.relaxation:
            check_state(self.network, state)
            res, bound, start = self.by_relaxation(state, start)
            if self.descent_moves:
                self.start_source += "+descent"
            if res is not None:
                self.start_source += "+relaxation"
        if res is None:
            res = solve_milp(
                self.network, state, st.time_limit, st.milp_gap, self.threads, start, self.abs_gap(bound), st.cpu_limit
            )
        self.milp = res
        if res.integers is None or res.objective is None:  # no incumbent
            self.previous = None
            fb = fallback(self.network, state)
            if not fb.status.feasible:
                return NoSchedule(
                    ControlStatus.INFEASIBLE,
                    f"no feasible plan at s0={state.s0}: the MILP is {res.status}, the fallback LP {fb.status}",
                )
            return fb.decision(), "fallback:keep_order", fb
        self.previous = (state.s0, res.integers)
        return res.decision(), "milp", res
