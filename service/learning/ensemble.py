"""Ensemble selection (Alg. 2), the bundled ``models/`` directory, and its loader.

``models/manifest.json`` holds the format, the case digest, reduction and normalisation, the class map,
the ordered networks (config, closed-loop scores, weight file and sha256), the dataset size and hash, the
code revision and the creation time. :func:`load_ensemble` refuses a manifest for another case or format.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from service.errors import EnsembleError
from service.learning.labels import decode
from service.learning.parallel import Executor, LocalExecutor
from service.learning.reduction import Normaliser, ReductionSpec, state_vector
from service.mpc.episode import EpisodeSpec, episode, milp_controller
from service.mpc.state import Integers, MpcState
from service.network.case import Network, load_case

FORMAT = "resched-models/1"
MANIFEST = "manifest.json"


class Ensemble:
    """Ordered networks that map a state to candidate integers (one per network, in ensemble order)."""

    def __init__(self, network: Network, manifest: dict, models: list):
        self.network = network
        self.manifest = manifest
        self.version: str = manifest["version"]
        self.models = models
        self.horizon = int(manifest["horizon"])
        self.spec = ReductionSpec(**manifest["reduction"])
        self.state = manifest.get("state", "reduced")  # which learning state the networks read
        self.normaliser = Normaliser.from_json(manifest["normaliser"])

    def __len__(self) -> int:
        return len(self.models)

    def predict(self, state: MpcState) -> list[Integers]:
        import torch

        if state.horizon != self.horizon:
            raise EnsembleError(f"state horizon {state.horizon}: the ensemble {self.version} was trained for "
                                f"horizon {self.horizon}")
        x = torch.as_tensor(self.normaliser(state_vector(self.network, state, self.state, self.spec)))[None, :]
        return [decode(self.network, m.predict(x)[0]) for m in self.models]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _policy(model_json: dict, weights: Path):
    import torch

    from service.learning.model import ModelConfig, Policy

    model = Policy(ModelConfig.from_json(model_json))
    model.load_state_dict(torch.load(weights, map_location="cpu", weights_only=True))
    return model.eval()


def load_ensemble(path: Path, network: Network) -> Ensemble:
    """Load ``path/manifest.json`` and its weights; raises :class:`EnsembleError` saying what is wrong."""
    path = Path(path)
    try:
        manifest = json.loads((path / MANIFEST).read_text())
    except FileNotFoundError as exc:
        raise EnsembleError(f"{path / MANIFEST}: not found; run `resched ensemble select` or point at a models dir") from exc
    except json.JSONDecodeError as exc:
        raise EnsembleError(f"{path / MANIFEST}: not valid JSON ({exc})") from exc
    if manifest.get("format") != FORMAT:
        raise EnsembleError(f"{path / MANIFEST}: format {manifest.get('format')!r}, this code reads {FORMAT!r}; "
                            f"regenerate the models with this version")
    if manifest.get("case_digest") != network.digest:
        raise EnsembleError(f"{path / MANIFEST}: made for case {manifest.get('case')!r} with digest "
                            f"{str(manifest.get('case_digest'))[:12]}, but the loaded case {network.name!r} has "
                            f"{network.digest[:12]}; retrain for this case")
    problems = verify(path, manifest)
    if problems:
        raise EnsembleError(f"{path}: " + "; ".join(problems))
    try:
        models = [_policy(n["model"], path / n["file"]) for n in manifest["networks"]]
    except (RuntimeError, KeyError, TypeError, ValueError) as exc:
        raise EnsembleError(f"{path}: cannot load the weights ({exc})") from exc
    return Ensemble(network, manifest, models)


def verify(path: Path, manifest: dict | None = None) -> list[str]:
    """Problems with the weight files against the manifest's checksums (empty when all match)."""
    path = Path(path)
    if manifest is None:
        try:
            manifest = json.loads((path / MANIFEST).read_text())
        except (FileNotFoundError, json.JSONDecodeError) as exc:
            return [f"{path / MANIFEST}: {exc}"]
    out = []
    for n in manifest.get("networks", []):
        f = path / n["file"]
        if not f.is_file():
            out.append(f"{n['file']}: missing")
        elif _sha256(f) != n["sha256"]:
            out.append(f"{n['file']}: sha256 does not match the manifest")
    if not manifest.get("networks"):
        out.append("the manifest lists no networks")
    return out


# ------------------------------------------------------------------------------------------ selection


