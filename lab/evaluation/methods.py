"""The methods of the paper's Table 2 (docs/model.md section 10) as closed-loop controllers, built inside a worker.

A method is plain data (picklable) so the evaluation can ship it to a process pool or Ray; ``controller``
builds the real controller where it runs. A method that cannot run here says why in ``unavailable``.

Learning + NLP (IV, VI) is the served learned controller (its integers: the first feasible network, else its
fallback ladder) followed by the fixed-integer NLP (Ipopt, ``lab.nonlinear.nlp``), whose decision is applied.

The benchmark (I) has two definitions (:data:`BENCHMARKS`): ``best-known``, the best of the MILP, the NLP at the
MILP's integers and SCIP's MINLP on the nonlinear index (``lab.nonlinear.best_known``), as the paper's (I) is the
MINLP; and ``milp-linear``, the MILP on the linear index, the definition of earlier reports.

(VII) is the paper's method, the networks' plan checked by the LP. The service then polishes that plan with the
MILP for up to ``RESCHED_POLISH_S``; (VII-served) is that controller, so the evaluation also measures what an
operator gets.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

from lab.simulation.episode import EpisodeController, milp_controller
from service.control.config import ControlConfig
from service.errors import ArgumentError, UsageError
from service.network.case import Network

PAPER = {  # docs/model.md section 10: gap mean, max, std (%), CPU mean, max, std (s)
    "I": (0.00, 0.00, 0.00, 196.00, 600.40, 272.50),
    "II": (0.00, 3.07, 0.24, 26.99, 240.1, 39.01),
    "III": (0.30, 1.47, 0.35, 4.00, 115.3, 10.13),
    "IV": (7.38, 44.66, 9.61, 6.88, 56.07, 7.18),
    "V": (8.03, 44.27, 10.27, 0.15, 0.37, 0.11),
    "VI": (0.25, 5.58, 1.30, 6.65, 30.45, 5.62),
    "VII": (0.15, 3.61, 0.92, 0.16, 0.41, 0.03),
}
NO_CASADI = "casadi not installed (pip install '.[nlp]')"
NO_SCIP = "pyscipopt not installed (pip install '.[minlp]')"
BENCHMARKS = ("best-known", "milp-linear")
SERVED_POLISH_S = ControlConfig.served().polish_s  # the service's default polish cap


@dataclass(frozen=True)
class Method:
    key: str  # I, III, V, VII, VII-topk, VII-forecast, VII-served, II, IV, VI
    label: str
    kind: str  # milp | learned | nlp (learning + NLP) | minlp | best-known
    time_limit: float = 240.0  # s; (I) best-known: the MILP's limit
    mip_gap: float = 1e-3
    models: str | None = None  # ensemble directory for learned methods
    forecast: str = "realised"
    top_k: int = 0  # > 0: solve the top-k networks in parallel and keep the cheapest feasible
    minlp_limit: float = 240.0  # s, SCIP's limit inside (I) best-known
    node_limit: int | None = None  # SCIP's node limit (tests: independent of the machine's load)
    reference_limit: float = 0.0  # CPU s; > 0 (learned methods): every step's state is also solved by the MILP
    polish_s: float = 0.0  # learned methods: the MILP polish after the LP-checked plan, as the service does (0 = off)

    def __post_init__(self):
        if self.reference_limit > 0 and self.kind != "learned":  # an NLP's objective is on the other index
            raise ArgumentError(f"method {self.key}: an open-loop reference is for learned + LP methods only")

    def unavailable(self) -> str | None:
        """Why this method cannot run on this machine, or None."""
        if self.kind in ("nlp", "minlp", "best-known") and importlib.util.find_spec("casadi") is None:
            return NO_CASADI
        needs_scip = self.kind == "minlp" or (self.kind == "best-known" and self.minlp_limit > 0)
        if needs_scip and importlib.util.find_spec("pyscipopt") is None:
            return NO_SCIP
        if self.kind in ("learned", "nlp") and not (self.models and (Path(self.models) / "manifest.json").is_file()):
            return f"no ensemble manifest at {self.models!r}"
        return None

    def controller(self, network: Network) -> EpisodeController:
        if self.kind == "milp":
            return milp_controller(network, self.time_limit, self.mip_gap, threads=1)
        if self.kind == "minlp":
            from lab.nonlinear.best_known import minlp_controller

            return minlp_controller(network, self.time_limit, self.mip_gap, self.node_limit)
        if self.kind == "best-known":
            from lab.nonlinear.best_known import best_known_controller

            return best_known_controller(
                network, self.time_limit, self.mip_gap, self.minlp_limit, node_limit=self.node_limit
            )
        if self.kind in ("learned", "nlp"):  # the served controller: ensemble -> LP -> fallback ladder, budget T
            from lab.simulation.closed_loop import closed_loop_controller
            from service.inference.ensemble import load_ensemble

            config = ControlConfig.offline(
                budget_s=self.time_limit, milp_s=self.time_limit, top_k=max(1, self.top_k), polish_s=self.polish_s
            )
            learned = closed_loop_controller(network, load_ensemble(Path(str(self.models)), network), config)
            if self.kind == "learned":
                return learned
            from lab.nonlinear.nlp import nlp_controller

            return nlp_controller(network, learned, self.time_limit)
        raise UsageError(f"method {self.key}: {self.unavailable()}")


def benchmark_method(
    benchmark: str = "best-known", benchmark_limit: float = 600.0, minlp_limit: float = 600.0
) -> Method:
    """(I) by its definition (:data:`BENCHMARKS`); ``benchmark_limit`` is the MILP's limit, ``minlp_limit`` SCIP's."""
    if benchmark == "best-known":
        minlp = f"MINLP {minlp_limit:g} s" if minlp_limit > 0 else "MINLP off"
        return Method(
            "I",
            f"(I) Benchmark: best known on the nonlinear index (MILP, MILP + NLP, {minlp})",
            "best-known",
            benchmark_limit,
            1e-4,
            minlp_limit=minlp_limit,
        )
    if benchmark == "milp-linear":
        return Method("I", "(I) Benchmark: MILP, long limit, gap 1e-4", "milp", benchmark_limit, 1e-4)
    raise ArgumentError(f"benchmark: bad value {benchmark!r} (expected one of {', '.join(BENCHMARKS)})")


def default_methods(
    models: str,
    full_models: str | None,
    benchmark_limit: float = 600.0,
    step: float = 240.0,
    top_k: int = 4,
    benchmark: str = "best-known",
    benchmark_minlp_limit: float = 600.0,
    minlp_limit: float | None = None,
) -> list[Method]:
    """(I) benchmark, (III) MILP, (II) MINLP, (IV)/(VI) learning + NLP, (V)/(VII) learning + LP, and two settings
    beyond the paper. The full-state variants (IV, V) share ``full_models``, the reduced ones ``models``.
    ``minlp_limit`` is (II)'s whole step limit (default: ``step``, the paper's T)."""
    return [
        benchmark_method(benchmark, benchmark_limit, benchmark_minlp_limit),
        Method("II", f"(II) MINLP (SCIP), T = {minlp_limit or step:g} s", "minlp", minlp_limit or step),
        Method("III", "(III) MILP, T = 240 s, gap 1e-3", "milp", step, 1e-3),
        Method("IV", "(IV) Learning + NLP, full state", "nlp", step, models=full_models),
        Method("V", "(V) Learning + LP, full state", "learned", step, models=full_models),
        Method("VI", "(VI) Learning + NLP, reduced state", "nlp", step, models=models),
        Method("VII", "(VII) Learning + LP, reduced state", "learned", step, models=models),
        Method("VII-topk", f"(VII) parallel top-{top_k}", "learned", step, models=models, top_k=top_k),
        Method(
            "VII-forecast",
            "(VII) forecast = expectation, plant sampled",
            "learned",
            step,
            models=models,
            forecast="expected",
        ),
        Method(
            "VII-served",
            f"(VII) as served: then the MILP polish, {SERVED_POLISH_S:g} s",
            "learned",
            step,
            models=models,
            polish_s=SERVED_POLISH_S,
        ),
    ]
