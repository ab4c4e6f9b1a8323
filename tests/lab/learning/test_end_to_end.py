"""Tiny case, real code paths: data -> two trained networks -> ensemble of two -> models/ -> controller."""

import json

import numpy as np
import pytest
import torch

from lab.learning.selection import select
from lab.learning.train import GRIDS, bf16_kernels, sweep
from lab.simulation.closed_loop import closed_loop_controller
from lab.simulation.episode import EpisodeSpec, episode
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.errors import EnsembleError
from service.inference.ensemble import load_ensemble
from service.inference.labels import check
from service.inference.manifest import verify
from tests.conftest import plant_for
from tests.lab.learning.conftest import TINY


@pytest.fixture(scope="module")
def models(tiny_nets, tmp_path_factory):
    out = tmp_path_factory.mktemp("models")
    select(tiny_nets, out, episodes=2, size=2, steps=4, test_episodes=1, progress=False)
    return out


def test_sweep_saves_weights_config_and_curves(tiny_nets):
    runs = sorted((tiny_nets / "runs").iterdir())
    assert len(runs) == 2
    for run in runs:
        state = torch.load(run / "weights.pt", weights_only=True)
        assert "lstm.weight_ih_l0" in state and "seen" in state
        curves = json.loads((run / "curves.json").read_text())
        assert len(curves["val_loss"]) >= 1


def test_manifest_orders_networks_and_records_provenance(models, tiny):
    man = json.loads((models / "manifest.json").read_text())
    assert man["case_digest"] == tiny.digest and len(man["networks"]) == 2
    gaps = [n["scores"]["mean_gap"] for n in man["networks"]]
    assert gaps == sorted(gaps)
    assert man["dataset"]["hash"] and man["held_out"]["episodes"] == 1 and len(man["normaliser"]["lo"]) == 44
    assert [d["demand"] for d in man["dataset"]["demand"]] == [TINY.demand]  # what demand it was trained on
    assert man["dataset"]["demand"][0]["range"] == [TINY.demand_low, TINY.demand_high]
    assert verify(models) == []


def test_selection_stores_the_training_distribution_and_the_controller_reports_it(models, tiny):
    man = json.loads((models / "manifest.json").read_text())
    d = man["distribution"]
    assert len(d["lo"]) == len(d["s0_edges"]) + 1 and len(d["lo"][0]) == len(man["normaliser"]["lo"])
    assert d["threshold"] >= 0 and set(d["blocks"]) == {"waiting", "depot", "time", "rates", "units"}
    ens = load_ensemble(models, tiny)
    state = plant_for(tiny, 7).state(10)
    res = Controller(tiny, ens, ControlConfig.offline(budget_s=30.0)).decide(state)
    assert res.in_distribution == ens.screen(state, ens.reduce(state)) and res.in_distribution is not None


def test_loaded_ensemble_drives_the_learned_controller(models, tiny):
    ens = load_ensemble(models, tiny)
    assert len(ens) == 2 and ens.version == json.loads((models / "manifest.json").read_text())["version"]
    ep = episode(
        tiny,
        closed_loop_controller(tiny, ens),
        EpisodeSpec.draw(tiny, 7),
        steps=3,
        horizon=10,
        on_step=lambda rec: [check(tiny, c) == [] or pytest.fail("invalid candidate") for c in ens.predict(rec.state)],
    )
    assert len(ep.steps) == 3 and np.isfinite(ep.cost)
    assert all(
        s.outcome.source in ("network:0", "network:1", "fallback:shift", "fallback:keep_order", "fallback:milp")
        for s in ep.steps
    )


def test_loader_refuses_other_case_format_or_damaged_weights(models, tiny, beijing, tmp_path):
    with pytest.raises(EnsembleError, match="digest"):
        load_ensemble(models, beijing)
    man = json.loads((models / "manifest.json").read_text())
    bad = tmp_path / "m"
    bad.mkdir()
    (bad / "weights").mkdir()
    for n in man["networks"]:
        (bad / n["file"]).write_bytes((models / n["file"]).read_bytes())
    (bad / "manifest.json").write_text(json.dumps(man | {"format": "resched-models/0"}))
    with pytest.raises(EnsembleError, match="format"):
        load_ensemble(bad, tiny)
    (bad / "manifest.json").write_text(json.dumps(man))
    (bad / man["networks"][0]["file"]).write_bytes(b"tampered")
    assert verify(bad) and "sha256" in verify(bad)[0]
    with pytest.raises(EnsembleError, match="sha256"):
        load_ensemble(bad, tiny)
    with pytest.raises(EnsembleError, match="not found"):
        load_ensemble(tmp_path / "nowhere", tiny)


