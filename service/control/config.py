"""The controller's knobs, built from the service's settings in one place (:meth:`ControlConfig.from_settings`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from service.mpc.validation import Tolerances
from service.settings import Settings


@dataclass(frozen=True)
class ControlConfig:
    """The controller's knobs. The served values are the settings' (:meth:`from_settings`, the one place settings
    become a configuration); :meth:`offline` is the lab's controller, the same with polish and certificate off."""

    budget_s: float  # wall-time budget of one control call (RESCHED_BUDGET_S)
    milp_s: float  # time limit of the MILP fallback rung (RESCHED_MILP_FALLBACK_S)
    top_k: int  # ensemble members solved at once in parallel threads
    highs_threads: int
    warm_across_requests: bool
    certify: bool  # bound every LP-checked answer by the LP relaxation
    polish_s: float  # cap of the MILP polish after an LP-checked answer (0 = off)
    polish_mip_gap: float  # the polish stops once it proves this relative gap
    polish_scan_share: float  # share of the polish cap for LP-checking the other members first (0 = off)
    polish_descent_share: float  # share of the polish cap for the descent from the best member (0 = off)
    polish_target_gap: float  # past the cap the polish goes on while the certified gap is above this
    polish_max_s: float  # ... until this long after the call began (at most polish_s: never past the cap)
    own_plans: bool  # the scan checks the demand-built plans and the stream's previous plan too
    streams: int  # dispatch streams whose warm starts are kept (LRU)
    tolerances: Tolerances  # slack of the state validator's rules (RESCHED_STATE_TOLERANCE_*)
    polish_guard_s: float = 0.25  # a polish still running this long past its time limit is cancelled (no setting)

    @classmethod
    def from_settings(cls, settings: Settings, **overrides: Any) -> ControlConfig:
        """The served configuration of ``settings``, with ``overrides`` (field names) on top."""
        s = settings
        served: dict[str, Any] = dict(
            budget_s=s.budget_s,
            milp_s=s.milp_fallback_s,
            top_k=s.top_k,
            highs_threads=s.highs_threads,
            warm_across_requests=s.warm_across_requests,
            certify=s.certify,
            polish_s=s.polish_s,
            polish_mip_gap=s.polish_mip_gap,
            polish_scan_share=s.polish_scan_share,
            polish_descent_share=s.polish_descent_share,
            polish_target_gap=s.polish_target_gap,
            polish_max_s=s.polish_max_s,
            own_plans=s.own_plans,
            streams=s.streams,
            tolerances=Tolerances(operating_s=s.state_tolerance_s, pax=s.state_tolerance_pax),
        )
        return cls(**(served | overrides))

    @classmethod
    def served(cls, **overrides: Any) -> ControlConfig:
        """The configuration the service runs with its default settings (the environment is not read)."""
        return cls.from_settings(Settings.model_construct(), **overrides)

    @classmethod
    def offline(cls, **overrides: Any) -> ControlConfig:
        """The lab's controller: the served defaults with the polish (and its extension past the cap) and the
        certificate off (Alg. 1 and 2 and the evaluation's learned + LP methods measure the plan, not the anytime
        service around it)."""
        return cls.served(**({"polish_s": 0.0, "polish_max_s": 0.0, "certify": False} | overrides))
