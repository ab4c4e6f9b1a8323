"""The service's process-wide state and its lifecycle: network, database, model registry, workers.

The model lifecycle is :class:`service.control.registry.ModelRegistry` (``loading -> warming -> ready`` or
``failed``); the runtime runs its ``load()`` in a thread started by the lifespan so the server answers
``/healthz`` and ``/readyz`` (false) while models load, and gives it the warm-up state (the case's shipped
request, so the first request is not cold) and what to do once loaded (restore the previous
plan). :meth:`Runtime.reload` (``POST /models/reload``, SIGHUP) loads the directory again while the current
set serves and switches only when the new set verified and warmed.
"""

from __future__ import annotations

import importlib.metadata
import logging
import re
import threading
from concurrent.futures import ThreadPoolExecutor
from datetime import timedelta

from service.api.admission import Admission
from service.api.auth import keyring_of
from service.api.codec import integers_from_body
from service.api.example import example_state
from service.control.config import ControlConfig
from service.control.predictor import Predictor
from service.control.registry import ModelRegistry, ModelState, Reload, Served
from service.mpc.state import MpcState
from service.network.case import Network
from service.network.demand import expected_rates
from service.network.loader import load_case
from service.observability import metrics
from service.revision import source_revision
from service.settings import Settings
from service.storage.database import make_engine, ping, sessions
from service.storage.migrate import upgrade
from service.storage.repository import Repository

log = logging.getLogger("resched")
ABSOLUTE = re.compile(r"(?<![\w.:/])/(?:[\w.\-]+/)+[\w.\-]*")  # a POSIX path from the root (not inside a URL)


def package_version() -> str:
    try:
        return importlib.metadata.version("resched")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


__all__ = ["ModelState", "Runtime"]


class Runtime:
    """Everything a request needs, built once per process (see :func:`service.api.app.create_app`)."""

    def __init__(self, settings: Settings, network: Network | None = None, predictor: Predictor | None = None):
        s = settings
        self.settings = settings
        self.network = network or load_case(s.case)
        self.expected = expected_rates(self.network)
        self.engine = make_engine(s.url, s.sqlite_synchronous)
        self.repo = Repository(sessions(self.engine))
        self.registry = ModelRegistry(
            self.network,
            s.models_dir,
            ControlConfig.from_settings(s),
            warm_state=self._warm_state,
            predictor=predictor,
            torch_threads=s.torch_threads,
            on_loaded=self._on_loaded,
        )
        self.executor = ThreadPoolExecutor(s.max_concurrency, thread_name_prefix="control")
        self.shadow_executor = ThreadPoolExecutor(1, thread_name_prefix="shadow")
        self.shadow_slot = threading.BoundedSemaphore(1)  # at most one shadow MILP queued or running
        self.keyring = keyring_of(settings)
        self.admission = Admission(settings.max_concurrency, settings.queue_size, settings.queue_wait_s)
        self.version = package_version()
        self.revision = settings.revision or source_revision() or "unknown"
        self._loader: threading.Thread | None = None
        self._stop = threading.Event()

    # ------------------------------------------------------------------------------------------ the models

    @property
    def state(self) -> ModelState:
        return self.registry.state

    @property
    def error(self) -> str | None:
        return self.registry.error

    @property
    def ensemble(self) -> Predictor:
        return self.registry.predictor

    @property
    def controller(self):
        """The served controller, or None before the models are loaded."""
        return None if self.registry.current is None else self.registry.current.controller

    # ------------------------------------------------------------------------------------------ lifecycle

    def migrate(self) -> None:
        if self.settings.migrate_on_startup:
            upgrade(self.engine)
            log.info("database %s migrated to head", self.engine.url.render_as_string(hide_password=True))

    def start(self) -> None:
        """Load and warm the models in the background; start the retention thread when retention is set."""
        self._loader = threading.Thread(target=self._load, name="model-loader", daemon=True)
        self._loader.start()
        if self.settings.retention_days is not None:
            age = timedelta(days=self.settings.retention_days)
            threading.Thread(target=self._retain, args=(age,), name="retention", daemon=True).start()

    def _retain(self, age: timedelta) -> None:
        """Every ``retention_interval_s`` (first at start-up), delete what is older than ``age``."""
        while not self._stop.is_set():
            try:
                metrics.retention_deleted_total.inc(self.repo.prune(age))
            except Exception as exc:  # noqa: BLE001 - retention must never stop serving; it retries next period
                log.warning("retention run failed: %s: %s", type(exc).__name__, exc)
            self._stop.wait(self.settings.retention_interval_s)

    def _load(self) -> None:
        try:
            if self._stop.wait(self.settings.warm_delay_s):
                return
            self.registry.load()
            self._export()
        finally:
            self.refresh_ready()

    def _warm_state(self) -> MpcState | None:
        """The case's shipped request (:mod:`service.api.example`): the warm-up solves a real state."""
        return example_state(self.network, self.settings.horizon, self.expected)

    def _on_loaded(self, served: Served) -> None:
        self._restore_previous_plans(served)

    def _export(self) -> None:
        """Export what serves now (after a load or reload): the model version and the build info."""
        current = self.registry.current
        if current is not None:
            metrics.set_model_loaded(current.predictor.version)
            metrics.set_build_info(self.version, self.revision, current.predictor.version)
            log.info(
                "models %s serve: %d networks from %s",
                current.predictor.version,
                len(current.predictor),
                self.settings.models_dir.name,
            )

    def reload(self) -> Reload:
        """Load, verify and warm the models directory again and switch to it (POST /models/reload, SIGHUP);
        the old set keeps serving if the new one fails. Raises ``ReloadBusy`` while a reload runs."""
        outcome = self.registry.reload()
        metrics.model_reloads_total.labels("ok" if outcome.ok else "failed").inc()
        metrics.model_reload_failed.set(0 if outcome.ok else 1)
        if outcome.ok:
            self._export()
        self.refresh_ready()
        return outcome

    def _restore_previous_plans(self, served: Served) -> None:
        """Hand the controller each stream's last stored schedule as its previous plan, so that fallback (a), the
        shifted previous plan, survives a restart. Best effort: another case or horizon, or a database error, is
        skipped (that stream's ladder starts from the initial plan)."""
        try:
            found = self.repo.last_ok_responses(self.settings.streams)
        except Exception as exc:  # noqa: BLE001 - without them the ladders start from the initial plan, as before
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
            served.controller.restore(int(body["s0"]), integers, self.settings.horizon, stream)
            log.info("previous plan of stream %r restored from the decision for s0=%d", stream, body["s0"])

    def public(self, text: str | None) -> str | None:
        """``text`` (an error or reason) without the server's absolute paths: the models directory is named by
        its last component, anything else under the filesystem root by its file name."""
        if text is None:
            return None
        models = str(self.settings.models_dir.resolve())
        text = text.replace(models, self.settings.models_dir.name).replace(
            str(self.settings.models_dir), self.settings.models_dir.name
        )
        return ABSOLUTE.sub(lambda m: m.group(0).rsplit("/", 1)[-1], text)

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
        self.registry.close()
        self.engine.dispose()
        metrics.ready.set(0)
