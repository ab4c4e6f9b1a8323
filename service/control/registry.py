"""The served models' lifecycle: load the ensemble, build the controller, warm it, and say which state it is in.

This is the composition root's loader and the one module of ``control`` that reaches into
``service.inference``; the other modules see only :class:`~service.control.predictor.Predictor`. The registry moves through named states
(``loading -> warming -> ready`` or ``failed``); readiness and ``GET /models`` read them. :meth:`ModelRegistry.load`
runs once per load (the API runs it in a background thread); :attr:`ModelRegistry.current` is what serves,
swapped in one assignment, so a later reload can replace it without a request seeing half of it.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from enum import StrEnum
from pathlib import Path

from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.predictor import EmptyEnsemble, Predictor
from service.errors import ReloadBusy
from service.inference.ensemble import load_ensemble
from service.inference.manifest import MANIFEST
from service.mpc.state import MpcState
from service.network.case import Network

log = logging.getLogger("resched")


class ModelState(StrEnum):
    LOADING = "loading"
    WARMING = "warming"
    READY = "ready"
    FAILED = "failed"


@dataclass(frozen=True)
class Reload:
    """The outcome of the last reload: ``ok``, when, the version it switched to, or the error that kept the
    previous set serving; ``seconds`` it took (load, verify, warm)."""

    ok: bool
    at: datetime
    version: str | None
    error: str | None
    seconds: float


@dataclass(frozen=True)
class Served:
    """The models that answer requests: the ensemble and the controller built on it."""

    predictor: Predictor
    controller: Controller


def load_predictor(models_dir: Path, network: Network) -> Predictor:
    """The bundled ensemble of ``models_dir``, or an :class:`EmptyEnsemble` when there is none.

    "None" means: no ``manifest.json`` in ``models_dir``. A manifest that is there but does not load raises
    (``EnsembleError``): a broken model is not silently ignored.
    """
    if not (Path(models_dir) / MANIFEST).is_file():
        return EmptyEnsemble(f"no {MANIFEST} in {models_dir}")
    return load_ensemble(Path(models_dir), network)


class ModelRegistry:
    """Loads, warms and holds the served models.

    ``warm_state`` gives the state of the warm-up solve (a real one, so the first request is not cold);
    ``on_loaded`` runs after the controller is built and before warming (the API restores the previous plan
    and exports the model version there). ``predictor`` replaces the bundled ensemble (tests).
    """

    def __init__(
        self,
        network: Network,
        models_dir: Path,
        config: ControlConfig,
        warm_state: Callable[[], MpcState | None] | None = None,
        predictor: Predictor | None = None,
        torch_threads: int | None = None,
        on_loaded: Callable[[Served], None] | None = None,
    ):
        self.network, self.models_dir, self.config = network, Path(models_dir), config
        self._warm_state, self._given, self._torch_threads, self._on_loaded = (
            warm_state,
            predictor,
            torch_threads,
            on_loaded,
        )
        self.state = ModelState.LOADING
        self.error: str | None = None
        self.current: Served | None = None
        self._pending: Served | None = None  # loaded, being warmed
        self.last_reload: Reload | None = None
        self._reload_lock = threading.Lock()

    @property
    def predictor(self) -> Predictor:
        """The served ensemble (while warming: the one being warmed), or an empty one saying why there is none."""
        for served in (self.current, self._pending):
            if served is not None:
                return served.predictor
        return EmptyEnsemble("not loaded yet")

    @property
    def ready(self) -> bool:
        return self.state == ModelState.READY and self.current is not None

    def load(self) -> None:
        """Load the ensemble, build and warm its controller, then serve it; a failure is the state ``failed``."""
        try:
            self.state = ModelState.LOADING
            self._swap(self._build(on_warming=lambda: setattr(self, "state", ModelState.WARMING)))
            self.error = None
            self.state = ModelState.READY
        except Exception as exc:  # noqa: BLE001 - a failed load is a state readiness reports, not a crash
            self.error = f"{type(exc).__name__}: {exc}"
            self.state = ModelState.FAILED
            log.error("model registry failed: %s", self.error)

    def reload(self) -> Reload:
        """Load the models directory again, verify and warm the new set while the current one keeps serving,
        then switch in one assignment. A failure leaves the current set serving (and the state as it was) and
        is reported in :attr:`last_reload`; with nothing served yet (a failed start) a success makes it ready.
        One reload at a time: a second one meanwhile raises :class:`ReloadBusy`."""
        if not self._reload_lock.acquire(blocking=False):
            raise ReloadBusy("a model reload is already running")
        t = time.perf_counter()
        try:
            served = self._build(pending=False)
            self._swap(served)
            self.error, self.state = None, ModelState.READY
            self.last_reload = Reload(
                True, datetime.now(timezone.utc), served.predictor.version, None, time.perf_counter() - t
            )
            log.info("models reloaded: %s serves (%.1f s)", served.predictor.version, time.perf_counter() - t)
        except Exception as exc:  # noqa: BLE001 - a bad new set is an answer, the old set keeps serving
            self.last_reload = Reload(
                False, datetime.now(timezone.utc), None, f"{type(exc).__name__}: {exc}", time.perf_counter() - t
            )
            log.error("model reload failed, %s still serves: %s", self.predictor.version, self.last_reload.error)
        finally:
            self._reload_lock.release()
        return self.last_reload

    def _build(self, on_warming: Callable[[], None] | None = None, pending: bool = True) -> Served:
        """Load (verifying checksums and case), build the controller and warm it on one real state."""
        predictor = self._given or load_predictor(self.models_dir, self.network)
        if len(predictor) and self._torch_threads and "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(self._torch_threads)
        served = Served(predictor, Controller(self.network, predictor, self.config))
        if pending:
            self._pending = served
        if self._on_loaded is not None:
            self._on_loaded(served)
        if on_warming is not None:
            on_warming()
        state = self._warm_state() if self._warm_state is not None else None
        if state is not None:
            t = time.perf_counter()
            res = served.controller.decide(state, record=False)
            log.info("warmed: %s via %s in %.3f s", res.status, res.source, time.perf_counter() - t)
        return served

    def _swap(self, served: Served) -> None:
        """Serve ``served`` from now on. The previous controller is closed only after a whole budget has passed:
        a request that started on it still finishes on it."""
        previous, self.current, self._pending = self.current, served, None
        if previous is not None:
            timer = threading.Timer(2 * self.config.budget_s + 5, previous.controller.close)
            timer.daemon = True
            timer.start()

    def close(self) -> None:
        if self.current is not None:
            self.current.controller.close()
