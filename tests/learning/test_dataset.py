import json
from dataclasses import replace

import numpy as np
import pytest

from service.learning import dataset
from service.learning.dataset import generate, load_records, shard_name
from tests.learning.conftest import TINY


def _rows(directory, seed):
    with np.load(directory / shard_name(seed)) as z:
        return {k: z[k] for k in z.files}


def test_manifest_counts_and_labels(tiny_data, tiny):
    man = json.loads((tiny_data / dataset.MANIFEST).read_text())
    assert man["case_digest"] == tiny.digest and man["counts"]["episodes"] == 6
    assert man["counts"]["labelled"] + man["counts"]["infeasible"] + man["counts"]["time_limit"] <= man["counts"]["steps"]
    rec = load_records(tiny_data)
    assert rec["x"].shape[1] == 7 * 6 + 1 + 1 and rec["y"].shape[1:] == (1, 8)
    assert rec["y"].min() >= 0 and rec["y"].max() < 12


def test_resume_skips_finished_shards_and_records_repeat(tmp_path, tiny_data, monkeypatch):
    generate(tmp_path, TINY, episodes=2, seed=0, progress=False)
    before = (tmp_path / shard_name(0)).stat().st_mtime_ns
    calls = []
    real = dataset.run_episode
    monkeypatch.setattr(dataset, "run_episode", lambda job: calls.append(job[1]) or real(job))
    man = generate(tmp_path, TINY, episodes=3, seed=0, progress=False)
    assert calls == [2] and man["counts"]["episodes"] == 3
    assert (tmp_path / shard_name(0)).stat().st_mtime_ns == before
    for seed in range(3):  # the same seed gives the same records as the session's dataset
        a, b = _rows(tmp_path, seed), _rows(tiny_data, seed)
        for k in ("full", "reduced", "labels", "labelled", "status", "s0", "objective", "stage_cost"):
            assert np.array_equal(a[k], b[k]), k


def test_other_settings_are_refused(tmp_path):
    generate(tmp_path, TINY, episodes=1, progress=False)
    with pytest.raises(ValueError, match="other settings"):
        generate(tmp_path, replace(TINY, steps=4), episodes=1, progress=False)


def test_datasets_combine_when_their_records_mean_the_same(tmp_path, tiny_data):
    other = tmp_path / "short-limit"
    generate(other, replace(TINY, time_limit=30.0), episodes=2, seed=100, progress=False)
    one, two = load_records(tiny_data), load_records(other)
    both = load_records([tiny_data, other])
    assert np.array_equal(both["x"], np.concatenate([one["x"], two["x"]]))
    assert np.array_equal(both["episode"], np.concatenate([one["episode"], two["episode"]]))
    man = both["manifest"]
    assert len(man["shards"]) == 8 and man["counts"]["labelled"] == len(both["x"])
    assert [s["settings"]["time_limit"] for s in man["settings"]["sources"]] == [TINY.time_limit, 30.0]
    assert dataset.dataset_hash(man) not in (dataset.dataset_hash(one["manifest"]), dataset.dataset_hash(two["manifest"]))


def test_combining_refuses_repeated_seeds_and_other_reductions(tmp_path, tiny_data):
    same_seeds = tmp_path / "again"
    generate(same_seeds, TINY, episodes=1, seed=0, progress=False)
    with pytest.raises(ValueError, match="seed 0 is also in"):
        load_records([tiny_data, same_seeds])
    coarse = tmp_path / "coarse"
    generate(coarse, replace(TINY, segments=1), episodes=1, seed=50, progress=False)
    with pytest.raises(ValueError, match="settings.segments"):
        load_records([tiny_data, coarse])