def _runs_ensemble(network: Network, directory: Path, names: list[str]) -> Ensemble:
    """An in-memory ensemble of trained runs (for closed-loop tests before ``models/`` exists)."""
    info = json.loads((directory / "prepared.json").read_text())
    models = []
    for name in names:
        cfg = json.loads((directory / "runs" / name / "config.json").read_text())
        models.append(_policy(cfg["model"], directory / "runs" / name / "weights.pt"))
    manifest = {"version": f"runs:{'+'.join(names)}", "horizon": info["horizon"], "reduction": info["reduction"],
                "state": info.get("state", "reduced"),
                "normaliser": info["normaliser"]}
    return Ensemble(network, manifest, models)


def closed_loop_job(job: tuple) -> dict:
    """Closed-loop costs on ``seeds``: ``("milp", case, ...)`` or ``("runs", case, ..., directory, names)``."""
    from service.control.closed_loop import closed_loop_controller
    from service.control.controller import ControlConfig

    kind, case, seeds, steps, horizon, time_limit, mip_gap, *rest = job
    net = load_case(case)
    if kind == "milp":
        controller = milp_controller(net, time_limit, mip_gap, threads=1)
    else:
        directory, names = rest
        config = ControlConfig(budget_s=time_limit, milp_s=time_limit)
        controller = closed_loop_controller(net, _runs_ensemble(net, Path(directory), list(names)), config)
    costs, learned, total, seconds = [], 0, 0, 0.0
    for seed in seeds:
        ep = episode(net, controller, EpisodeSpec.draw(net, seed), steps, horizon)
        costs.append(ep.cost)
        learned += sum(s.outcome.source.startswith("network") for s in ep.steps)
        total += len(ep.steps)
        seconds += sum(s.outcome.time for s in ep.steps)
    return {"costs": costs, "steps": total, "feasible_before_fallback": learned / max(total, 1),
            "seconds_per_step": seconds / max(total, 1)}


def gaps(costs: list[float], reference: list[float]) -> np.ndarray:
    """Relative closed-loop cost above the MILP per episode."""
    c, r = np.asarray(costs), np.asarray(reference)
    return (c - r) / np.maximum(np.abs(r), 1e-9)


def select(networks: Path, out: Path, episodes: int = 10, size: int = 15, seed: int = 100_000,
           steps: int = 30, test_episodes: int = 0, time_limit: float = 240.0, mip_gap: float = 1e-3,
           executor: Executor | None = None, progress: bool = True, reference: Path | None = None) -> dict:
    """Rank every trained run by mean closed-loop gap to the MILP on the same episodes; write the best ``size``.

    Selection episodes use seeds ``seed ..`` (not the dataset's); ``test_episodes`` more, after them, score
    the selected ensemble as a whole on held-out episodes. ``reference`` is a JSON file that keeps the MILP's
    closed-loop results per episode, so that selecting a second ensemble (e.g. on the full state) on the same
    episodes does not solve the same MILPs again.
    """
    networks, out = Path(networks), Path(out)
    info = json.loads((networks / "prepared.json").read_text())
    names = sorted(p.name for p in (networks / "runs").iterdir() if (p / "config.json").exists())
    if not names:
        raise ValueError(f"{networks}/runs: no trained networks; run `resched train` first")
    case, horizon = info["case"], info["horizon"]
    net = load_case(case)
    sel_seeds = list(range(seed, seed + episodes))
    test_seeds = list(range(seed + episodes, seed + episodes + test_episodes))
    common = (steps, horizon, time_limit, mip_gap)
    methods = [("milp",)] + [("runs", str(networks), (n,)) for n in names]
    executor = executor or LocalExecutor(1)
    milp, *results = _closed_loop(executor, case, methods, sel_seeds, common, progress, "closed-loop tests", reference)
    scored = []
    for name, r in zip(names, results):
        g = gaps(r["costs"], milp["costs"])
        scored.append((float(g.mean()), name, {"mean_gap": float(g.mean()), "max_gap": float(g.max()),
                                               "feasible_before_fallback": r["feasible_before_fallback"],
                                               "seconds_per_step": r["seconds_per_step"]}))
    scored.sort(key=lambda t: (t[0], t[1]))
    chosen = scored[:size]
    held_out = None
    if test_seeds:
        chosen_names = tuple(n for _, n, _ in chosen)
        ref, ens = _closed_loop(executor, case, [("milp",), ("runs", str(networks), chosen_names)], test_seeds,
                                common, progress, "held-out test", reference)
        g = gaps(ens["costs"], ref["costs"])
        held_out = {"episodes": len(test_seeds), "seeds": [test_seeds[0], test_seeds[-1]], "steps": ens["steps"],
                    "mean_gap": float(g.mean()), "max_gap": float(g.max()),
                    "feasible_before_fallback": ens["feasible_before_fallback"],
                    "seconds_per_step": ens["seconds_per_step"], "milp_seconds_per_step": ref["seconds_per_step"]}
    return write_models(out, networks, info, chosen, {"episodes": episodes, "seeds": [seed, seed + episodes - 1],
                        "steps": steps, "milp_costs": milp["costs"], "ranked": [
                            {"name": n, **s} for _, n, s in scored]}, held_out, net)