def test_horizon_mismatch_is_an_ensemble_error(models, tiny):

    with pytest.raises(EnsembleError, match="horizon"):
        load_ensemble(models, tiny).predict(plant_for(tiny, 0).state(12))


def test_joint_encoding_setting_trains_and_predicts_valid_plans(tiny_nets, tiny, tmp_path):
    import shutil

    from lab.learning.train import TrainConfig, train_run
    from service.inference.ensemble import runs_ensemble

    for name in ("prepared.npz", "prepared.json"):  # a private copy: the other tests see exactly two runs
        shutil.copy(tiny_nets / name, tmp_path / name)
    cfg = TrainConfig(hidden=8, epochs=2, labels="joint", joint_threshold=1)
    summary = train_run((str(tmp_path), cfg))
    assert summary["model"]["joint"] and summary["model"]["classes"] == [len(summary["model"]["joint"])]
    ens = runs_ensemble(tiny, tmp_path, [cfg.name])
    assert check(tiny, ens.predict(plant_for(tiny, 0).state(10))[0]) == []


@pytest.mark.skipif(not bf16_kernels(), reason="this CPU has no bfloat16 kernels (AVX-512 or AMX)")
def test_bf16_training_keeps_float32_weights_the_service_loads(tiny_nets, tiny, tmp_path):
    """A bf16 run autocasts only its training step: the weights it saves are float32 and predict valid plans;
    an unknown precision is refused before any training."""
    import shutil

    from lab.learning.train import TrainConfig, train_run
    from service.inference.ensemble import runs_ensemble

    for name in ("prepared.npz", "prepared.json"):
        shutil.copy(tiny_nets / name, tmp_path / name)
    cfg = TrainConfig(hidden=8, epochs=2, precision="bf16")
    summary = train_run((str(tmp_path), cfg))
    assert cfg.name.endswith("_bf16") and np.isfinite(summary["best_val_loss"])
    state = torch.load(tmp_path / "runs" / cfg.name / "weights.pt", weights_only=True)
    assert all(v.dtype == torch.float32 for k, v in state.items() if v.is_floating_point())
    ens = runs_ensemble(tiny, tmp_path, [cfg.name])
    assert check(tiny, ens.predict(plant_for(tiny, 0).state(10))[0]) == []
    with pytest.raises(ValueError, match="precision: bad value"):
        train_run((str(tmp_path), TrainConfig(hidden=8, epochs=1, precision="fp8")))


@pytest.mark.parametrize("kernels", [True, False])
def test_auto_precision_follows_the_cpu_and_a_sweep_resumes_across_cpus(
    tiny_data, tiny_nets, tmp_path, monkeypatch, kernels
):
    """ "auto" is bf16 for large nets only where the CPU has bfloat16 kernels (oneDNN has no bf16 LSTM on an
    AVX2 CPU: the training step raised there); an explicit bf16 there is refused before any training; and a
    large "auto" run finished on the other kind of CPU counts as done, so the sweep does not train it again."""
    import shutil

    from lab.learning import train
    from lab.learning.train import TrainConfig, finished, sweep, train_run

    monkeypatch.setattr(train, "bf16_kernels", lambda: kernels)
    big, small = TrainConfig(hidden=256, precision="auto"), TrainConfig(hidden=32, precision="auto")
    assert big.bf16 is kernels and not small.bf16 and small.names == (small.name,)
    assert big.name.endswith("_bf16") is kernels and len(big.names) == 2
    if not kernels:
        with pytest.raises(ValueError, match="precision: 'bf16' needs a CPU with bfloat16 kernels"):
            train_run((str(tiny_nets), TrainConfig(hidden=8, epochs=1, precision="bf16")))

    out = tmp_path / "sweep"
    shutil.copytree(tiny_nets, out)
    cfg = TrainConfig(hidden=128, epochs=1, precision="auto")
    other = out / "runs" / cfg.names[1]  # the run as the other kind of CPU named it
    other.mkdir(parents=True)
    (other / "config.json").write_text(json.dumps({"name": other.name}))
    assert finished(out, cfg) == other / "config.json"
    grid = tmp_path / "grid.yaml"
    grid.write_text("base: {hidden: 128, epochs: 1, precision: auto}\n")
    assert sweep(tiny_data, grid, out, progress=False) == [{"name": other.name}]
    assert not (out / "runs" / cfg.name).exists()


