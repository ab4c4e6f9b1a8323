"""Shared fixtures: the bundled cases and closed-loop states produced by the plant."""

import pytest

from service.mpc.episode import EpisodeSpec, scenario
from service.mpc.plant import Plant
from service.network.case import load_case


@pytest.fixture(scope="session")
def tiny():
    return load_case("tiny")


@pytest.fixture(scope="session")
def beijing():
    return load_case("beijing")


def plant_for(network, seed: int) -> Plant:
    spec = EpisodeSpec.draw(network, seed)
    realised, _ = scenario(network, spec)
    return Plant(network, realised, spec.s0, spec.depot)


@pytest.fixture(scope="session")
def beijing_state(beijing):
    return plant_for(beijing, 7).state(40)
