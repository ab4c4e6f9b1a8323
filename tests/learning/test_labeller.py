"""The labeller's MIP start: the previous incumbent shifted by one service."""

import numpy as np
import pytest

from service.learning.labeller import CertifiedLabeller, LabelSettings, shift
from service.learning.labels import check, encode
from tests.conftest import plant_for


def test_shift_moves_every_free_service_one_ahead(tiny):
    plant = plant_for(tiny, 2)
    state = plant.state(10)
    lab = CertifiedLabeller(tiny, LabelSettings(start="previous"))
    out = lab(state)
    assert out.source == "milp" and lab.start_source == "none"  # no previous step yet
    c = encode(tiny, out.result.integers)
    nxt = shift(tiny, out.result.integers)
    assert check(tiny, nxt) == []
    assert np.array_equal(encode(tiny, nxt)[:, :-2], c[:, 1:-1])
    plant.apply(out.decision)
    lab(plant.state(10))
    assert lab.start_source == "previous"


def test_unknown_start_is_refused():
    with pytest.raises(ValueError, match="start: bad value"):
        LabelSettings(start="guess")