def _closed_loop(executor: Executor, case: str, methods: list[tuple], seeds: list[int], common: tuple,
                 progress: bool, desc: str, reference: Path | None = None) -> list[dict]:
    """Every method on every seed, one job per (method, episode) so the slow MILP spreads over the workers."""
    from tqdm import tqdm

    jobs = [(m[0], case, [s], *common, *m[1:]) for m in methods for s in seeds]
    cache = json.loads(reference.read_text()) if reference and reference.exists() else {}
    digest = load_case(case).digest

    def key(job: tuple) -> str:  # the MILP's result depends on the case, the episode and the settings only
        return json.dumps([digest, job[2][0], *common])

    got = {i: cache[key(j)] for i, j in enumerate(jobs) if j[0] == "milp" and key(j) in cache}
    todo = [i for i in range(len(jobs)) if i not in got]
    bar = tqdm(total=len(todo), desc=desc, unit="ep", disable=not progress)
    for i, r in executor.run(closed_loop_job, [jobs[i] for i in todo]):
        got[todo[i]] = r
        if reference and jobs[todo[i]][0] == "milp":
            cache[key(jobs[todo[i]])] = r
            reference.parent.mkdir(parents=True, exist_ok=True)
            reference.write_text(json.dumps(cache))
        bar.update(1)
    bar.close()
    out = []
    for j in range(len(methods)):
        rs = [got[j * len(seeds) + e] for e in range(len(seeds))]
        steps = sum(r["steps"] for r in rs)
        out.append({"costs": [r["costs"][0] for r in rs], "steps": steps,
                    "feasible_before_fallback": sum(r["feasible_before_fallback"] * r["steps"] for r in rs) / max(steps, 1),
                    "seconds_per_step": sum(r["seconds_per_step"] * r["steps"] for r in rs) / max(steps, 1)})
    return out


def _revision() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                              cwd=Path(__file__).parent, check=True).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def write_models(out: Path, networks: Path, info: dict, chosen: list, selection: dict, held_out: dict | None,
                 net: Network) -> dict:
    """Copy the chosen weights into ``out/weights`` and write the manifest last (a reader never sees half)."""
    created = datetime.now(timezone.utc)
    (out / "weights").mkdir(parents=True, exist_ok=True)
    for old in (out / "weights").glob("*.pt"):
        old.unlink()
    members = []
    for rank, (_, name, scores) in enumerate(chosen):
        cfg = json.loads((networks / "runs" / name / "config.json").read_text())
        rel = f"weights/{rank:02d}_{name}.pt"
        shutil.copyfile(networks / "runs" / name / "weights.pt", out / rel)
        members.append({"rank": rank, "name": name, "file": rel, "sha256": _sha256(out / rel), "model": cfg["model"],
                        "train": cfg["train"], "training": {k: cfg[k] for k in ("epochs", "best_val_loss",
                        "test_loss", "test_accuracy", "seconds")}, "scores": scores})
    digest = hashlib.sha256("".join(m["sha256"] for m in members).encode()).hexdigest()[:8]
    manifest = {"format": FORMAT, "version": f"{created:%Y%m%dT%H%M%SZ}-{digest}", "created": created.isoformat(),
                "code_revision": _revision(), "case": info["case"], "case_digest": net.digest,
                "horizon": info["horizon"], "state": info.get("state", "reduced"), "reduction": info["reduction"],
                "normaliser": info["normaliser"],
                "class_map": info["class_map"], "dataset": info["dataset"] | {"records": info["records"]},
                "selection": selection, "held_out": held_out, "networks": members}
    tmp = out / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=1))
    tmp.replace(out / MANIFEST)
    return manifest
