"""Closed-loop episodes: a plant, a pluggable controller, and the realised cost of every step.

A controller is any callable ``state -> StepOutcome`` (a decision, or none with a status and a reason, which
ends the episode); the MILP controller lives here, the learned
controller of the learning pipeline plugs in the same way.
"""

from __future__ import annotations

import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from lab.simulation.plant import Plant
from service.control.outcome import ControlStatus
from service.errors import ArgumentError
from service.mpc.cost import nonlinear_cost
from service.mpc.heuristics import keep_order
from service.mpc.results import MpcResult
from service.mpc.solve import LpSession, solve_milp
from service.mpc.state import Decision, MpcState
from service.network.case import Network
from service.network.demand import Demand, DemandScaling, expected_rates, poisson_scenario, scaled


@dataclass(frozen=True)
class StepOutcome:
    """A controller's answer: the decision to apply and where it came from, or none and why.

    ``status`` is ``ok`` exactly when there is a decision; otherwise ``reason`` says why there is none and the
    episode ends at this step (it is recorded, not raised).
    """

    decision: Decision | None
    source: str | None  # e.g. "milp", "network:3", "fallback:keep_order"; None without a decision
    result: MpcResult | None  # the solve that produced the decision (its schedule covers the horizon)
    time: float  # s of wall time for the whole control call
    cpu: float  # s of CPU time of this process (and of its finished children) during the call: the paper's measure, robust to other load
    status: ControlStatus = ControlStatus.OK
    reason: str | None = None


@dataclass(frozen=True)
class NoSchedule:
    """What a controller function returns instead of ``(decision, source, result)`` when it finds no schedule."""

    status: ControlStatus
    reason: str


class EpisodeController(Protocol):
    """A closed-loop controller: one call per step, answering the decision to apply and where it came from."""

    def __call__(self, state: MpcState) -> StepOutcome: ...


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that makes an episode reproducible: demand seed, start index, initial depot ledgers."""

    seed: int
    s0: int
    depot: tuple[int, ...]

    @classmethod
    def draw(cls, network: Network, seed: int, early_share: float = 0.0, early_end: int = 60) -> EpisodeSpec:
        """Random start in the case's start range and depot stocks in each line's range (docs/model.md (33)).

        With ``early_share`` > 0, that share of the seeds (a stream of its own, so the others do not move) start
        in ``[start, early_end)`` instead: the early morning, where light demand and few labels meet.
        """
        rng = np.random.default_rng([seed, 0x5EED])
        lo, hi = network.episodes["start_range"]
        depot = tuple(int(rng.integers(ln.initial_stock[0], ln.initial_stock[1] + 1)) for ln in network.lines)
        s0 = int(rng.integers(lo, hi))
        if early_share > 0:
            if not (0 < early_share <= 1 and lo < early_end <= hi):
                raise ArgumentError(
                    f"early start: bad value share {early_share}, end {early_end} (expected a share "
                    f"in (0, 1] and an end in ({lo}, {hi}])"
                )
            early = np.random.default_rng([seed, 0xEA21])
            if early.random() < early_share:
                s0 = int(early.integers(lo, early_end))
        return cls(seed=seed, s0=s0, depot=depot)


def seeds_by_bin(network: Network, first: int, per_bin: int, bins: list[tuple[int, int]]) -> list[int]:
    """``per_bin`` episode seeds from ``first`` on whose start s0 lies in each ``[lo, hi)`` bin, bin by bin.

    Episodes start anywhere in the day, so held-out episodes of a part of the day are found by drawing seeds in
    order and keeping those that fall in it (a pure function of the arguments: every method and rerun gets the
    same seeds)."""
    if per_bin < 1 or not bins or any(lo >= hi for lo, hi in bins):
        raise ArgumentError(f"s0 bins: bad value {bins} with {per_bin} episodes each (expected lo < hi, >= 1 episode)")
    found: dict[tuple[int, int], list[int]] = {b: [] for b in bins}
    seed = first
    while any(len(v) < per_bin for v in found.values()):
        if seed - first > 1000 * per_bin * len(bins):
            raise ArgumentError(
                f"s0 bins {bins}: no episode starts in {[b for b, v in found.items() if len(v) < per_bin]}"
            )
        s0 = EpisodeSpec.draw(network, seed).s0
        for (lo, hi), v in found.items():
            if lo <= s0 < hi and len(v) < per_bin:
                v.append(seed)
        seed += 1
    return [s for b in bins for s in found[b]]


@dataclass(frozen=True)
class StepRecord:
    step: int
    s0: int
    state: MpcState
    outcome: StepOutcome
    stage_cost: float  # nonlinear cost of the applied services (docs/model.md (28))

    @property
    def result(self) -> MpcResult:
        """The solve whose decision was applied (a recorded step always has one)."""
        assert self.outcome.result is not None, "a recorded step has a result"
        return self.outcome.result


@dataclass
class Episode:
    """The applied steps of one episode; ``stopped`` is the answer of the step that found no schedule, if any."""

    spec: EpisodeSpec
    plant: Plant
    steps: list[StepRecord] = field(default_factory=list)
    stopped: StepOutcome | None = None

    @property
    def cost(self) -> float:
        return float(sum(s.stage_cost for s in self.steps))


Answer = tuple[Decision, str, MpcResult] | NoSchedule


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the MINLP solves in a child process)."""
    child = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + child.ru_utime + child.ru_stime


