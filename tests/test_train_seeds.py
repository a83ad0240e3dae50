"""eil run --train-seeds: several policies per method, mean and std over them."""

import json

import pytest

from eil.stages.evaluate import over_training_seeds


def _report(means, std):
    return {
        "success_rate": {"mean": means[0], "std": std, "per_seed": []},
        "min_distance": {"mean": means[1], "std": std, "per_seed": []},
    }


def test_figures_over_training_seeds_by_hand():
    combined = over_training_seeds([_report((0.2, 0.05), 0.1), _report((0.6, 0.03), 0.3)])
    assert combined["training_seeds"] == 2
    s = combined["success_rate"]
    assert s["mean"] == pytest.approx(0.4) and s["std"] == pytest.approx(0.2)
    assert s["per_seed"] == [0.2, 0.6] and s["eval_std"] == pytest.approx(0.2)
    assert "final_success_rate" not in combined  # in neither report
    one = _report((0.5, 0.1), 0.1)
    assert over_training_seeds([one]) is one


def test_run_with_two_training_seeds(tmp_path, eil_cli):
    out = tmp_path / "run"
    r = eil_cli(
        "run",
        "--task",
        "reach",
        "--profile",
        "tiny",
        "--methods",
        "random,bc",
        "--train-seeds",
        "2",
        "--out",
        out,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    configs = [
        json.loads((out / "policies" / p / "config.json").read_text()) for p in ("bc", "bc-s1")
    ]
    assert [c["seed"] for c in configs] == [0, 1]  # policies/bc, policies/bc-s1 ...
    evals = [json.loads((out / "eval" / p / "report.json").read_text()) for p in ("bc", "bc-s1")]
    results = json.loads((out / "results.json").read_text())
    bc = results["methods"]["BC"]
    assert results["train_seeds"] == 2 and bc["training_seeds"] == 2
    assert bc["success_rate"]["per_seed"] == [e["success_rate"]["mean"] for e in evals]
    assert "training_seeds" not in results["methods"]["Random"]  # nothing trained
    r = eil_cli("results", out)
    assert r.returncode == 0 and "spread over 2 training seeds" in r.stdout, r.stdout
