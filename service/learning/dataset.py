"""Closed-loop data acquisition (Alg. 1): MILP-controlled episodes, one resumable shard per episode.

A dataset directory holds ``dataset.json`` (case digest, settings, per-shard counts) and
``episode_<seed>.npz`` shards. Each shard has one row per step:

    full ``[S, D_full]``, reduced ``[S, D_red]`` float32    learning states (:mod:`service.learning.reduction`)
    labels ``[S, M, K]`` int16                             classes of the free services (-1 unless labelled)
    labelled ``[S]`` bool                                  optimal MILP (time-limited and failed solves are not)
    status ``[S]`` str, gap, objective, solve_time, stage_cost ``[S]`` float, s0 ``[S]`` int
    aborted ``[]`` str                                     why the episode stopped early ("" if it did not)

Rows are a pure function of (case, seed, settings), so a rerun skips shards that exist and gives the same
records; a settings change is refused rather than mixed into one dataset.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from service.learning.labels import encode
from service.learning.parallel import Executor, LocalExecutor
from service.learning.reduction import ReductionSpec, state_vector
from service.mpc.episode import EpisodeSpec, episode, milp_controller
from service.mpc.results import SolveStatus
from service.network.loader import load_case

MANIFEST = "dataset.json"
FORMAT = "resched-dataset/1"


@dataclass(frozen=True)
class DataSettings:
    """Everything that determines the records (besides the case and the seeds)."""

    case: str
    steps: int = 30
    horizon: int = 40
    time_limit: float = 240.0
    mip_gap: float = 1e-3
    segments: int = 4
    segment_length: int = 9

    @property
    def reduction(self) -> ReductionSpec:
        return ReductionSpec(self.segments, self.segment_length)


def shard_name(seed: int) -> str:
    return f"episode_{seed:06d}.npz"


def run_episode(job: tuple[DataSettings, int]) -> dict[str, np.ndarray]:
    """One MILP-controlled episode as arrays (runs in a worker)."""
    settings, seed = job
    net = load_case(settings.case)
    rows = []

    def on_step(rec):
        r = rec.result
        ok = rec.outcome.source == "milp" and r.status == SolveStatus.OPTIMAL
        labels = encode(net, r.integers) if ok else None
        rows.append((state_vector(net, rec.state, "full"), state_vector(net, rec.state, "reduced", settings.reduction),
                     labels, ok, r.status.value if rec.outcome.source == "milp" else SolveStatus.INFEASIBLE.value,
                     np.nan if r.mip_gap is None else r.mip_gap, r.objective, r.solve_time, rec.stage_cost, rec.s0))

    controller = milp_controller(net, settings.time_limit, settings.mip_gap, threads=1)
    ep = episode(net, controller, EpisodeSpec.draw(net, seed), settings.steps, settings.horizon, on_step=on_step)
    aborted = "" if ep.stopped is None else str(ep.stopped.reason)  # even the fallback LP is infeasible
    M, K = len(net.lines), settings.horizon - 2
    if not rows:
        return {"seed": np.array(seed), "aborted": np.array(aborted)}
    full, red, lab, ok, status, gap, obj, t, cost, s0 = zip(*rows)
    labels = np.stack([x if x is not None else np.full((M, K), -1) for x in lab]).astype(np.int16)
    return {"seed": np.array(seed), "full": np.stack(full), "reduced": np.stack(red), "labels": labels,
            "labelled": np.array(ok), "status": np.array(status), "gap": np.array(gap, dtype=float),
            "objective": np.array(obj, dtype=float), "solve_time": np.array(t, dtype=float),
            "stage_cost": np.array(cost, dtype=float), "s0": np.array(s0, dtype=int), "aborted": np.array(aborted)}


def _counts(arrays: dict) -> dict:
    status = arrays.get("status", np.array([], dtype=str))
    return {"steps": int(len(status)), "labelled": int(np.sum(arrays.get("labelled", 0))),
            "infeasible": int(np.sum(status == SolveStatus.INFEASIBLE.value)),
            "time_limit": int(np.sum(status == SolveStatus.TIME_LIMIT.value)),
            "solve_time": float(np.sum(arrays.get("solve_time", 0.0))), "aborted": bool(str(arrays.get("aborted", "")))}


def _write_shard(path: Path, arrays: dict) -> str:
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_manifest(out: Path, manifest: dict) -> None:
    tmp = out / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=1))
    os.replace(tmp, out / MANIFEST)


def generate(out: Path, settings: DataSettings, episodes: int, seed: int = 0, executor: Executor | None = None,
             progress: bool = True) -> dict:
    """Generate (or complete) a dataset of ``episodes`` episodes with seeds ``seed .. seed + episodes - 1``."""
    from tqdm import tqdm

    net = load_case(settings.case)
    settings.reduction.check(settings.horizon)
    out.mkdir(parents=True, exist_ok=True)
    path = out / MANIFEST
    manifest: dict[str, Any] = {"format": FORMAT, "case": settings.case, "case_digest": net.digest, "settings": asdict(settings),
                "shards": {}}
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("case_digest") != net.digest or old.get("settings") != asdict(settings):
            raise ValueError(f"{path}: made with other settings or another case ({old.get('settings')}); "
                             f"use a new --out directory")
        manifest["shards"] = old["shards"]
    seeds = [s for s in range(seed, seed + episodes)
             if not (shard_name(s) in manifest["shards"] and (out / shard_name(s)).exists())]
    executor = executor or LocalExecutor(1)
    t0, labelled = time.perf_counter(), 0
    bar = tqdm(total=len(seeds), desc="episodes", unit="ep", disable=not progress)
    for _, arrays in executor.run(run_episode, [(settings, s) for s in seeds]):
        s = int(arrays["seed"])
        digest = _write_shard(out / shard_name(s), arrays)
        manifest["shards"][shard_name(s)] = {"seed": s, "sha256": digest} | _counts(arrays)
        manifest["counts"] = totals(manifest)
        _write_manifest(out, manifest)
        labelled += _counts(arrays)["labelled"]
        bar.set_postfix(labels_per_min=f"{60 * labelled / max(time.perf_counter() - t0, 1e-9):.0f}")
        bar.update(1)
    bar.close()
    manifest["counts"] = totals(manifest)
    _write_manifest(out, manifest)
    return manifest


def totals(manifest: dict) -> dict:
    keys = ("steps", "labelled", "infeasible", "time_limit", "solve_time", "aborted")
    t = {k: sum(sh.get(k, 0) for sh in manifest["shards"].values()) for k in keys}
    return {"episodes": len(manifest["shards"])} | t


def load_records(directories: Path | Sequence[Path], kind: str = "reduced") -> dict[str, Any]:
    """The labelled records of one or more datasets: ``x [R, D]``, ``y [R, M, K]``, ``episode [R]`` (seed), ``s0 [R]``.

    Datasets may differ in how they were solved (e.g. the MILP time limit: only optimal solves are labelled
    either way), but not in what a record means: case, horizon and reduction must agree, and no episode seed
    may appear twice (the train/val/test split is by seed). ``manifest`` is the merged manifest; its shard
    names carry the dataset's folder name when there are several.
    """
    dirs = [Path(directories)] if isinstance(directories, (str, Path)) else [Path(d) for d in directories]
    manifests = [json.loads((d / MANIFEST).read_text()) for d in dirs]
    merged = _merge(dirs, manifests)
    xs, ys, eps, s0s = [], [], [], []
    for d, man in zip(dirs, manifests):
        for name in sorted(man["shards"]):
            with np.load(d / name) as z:
                if "labelled" not in z:
                    continue
                keep = z["labelled"]
                xs.append(z[kind][keep])
                ys.append(z["labels"][keep])
                s0s.append(z["s0"][keep])
                eps.append(np.full(int(keep.sum()), int(z["seed"])))
    if not xs:
        raise ValueError(f"{', '.join(map(str, dirs))}: no labelled records")
    return {"x": np.concatenate(xs), "y": np.concatenate(ys).astype(np.int64), "episode": np.concatenate(eps),
            "s0": np.concatenate(s0s), "manifest": merged}


MEANING = ("case", "horizon", "segments", "segment_length")  # settings that change what a record is


def _merge(dirs: list[Path], manifests: list[dict]) -> dict:
    """One manifest for several datasets; refuses datasets whose records mean different things."""
    if len(manifests) == 1:
        return manifests[0]
    first = manifests[0]
    seeds: dict[int, Path] = {}
    shards = {}
    for d, man in zip(dirs, manifests):
        if man["case_digest"] != first["case_digest"]:
            raise ValueError(f"{d}: made for case digest {man['case_digest'][:12]}, {dirs[0]} for "
                             f"{first['case_digest'][:12]}; datasets of different cases cannot be combined")
        for key in MEANING:
            if man["settings"][key] != first["settings"][key]:
                raise ValueError(f"{d}: settings.{key} = {man['settings'][key]!r}, {dirs[0]} has "
                                 f"{first['settings'][key]!r}; records of both cannot be combined")
        for name, sh in man["shards"].items():
            if sh["seed"] in seeds:
                raise ValueError(f"{d}: episode seed {sh['seed']} is also in {seeds[sh['seed']]}; "
                                 "generate with another --seed so the split by episode stays clean")
            seeds[sh["seed"]] = d
            shards[f"{d.name}/{name}"] = sh
    merged = {"format": first["format"], "case": first["case"], "case_digest": first["case_digest"],
              "settings": {k: first["settings"][k] for k in MEANING}
              | {"sources": [{"path": str(d), "settings": m["settings"]} for d, m in zip(dirs, manifests)]},
              "shards": shards}
    return merged | {"counts": totals(merged)}


def dataset_hash(manifest: dict) -> str:
    """One hash over the shard hashes: what the models were trained on."""
    h = hashlib.sha256()
    for name in sorted(manifest["shards"]):
        h.update(f"{name}:{manifest['shards'][name]['sha256']}\n".encode())
    return h.hexdigest()