def timed(control: Callable[[MpcState], Answer]) -> EpisodeController:
    """A controller from ``state -> (decision, source, result)`` (or :class:`NoSchedule`): every controller's wall
    and CPU time is measured here, the same way, around the whole call."""

    def run(state: MpcState) -> StepOutcome:
        t0, c0 = time.perf_counter(), _cpu()
        answer = control(state)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        if isinstance(answer, NoSchedule):
            return StepOutcome(None, None, None, wall, cpu, answer.status, answer.reason)
        decision, source, result = answer
        return StepOutcome(decision, source, result, wall, cpu)

    return run


def milp_controller(
    network: Network, time_limit: float = 240.0, mip_rel_gap: float = 1e-3, threads: int = 1
) -> EpisodeController:
    """Solve the MILP; if it has no solution, fall back to minimum units in the planned order."""

    @timed
    def control(state: MpcState) -> Answer:
        res = solve_milp(network, state, time_limit, mip_rel_gap, threads)
        if res.status.feasible:
            return res.decision(), "milp", res
        return fallback_answer(network, state)

    return control


def fallback_answer(network: Network, state: MpcState) -> Answer:
    """The answer of a MILP-based controller whose MILP found no schedule: minimum units in the planned order, or
    no schedule."""
    res = fallback(network, state)
    if not res.status.feasible:
        return NoSchedule(
            ControlStatus.INFEASIBLE,
            f"no feasible plan at s0={state.s0}: the MILP and the fallback LP are {res.status}",
        )
    return res.decision(), "fallback:keep_order", res


def fallback(network: Network, state: MpcState) -> MpcResult:
    """Minimum composition in the planned order (docs/model.md (39)); its status says whether it is feasible."""
    return LpSession(network, state).solve(keep_order(network, state.horizon))


def scenario(
    network: Network, spec: EpisodeSpec, forecast: str = "realised", scaling: DemandScaling | None = None
) -> tuple[Demand, Demand]:
    """The plant's demand and the forecast handed to the controller.

    ``forecast="realised"`` gives the controller the plant's own Poisson realisation (as in the paper);
    ``"expected"`` gives it the expected rates while the plant samples. ``scaling`` (per-line demand
    multipliers) scales the expected rates first, so it reaches both; None keeps the case's expected profile.
    """
    expected = expected_rates(network)
    if scaling is not None:
        expected = scaled(expected, network, scaling)
    realised = poisson_scenario(network, expected, spec.seed)
    if forecast == "realised":
        return realised, realised
    if forecast == "expected":
        return realised, expected
    raise ArgumentError(f"forecast: bad value {forecast!r} (expected 'realised' or 'expected')")


def max_steps(network: Network, s0: int, horizon: int, steps: int) -> int:
    """Steps an episode may run before its window runs into the end of the day (docs/model.md (33))."""
    last = network.timetable.services - network.episodes["end_margin"] - horizon
    return max(0, min(steps, last - s0 + 1))


def episode(
    network: Network,
    controller: EpisodeController,
    spec: EpisodeSpec,
    steps: int = 30,
    horizon: int = 40,
    forecast: str = "realised",
    on_step: Callable[[StepRecord], None] | None = None,
    scaling: DemandScaling | None = None,
) -> Episode:
    """Run a whole episode and keep the plant (for checks and diagrams); a step without a schedule ends it
    (``Episode.stopped``)."""
    realised, predicted = scenario(network, spec, forecast, scaling)
    plant = Plant(network, realised, spec.s0, spec.depot)
    ep = Episode(spec, plant)
    for step in range(max_steps(network, plant.s0, horizon, steps)):
        state = plant.state(horizon, predicted)
        outcome = controller(state)
        if outcome.decision is None:
            ep.stopped = outcome
            break
        applied = plant.apply(outcome.decision)
        rec = StepRecord(step, state.s0, state, outcome, applied_cost(network, plant, applied))
        ep.steps.append(rec)
        if on_step:
            on_step(rec)
    return ep


def applied_cost(network: Network, plant: Plant, applied: list[tuple[int, int, int]]) -> float:
    """Nonlinear stage cost of the services just applied, from the plant's realised values."""
    total = 0.0
    T = network.timetable.interval
    for m, ln in enumerate(network.lines):
        sel = np.array([(p, j) for (mm, p, j) in applied if mm == m])
        p, j = sel[:, 0], sel[:, 1]
        rec = plant.records[m]
        dpre = network.planned_departure(m, 0)[p, 0] + T * j
        total += nonlinear_cost(
            network.cost,
            rec.departure[p, j],
            dpre,
            dpre + T,
            rec.waiting[p, j],
            rec.before[p, j] - rec.boarded[p, j],
            rec.units[p, j] * (p < ln.platforms - 1),
            ln.energy[p],
        )
    return total
