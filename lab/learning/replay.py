"""The states of a dataset episode, rebuilt by replaying its labels through the fixed-integer LP.

Why: a shard keeps each state's learning vectors (full and reduced), not the state. An input or a target computed
from the state itself needs the state: for example the queue a train meets under the trains before it, or a plan's
LP cost. An episode is a pure function of its seed and settings up to each step's decision. The decision applied is
the labels' integers with their times, and where those times are the fixed LP's, replaying the labels gives the
states back. Each rebuilt state's full vector is checked against the stored one, and the replay stops at the first
that differs, so it never hands out other states than the stored ones. In a sample of 36 episodes of the format-3
datasets (six of each), 33 came back whole and 3 stopped at steps 6, 7 and 29. The stored MILP answers there are
not their fixed LP's to the solver's tolerances: twice the fixed LP is 0.007-0.008 above the MILP's objective (so
its times, and the next state, differ slightly), once the fixed LP calls the MILP's integers infeasible. A step
the MILP did not answer has no labels (-1), so there is no decision to replay: the replay stops with that step's
state. Datasets made by earlier code (formats 1 and 2) do not replay: their first state already differs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lab.learning.dataset import ADDED_SETTINGS, FORMAT, MANIFEST, DataSettings, shard_name
from lab.simulation.episode import EpisodeSpec, StepOutcome, episode
from service.errors import DataError
from service.inference.labels import decode
from service.inference.reduction import state_vector
from service.mpc.solve import LpSession
from service.mpc.state import MpcState
from service.network.demand import draw_scaling
from service.network.loader import load_case

TOLERANCE = 1e-6  # largest difference between a rebuilt full vector and the stored one (float32 storage)


@dataclass(frozen=True)
class Replayed:
    """The states rebuilt and checked, one per step in order, and why the replay stopped before the episode's
    stored end (None: it did not)."""

    states: list[MpcState]
    stopped: str | None


def settings_of(directory: Path) -> DataSettings:
    """The settings a dataset of this code's format was generated with (its manifest, with the defaults of the
    settings added since)."""
    return _settings(directory, _manifest(directory))


def _manifest(directory: Path) -> dict:
    manifest = json.loads((directory / MANIFEST).read_text())
    if manifest.get("format") != FORMAT:
        raise DataError(f"{directory}: format {manifest.get('format')}, made by earlier code: its states do not replay")
    return manifest


def _settings(directory: Path, manifest: dict) -> DataSettings:
    try:
        return DataSettings(**(ADDED_SETTINGS | manifest["settings"]))
    except TypeError as e:
        raise DataError(f"{directory}: settings this code does not know ({e})") from None


class _Stop(Exception):
    """The replay ends here; the message says why."""


def replay(directory: Path, seed: int) -> Replayed:
    """The states of episode ``seed`` of the dataset in ``directory``, as far as they replay."""
    manifest = _manifest(directory)
    settings = _settings(directory, manifest)
    net = load_case(settings.case)
    if manifest.get("case_digest") != net.digest:
        raise DataError(f"{directory}: made for another version of the case {settings.case!r}")
    shard = directory / shard_name(seed)
    if not shard.exists():
        raise DataError(f"{directory}: no episode {seed} ({shard.name})")
    with np.load(shard) as z:
        if "full" not in z.files:
            return Replayed([], "the episode stored no step")
        labels, full = z["labels"].astype(int), z["full"]
    scaling = draw_scaling(net, seed, settings.demand_low, settings.demand_high, settings.demand, settings.demand_step)
    states: list[MpcState] = []

    def from_labels(state: MpcState) -> StepOutcome:
        i = len(states)
        if np.abs(state_vector(net, state, "full") - full[i]).max() > TOLERANCE:
            raise _Stop(f"step {i} is not the stored state")
        states.append(state)
        if (labels[i] < 0).any():
            raise _Stop(f"step {i} has no labels")
        res = LpSession(net, state).solve(decode(net, labels[i]))
        if not res.status.feasible:
            raise _Stop(f"the labels of step {i} are {res.status.value}")
        return StepOutcome(res.decision(), "labels", res, 0.0, 0.0)

    spec = EpisodeSpec.draw(net, seed, settings.early_share, settings.early_end)
    try:
        episode(net, from_labels, spec, len(full), settings.horizon, settings.forecast, scaling=scaling)
    except _Stop as stop:
        return Replayed(states, str(stop))
    return Replayed(states, None)
