"""The served models' lifecycle: load the ensemble, build the controller, warm it, and say which state it is in.

This is the composition root's loader and the one module of ``control`` that reaches into
``service.learning`` (by a plain import, at load time); the other modules see only
:class:`~service.control.predictor.Predictor`. The registry moves through named states
(``loading -> warming -> ready`` or ``failed``); readiness and ``GET /models`` read them. :meth:`ModelRegistry.load`
runs once per load (the API runs it in a background thread); :attr:`ModelRegistry.current` is what serves,
swapped in one assignment, so a later reload can replace it without a request seeing half of it.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from service.control.controller import ControlConfig, Controller
from service.control.predictor import EmptyEnsemble, Predictor
from service.mpc.state import MpcState
from service.network.case import Network

log = logging.getLogger("resched")
MANIFEST = "manifest.json"  # learning.manifest.MANIFEST, named here so a lean install (no learning package) starts


class ModelState(StrEnum):
    LOADING = "loading"
    WARMING = "warming"
    READY = "ready"
    FAILED = "failed"


@dataclass(frozen=True)
class Served:
    """The models that answer requests: the ensemble and the controller built on it."""

    predictor: Predictor
    controller: Controller


def load_predictor(models_dir: Path, network: Network) -> Predictor:
    """The bundled ensemble of ``models_dir``, or an :class:`EmptyEnsemble` when there is none.

    "None" means: no ``manifest.json`` in ``models_dir`` or the learning package is not installed. A manifest
    that is there but does not load raises (``EnsembleError``): a broken model is not silently ignored.
    """
    if not (Path(models_dir) / MANIFEST).is_file():
        return EmptyEnsemble(f"no {MANIFEST} in {models_dir}")
    try:
        from service.learning.ensemble import load_ensemble
    except ModuleNotFoundError as exc:  # a lean install without the learning package
        if not "service.learning.ensemble".startswith(exc.name or "\0"):
            raise
        return EmptyEnsemble("the learning package (service.learning) is not installed")
    return load_ensemble(Path(models_dir), network)


class ModelRegistry:
    """Loads, warms and holds the served models.

    ``warm_state`` gives the state of the warm-up solve (a real one, so the first request is not cold);
    ``on_loaded`` runs after the controller is built and before warming (the API restores the previous plan
    and exports the model version there). ``predictor`` replaces the bundled ensemble (tests).
    """

    def __init__(self, network: Network, models_dir: Path, config: ControlConfig,
                 warm_state: Callable[[], MpcState] | None = None, predictor: Predictor | None = None,
                 torch_threads: int | None = None, on_loaded: Callable[[Served], None] | None = None):
        self.network, self.models_dir, self.config = network, Path(models_dir), config
        self._warm_state, self._given, self._torch_threads, self._on_loaded = (
            warm_state, predictor, torch_threads, on_loaded)
        self.state = ModelState.LOADING
        self.error: str | None = None
        self.current: Served | None = None
        self._pending: Served | None = None  # loaded, being warmed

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
            predictor = self._given or load_predictor(self.models_dir, self.network)
            if len(predictor) and self._torch_threads and "torch" in sys.modules:
                sys.modules["torch"].set_num_threads(self._torch_threads)
            served = Served(predictor, Controller(self.network, predictor, self.config))
            self._pending = served
            if self._on_loaded is not None:
                self._on_loaded(served)
            self.state = ModelState.WARMING
            if self._warm_state is not None:
                t = time.perf_counter()
                res = served.controller.decide(self._warm_state(), record=False)
                log.info("warmed: %s via %s in %.3f s", res.status, res.source, time.perf_counter() - t)
            previous, self.current, self._pending = self.current, served, None
            self.error = None
            self.state = ModelState.READY
            if previous is not None:
                previous.controller.close()
        except Exception as exc:  # noqa: BLE001 - a failed load is a state readiness reports, not a crash
            self.error = f"{type(exc).__name__}: {exc}"
            self.state = ModelState.FAILED
            log.error("model registry failed: %s", self.error)

    def close(self) -> None:
        if self.current is not None:
            self.current.controller.close()
