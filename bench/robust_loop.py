"""The robustness benchmark's closed loop: whole episodes through the morning peak at light and heavy demand,
run by the served controller, the networks alone and the MILP controller (its steps cached, see
:mod:`bench.robust_cache`), scored by the nonlinear stage cost the plant realises (docs/model.md (28))."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.robust_cache import CACHE, integers_of, milp
from lab.simulation.closed_loop import closed_loop_controller
from lab.simulation.episode import EpisodeSpec, NoSchedule, episode, fallback, timed
from service.control.config import ControlConfig
from service.control.outcome import ControlStatus
from service.control.predictor import Predictor
from service.mpc.solve import LpSession
from service.mpc.state import MpcState
from service.network.case import Network
from service.network.demand import DemandScaling

LOOP_SEED0 = 9_900_000  # held out like bench.robust_cells.SEED0, apart from the open-loop cells' seeds


@dataclass(frozen=True)
class LoopSetting:
    """One closed-loop episode: every line's demand ``multiplier`` over the whole day, from window start ``s0``."""

    name: str
    multiplier: float
    s0: int
    seed: int

    def scaling(self, lines: int) -> DemandScaling:
        return DemandScaling(np.full((lines, 1), self.multiplier), 40)

    def spec(self, net: Network) -> EpisodeSpec:
        return EpisodeSpec(self.seed, self.s0, EpisodeSpec.draw(net, self.seed).depot)


def loop_settings(light: float = 0.5, heavy: float = 2.0, s0: int = 40) -> tuple[LoopSetting, ...]:
    """Light and heavy demand from ``s0`` (Beijing: 40 is 06:44; 30 steps reach 08:44, through the morning peak)."""
    return (
        LoopSetting(f"light x{light:g}", light, s0, LOOP_SEED0),
        LoopSetting(f"heavy x{heavy:g}", heavy, s0, LOOP_SEED0 + 1),
    )


def cached_milp_controller(net: Network, time_limit: float, mip_gap: float, cache: Path = CACHE):
    """The MILP controller, with each step's MILP cached by state digest (a rerun replays its integers through
    the fixed-integer LP, which gives the same schedule)."""

    @timed
    def control(state: MpcState):
        entry = milp(net, state, time_limit, mip_gap, kind="loop", cache=cache)
        if entry["integers"] is not None:
            res = LpSession(net, state).solve(integers_of(entry["integers"]))
            if res.status.feasible:
                return res.decision(), "milp", res
        res = fallback(net, state)
        if not res.status.feasible:
            return NoSchedule(ControlStatus.INFEASIBLE, f"no feasible plan at s0={state.s0}")
        return res.decision(), "fallback:keep_order", res

    return control


def run_episode(
    net: Network, controller, setting: LoopSetting, steps: int, horizon: int, on_step: Callable | None = None
) -> dict:
    """One episode: per step its s0, stage cost, source, wall time and the linear objective."""
    ep = episode(
        net, controller, setting.spec(net), steps, horizon, scaling=setting.scaling(len(net.lines)), on_step=on_step
    )
    return {
        "steps": [
            {
                "step": s.step,
                "s0": s.s0,
                "stage_cost": s.stage_cost,
                "source": s.outcome.source,
                "wall_s": s.outcome.time,
                "objective": s.result.objective,
            }
            for s in ep.steps
        ],
        "cost": ep.cost,
        "stopped": None if ep.stopped is None else ep.stopped.reason,
    }


def closed_loop(
    net: Network,
    predictor: Predictor,
    served: ControlConfig,
    settings: tuple[LoopSetting, ...],
    steps: int,
    horizon: int,
    milp_limit: float,
    mip_gap: float,
    progress=None,
    cache: Path = CACHE,
) -> dict:
    """Every setting's episode by the MILP controller, the served controller and the networks alone (polish
    off); each method's episode cost and its gap to the MILP controller's (%)."""
    from dataclasses import replace

    out = {}
    methods = {
        "milp": lambda: cached_milp_controller(net, milp_limit, mip_gap, cache),
        "served": lambda: closed_loop_controller(net, predictor, served),
        "network": lambda: closed_loop_controller(net, predictor, replace(served, polish_s=0.0)),
    }
    for s in settings:
        block = {}
        for name, make in methods.items():
            block[name] = run_episode(
                net,
                make(),
                s,
                steps,
                horizon,
                on_step=(lambda rec: progress.update(1)) if progress is not None else None,
            )
        ref = block["milp"]["cost"]
        for name in ("served", "network"):
            b = block[name]
            b["gap_to_milp_pct"] = (
                (b["cost"] - ref) / abs(ref) * 100 if len(b["steps"]) == len(block["milp"]["steps"]) else None
            )
        out[s.name] = {"multiplier": s.multiplier, "s0": s.s0, "seed": s.seed} | block
    return out
