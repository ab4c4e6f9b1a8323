"""The online controller as a closed-loop plug-in, so evaluation and ensemble selection run the served code path."""

from __future__ import annotations

from lab.simulation.episode import NoSchedule, timed
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.outcome import ControlStatus
from service.control.predictor import Predictor
from service.mpc.state import MpcState
from service.network.case import Network


def closed_loop_controller(network: Network, ensemble: Predictor, config: ControlConfig = ControlConfig.offline()):
    """``state -> StepOutcome`` over one :class:`Controller` (it keeps the previous plan between steps); a call
    without a schedule is an outcome with its status and reason, which ends the episode."""
    controller = Controller(network, ensemble, config)

    @timed
    def control(state: MpcState):
        out = controller.decide(state)
        if out.status != ControlStatus.OK:
            return NoSchedule(out.status, f"no schedule at s0={state.s0}: {out.status}: {out.reason}")
        return out.decision(), out.source, out.result

    return control
