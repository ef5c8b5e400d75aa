"""`vpdrake train` / `vpdrake evaluate` on a small config: models save, reload to the same numbers, bad files fail."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml

from vpdrake.training import bundled_configs, load_experiment


def vpdrake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *args], capture_output=True, text=True,
                          timeout=600)


def _config(tmp_path, algorithm: str, hp: dict, budget: int = 3, name: str = "small"):
    doc = {"name": name, "algorithm": algorithm, "workpiece": "flange", "budget": budget, "episodes": 60,
           "candidates": {"set": "seed-square", "step_x": 0.15, "step_y": 0.15, "z_offsets": [0.42],
                          "yaws_deg": [45.0, 225.0]},
           "hyperparameters": hp}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_bundled_seed_configs_load():
    names = bundled_configs()
    for run in ("01", "03", "04", "05", "06", "10", "11", "12", "14", "15", "16", "17", "18"):
        assert f"seed-run{run}" in names
        cfg = load_experiment(f"seed-run{run}")
        assert cfg.seed_result["final_mean_coverage"] > 0 and cfg.reward == "total_area"


@pytest.mark.parametrize("algorithm, hp, steps", [("qlearning", {"epsilon_decay": 0.98}, "180"),
                                                  ("dqn", {"learning_rate": 0.001, "net_arch": [32, 32]}, "300")])
def test_train_evaluate_reload(tmp_path, algorithm, hp, steps):
    cfg = _config(tmp_path, algorithm, hp, name=f"small-{algorithm}")
    out = tmp_path / "run"
    r = vpdrake("train", str(cfg), "--steps", steps, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "model.zip").is_file() and (out / "config.yaml").is_file()
    results = []
    for k in range(2):
        j = tmp_path / f"eval{k}.json"
        r = vpdrake("evaluate", str(out / "model.zip"), "--episodes", "3", "--json", str(j))
        assert r.returncode == 0, r.stderr
        results.append(json.loads(j.read_text()))
    assert results[0]["coverage"] == results[1]["coverage"]
    c = results[0]["coverage"]["inspectable"]
    assert 0 < c["mean"] <= c["max"] <= 1
    assert results[0]["greedy_same_budget"]["inspectable"] > 0
    assert len(results[0]["best_rollout"]) == 3 and len(set(results[0]["best_rollout"])) == 3


def test_bad_and_mismatched_models_give_one_line(tmp_path):
    cfg = _config(tmp_path, "qlearning", {}, name="small-q")
    out = tmp_path / "run"
    assert vpdrake("train", str(cfg), "--steps", "30", "--out", str(out)).returncode == 0
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.yaml").write_text((out / "config.yaml").read_text())
    (bad / "model.zip").write_bytes(b"not a zip at all")
    r = vpdrake("evaluate", str(bad / "model.zip"))
    assert r.returncode == 2 and "not a zip" in r.stderr and "Traceback" not in r.stderr
    # The same model against a config with another action set: it says what it expects.
    other = yaml.safe_load((out / "config.yaml").read_text())
    other["candidates"]["yaws_deg"] = [45.0]
    (out / "config.yaml").write_text(yaml.safe_dump(other))
    r = vpdrake("evaluate", str(out / "model.zip"))
    assert r.returncode == 2 and "actions" in r.stderr and "Traceback" not in r.stderr


def test_ppo_on_the_continuous_environment(tmp_path):
    doc = {"name": "small-ppo", "algorithm": "ppo", "env": "continuous", "workpiece": "flange", "budget": 3,
           "episodes": 20, "candidates": {}, "hyperparameters": {"n_steps": 32, "batch_size": 16, "net_arch": [32, 32]}}
    cfg = tmp_path / "ppo.yaml"
    cfg.write_text(yaml.safe_dump(doc))
    out = tmp_path / "run"
    r = vpdrake("train", str(cfg), "--steps", "64", "--out", str(out))
    assert r.returncode == 0, r.stderr
    j = tmp_path / "e.json"
    r = vpdrake("evaluate", str(out / "model.zip"), "--episodes", "2", "--json", str(j))
    assert r.returncode == 0, r.stderr
    res = json.loads(j.read_text())
    c = res["coverage"]
    assert 0 < c["inspectable"]["mean"] <= 1 and c["total_area"]["mean"] < c["inspectable"]["mean"]
    assert res["greedy_same_budget"]["inspectable"] > 0
    assert len(res["best_rollout"]) == 3 and all(len(a) == 2 for a in res["best_rollout"])
