"""The service's process-wide state and its lifecycle: network, database, model registry, workers.

The model registry moves through named states (``loading -> warming -> ready`` or ``failed``), in a thread
started by the lifespan so the server answers ``/healthz`` and ``/readyz`` (false) while models load.
Warming solves one real state (the plant's, at a drawn episode start) so the first request is not cold.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from enum import StrEnum

from service.api.codec import integers_from_body
from service.control.controller import ControlConfig, Controller
from service.control.predictor import EmptyEnsemble, Predictor
from service.control.registry import load_predictor
from service.mpc.episode import EpisodeSpec
from service.mpc.plant import Plant
from service.network.case import Network
from service.network.loader import load_case
from service.network.demand import expected_rates
from service.observability import metrics
from service.settings import Settings
from service.storage.database import make_engine, ping, sessions
from service.storage.migrate import upgrade
from service.storage.repository import Repository

log = logging.getLogger("resched")


class ModelState(StrEnum):
    LOADING = "loading"
    WARMING = "warming"
    READY = "ready"
    FAILED = "failed"


class Runtime:
    """Everything a request needs, built once per process (see :func:`service.api.app.create_app`)."""

    def __init__(self, settings: Settings, network: Network | None = None, predictor: Predictor | None = None):
        self.settings = settings
        self.network = network or load_case(settings.case)
        self.expected = expected_rates(self.network)
        self.engine = make_engine(settings.url)
        self.repo = Repository(sessions(self.engine))
        self.state = ModelState.LOADING
        self.error: str | None = None
        self.ensemble: Predictor = EmptyEnsemble("not loaded yet")
        self._given = predictor
        self.controller: Controller | None = None
        self.executor = ThreadPoolExecutor(settings.max_concurrency, thread_name_prefix="control")
        self.shadow_executor = ThreadPoolExecutor(1, thread_name_prefix="shadow")
        self.shadow_slot = threading.BoundedSemaphore(1)  # at most one shadow MILP queued or running
        self.inflight = 0
        self._loader: threading.Thread | None = None
        self._stop = threading.Event()

    # ------------------------------------------------------------------------------------------ lifecycle

    def migrate(self) -> None:
        if self.settings.migrate_on_startup:
            upgrade(self.engine)

    def start(self) -> None:
        """Load and warm the models in the background."""
        self._loader = threading.Thread(target=self._load, name="model-loader", daemon=True)
        self._loader.start()

    def _load(self) -> None:
        s = self.settings
        try:
            if self._stop.wait(s.warm_delay_s):
                return
            predictor = self._given or load_predictor(s.models_dir, self.network)
            if len(predictor) and "torch" in sys.modules:
                sys.modules["torch"].set_num_threads(s.torch_threads)
            self.ensemble = predictor
            metrics.model_loaded.labels(predictor.version).set(1)
            self.controller = Controller(self.network, predictor, ControlConfig(
                budget_s=s.budget_s, milp_s=s.milp_fallback_s, top_k=s.top_k, highs_threads=s.highs_threads,
                warm_across_requests=s.warm_across_requests, certify=s.certify, polish_s=s.polish_s,
                polish_mip_gap=s.polish_mip_gap, streams=s.streams))
            self._restore_previous_plans()
            self.state = ModelState.WARMING
            t = time.perf_counter()
            spec = EpisodeSpec.draw(self.network, 0)
            plant = Plant(self.network, self.expected, spec.s0, spec.depot)
            res = self.controller.decide(plant.state(s.horizon), record=False)
            log.info("warmed on s0=%d: %s via %s in %.3f s", spec.s0, res.status, res.source, time.perf_counter() - t)
            self.state = ModelState.READY
        except Exception as exc:  # noqa: BLE001 - a failed load is a state readiness reports, not a crash
            self.error = f"{type(exc).__name__}: {exc}"
            self.state = ModelState.FAILED
            log.error("model registry failed: %s", self.error)
        finally:
            self.refresh_ready()

    def _restore_previous_plans(self) -> None:
        """Hand the controller each stream's last stored schedule as its previous plan, so that fallback (a), the
        shifted previous plan, survives a restart. Best effort: another case or horizon, or a database error, is
        skipped (that stream's ladder starts from the initial plan)."""
        try:
            found = self.repo.last_ok_responses(self.settings.streams)
        except Exception as exc:  # noqa: BLE001
            log.warning("previous plans not restored: %s: %s", type(exc).__name__, exc)
            return
        for stream, body in found.items():  # oldest first, so the LRU order is kept
            try:
                if body.get("horizon") != self.settings.horizon or body.get("schedule") is None:
                    continue
                integers = integers_from_body(self.network, body)
            except Exception as exc:  # noqa: BLE001
                log.warning("previous plan of stream %r not restored: %s: %s", stream, type(exc).__name__, exc)
                continue
            self.controller.restore(int(body["s0"]), integers, self.settings.horizon, stream)
            log.info("previous plan of stream %r restored from the decision for s0=%d", stream, body["s0"])

    def db_ok(self) -> bool:
        return ping(self.engine)

    def refresh_ready(self) -> bool:
        ok = self.state == ModelState.READY and self.db_ok()
        metrics.ready.set(1 if ok else 0)
        return ok

    def close(self) -> None:
        """Graceful: finish control calls in flight, drop queued shadow checks, close the database."""
        self._stop.set()
        if self.controller is not None:
            self.controller.cancel()  # polishes in flight answer with their plans now
        self.executor.shutdown(wait=True)
        self.shadow_executor.shutdown(wait=False, cancel_futures=True)
        if self.controller is not None:
            self.controller.close()
        self.engine.dispose()
        metrics.ready.set(0)
