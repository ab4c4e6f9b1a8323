"""Regenerate ``vi_500002.json``: the (VI) episode of seed 500002 on Beijing that reached a state the MILP proves
infeasible (docs/mpc.md), as the integers and decisions of every step.

Run from the repository root (about 3-5 min; the bundled ensemble and casadi are needed)::

    PYTHONPATH=$PWD python -m tests.lab.nonlinear.data.make_vi_500002

The decisions are re-timed by the NLP *without* the projection (``project=False``: Ipopt's point accepted at its own
1e-6 tolerance, as before the projection existed), which is what led the plant there. The file keeps what a test
needs to replay the episode without the ensemble: the learned controller's integers at each step and the
decision applied.
"""

from __future__ import annotations

import json
from pathlib import Path

from lab.nonlinear.nlp import nlp_controller
from lab.simulation.closed_loop import closed_loop_controller
from lab.simulation.episode import EpisodeSpec, episode
from service.control.config import ControlConfig
from service.inference.ensemble import load_ensemble
from service.mpc.solve import solve_milp
from service.network.loader import load_case

SEED, STEPS, HORIZON = 500002, 14, 40
OUT = Path(__file__).with_name("vi_500002.json")
REPO = Path(__file__).resolve().parents[3]


def main() -> None:
    net = load_case("beijing")
    spec = EpisodeSpec.draw(net, SEED)
    learned = closed_loop_controller(
        net, load_ensemble(REPO / "models", net), ControlConfig.offline(budget_s=240.0, milp_s=240.0)
    )
    controller = nlp_controller(net, learned, 240.0, **({"project": False} if _has_project() else {}))
    steps = []

    def record(rec):
        out, dec = rec.outcome, rec.outcome.decision
        ints = out.result.integers
        steps.append(
            {
                "s0": rec.s0,
                "source": out.source,
                "integers": {"units": [u.tolist() for u in ints.units], "order": [o.tolist() for o in ints.order]},
                "decision": {
                    "departure": [a.tolist() for a in dec.departure],
                    "arrival": [a.tolist() for a in dec.arrival],
                    "running": [a.tolist() for a in dec.running],
                    "units": list(dec.units),
                },
            }
        )
        print(rec.s0, out.source, flush=True)

    ep = episode(net, controller, spec, STEPS, HORIZON, on_step=record)
    final = ep.plant.state(HORIZON)
    last = {
        "s0": final.s0,
        "milp": solve_milp(net, final, 120.0).status.value,
        "stopped": None if ep.stopped is None else ep.stopped.reason,
    }
    OUT.write_text(
        json.dumps(
            {
                "seed": SEED,
                "horizon": HORIZON,
                "spec": {"s0": spec.s0, "depot": list(spec.depot)},
                "steps": steps,
                "after": last,
            }
        )
    )
    print("wrote", OUT, last)


def _has_project() -> bool:
    import inspect

    return "project" in inspect.signature(nlp_controller).parameters


if __name__ == "__main__":
    main()
