"""Rebuilding a dataset episode's states from its labels: the stored vectors come back, and a drift stops it."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from lab.learning.dataset import MANIFEST, shard_name
from lab.learning.replay import replay, settings_of
from service.errors import DataError
from service.inference.reduction import state_vector
from service.network.loader import load_case

DATASETS = Path(__file__).resolve().parents[3] / "datasets"


def test_a_labelled_episode_comes_back_step_by_step():
    """Every step of a light early episode (all 30 labelled): the replayed state's s0 and both stored vectors, the
    reduced one with the dataset's own reduction (the replay itself checks only the full one)."""
    directory, seed = DATASETS / "beijing-light", 3200000
    settings = settings_of(directory)
    net = load_case(settings.case)
    back = replay(directory, seed)
    states = back.states
    assert back.stopped is None
    with np.load(directory / shard_name(seed)) as z:
        assert len(states) == len(z["s0"]) == 30
        for i, state in enumerate(states):
            assert state.s0 == z["s0"][i]
            reduced = state_vector(net, state, "reduced", settings.reduction)
            assert np.abs(reduced - z["reduced"][i]).max() < 1e-5


def test_the_replay_ends_with_the_first_step_the_milp_did_not_answer(tmp_path):
    """Step 3 without labels (as a step answered by a fallback is stored): its state is the last one."""
    directory, seed = DATASETS / "beijing-light", 3200000
    labels = _copy(directory, seed, tmp_path)
    labels[3] = -1
    _write(tmp_path, seed, labels)
    with np.load(directory / shard_name(seed)) as z:
        back = replay(tmp_path, seed)
        assert [s.s0 for s in back.states] == list(z["s0"][:4]) and back.stopped == "step 3 has no labels"


def test_a_dataset_made_by_earlier_code_or_a_missing_episode_is_an_error():
    with pytest.raises(DataError, match="made by earlier code"):
        replay(DATASETS / "beijing-tl10", 1004)
    with pytest.raises(DataError, match="no episode 3199999"):
        replay(DATASETS / "beijing-light", 3199999)


def test_the_replay_stops_where_the_labels_no_longer_give_the_stored_states(tmp_path):
    """One unit more or less on the run step 2 applies: from step 3 on the plant is not the one the states were
    stored from, and the replay hands out only the three states before."""
    directory, seed = DATASETS / "beijing-light", 3200000
    labels = _copy(directory, seed, tmp_path)
    labels[2, 0, 0] += 1 if labels[2, 0, 0] % 4 < 3 else -1  # the applied run: its units, its order row unchanged
    _write(tmp_path, seed, labels)
    back = replay(tmp_path, seed)
    assert len(back.states) == 3 and back.stopped == "step 3 is not the stored state"


def _copy(directory: Path, seed: int, to: Path) -> np.ndarray:
    """The episode's manifest into ``to``; its labels, to change and :func:`_write`."""
    shutil.copy(directory / MANIFEST, to)
    shutil.copy(directory / shard_name(seed), to / shard_name(seed))
    with np.load(directory / shard_name(seed)) as z:
        return z["labels"].copy()


def _write(directory: Path, seed: int, labels: np.ndarray) -> None:
    with np.load(directory / shard_name(seed)) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(directory / shard_name(seed), **(arrays | {"labels": labels}))
