"""The reduced-against-full collation: memory from points and dimension, pairing only the shared configurations."""

import json

from bench.state_kinds import collate, report


def _sweep(root, state, dim, train, accuracies):
    root.mkdir()
    (root / "prepared.json").write_text(json.dumps({"state": state, "input_dim": dim,
                                                    "records": {"train": train, "val": 10, "test": 10}}))
    for name, acc in accuracies.items():
        (root / "runs" / name).mkdir(parents=True)
        (root / "runs" / name / "config.json").write_text(
            json.dumps({"name": name, "test_accuracy": acc, "epochs": 3, "seconds": 1.0}))
    return root


def test_memory_and_pairing(tmp_path):
    reduced = _sweep(tmp_path / "r", "reduced", 748, 4002, {"a": 0.60, "b": 0.70, "c": 0.65})
    full = _sweep(tmp_path / "f", "full", 4002, 748, {"a": 0.62, "b": 0.60})  # a prefix: c not trained
    result = collate([("reduced", reduced, None, None), ("full", full, None, None)])
    r, f = (e["sweep"] for e in result["entries"])
    assert r["memory_mb"] == f["memory_mb"] == 4002 * 748 * 4 / 1e6  # the same memory budget, fewer points
    p = result["entries"][1]["paired_with_first"]
    assert p["configurations"] == 2 and (p["other_better"], p["base_better"]) == (1, 1)
    assert abs(p["difference"]["min"] + 0.10) < 1e-12 and abs(p["difference"]["max"] - 0.02) < 1e-12
    text = report(result)
    assert "| full | 2 |" in text and "| reduced | 748 | 4,002 |" in text
