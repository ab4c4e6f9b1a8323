"""The methods of the paper's Table 2 (docs/model.md section 10) as closed-loop controllers, built inside a worker.

A method is plain data (picklable) so the evaluation can ship it to a process pool or Ray; ``controller``
builds the real controller where it runs. A method that cannot run here says why in ``unavailable``.

Learning + NLP (IV, VI) is the served learned controller (its integers: the first feasible network, else its
fallback ladder) followed by the fixed-integer NLP (Ipopt, ``service.mpc.nlp``), whose decision is applied.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

from service.mpc.episode import EpisodeController, milp_controller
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
# Measured with casadi 3.8.2's Bonmin (B-BB over Ipopt), the one MINLP solver installable here (docs/evaluation.md).
MINLP_HOPELESS = ("Bonmin (casadi) cannot: on one Beijing state (342 integers, 31k columns) with a 240 s limit it "
                  "returned nothing within 400 s; on the tiny case its B-BB (a heuristic on this nonconvex index) "
                  "stops 11 % above learning + NLP with the MILP's integers")


@dataclass(frozen=True)
class Method:
    key: str  # I, III, V, VII, VII-topk, VII-forecast, II, IV, VI
    label: str
    kind: str  # milp | learned | nlp (learning + NLP) | minlp
    time_limit: float = 240.0
    mip_gap: float = 1e-3
    models: str | None = None  # ensemble directory for learned methods
    forecast: str = "realised"
    top_k: int = 0  # > 0: solve the top-k networks in parallel and keep the cheapest feasible

    def unavailable(self) -> str | None:
        """Why this method cannot run on this machine, or None."""
        if self.kind in ("nlp", "minlp") and importlib.util.find_spec("casadi") is None:
            return NO_CASADI
        if self.kind == "minlp":
            return MINLP_HOPELESS
        if self.kind in ("learned", "nlp") and not (self.models and (Path(self.models) / "manifest.json").is_file()):
            return f"no ensemble manifest at {self.models!r}"
        return None

    def controller(self, network: Network) -> EpisodeController:
        if self.kind == "milp":
            return milp_controller(network, self.time_limit, self.mip_gap, threads=1)
        if self.kind in ("learned", "nlp"):  # the served controller: ensemble -> LP -> fallback ladder, budget T
            from service.control.closed_loop import closed_loop_controller
            from service.control.controller import ControlConfig
            from service.learning.ensemble import load_ensemble

            config = ControlConfig(budget_s=self.time_limit, milp_s=self.time_limit, top_k=max(1, self.top_k))
            learned = closed_loop_controller(network, load_ensemble(Path(str(self.models)), network), config)
            if self.kind == "learned":
                return learned
            from service.mpc.nlp import nlp_controller

            return nlp_controller(network, learned, self.time_limit)
        raise RuntimeError(f"method {self.key}: {self.unavailable()}")


def default_methods(models: str, full_models: str | None, benchmark_limit: float = 600.0,
                    step: float = 240.0, top_k: int = 4) -> list[Method]:
    """(I) and (III) MILPs, (II) MINLP, (IV)/(VI) learning + NLP, (V)/(VII) learning + LP, and two settings
    beyond the paper. The full-state variants (IV, V) share ``full_models``, the reduced ones ``models``."""
    return [
        Method("I", "(I) Benchmark: MILP, long limit, gap 1e-4", "milp", benchmark_limit, 1e-4),
        Method("II", "(II) MINLP", "minlp", step),
        Method("III", "(III) MILP, T = 240 s, gap 1e-3", "milp", step, 1e-3),
        Method("IV", "(IV) Learning + NLP, full state", "nlp", step, models=full_models),
        Method("V", "(V) Learning + LP, full state", "learned", step, models=full_models),
        Method("VI", "(VI) Learning + NLP, reduced state", "nlp", step, models=models),
        Method("VII", "(VII) Learning + LP, reduced state", "learned", step, models=models),
        Method("VII-topk", f"(VII) parallel top-{top_k}", "learned", step, models=models, top_k=top_k),
        Method("VII-forecast", "(VII) forecast = expectation, plant sampled", "learned", step, models=models,
               forecast="expected"),
    ]
