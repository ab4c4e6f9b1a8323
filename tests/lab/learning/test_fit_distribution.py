"""The bundled ensemble's training distribution, fitted on its datasets by ``python -m lab ensemble distribution``:
it passes the training states and flags plant states whose demand lies outside the training data's range (below
0.4 x its lowest multiplier, above 1.6 x its highest); the fit refuses data that do not give the stored
normaliser."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lab.learning.dataset import load_records
from lab.learning.fit_distribution import fit_from_data
from lab.learning.selection import demand_range
from lab.simulation.episode import EpisodeSpec, scenario
from lab.simulation.plant import Plant
from service.control.predictor import Verdict
from service.errors import EnsembleError
from service.inference.ensemble import load_ensemble
from service.network.demand import DemandScaling
from service.network.loader import load_case

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def bundle():
    net = load_case("beijing")
    ens = load_ensemble(REPO / "models", net)
    assert ens.distribution is not None, (
        "models/manifest.json has no distribution: run `python -m lab ensemble distribution`"
    )
    return net, ens


def plant_state(net, seed: int, s0: int, multiplier: float):
    spec = EpisodeSpec(seed, s0, EpisodeSpec.draw(net, seed).depot)
    realised, _ = scenario(net, spec, scaling=DemandScaling(np.full((len(net.lines), 1), multiplier), 40))
    return Plant(net, realised, s0, spec.depot).state(40)


def test_the_bundle_passes_its_training_states(bundle):
    net, ens = bundle
    rec = load_records(REPO / "datasets" / "beijing-cert")
    x = ens.normaliser(rec["x"])
    verdicts = [ens.distribution.screen(a, s).verdict for a, s in zip(x, rec["s0"])]
    assert np.mean([v == Verdict.IN for v in verdicts]) >= 0.97


@pytest.mark.parametrize("side", ["light", "heavy"])
def test_the_bundle_flags_demand_outside_its_range_and_passes_nominal(bundle, side):
    net, ens = bundle
    lo, hi = demand_range(json.loads((REPO / "models" / "manifest.json").read_text()))
    multiplier = 0.4 * lo if side == "light" else 1.6 * hi
    starts = [(9_800_000 + i, s0) for i, s0 in enumerate((40, 60, 90, 120, 150))]
    nominal = [ens.screen(st, ens.reduce(st)) for st in (plant_state(net, seed, s0, 1.0) for seed, s0 in starts)]
    scaled = [ens.screen(st, ens.reduce(st)) for st in (plant_state(net, seed, s0, multiplier) for seed, s0 in starts)]
    assert all(v.verdict == Verdict.IN for v in nominal), [v.score for v in nominal]
    assert all(v.verdict == Verdict.OUT for v in scaled), [v.score for v in scaled]
    assert all(v.block in ("waiting", "rates") for v in scaled)


def test_the_fit_refuses_other_data_than_the_networks_were_trained_on(tmp_path):
    manifest = json.loads((REPO / "models" / "manifest.json").read_text())
    only = manifest | {"dataset": manifest["dataset"] | {"path": "datasets/beijing-cert"}}
    with pytest.raises(EnsembleError, match="hash"):
        fit_from_data(only, REPO)
