"""The model lifecycle: loading -> warming -> ready, or failed saying why; an empty ensemble without models."""

import json

from service.control.config import ControlConfig
from service.control.predictor import EmptyEnsemble
from service.control.registry import ModelRegistry, ModelState, load_predictor
from service.control.streams import DEFAULT_STREAM
from tests.control.control_support import FixedPredictor


def test_load_warms_and_serves(tiny, plant_state, tmp_path):
    seen = []
    reg = ModelRegistry(
        tiny,
        tmp_path,
        ControlConfig.offline(budget_s=5.0),
        warm_state=lambda: plant_state,
        predictor=FixedPredictor(tiny, [2]),
        on_loaded=lambda s: seen.append(reg.state),
    )
    assert reg.state == ModelState.LOADING and reg.current is None and len(reg.predictor) == 0
    reg.load()
    assert reg.state == ModelState.READY and reg.ready and reg.error is None
    assert seen == [ModelState.LOADING]  # on_loaded runs before warming
    assert reg.predictor.version == "test-fixed" and reg.current.controller.ensemble is reg.predictor
    warm = reg.current.controller.streams.get(DEFAULT_STREAM, plant_state.horizon)
    assert warm.previous is None and warm.basis is not None  # the warm-up is not a previous answer
    reg.close()


def test_a_failed_load_is_a_state_naming_the_error(tiny, tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "something-else"}))
    reg = ModelRegistry(tiny, tmp_path, ControlConfig.offline())
    reg.load()
    assert reg.state == ModelState.FAILED and not reg.ready and reg.current is None
    assert "EnsembleError" in reg.error and "format" in reg.error


def test_no_manifest_is_an_empty_ensemble(tiny, tmp_path):
    p = load_predictor(tmp_path, tiny)
    assert isinstance(p, EmptyEnsemble) and len(p) == 0 and "manifest.json" in p.reason
