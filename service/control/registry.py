"""Loading the served ensemble at the composition root: the one place that reaches into ``service.learning``.

:func:`load_predictor` is called by the API runtime (and any CLI that serves); ``control``'s other modules
see only :class:`~service.control.predictor.Predictor`.
"""

from __future__ import annotations

from pathlib import Path

from service.control.predictor import EmptyEnsemble, Predictor
from service.network.case import Network

MANIFEST = "manifest.json"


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