def test_a_stopped_run_resumes_at_its_last_epoch_as_if_never_stopped(tiny_nets, tmp_path, monkeypatch):
    """A sweep stopped mid-run (the end of a working session) loses no whole epoch: the run resumes from its
    checkpoint to the very weights and curves of a run never stopped (dropout and plateau make that need the
    RNG, optimiser and scheduler states), within the same wall-clock budget. A checkpoint of other settings
    under the same name, or of another preparation of the data, is not resumed."""
    import shutil
    from dataclasses import replace

    from lab.learning import train
    from lab.learning.train import CHECKPOINT, TrainConfig, train_run

    def copy(key):
        (tmp_path / key).mkdir()
        for name in ("prepared.npz", "prepared.json"):
            shutil.copy(tiny_nets / name, tmp_path / key / name)
        return tmp_path / key

    def curves(d, c):
        return json.loads((d / "runs" / c.name / "curves.json").read_text())

    def weights(d, c):
        return torch.load(d / "runs" / c.name / "weights.pt", weights_only=True)

    whole, stopped, late, other, fresh, refiltered = (
        copy(k) for k in ("whole", "stopped", "late", "other", "fresh", "refiltered")
    )
    info = json.loads((refiltered / "prepared.json").read_text())  # the same data, another gap filter
    (refiltered / "prepared.json").write_text(json.dumps(info | {"dataset": info["dataset"] | {"max_gap": 0.5}}))
    cfg = TrainConfig(lr=1.0, hidden=8, epochs=10, dropout=0.5, plateau=True, patience=100)
    summary = train_run((str(whole), cfg))
    assert curves(whole, cfg)["lr"][-1] < cfg.lr  # the scheduler halved it after the stop: its state counts

    save, saved = train._save_checkpoint, []

    def save_then_stop(path, state):
        save(path, state)
        saved.append(path)
        if len(saved) == 3:
            raise KeyboardInterrupt  # the sweep is killed after the run's third epoch

    monkeypatch.setattr(train, "_save_checkpoint", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        train_run((str(stopped), cfg))
    monkeypatch.setattr(train, "_save_checkpoint", save)
    run = stopped / "runs" / cfg.name
    assert (run / CHECKPOINT).exists() and not (run / "config.json").exists()
    state = torch.load(run / CHECKPOINT, weights_only=True)
    for d in (late, refiltered, other):  # resumed, this checkpoint stops its run one epoch on: budget spent
        train._save_checkpoint(d / "runs" / cfg.name / CHECKPOINT, state | {"seconds": 60 * cfg.max_minutes})

    resumed = train_run((str(stopped), cfg))
    assert not (run / CHECKPOINT).exists()
    assert curves(stopped, cfg) == curves(whole, cfg) and len(curves(whole, cfg)["lr"]) == 10
    assert (resumed["best_val_loss"], resumed["test_loss"]) == (summary["best_val_loss"], summary["test_loss"])
    assert all(torch.equal(v, weights(whole, cfg)[k]) for k, v in weights(stopped, cfg).items())

    train_run((str(late), cfg))  # the wall-clock budget counts the time before the stop: one epoch more
    assert len(curves(late, cfg)["lr"]) == 4

    train_run((str(refiltered), cfg))  # the checkpoint is of another preparation: the run starts over
    assert curves(refiltered, cfg) == curves(whole, cfg) and len(curves(refiltered, cfg)["lr"]) == 10

    shorter = replace(cfg, epochs=8)  # the same name, other settings: the checkpoint is not its own
    assert shorter.name == cfg.name
    train_run((str(other), shorter))
    train_run((str(fresh), shorter))
    assert curves(other, shorter) == curves(fresh, shorter) and len(curves(other, shorter)["lr"]) == 8


def test_sweep_refuses_runs_of_other_data(tiny_nets, tmp_path):
    import shutil

    from lab.learning.dataset import generate
    from tests.lab.learning.conftest import TINY

    generate(tmp_path / "other", TINY, episodes=3, seed=50, progress=False)
    shutil.copytree(tiny_nets, tmp_path / "nets")
    with pytest.raises(ValueError, match="new --out"):
        sweep(tmp_path / "other", GRIDS / "tiny.yaml", tmp_path / "nets", progress=False)


def test_networks_on_the_full_state(tiny_data, tiny, tmp_path):
    """Method (V): the same sweep reads the full state; the in-memory ensemble predicts valid plans with it."""
    from service.inference.ensemble import runs_ensemble
    from service.inference.reduction import dimension

    out = tmp_path / "full"
    runs = sweep(tiny_data, GRIDS / "tiny.yaml", out, progress=False, state="full")
    info = json.loads((out / "prepared.json").read_text())
    assert info["state"] == "full" and info["input_dim"] == dimension(tiny, info["horizon"], "full")
    ens = runs_ensemble(tiny, out, [r["name"] for r in runs])
    assert ens.state == "full"
    assert all(check(tiny, c) == [] for c in ens.predict(plant_for(tiny, 0).state(info["horizon"])))


def test_selection_reuses_the_milp_reference_of_the_same_episodes(tiny_nets, tmp_path, monkeypatch):
    from lab.learning import selection

    ref = tmp_path / "reference.json"
    first = select(
        tiny_nets, tmp_path / "a", episodes=2, size=2, steps=3, test_episodes=1, progress=False, reference=ref
    )
    assert len(json.loads(ref.read_text())) == 3  # two selection episodes and one held-out
    kinds = []
    real = selection.closed_loop_job
    monkeypatch.setattr(selection, "closed_loop_job", lambda job: kinds.append(job[0]) or real(job))
    again = select(
        tiny_nets, tmp_path / "b", episodes=2, size=2, steps=3, test_episodes=1, progress=False, reference=ref
    )
    assert "milp" not in kinds and kinds.count("runs") == 2 * 2 + 1
    assert again["selection"]["milp_costs"] == first["selection"]["milp_costs"]
    longer = select(tiny_nets, tmp_path / "c", episodes=2, size=2, steps=4, progress=False, reference=ref)
    assert kinds.count("milp") == 2 and len(longer["selection"]["milp_costs"]) == 2  # other settings: solved anew


def test_full_state_at_the_memory_of_the_reduced_state(tiny_data, tiny, tmp_path):
    """Table 1's comparison: the full-state training split is thinned to what the reduced state fits in the same
    memory, seeded; validation and test stay whole, and the reduced state refuses the option."""
    from lab.learning.train import UNUSED, prepare, same_memory
    from service.inference.reduction import ReductionSpec, dimension

    whole = prepare(tiny_data, tmp_path / "whole", state="full")
    info = prepare(tiny_data, tmp_path / "budget", state="full", memory_of_reduced=True)
    spec = ReductionSpec(**info["reduction"])
    dr, df = (dimension(tiny, info["horizon"], k, spec) for k in ("reduced", "full"))
    mem = info["memory"]
    assert mem == {
        "reduced_dim": dr,
        "full_dim": df,
        "train_points_all": whole["records"]["train"],
        "train_points": whole["records"]["train"] * dr // df,
    }
    assert info["records"]["train"] == mem["train_points"] < whole["records"]["train"]
    assert info["records"]["val"] == whole["records"]["val"] and info["records"]["test"] == whole["records"]["test"]
    assert mem["train_points"] * df <= mem["train_points_all"] * dr  # within the reduced state's memory
    part = np.array([0] * 10 + [1, 2])
    thinned = same_memory(part, 3, 10)
    assert (thinned == 0).sum() == 3 and (thinned == UNUSED).sum() == 7 and list(thinned[-2:]) == [1, 2]
    assert np.array_equal(thinned, same_memory(part, 3, 10))  # seeded
    with pytest.raises(ValueError, match="full-state training set only"):
        prepare(tiny_data, tmp_path / "r", state="reduced", memory_of_reduced=True)


def test_a_preparation_without_its_arrays_rebuilds_them_from_the_data(tiny_data, tmp_path):
    """git keeps a sweep's runs and prepared.json, not the derivable prepared.npz: a resumed sweep rebuilds the
    same arrays, and refuses when the rebuilt split no longer matches the one its runs were trained on."""
    from lab.learning.train import prepare

    out = tmp_path / "prep"
    info = prepare(tiny_data, out)
    with np.load(out / "prepared.npz") as z:
        before = {k: z[k].copy() for k in z.files}
    (out / "prepared.npz").unlink()
    assert prepare(tiny_data, out) == json.loads((out / "prepared.json").read_text()) == info
    with np.load(out / "prepared.npz") as z:
        assert all(np.array_equal(before[k], z[k]) for k in before)
    (out / "prepared.npz").unlink()
    tampered = info | {"split": {k: v[::-1] for k, v in info["split"].items()}}
    (out / "prepared.json").write_text(json.dumps(tampered))
    with pytest.raises(ValueError, match="no longer give the split"):
        prepare(tiny_data, out)
    assert not (out / "prepared.npz").exists()
