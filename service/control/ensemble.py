"""The ensemble as the controller sees it: a ranked list of integer predictors, or none.

The learned ensemble (``service.learning.ensemble``) is loaded here behind one function so the service also
starts when ``models/`` holds no ensemble yet (or the learning package is absent): it then runs with an
:class:`EmptyEnsemble` and every request goes straight to the fallback ladder.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Protocol, runtime_checkable

from service.mpc.state import Integers, MpcState
from service.network.case import Network

MANIFEST = "manifest.json"


@runtime_checkable
class Predictor(Protocol):
    """What the controller needs from an ensemble: candidates in rank order, a version and metadata."""

    version: str
    manifest: dict

    def __len__(self) -> int: ...

    def predict(self, state: MpcState) -> list[Integers]: ...


class EmptyEnsemble:
    """No networks: the controller goes straight to the fallback ladder."""

    version = "none"

    def __init__(self, reason: str = "no ensemble"):
        self.manifest: dict = {}
        self.reason = reason

    def __len__(self) -> int:
        return 0

    def predict(self, state: MpcState) -> list[Integers]:
        return []


def load_predictor(models_dir: Path, network: Network) -> Predictor:
    """The bundled ensemble of ``models_dir``, or an :class:`EmptyEnsemble` when there is none.

    "None" means: no ``manifest.json`` in ``models_dir`` or the learning package is not installed. A manifest
    that is there but does not load raises (``EnsembleError``): a broken model is not silently ignored.
    """
    if not (models_dir / MANIFEST).is_file():
        return EmptyEnsemble(f"no {MANIFEST} in {models_dir}")
    try:
        module = importlib.import_module("service.learning.ensemble")
    except ModuleNotFoundError as exc:
        if not "service.learning.ensemble".startswith(exc.name or "\0"):
            raise
        return EmptyEnsemble("the learning package (service.learning) is not installed")
    return module.load_ensemble(models_dir, network)
